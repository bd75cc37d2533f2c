"""Falls read from proprioception alone (the robot path has no contacts), and a loop that is late every
other tick trips the overrun fault although it never misses ten deadlines in a row."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.core.state import RobotState
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.safety.fall_detector import FallDetector
from bat_deploy.safety.state_machine import DAMP, RUN, StateMachine
from robot_configs import MJCF_PATH
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand


@pytest.fixture(scope="module")
def bundle():
    return load_bundle()


def _state(joints, quat=(1.0, 0.0, 0.0, 0.0), **q: float) -> RobotState:
    st = RobotState(joints.num_joints)
    st.q[:] = joints.default_pose
    for name, v in q.items():
        st.q[joints.names.index(name)] = v
    st.imu_quat_wxyz[:] = quat
    return st


def test_tilt_and_a_low_pelvis_read_as_falls(bundle) -> None:
    j = bundle.robot
    det = FallDetector(MJCF_PATH, j)
    for _ in range(5):
        assert det.update(_state(j)) == ""
    assert 0.65 < det.pelvis_height_m < 0.85  # the default stance
    a = math.radians(70) / 2
    assert "tilt 70 deg" in det.update(_state(j, quat=(math.cos(a), math.sin(a), 0.0, 0.0)))
    # sitting on the floor: hips flexed, knees straight, legs out in front, torso upright
    sit = {f"{side}_{k}": v for side in ("left", "right")
           for k, v in (("hip_pitch_joint", -1.55), ("knee_joint", 0.0), ("ankle_pitch_joint", 0.0))}
    det.reset()
    causes = [det.update(_state(j, **sit)) for _ in range(3)]
    assert causes[:2] == ["", ""] and "estimated pelvis height" in causes[2]  # held 3 ticks


class HiddenTruth:
    """The robot's view of a simulator: no contacts, no pelvis position (the privileged fields marked
    invalid), like lowstate from a G1."""

    def __init__(self, inner: MujocoBackend) -> None:
        self.inner = inner

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def read(self, state: RobotState) -> bool:
        fresh = self.inner.read(state)
        state.sim.valid = False
        return fresh


def test_a_shoved_robot_falls_on_the_robot_path_and_the_summary_counts_it(bundle) -> None:
    task = parse_task({"name": "shove", "segments": [{"kind": "stand", "duration_s": 5}]}, "<test>",
                      bundle.control_dt, 6574)
    be = MujocoBackend(elastic_band=ElasticBand())
    seen = {}

    def on_tick(rt: Runtime) -> None:
        if rt.sm.mode == RUN and "pushed" not in seen and rt.run_t0 is not None and rt.rec["t"] - rt.run_t0 > 1.0:
            seen["pushed"] = True
            be.physics.apply_push((0.0, 2000.0, 0.0), 0.3, body="torso_link")

    rt = Runtime(HiddenTruth(be), bundle, task, operators=[ScriptedOperator(on_run=be.release_elastic_band)],
                 config=RunConfig(max_s=12), on_tick=on_tick)
    rt.run()
    assert seen and rt.sm.mode == DAMP
    assert len(rt.falls) == 1 and ("tilt" in rt.falls[0][1] or "pelvis height" in rt.falls[0][1]), rt.falls


def test_a_loop_late_every_other_tick_trips_the_overrun_fault(bundle) -> None:
    sm = StateMachine(bundle.robot, control_dt=bundle.control_dt)
    sm.mode = RUN
    for k in range(200):
        sm.note_overrun(k % 2 == 0, k * 0.02)  # never two missed deadlines in a row
        if sm.mode == DAMP:
            break
    assert sm.mode == DAMP and sm.reason.startswith("persistent_overruns") and "% of the last" in sm.reason
    assert k < 100  # within about two seconds
    calm = StateMachine(bundle.robot, control_dt=bundle.control_dt)
    calm.mode = RUN
    for k in range(2000):
        calm.note_overrun(k % 20 == 0, k * 0.02)  # a missed deadline every 0.4 s is no fault
    assert calm.mode == RUN
    np.testing.assert_equal(calm.fault, 0)
