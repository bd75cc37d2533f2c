"""What the loop hands to its non-blocking sinks (telemetry, recorder) once per tick.

The loop owns one :class:`TickRecord` (a numpy structured scalar, allocated once) and fills it in place;
a sink must copy it (e.g. into a preallocated ring) and return at once. Events (state-machine transitions,
faults, switch decisions) are rare and go through :meth:`RunSink.on_event` as small dicts.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

STAGES: tuple[str, ...] = ("read", "task", "obs_d", "infer_d", "obs_c", "infer_c", "switch", "safety", "write",
                           "total")
"""Per-stage timing slots of one tick (microseconds), in execution order; ``total`` is the whole tick."""


def tick_dtype(num_joints: int) -> np.dtype:
    """Structured dtype of one tick record for a robot with ``num_joints`` joints.

    Fields: ``t`` (s, runtime clock), ``tick`` (loop tick), ``robot_tick`` (lowstate tick), ``mode`` (a
    :class:`~bat_deploy.core.enums.Mode`), ``active`` (a :class:`~bat_deploy.core.enums.Slot`), ``segment``
    (task segment index, -1 none),
    ``q``/``dq`` (rad, rad/s), ``q_target`` (written PD targets, rad), ``q_ref`` (reference joint positions
    of the active task, rad; NaN when there is none), ``action_d``/``action_c`` (raw actions of both
    controllers, 29-d after remap), ``imu_quat_wxyz``, ``gyro`` (rad/s, pelvis frame), ``base_pos_w``
    (m, sim only, NaN on the robot), ``cmd_vel`` (vx m/s, vy m/s, yaw rate rad/s), ``omega`` and
    ``signals`` (switcher fusion value and its three normalised signals, NaN when not computed),
    ``stage_us`` (per-stage timings, see STAGES), ``overruns`` (missed deadlines so far), ``fault`` (0 none,
    else a fault code, see ``bat_deploy.core.enums.Fault``).
    """
    n = num_joints
    return np.dtype([
        ("t", "f8"), ("tick", "i8"), ("robot_tick", "i8"), ("mode", "i1"), ("active", "i1"), ("segment", "i2"),
        ("q", "f4", (n,)), ("dq", "f4", (n,)), ("q_target", "f4", (n,)), ("q_ref", "f4", (n,)),
        ("action_d", "f4", (n,)), ("action_c", "f4", (n,)),
        ("imu_quat_wxyz", "f4", (4,)), ("gyro", "f4", (3,)), ("base_pos_w", "f4", (3,)),
        ("cmd_vel", "f4", (3,)), ("omega", "f4"), ("signals", "f4", (3,)),
        ("stage_us", "f4", (len(STAGES),)), ("overruns", "i4"), ("fault", "i2"),
    ])


def new_tick_record(num_joints: int) -> np.ndarray:
    """A zeroed tick record (0-d structured array); index fields as ``rec['q']``."""
    return np.zeros((), dtype=tick_dtype(num_joints))


class RunSink(Protocol):
    """A consumer of the loop's records: must never block, allocate little, and drop rather than wait."""

    def on_start(self, meta: dict[str, Any]) -> None:
        """Called once before the first tick with run metadata (bundle, robot, task, config)."""
        ...

    def on_tick(self, record: np.ndarray) -> None:
        """Copy ``record`` (the loop reuses it) and return at once."""
        ...

    def on_event(self, event: dict[str, Any]) -> None:
        """A rare event: ``{"t": s, "kind": "transition"|"fault"|"switch"|"decision", ...}``."""
        ...

    def close(self) -> None:
        """Flush and release resources (called on normal exit, Ctrl-C and faults)."""
        ...
