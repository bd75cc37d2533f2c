"""The robot-agnostic joint table: static per-joint facts of a robot in its motor order.

A robot's own table (limits, gains, default pose) is built in ``robot_configs`` (e.g. ``g1_29dof.py``);
everything in the runtime is written against this type only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class JointTable:
    """Static per-joint facts of a robot, in motor (DDS) order. All arrays have shape ``(num_joints,)``.

    Attributes:
        robot: Robot identifier, e.g. ``"g1_29dof"``.
        names: Joint names in motor order (match the MJCF joint names).
        motor_index: DDS motor slot of each joint.
        pos_lower, pos_upper: Position limits (rad).
        vel_limit: Velocity limits (rad/s).
        effort_limit: Torque limits (Nm); PD torques are clipped to these.
        armature: Reflected rotor inertia (kg m^2).
        default_pose: Nominal standing pose (rad); RAMP and HOLD drive here.
        kp: Default position gain (Nm/rad).
        kd: Default velocity gain (Nm s/rad).
        damp_kd: Velocity gain used in DAMP (Nm s/rad), with kp = 0.
        pelvis_height_m: Nominal standing pelvis height above the floor (m).
    """

    robot: str
    names: tuple[str, ...]
    motor_index: np.ndarray
    pos_lower: np.ndarray
    pos_upper: np.ndarray
    vel_limit: np.ndarray
    effort_limit: np.ndarray
    armature: np.ndarray
    default_pose: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    damp_kd: float = 8.0
    pelvis_height_m: float = 0.757
    _index: dict[str, int] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        for arr in (self.motor_index, self.pos_lower, self.pos_upper, self.vel_limit, self.effort_limit,
                    self.armature, self.default_pose, self.kp, self.kd):
            arr.setflags(write=False)
        self._index.update({n: i for i, n in enumerate(self.names)})

    @property
    def num_joints(self) -> int:
        """Number of actuated joints."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Motor-order index of a joint name; raises KeyError listing valid names."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"unknown joint {name!r}; {self.robot} joints are: {', '.join(self.names)}") from None

    def indices(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        """Motor-order indices of several joint names, shape ``(len(names),)``."""
        return np.array([self.index(n) for n in names], dtype=np.intp)


__all__ = ["JointTable"]
