"""Stability gate for switching back to the stable controller, from signals the real robot has.

With the default pair, a hand-back from the agile tracker to the stable controller fails far more often in
single support than with both feet down and a slow body (``docs/eval.md`` has the figures).
The G1 reports neither foot contact nor pelvis velocity, so the gate estimates both from proprioception,
identically on the robot and in simulation:

* both feet down: forward kinematics of the project's MJCF from the IMU orientation and joint angles gives
  both soles' heights relative to the pelvis in a gravity-aligned frame; on flat ground both feet are
  down when those heights agree within ``feet_dz_m`` and both soles are level;
* pelvis speed: with the feet planted, the pelvis moves opposite to the feet in the pelvis frame, so the
  finite difference of the mean sole position estimates its velocity;
* joint-speed RMS over all joints.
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


@dataclass(frozen=True)
class GateConfig:
    """Thresholds of the stability gate.

    Attributes:
        feet_dz_m: Largest sole height difference that counts as both feet down (m).
        max_sole_tilt_rad: Largest sole tilt from level for a planted foot (rad).
        max_pelvis_speed: Largest estimated pelvis speed (m/s).
        max_joint_speed_rms: Largest joint-speed RMS (rad/s).
        hold_ticks: Ticks the conditions must hold in a row before the gate opens.
    """

    feet_dz_m: float = 0.02
    max_sole_tilt_rad: float = 0.15
    max_pelvis_speed: float = 0.3
    max_joint_speed_rms: float = 1.0
    hold_ticks: int = 3


class OpenGate:
    """A gate that is always open (a switcher that is not gated, :attr:`SwitcherConfig.gated` False)."""

    open = True
    both_feet_down = True


class StabilityGate(Stateful):
    """Evaluates the gate once per tick from the robot state (allocation-free after construction).

    Attributes:
        open: True when a switch back to the stable controller is allowed now.
        feet_dz_m: Sole height difference (m). pelvis_speed: estimated pelvis speed (m/s).
        joint_speed_rms: RMS joint speed (rad/s).
    """

    STATE_FIELDS = ("open", "feet_dz_m", "pelvis_speed", "joint_speed_rms", "both_feet_down", "_streak", "_has_prev",
                    "_prev_mid", "_mid")

    def __init__(self, mjcf_path: str | Path, joints: JointTable, control_dt: float,
                 cfg: GateConfig | None = None) -> None:
        self.cfg = cfg or GateConfig()
        self.dt = control_dt
        self.model = mujoco.MjModel.from_xml_path(str(mjcf_path))
        self.data = mujoco.MjData(self.model)
        self._qadr = np.array([self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                               for n in joints.names])
        self._feet = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, b)
                      for b in ("left_ankle_roll_link", "right_ankle_roll_link")]
        # Views into MjData (valid for the life of ``data``): no array objects are made per tick.
        d = self.data
        start = int(self._qadr[0])
        contiguous = bool(np.array_equal(self._qadr, np.arange(start, start + len(self._qadr))))
        self._q_view = d.qpos[start:start + len(self._qadr)] if contiguous else None
        self._base_pos, self._base_quat = d.qpos[0:3], d.qpos[3:7]
        lf, rf = self._feet
        self._lpos, self._rpos = d.xpos[lf], d.xpos[rf]
        self._lmat, self._rmat = d.xmat[lf], d.xmat[rf]
        self._prev_mid = np.zeros(3)
        self._mid = np.zeros(3)
        self._has_prev = False
        self._cos_tilt = float(np.cos(self.cfg.max_sole_tilt_rad))
        self._streak = 0
        self.open = False
        self.feet_dz_m = 0.0
        self.pelvis_speed = 0.0
        self.joint_speed_rms = 0.0
        self.both_feet_down = False

    def update(self, state: RobotState) -> bool:
        """Recompute the gate from ``state``; returns :attr:`open`."""
        d = self.data
        self._base_pos.fill(0.0)
        self._base_quat[:] = state.imu_quat_wxyz
        if self._q_view is not None:
            np.copyto(self._q_view, state.q)
        else:
            d.qpos[self._qadr] = state.q
        mujoco.mj_kinematics(self.model, d)
        lpos, rpos = self._lpos, self._rpos
        self.feet_dz_m = abs(float(lpos[2]) - float(rpos[2]))
        # sole level: body z axis of each foot close to world z (xmat row-major, element [2,2])
        level = self._lmat[8] > self._cos_tilt and self._rmat[8] > self._cos_tilt
        self.both_feet_down = bool(self.feet_dz_m < self.cfg.feet_dz_m and level)
        np.add(lpos, rpos, out=self._mid)
        self._mid *= 0.5
        mid, prev = self._mid, self._prev_mid
        if self._has_prev:
            self.pelvis_speed = math.hypot(mid[0] - prev[0], mid[1] - prev[1]) / self.dt
        prev[:] = mid
        self._has_prev = True
        dq = state.dq
        self.joint_speed_rms = math.sqrt(float(np.dot(dq, dq)) / dq.shape[0])
        ok = (self.both_feet_down and self.pelvis_speed < self.cfg.max_pelvis_speed
              and self.joint_speed_rms < self.cfg.max_joint_speed_rms)
        self._streak = self._streak + 1 if ok else 0
        self.open = self._streak >= self.cfg.hold_ticks
        return self.open
