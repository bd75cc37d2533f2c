"""Golden observations: each built-in spec's vector, built by hand from a known state, must equal the
builder's output term by term (order, scale, clip, history layout)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bat_deploy.core.spec import builtin_spec
from bat_deploy.observations.builder import ObservationBuilder
from bat_deploy.observations.context import ControllerState, ObsContext
from robot_configs import G1_29DOF as JT

J23 = [i for i, n in enumerate(JT.names) if not any(k in n for k in ("waist_roll", "waist_pitch", "wrist_pitch",
                                                                      "wrist_yaw"))]


def rotmat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def builder_for(name: str, state, outputs=None, action_dim=None):
    spec = builtin_spec(name)
    ctx = ObsContext(state, JT)
    outs = outputs or {k: np.zeros(v, np.float32) for k, v in spec.outputs.items()}
    ctl = ControllerState(action_dim or (spec.action.dim if spec.action else 29), outs, 2 * math.pi * 0.02)
    ctx.update()
    return spec, ctx, ctl, ObservationBuilder(spec, JT, ctx, ctl)


def test_holosoma_loco_100(known_state):
    _spec, ctx, ctl, b = builder_for("holosoma_loco", known_state)
    ctl.last_action[:] = np.linspace(-150, 150, 29)  # beyond the +-100 clip? no: obs shows the stored action
    ctx.command.vel[:] = (0.5, -0.1, 0.3)
    ctl.phase[:] = (0.7, -2.0)
    obs = b.build()
    g = rotmat(known_state.imu_quat_wxyz).T @ np.array([0, 0, -1.0])
    expected = np.concatenate([
        ctl.last_action, 0.25 * known_state.gyro, [0.3], [0.5, -0.1], np.cos(ctl.phase),
        known_state.q - JT.default_pose, 0.05 * known_state.dq, g, np.sin(ctl.phase)])
    assert obs.shape == (100,)
    np.testing.assert_allclose(obs, expected, rtol=0, atol=1e-5)


def test_holosoma_wbt_154_uses_previous_outputs_and_torso_frame(known_state):
    spec = builtin_spec("holosoma_wbt_dance")
    outs = {k: np.zeros(v, np.float32) for k, v in spec.outputs.items()}
    outs["joint_pos"][:] = np.linspace(-1, 1, 29)
    outs["joint_vel"][:] = np.linspace(2, -2, 29)
    ref_wxyz = np.array([0.9, 0.1, -0.2, 0.3])
    ref_wxyz /= np.linalg.norm(ref_wxyz)
    outs["ref_quat_xyzw"][0] = [ref_wxyz[1], ref_wxyz[2], ref_wxyz[3], ref_wxyz[0]]
    _, _ctx, ctl, b = builder_for("holosoma_wbt_dance", known_state, outs)
    ctl.last_action[:] = np.arange(29) * 0.1
    ctl.robot_yaw, ctl.motion_yaw = 0.25, -0.4
    obs = b.build()
    # torso = pelvis * Rz(waist yaw) * Rx(waist roll) * Ry(waist pitch)
    q = known_state.q
    def rz(a): return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    def rx(a): return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    def ry(a): return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    R_torso = rotmat(known_state.imu_quat_wxyz) @ rz(q[12]) @ rx(q[13]) @ ry(q[14])
    R_rel = (rz(-0.25) @ R_torso).T @ (rz(0.4) @ rotmat(ref_wxyz))
    expected = np.concatenate([ctl.last_action, known_state.gyro, q - JT.default_pose, known_state.dq,
                               outs["joint_pos"][0], outs["joint_vel"][0], R_rel[:, :2].reshape(-1)])
    assert obs.shape == (154,)
    np.testing.assert_allclose(obs, expected, rtol=0, atol=1e-5)
    # a held reference (active tracker, time step not advancing) asks for no motion: velocities zero
    ctl.holding = True
    held = b.build()
    np.testing.assert_array_equal(held[90:119], outs["joint_pos"][0].astype(held.dtype))
    assert not held[119:148].any()
    np.testing.assert_allclose(np.delete(held, np.s_[119:148]), np.delete(expected, np.s_[119:148]),
                               rtol=0, atol=1e-5)


def _fill_velocity_refs(ctx):
    ctx.command.vel[:] = (0.4, 0.1, -0.2)
    ctx.command.stand = 0.0
    ctx.command.base_height_m = 0.72
    ctx.command.waist_ref[:] = (0.05, -0.02, 0.1)
    ctx.command.upper_ref[:] = np.linspace(-0.5, 0.5, 14)


def test_paper_pi_d_575_stacks_five_steps_oldest_first(known_state):
    _, ctx, ctl, b = builder_for("paper_pi_d", known_state)
    _fill_velocity_refs(ctx)
    g = rotmat(known_state.imu_quat_wxyz).T @ np.array([0, 0, -1.0])

    def h(a):
        return np.concatenate([a, known_state.gyro, [-0.2], [0.72], [0.4, 0.1], [0.0], ctx.command.waist_ref,
                               known_state.q - JT.default_pose, known_state.dq, g, ctx.command.upper_ref])

    b.reset()  # history filled with the step where a_prev = 0
    steps = [h(np.zeros(29))]
    for k in range(1, 6):
        ctl.last_action[:] = k
        steps.append(h(np.full(29, float(k))))
        obs = b.build()
    assert obs.shape == (575,)
    np.testing.assert_allclose(obs, np.concatenate(steps[-5:]), atol=1e-5)


def test_paper_pi_c_2154_motion_window_and_23_dof_history(known_state):
    _, ctx, ctl, b = builder_for("paper_pi_c", known_state, action_dim=23)
    m = ctx.motion
    frames, props = [], []
    b_first = True
    for k in range(22):
        m.root_pos_w[:] = (0, 0, 0.7 + 0.001 * k)
        m.root_quat_wxyz[:] = [1, 0, 0, 0]
        m.root_lin_vel_b[:] = (0.1 * k, 0, 0)
        m.yaw_rate = -0.01 * k
        m.joint_pos[:] = 0.02 * k + 0.001 * np.arange(29)
        ctl.last_action[:] = k
        known_state.gyro[:] = (0.01 * k, 0, 0)
        ctx.update()
        rp = np.array([0.0, 0.0])
        w, x, y, z = known_state.imu_quat_wxyz
        rp[0] = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        rp[1] = math.asin(2 * (w * y - z * x))
        frames.append(np.concatenate([[m.root_pos_w[2]], [0, 0], m.root_lin_vel_b, [m.yaw_rate], m.joint_pos[J23]]))
        props.append(np.concatenate([known_state.gyro, rp, (known_state.q - JT.default_pose)[J23],
                                     known_state.dq[J23], np.full(23, float(k))]))
        obs = b.reset() if b_first else b.build()
        if b_first:
            frames = [frames[0]] * 20
            props = [props[0]] * 20
            b_first = False
    expected = np.concatenate([*frames[-20:], props[-1], *props[-20:]])
    assert obs.shape == (2154,)
    np.testing.assert_allclose(obs, expected, atol=1e-5)


def test_paper_pi_sw_650_newest_first_and_flags_sim_only(known_state):
    _, ctx, _ctl, b = builder_for("paper_pi_sw", known_state)
    assert b.sim_only_terms == ["o_bar.v"]
    g = rotmat(known_state.imu_quat_wxyz).T @ np.array([0, 0, -1.0])
    steps = []
    for k in range(7):
        ctx.motion.joint_pos[:] = 0.1 * k
        ctx.selection[:] = (1, 0) if k % 2 else (0, 1)
        ctx.executed_action[:] = -k
        ctx.policy_state[:] = (0.1 * k, 1.0, 0.5)
        steps.append(np.concatenate([known_state.sim.base_lin_vel_b, known_state.gyro, g, ctx.motion.joint_pos,
                                     known_state.q - JT.default_pose, known_state.dq, ctx.selection,
                                     ctx.executed_action, ctx.policy_state]))
        obs = b.reset() if k == 0 else b.build()
    assert obs.shape == (650,)
    np.testing.assert_allclose(obs, np.concatenate(steps[::-1][:5]), atol=1e-5)


@pytest.mark.parametrize("name", ["holosoma_loco", "holosoma_wbt_dance", "paper_pi_d", "paper_pi_c", "paper_pi_sw"])
def test_build_allocates_nothing(known_state, name):
    import tracemalloc

    _, ctx, _ctl, b = builder_for(name, known_state, action_dim=23 if name == "paper_pi_c" else None)
    b.reset()
    for _ in range(50):
        b.build()
    tracemalloc.start()
    s0 = tracemalloc.take_snapshot()
    for _ in range(500):
        ctx.update()
        b.build()
    s1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(st.size_diff for st in s1.compare_to(s0, "filename") if st.size_diff > 0)
    assert grown < 4096, f"{name}: builder grew memory by {grown} B over 500 builds"
