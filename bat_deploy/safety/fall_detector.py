"""Fall detection from proprioception only (the G1 reports neither contacts nor a pelvis position), the same
on the robot and in simulation.

Two signs:

* tilt: the pelvis z axis (from the IMU orientation) more than ``max_tilt_rad`` from upright (at once, as
  the safety's ``excessive_tilt`` trip);
* estimated pelvis height: forward kinematics of the project's MJCF, with the pelvis at the origin oriented
  by the IMU and the measured joint angles, gives both soles' heights in a gravity-aligned frame; the pelvis
  stands ``-min(sole z) + SOLE_BELOW_ANKLE_M`` above the lower sole, ~0.75 m in the default stance. A robot
  that sits, kneels or lies down reads far lower, whatever its tilt (held ``hold_ticks`` ticks in a row).

Timing: one ``mj_kinematics`` of the G1 (~15 us) and a few scalar operations per call; nothing allocates
after construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from bat_deploy.core.joints import JointTable
from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.state import RobotState

SOLE_BELOW_ANKLE_M = 0.036
"""Height of the ankle-roll body's origin above its sole in the project's MJCF (m)."""


@dataclass(frozen=True)
class FallConfig:
    """Thresholds of the fall detector.

    Attributes:
        max_tilt_rad: Pelvis tilt from upright that reads as a fall (rad; the safety's tilt trip).
        min_pelvis_height_m: Estimated pelvis height above the lower sole below which the robot has fallen
            (m; the default stance reads ~0.75 m, the default dance's deepest pose ~0.6 m in simulation).
        hold_ticks: Ticks the low pelvis must hold in a row.
    """

    max_tilt_rad: float = 1.0
    min_pelvis_height_m: float = 0.45
    hold_ticks: int = 3


class FallDetector(Stateful):
    """Evaluates the fall signs once per tick (see the module docstring).

    Attributes:
        tilt_rad: Last pelvis tilt from upright (rad). pelvis_height_m: Last estimated pelvis height (m).
        cause: Why the robot reads as fallen now ("" standing).
    """

    STATE_FIELDS = ("_low", "tilt_rad", "pelvis_height_m", "cause")

    def __init__(self, mjcf_path: str | Path, joints: JointTable, cfg: FallConfig | None = None) -> None:
        self.cfg = cfg or FallConfig()
        self.model = mujoco.MjModel.from_xml_path(str(mjcf_path))
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in joints.names])
        start = int(qadr[0])
        contiguous = bool(np.array_equal(qadr, np.arange(start, start + qadr.size)))
        self._qadr = qadr
        self._q_view = d.qpos[start:start + qadr.size] if contiguous else None
        self._base_pos, self._base_quat = d.qpos[0:3], d.qpos[3:7]
        feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("left_ankle_roll_link",
                                                                          "right_ankle_roll_link")]
        self._lpos, self._rpos = d.xpos[feet[0]], d.xpos[feet[1]]
        self._cos_tilt = math.cos(self.cfg.max_tilt_rad)
        self._low = 0
        self.tilt_rad = 0.0
        self.pelvis_height_m = float("nan")
        self.cause = ""

    def update(self, state: RobotState) -> str:
        """Read ``state``; returns :attr:`cause` ("" while the robot stands)."""
        _w, x, y, _z = state.imu_quat_wxyz
        up_z = 1.0 - 2.0 * (x * x + y * y)
        self.tilt_rad = math.acos(max(-1.0, min(1.0, up_z)))
        d = self.data
        self._base_pos.fill(0.0)
        self._base_quat[:] = state.imu_quat_wxyz
        if self._q_view is not None:
            np.copyto(self._q_view, state.q)
        else:
            d.qpos[self._qadr] = state.q
        mujoco.mj_kinematics(self.model, d)
        self.pelvis_height_m = SOLE_BELOW_ANKLE_M - min(float(self._lpos[2]), float(self._rpos[2]))
        low = self.pelvis_height_m < self.cfg.min_pelvis_height_m  # False for NaN: a bad reading is no fall
        self._low = self._low + 1 if low else 0
        if up_z < self._cos_tilt:
            self.cause = f"pelvis tilt {math.degrees(self.tilt_rad):.0f} deg (IMU)"
        elif self._low >= self.cfg.hold_ticks:
            self.cause = f"estimated pelvis height {self.pelvis_height_m:.2f} m (kinematics)"
        else:
            self.cause = ""
        return self.cause

    def reset(self) -> None:
        """Forget the streaks (e.g. after a reset to PASSIVE)."""
        self._low = 0
        self.cause = ""


__all__ = ["SOLE_BELOW_ANKLE_M", "FallConfig", "FallDetector"]
