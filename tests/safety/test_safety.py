"""The operator state machine and fault latch, on the real loop: nothing starts without an operator,
every fault ends in a damped, latched stop, and reset never restarts motion."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.core.state import RobotCommand, RobotState
from bat_deploy.operators.request import OperatorRequest
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.safety.state_machine import DAMP, HOLD, PASSIVE, RAMP, RUN, StateMachine
from robot_configs import G1_29DOF
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand


@pytest.fixture(scope="module")
def bundle():
    return load_bundle()


def make_rt(bundle, operators, on_tick=None, max_s=6.0):
    task = parse_task({"segments": [{"kind": "stand", "duration_s": 3}]}, "<t>")
    be = MujocoBackend(elastic_band=ElasticBand())
    rt = Runtime(be, bundle, task, operators=operators, config=RunConfig(max_s=max_s), on_tick=on_tick)
    return rt, be


def test_nothing_starts_without_an_operator(bundle):
    modes, enabled = set(), set()

    def on_tick(rt):
        modes.add(rt.sm.mode)
        enabled.add(rt.command.enable)

    rt, be = make_rt(bundle, operators=[], on_tick=on_tick, max_s=2.0)
    rt.run()
    assert modes == {PASSIVE} and enabled == {False}
    assert np.all(be.physics.data.ctrl == 0.0)


@pytest.mark.parametrize(("fault", "name"), [("nan_reads", "non_finite_state"), ("stale_reads", "stale_state")])
def test_fault_in_run_damps_and_latches(bundle, fault, name):
    seen = []

    def on_tick(rt):
        seen.append((rt.sm.mode, rt.command.enable, float(rt.command.kp.max()), float(rt.command.kd.max())))
        if rt.sm.mode == RUN and rt.tick % 50 == 0 and not getattr(rt, "_injected", False):
            setattr(rt.backend.faults, fault, 10)
            rt._injected = True

    be_holder = {}
    op = ScriptedOperator(hold_s=0.5, on_run=lambda: be_holder["be"].release_elastic_band())
    rt, be = make_rt(bundle, [op], on_tick=on_tick)
    be_holder["be"] = be
    rt.run()
    assert rt.sm.mode == DAMP and rt.sm.reason.startswith(name)
    damp = [s for s in seen if s[0] == DAMP]
    assert damp and all(s[1] and s[2] == 0.0 and s[3] == 8.0 for s in damp)
    assert rt.stop_reason.startswith("DAMP")


def test_state_machine_sequence_and_reset_never_restarts():
    sm = StateMachine(G1_29DOF, control_dt=0.02)
    st = RobotState(29)
    st.q[:] = G1_29DOF.default_pose
    cmd = RobotCommand(29)
    req = OperatorRequest()
    sm.handle(req, st, 0.0)
    assert sm.mode == PASSIVE
    req.run = True  # run before start does nothing
    sm.handle(req, st, 0.0)
    assert sm.mode == PASSIVE
    req.clear()
    req.start = True
    sm.handle(req, st, 0.0)
    assert sm.mode == RAMP
    for k in range(100):
        sm.command(st, st.q, G1_29DOF.kp, G1_29DOF.kd, cmd, k * 0.02)
    assert sm.mode == HOLD
    req.clear()
    req.run = True
    sm.handle(req, st, 2.0)
    assert sm.mode == RUN
    req.clear()
    req.estop = True
    sm.handle(req, st, 2.1)
    assert sm.mode == DAMP and sm.reason == "operator_estop"
    req.clear()
    req.start = req.run = True  # ignored while damped
    sm.handle(req, st, 2.2)
    assert sm.mode == DAMP
    req.clear()
    req.reset = True
    sm.handle(req, st, 2.3)
    assert sm.mode == PASSIVE  # never straight back to motion
    sm.command(st, st.q, G1_29DOF.kp, G1_29DOF.kd, cmd, 2.3)
    assert not cmd.enable and cmd.kp.max() == 0.0


def test_ramp_interpolates_from_measured_pose():
    sm = StateMachine(G1_29DOF, control_dt=0.02)
    st = RobotState(29)
    st.q[:] = 0.0
    cmd = RobotCommand(29)
    sm.handle(OperatorRequest(start=True), st, 0.0)
    sm.command(st, st.q, G1_29DOF.kp, G1_29DOF.kd, cmd, 0.0)
    np.testing.assert_allclose(cmd.q_target, G1_29DOF.default_pose / 100, atol=1e-12)
    for _k in range(49):
        sm.command(st, st.q, G1_29DOF.kp, G1_29DOF.kd, cmd, 0.0)
    np.testing.assert_allclose(cmd.q_target, G1_29DOF.default_pose / 2, atol=1e-12)


def test_tilt_trips_damp():
    sm = StateMachine(G1_29DOF, control_dt=0.02)
    st = RobotState(29)
    st.q[:] = G1_29DOF.default_pose
    sm.handle(OperatorRequest(start=True), st, 0.0)
    st.imu_quat_wxyz[:] = (np.cos(0.6), np.sin(0.6), 0, 0)  # 69 degrees of roll
    sm.check_state(True, st, 0.1)
    assert sm.mode == DAMP and sm.reason.startswith("excessive_tilt")


@pytest.mark.parametrize("field", ["q", "dq", "tau_est", "imu_quat_wxyz", "gyro", "acc"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_any_non_finite_reading_is_caught(field, bad):
    st = RobotState(29)
    st.q[:] = G1_29DOF.default_pose
    st.imu_quat_wxyz[:] = (1.0, 0.0, 0.0, 0.0)
    assert st.is_finite()
    getattr(st, field)[-1] = bad
    assert not st.is_finite()


def test_joint_speed_trips_only_when_sustained():
    sm = StateMachine(G1_29DOF, control_dt=0.02)
    st = RobotState(29)
    st.q[:] = G1_29DOF.default_pose
    st.imu_quat_wxyz[:] = (1.0, 0.0, 0.0, 0.0)
    sm.handle(OperatorRequest(start=True), st, 0.0)
    limit = G1_29DOF.vel_limit[3]
    for k, dq in enumerate([1.6 * limit, 1.6 * limit, 0.5 * limit, 1.6 * limit, 1.6 * limit]):
        st.dq[3] = dq
        sm.check_state(True, st, 0.02 * k)
    assert sm.mode == RAMP  # spikes of 1-2 ticks (an impact) are not a fault
    sm.check_state(True, st, 0.2)
    assert sm.mode == DAMP and sm.reason.startswith("joint_speed_excessive: left_knee_joint")
