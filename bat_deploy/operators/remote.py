"""The G1 wireless remote as an operator: what its keys mean, their rising edges, and the sticks.

Operator mapping used by bat-deploy (the de-facto Unitree start-up sequence, plus an e-stop chord):

============  ==========  ============================================================================
input         buttons     meaning
============  ==========  ============================================================================
``start``     start       PASSIVE -> RAMP (interpolate to the default pose)
``run``       A           HOLD -> RUN (policies take over)
``stop``      select      controlled stop: DAMP (held, damping commands keep going out); a second
                          select (in DAMP or PASSIVE) exits the runtime
``reset``     B           DAMP -> PASSIVE (zero torque); never restarts motion. The remote and the
                          runtime's terminal are the only places that can clear an e-stop
``estop``     L1 + R1     latched emergency damping; both shoulder buttons together, so one stray
                          thumb cannot trigger it, and it is not one of Unitree's own chords
                          (L2+R2 is the robot's debug/damping mode, L2+B/L2+A are sport-mode chords)
============  ==========  ============================================================================

Inputs are *levels* decoded from the key mask; :class:`RemoteEdges` turns them into rising edges (a held
button fires once), which is what a state machine should act on.

Sticks (:class:`StickMapping`): left stick forward/back = vx, left stick sideways = vy, right stick
sideways = yaw rate, each with a dead band and scaled to a conservative maximum; outside the dead band they
override the task's stand/walk velocity (dance segments ignore them), like the joystick walking mode of
Unitree's own deploy examples. Centred sticks give control back to the task.

Key bits 0..15 of the remote's mask (decoded from lowstate by :mod:`bat_deploy.backends.dds.remote`):
R1, L1, start, select, R2, L2, F1, F2, A, B, X, Y, up, right, down, left.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from bat_deploy.core.state import RobotState
from bat_deploy.operators.request import CMD_VEL_LIMITS, OperatorRequest


class Key(enum.IntFlag):
    """Bits of the key mask."""

    R1 = 1 << 0
    L1 = 1 << 1
    START = 1 << 2
    SELECT = 1 << 3
    R2 = 1 << 4
    L2 = 1 << 5
    F1 = 1 << 6
    F2 = 1 << 7
    A = 1 << 8
    B = 1 << 9
    X = 1 << 10
    Y = 1 << 11
    UP = 1 << 12
    RIGHT = 1 << 13
    DOWN = 1 << 14
    LEFT = 1 << 15


START_KEYS = int(Key.START)
RUN_KEYS = int(Key.A)
STOP_KEYS = int(Key.SELECT)
RESET_KEYS = int(Key.B)
ESTOP_KEYS = int(Key.L1 | Key.R1)
"""The e-stop chord: every one of these bits held."""


def parse_keys(spec: str) -> int:
    """Key mask of ``"start"``, ``"A"``, ``"L1+R1"`` ... (case-insensitive; ``estop`` = the e-stop chord).

    Raises ValueError listing the valid names.
    """
    mask = 0
    for name in spec.split("+"):
        key = name.strip().upper()
        if key == "ESTOP":
            mask |= ESTOP_KEYS
        elif key in Key.__members__:
            mask |= int(Key[key])
        else:
            valid = ", ".join([*Key.__members__, "ESTOP"])
            raise ValueError(f"unknown remote button {name.strip()!r}; valid: {valid}")
    return mask


def held(keys: int, chord: int) -> bool:
    """True when every bit of ``chord`` is held in ``keys``."""
    return keys & chord == chord


class RemoteEdges:
    """Rising edges of the operator inputs, updated once per tick from the key mask.

    After :meth:`update`, the attributes ``start``, ``run``, ``stop``, ``reset`` and ``estop`` are True only
    on the tick their chord becomes fully held. ``estop`` wins: while it fires, the others are False.
    """

    def __init__(self) -> None:
        self._prev = 0
        self.start = self.run = self.stop = self.reset = self.estop = False

    def update(self, keys: int) -> None:
        """Feed this tick's key mask."""
        prev, self._prev = self._prev, keys

        def edge(chord: int) -> bool:
            return held(keys, chord) and not held(prev, chord)

        self.estop = edge(ESTOP_KEYS)
        busy = self.estop or held(keys, ESTOP_KEYS)
        self.start = edge(START_KEYS) and not busy
        self.run = edge(RUN_KEYS) and not busy
        self.stop = edge(STOP_KEYS) and not busy
        self.reset = edge(RESET_KEYS) and not busy


