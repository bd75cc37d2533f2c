"""Shared fixtures: a known robot state, and bundles with and without a (small, random) learned switcher."""

from __future__ import annotations

from pathlib import Path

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


def _controllers_only(out: Path) -> Path:
    """A bundle folder with the default controller pair (installed package files) and no switcher."""
    import yaml

    from bat_deploy.config.bundle_files import MANIFEST_NAME

    default = Path(__file__).resolve().parents[1] / "bat_deploy" / "data" / "default_bundle.yaml"
    m = yaml.safe_load(default.read_text())
    m["switcher"] = None
    m.pop("reports", None)
    out.mkdir(parents=True)
    (out / MANIFEST_NAME).write_text(yaml.safe_dump(m, sort_keys=False))
    return out


@pytest.fixture(scope="session")
def no_switcher_bundle(tmp_path_factory) -> Path:
    """The default controller pair with ``switcher: null``, whatever the default bundle ships."""
    return _controllers_only(tmp_path_factory.mktemp("no_switcher") / "bundle")


@pytest.fixture(scope="session")
def switcher_bundle(tmp_path_factory) -> Path:
    """The default controller pair plus a small random learned switcher (spec ``paper_pi_sw`` 650 -> 2; an
    Op-VQ-VAE option model on the ``paper_op_vqvae`` window, 4 tokens from a 16-entry codebook), exported
    with ``bat-export switcher`` and calibrated on random decisions: what a trained switcher looks like to
    the runtime, without training one."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnx")
    from export.switcher import OptionModel, export_switcher

    root = tmp_path_factory.mktemp("switcher")
    out = _controllers_only(root / "bundle")
    torch.manual_seed(0)
    nn = torch.nn
    pi_sw = nn.Sequential(nn.Linear(650, 32), nn.ELU(), nn.Linear(32, 2))
    rng = np.random.default_rng(0)
    np.savez(root / "calib.npz", sw_obs=rng.standard_normal((120, 650)).astype(np.float32),
             motion_windows=rng.standard_normal((120, 576)).astype(np.float32),
             episode_ids=np.repeat(np.arange(3), 40))
    export_switcher(pi_sw, OptionModel(nn.Linear(576, 64), torch.randn(16, 16), nn.Linear(64, 2)), out,
                    root / "calib.npz", kl_window=10, n_random=10)
    return out
