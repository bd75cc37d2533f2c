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
