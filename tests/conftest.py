"""Shared fixtures: a known robot state and the built-in specs."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.core.state import RobotState
from robot_configs import G1_29DOF


def quat_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) for a rotation of ``angle`` rad about ``axis``."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


@pytest.fixture
def known_state() -> RobotState:
    """A tilted, moving robot state with distinct values everywhere."""
    st = RobotState(G1_29DOF.num_joints)
    st.q[:] = G1_29DOF.default_pose + 0.01 * np.arange(29)
    st.dq[:] = 0.1 * np.sin(np.arange(29))
    st.imu_quat_wxyz[:] = quat_about([0.3, -0.5, 1.0], 0.4)
    st.gyro[:] = (0.3, -0.2, 0.5)
    st.sim.base_lin_vel_b[:] = (0.4, 0.05, -0.01)
    st.sim.valid = True
    return st


def synthetic_motion(name: str, frames: int, phase: float = 0.0, amp: float = 0.15):
    """A smooth made-up reference motion at 50 Hz with distinct values in every signal (within the G1's
    joint limits): joints swing about the default pose, the root bobs, tilts, walks forward and turns."""
    from bat_deploy.config.motions import Motion, heading_velocity
    from bat_deploy.observations.rotations import quat_from_rpy

    dt = 0.02
    t = np.arange(frames) * dt
    jp = G1_29DOF.default_pose + amp * np.sin(2 * np.pi * 0.7 * t[:, None] + phase + 0.3 * np.arange(29))
    jp = np.clip(jp, G1_29DOF.pos_lower, G1_29DOF.pos_upper)
    jv = np.gradient(jp, dt, axis=0)
    root = np.stack([0.3 * t, 0.05 * np.sin(t + phase), 0.74 + 0.02 * np.sin(3 * t + phase)], axis=1)
    quat = np.zeros((frames, 4))
    for i, ti in enumerate(t):
        quat_from_rpy(0.05 * np.sin(2 * ti + phase), 0.04 * np.cos(ti + phase), 0.2 * ti + phase, quat[i])
    lin, yaw_rate = heading_velocity(root, quat, dt)
    return Motion(name, 50.0, jp, jv, root, quat, lin, yaw_rate)


@pytest.fixture(scope="session")
def make_motion():
    """:func:`synthetic_motion`."""
    return synthetic_motion
