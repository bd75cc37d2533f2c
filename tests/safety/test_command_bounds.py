"""Bounds at run time, not only in ``bat-deploy check``: whatever the bundle, the policy or the reading says,
every command leaves the state machine inside the robot's joint table and finite; RAMP starts only from a
finite, in-range reading; one set of operator velocity limits; the control period the policies were
trained at; an e-stop cannot be cleared over the network."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.state import RobotCommand, RobotState
from bat_deploy.operators.inputs import KeyboardControl, OperatorInputs
from bat_deploy.operators.request import CMD_VEL_LIMITS, OperatorRequest, clamp_cmd_vel
from bat_deploy.runtime.loop import check_control_period
from bat_deploy.safety.state_machine import DAMP, HOLD, PASSIVE, RAMP, RUN, StateMachine
from robot_configs import G1_29DOF

J = G1_29DOF
KNEE = J.index("left_knee_joint")


def _standing() -> RobotState:
    st = RobotState(J.num_joints)
    st.q[:] = J.default_pose
    return st


def _in_run(sm: StateMachine, st: RobotState) -> None:
    sm.handle(OperatorRequest(start=True), st, 0.0)
    sm.mode = HOLD
    sm.handle(OperatorRequest(run=True), st, 0.1)
    assert sm.mode == RUN


def _assert_bounded(cmd: RobotCommand) -> None:
    for f in (cmd.q_target, cmd.dq_target, cmd.kp, cmd.kd, cmd.tau_ff):
        assert np.isfinite(f).all()
    assert (cmd.q_target >= J.pos_lower).all() and (cmd.q_target <= J.pos_upper).all()
    assert cmd.kp.max() <= 500.0 and cmd.kd.max() <= 50.0 and cmd.kp.min() >= 0.0 and cmd.kd.min() >= 0.0


def test_run_command_caps_gains_and_clamps_targets_whatever_the_bundle_says() -> None:
    sm, st, cmd = StateMachine(J), _standing(), RobotCommand(J.num_joints)
    _in_run(sm, st)
    target = J.default_pose.copy()
    target[KNEE] = 49.0
    sm.command(st, target, np.full(J.num_joints, 1e6), np.full(J.num_joints, 1e4), cmd, 0.2)
    _assert_bounded(cmd)
    assert cmd.kp.max() == 500.0 and cmd.kd.max() == 50.0 and cmd.q_target[KNEE] == J.pos_upper[KNEE]


def test_start_is_refused_from_a_nan_or_out_of_range_reading_with_a_named_reason() -> None:
    for value, why in ((np.nan, "not finite (q)"), (50.0, "left_knee_joint reads 50.00 rad, outside its range")):
        sm, st = StateMachine(J), _standing()
        st.q[KNEE] = value
        sm.handle(OperatorRequest(start=True), st, 0.0)
        assert sm.mode == PASSIVE
        assert len(sm.verdicts) == 1 and sm.verdicts[0][:2] == ("start", False) and why in sm.verdicts[0][2]
    st = _standing()
    st.acc[2] = np.nan  # every field the loop reads is checked, the accelerometer too
    sm = StateMachine(J)
    sm.handle(OperatorRequest(start=True), st, 0.0)
    assert sm.mode == PASSIVE and "acc" in sm.verdicts[0][2]


def test_ramp_targets_are_clamped() -> None:
    sm, st, cmd = StateMachine(J), _standing(), RobotCommand(J.num_joints)
    st.q[KNEE] = J.pos_upper[KNEE] + 0.25  # inside the fault margin: RAMP may start
    sm.handle(OperatorRequest(start=True), st, 0.0)
    assert sm.mode == RAMP
    sm.command(st, st.q, J.kp, J.kd, cmd, 0.02)
    _assert_bounded(cmd)


def test_damping_after_a_nan_reading_carries_no_nan() -> None:
    sm, st, cmd = StateMachine(J), _standing(), RobotCommand(J.num_joints)
    _in_run(sm, st)
    sm.command(st, J.default_pose, J.kp, J.kd, cmd, 0.2)
    st.q[KNEE] = np.nan
    sm.check_state(True, st, 0.22)
    assert sm.mode == DAMP and sm.reason == "non_finite_state"
    for _ in range(3):
        sm.command(st, J.default_pose, J.kp, J.kd, cmd, 0.24)
        _assert_bounded(cmd)
        assert cmd.kp.max() == 0.0 and cmd.kd.min() == 8.0
    fresh = RobotCommand(J.num_joints)  # no previous target at all: still finite
    fresh.set_damping(8.0, st.q)
    assert np.isfinite(fresh.q_target).all()


def test_every_velocity_source_is_clamped_to_one_set_of_limits() -> None:
    assert CMD_VEL_LIMITS == (0.6, 0.3, 0.6)
    vel = np.array([20.0, -5.0, -30.0])
    assert clamp_cmd_vel(vel) and vel.tolist() == [0.6, -0.3, -0.6]
    vel = np.array([np.nan, 0.1, np.inf])
    clamp_cmd_vel(vel)
    assert vel.tolist() == [0.0, 0.1, 0.0]
    inputs = OperatorInputs()
    kb = KeyboardControl(inputs.source("keyboard", cmd_vel_timeout_s=None))
    for _ in range(20):
        kb.handle_key("up")
        kb.handle_key("left")
    assert inputs.poll().cmd_vel.tolist() == [0.6, 0.0, 0.6]
    kb.handle_key("down")  # one press back, not 14
    assert inputs.poll().cmd_vel[0] == pytest.approx(0.5)


def test_an_estop_is_cleared_only_at_the_robot_never_over_the_network() -> None:
    inputs = OperatorInputs()
    net = inputs.source("zenoh", network=True)
    kb = inputs.source("keyboard", cmd_vel_timeout_s=None)
    sm, st = StateMachine(J), _standing()
    _in_run(sm, st)
    req = OperatorRequest(estop=True, estop_source="remote")  # the remote's L1+R1
    sm.handle(req, st, 1.0)
    assert sm.mode == DAMP
    for press in ("reset", "start", "run"):  # a local process tries to walk the robot again
        net.press(press)
        sm.handle(inputs.poll(), st, 1.1)
        assert sm.mode == DAMP
    net.estop()  # an e-stop over the network latches the inputs; a network reset does not clear it
    sm.handle(inputs.poll(), st, 1.2)
    net.press("reset")
    req = inputs.poll()
    assert req.estop and req.reset and req.reset_network
    sm.handle(req, st, 1.3)
    assert sm.mode == DAMP and ("reset", False) in [v[:2] for v in sm.verdicts]
    kb.press("reset")  # at the robot: the runtime's terminal clears the latch and resets
    sm.handle(inputs.poll(), st, 1.4)
    assert sm.mode == PASSIVE and sm.verdicts == [("reset", True, "PASSIVE (zero torque)")]


def test_control_period_must_match_the_one_the_policies_were_trained_at() -> None:
    bundle = load_bundle()
    check_control_period(bundle)
    fast = dataclasses.replace(bundle, control_dt=0.001)
    with pytest.raises(ConfigError, match=r"control_dt.*is 0.001 s; expected 0.02 s \(50 Hz\)"):
        check_control_period(fast)
