"""What operators ask for in one tick, and the protocol every operator input source implements."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.state import RobotState


@dataclass
class OperatorRequest(Stateful):
    """What the operators ask for in one tick, merged from the remote, keyboard and network.

    The loop owns one instance: every ``OperatorSource`` ORs its edges into it each tick, the state
    machine reads it, and :meth:`clear` resets it after the tick. ``bat_deploy.operators.inputs`` fills its
    own instance with the same fields (there ``estop`` is its latch).

    Attributes:
        start: Leave PASSIVE and ramp to the default pose.
        run: Hand over to the policies (from HOLD).
        stop: Damped stop (DAMP).
        estop: E-stop; overrides everything.
        estop_new: An e-stop arrived since the previous poll (operator inputs only).
        estop_source: Name of the source of the latest e-stop ("" when none).
        reset: Leave a latched DAMP to PASSIVE (never restarts motion by itself).
        reset_network: Every reset this tick came over the network (zenoh): it may not clear an e-stop.
        cmd_vel: Operator velocity command (vx m/s, vy m/s, yaw rate rad/s) in the pelvis heading frame,
            shape (3,); meaningful only while ``cmd_vel_active``.
        cmd_vel_active: Some operator holds a fresh non-zero velocity command this tick.
        task: Name of a newly selected task, or None.
    """

    STATE_FIELDS = ("start", "run", "stop", "estop", "estop_new", "estop_source", "reset", "reset_network",
                    "cmd_vel", "cmd_vel_active", "task")

    start: bool = False
    run: bool = False
    stop: bool = False
    estop: bool = False
    estop_new: bool = False
    estop_source: str = ""
    reset: bool = False
    reset_network: bool = False
    cmd_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cmd_vel_active: bool = False
    task: str | None = None

    def clear(self) -> None:
        """Reset every per-tick request (called after each tick; allocates nothing)."""
        self.start = self.run = self.stop = self.estop = self.reset = False
        self.estop_new = self.cmd_vel_active = self.reset_network = False
        self.estop_source = ""
        self.task = None


CMD_VEL_LIMITS: tuple[float, float, float] = (0.6, 0.3, 0.6)
"""The one set of operator velocity limits: largest |vx| (m/s), |vy| (m/s) and |yaw rate| (rad/s) that any
operator source (remote sticks, keyboard arrows, zenoh ``cmd_vel``) may ask for; the loop clamps to them."""


def clamp_cmd_vel(vel: np.ndarray) -> bool:
    """Clamp an operator velocity ``[vx, vy, yaw_rate]`` (shape (3,)) to :data:`CMD_VEL_LIMITS` in place;
    a non-finite component becomes 0. True when something was changed. No allocation."""
    changed = False
    for i in range(3):
        v, lim = float(vel[i]), CMD_VEL_LIMITS[i]
        c = max(-lim, min(lim, v)) if math.isfinite(v) else 0.0
        if c != v:
            vel[i] = c
            changed = True
    return changed


def clamped_cmd_vel(vx: float, vy: float, yaw_rate: float) -> tuple[float, float, float]:
    """``(vx, vy, yaw_rate)`` clamped to :data:`CMD_VEL_LIMITS` (non-finite -> 0)."""
    vx, vy, wz = (max(-lim, min(lim, float(v))) if math.isfinite(v) else 0.0
                  for v, lim in zip((vx, vy, yaw_rate), CMD_VEL_LIMITS, strict=True))
    return vx, vy, wz


class OperatorSource(Protocol):
    """Something the loop polls once per tick for operator requests (never blocks)."""

    def poll(self, state: RobotState, mode: int, t: float, req: OperatorRequest) -> None:
        """OR this source's requests for this tick into ``req``."""
        ...

    def close(self) -> None:
        """Release what the source holds (terminal mode, network subscriptions). Idempotent."""
        ...


__all__ = ["CMD_VEL_LIMITS", "OperatorRequest", "OperatorSource", "clamp_cmd_vel", "clamped_cmd_vel"]
