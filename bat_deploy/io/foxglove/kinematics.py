"""Every body's pose from the measured state: MuJoCo forward kinematics of the project's MJCF.

Inputs are what the robot has: the IMU orientation (pelvis, wxyz) and the 29 joint angles; the pelvis
position is the simulator's ground truth when the state carries it, else the nominal standing height above
the origin (the G1 reports no position). The same code runs on the robot and in simulation.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from bat_deploy.core.joints import JointTable


class BodyPoses:
    """World poses of the model's bodies for a joint configuration (preallocated, allocation-free).

    Args:
        mjcf_path: The model. joints: Joint table (motor order -> MJCF joint names).

    Attributes:
        names: Body names (``world`` excluded), shape (B,).
        pos: World positions (m), (B, 3), valid after :meth:`update`.
        quat_wxyz: World orientations, (B, 4).
    """

    def __init__(self, mjcf_path: str | Path, joints: JointTable) -> None:
        self.model = mujoco.MjModel.from_xml_path(str(mjcf_path))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                               for n in joints.names], dtype=np.intp)
        free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self._base = int(m.jnt_qposadr[free[0]]) if free else None
        self.names = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, m.nbody))
        self.pos = self.data.xpos[1:]
        self.quat_wxyz = self.data.xquat[1:]
        self.default_height_m = joints.pelvis_height_m

    def update(self, q: np.ndarray, imu_quat_wxyz: np.ndarray, base_pos_w: np.ndarray | None = None) -> None:
        """Forward kinematics for joint angles ``q`` (rad, motor order, (n,)), the pelvis orientation
        ``imu_quat_wxyz`` (4,) and, when known, the pelvis position ``base_pos_w`` (m, (3,))."""
        d = self.data
        if self._base is not None:
            b = self._base
            if base_pos_w is not None and np.isfinite(base_pos_w).all():
                d.qpos[b:b + 3] = base_pos_w
            else:
                d.qpos[b:b + 2] = 0.0
                d.qpos[b + 2] = self.default_height_m
            d.qpos[b + 3:b + 7] = imu_quat_wxyz
        d.qpos[self._qadr] = q
        mujoco.mj_kinematics(self.model, d)


__all__ = ["BodyPoses"]