@dataclass(frozen=True)
class StickMapping:
    """Sticks -> velocity command (pelvis heading frame).

    Attributes:
        vx_max: Forward speed at full left stick forward (m/s).
        vy_max: Lateral speed at full left stick left (m/s).
        yaw_max: Yaw rate at full right stick left (rad/s).
        dead_band: Stick deflection (of 1) below which an axis reads zero.
    """

    vx_max: float = CMD_VEL_LIMITS[0]
    vy_max: float = CMD_VEL_LIMITS[1]
    yaw_max: float = CMD_VEL_LIMITS[2]
    dead_band: float = 0.1


class RemoteOperator:
    """The wireless remote as an operator source of the runtime loop (``OperatorSource`` protocol):
    each tick, the key mask in ``state.remote.keys`` (decoded from lowstate) is turned into rising edges
    and OR-ed into the request: start -> ``start``, A -> ``run``, select -> ``stop``, B -> ``reset`` (a local
    reset: it may clear an e-stop), L1+R1 -> ``estop``.
    A stale state keeps the old mask, so no new edges appear from it. Deflected sticks set the request's
    velocity (see :class:`StickMapping`); the remote is polled before keyboard and network, so the
    operator holding it wins.

    Args:
        sticks: Stick mapping; None = sticks ignored.
    """

    def __init__(self, sticks: StickMapping | None = None) -> None:
        self.edges = RemoteEdges()
        self.sticks = sticks if sticks is not None else StickMapping()
        self._vel = np.zeros(3)

    def poll(self, state: RobotState, mode: int, t: float, req: OperatorRequest) -> None:
        """OR this tick's remote edges into ``req`` (fields start, run, stop, estop) and set its velocity
        from deflected sticks."""
        e = self.edges
        e.update(state.remote.keys)
        req.start |= e.start
        req.run |= e.run
        req.stop |= e.stop
        if e.reset:
            req.reset = True
            req.reset_network = False  # the operator at the robot
        if e.estop:
            req.estop = True
            req.estop_source = req.estop_source or "remote"
        m = self.sticks
        lx, ly, rx, _ry = state.remote.sticks
        vel = self._vel
        vel[0] = _axis(ly, m.dead_band) * m.vx_max
        vel[1] = -_axis(lx, m.dead_band) * m.vy_max
        vel[2] = -_axis(rx, m.dead_band) * m.yaw_max
        if (vel[0] or vel[1] or vel[2]) and not req.cmd_vel_active:
            req.cmd_vel[:] = vel
            req.cmd_vel_active = True

    def close(self) -> None:
        """Nothing to release (the remote arrives inside lowstate)."""


def _axis(value: float, dead_band: float) -> float:
    """A stick axis with a dead band, rescaled so the output still spans [-1, 1]; non-finite -> 0."""
    if not -1.5 < value < 1.5:  # also False for NaN
        return 0.0
    v = max(-1.0, min(1.0, float(value)))
    if abs(v) <= dead_band:
        return 0.0
    return (abs(v) - dead_band) / (1.0 - dead_band) * (1.0 if v > 0 else -1.0)


__all__ = ["ESTOP_KEYS", "RESET_KEYS", "RUN_KEYS", "START_KEYS", "STOP_KEYS", "Key", "RemoteEdges", "RemoteOperator",
           "StickMapping", "held", "parse_keys"]
