"""The tracker's graph on a worker thread: same trajectory bit for bit as inline inference, and a failing
worker ends in a latched damped stop that names the cause."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.io.trace import TraceSink
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.policy.parallel import InferenceWorker
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.safety.state_machine import DAMP, FAULT_CODE, RUN
from bat_deploy.switching.modes import make_mode
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand

SEGMENTS = [{"kind": "stand", "duration_s": 1.0}, {"kind": "dance", "frames": [0, 150]},
            {"kind": "walk", "duration_s": 2.0, "vx": 0.4}]


@pytest.fixture(scope="module")
def bundle():
    return load_bundle()


def _run(bundle, parallel: bool, before_run=None) -> tuple[Runtime, np.ndarray]:
    task = parse_task({"name": "t", "segments": SEGMENTS}, "<test>", bundle.control_dt, 6574)
    be = MujocoBackend(elastic_band=ElasticBand())
    trace = TraceSink(29, int((task.duration_s + 20) / bundle.control_dt))
    rt = Runtime(be, bundle, task, mode=make_mode("schedule"),
                 operators=[ScriptedOperator(on_run=be.release_elastic_band)], sinks=[trace],
                 config=RunConfig(max_s=task.duration_s + 10, parallel_inference=parallel))
    if before_run is not None:
        before_run(rt)
    rt.run()
    return rt, trace.data


def test_parallel_inference_gives_the_same_trajectory_as_inline(bundle) -> None:
    rt_a, a = _run(bundle, parallel=False)
    rt_b, b = _run(bundle, parallel=True)
    assert rt_a.stop_reason == rt_b.stop_reason == "task complete" and not rt_b.falls
    assert len(rt_b.switches) == 2 and rt_a.switches == rt_b.switches
    for field in ("q", "dq", "q_target", "action_d", "action_c", "active", "mode"):
        np.testing.assert_array_equal(a[field], b[field], err_msg=field)
    assert (b["stage_us"][:, 5] > 0).all()  # infer_c measured on the worker


def test_a_failing_worker_damps_and_stays_damped(bundle) -> None:
    calls = {"n": 0}

    def break_tracker(rt: Runtime) -> None:
        pc = rt.controllers[1]
        real = pc.infer

        def infer() -> None:
            calls["n"] += 1
            if calls["n"] == 200:  # during RUN (start-up + ramp + hold take ~160 ticks)
                raise RuntimeError("graph blew up")
            real()

        pc.infer = infer

    rt, rows = _run(bundle, parallel=True, before_run=break_tracker)
    assert rt.sm.mode == DAMP and rt.sm.fault == FAULT_CODE["inference_error"]
    assert "graph blew up" in rt.sm.reason
    k = int(np.argmax(rows["mode"] == DAMP))
    assert rows["mode"][k - 1] == RUN and (rows["mode"][k:] == DAMP).all()
    assert calls["n"] == 200  # the broken graph was never run again


def test_worker_hand_off_and_close() -> None:
    seen: list[int] = []
    w = InferenceWorker(lambda: seen.append(len(seen)))
    for _ in range(100):
        w.submit()
        assert w.wait(1.0)
    assert seen == list(range(100)) and not w.pending
    w.close()
    w.close()
