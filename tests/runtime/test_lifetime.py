"""How a run lives and ends, on the real loop in MuJoCo: on the robot (``hold``) the stable controller keeps
standing after the task until an operator stops, DAMP is held (damping every tick) until the operator
exits or resets, a reset works in the live process; unattended simulation still ends after its task;
``max_s`` counts from RUN; every abnormal way out writes damping first and tells the sinks."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.core.enums import Mode, Slot
from bat_deploy.io.trace import TraceSink
from bat_deploy.operators.inputs import OperatorInputs
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand


@pytest.fixture(scope="module")
def bundle():
    return load_bundle()


class WriteLog:
    """Wraps the MuJoCo backend and keeps (enable, kp max, kd max, all finite) of every command written."""

    def __init__(self, inner: MujocoBackend) -> None:
        self.inner = inner
        self.written: list[tuple[bool, float, float, bool]] = []
        self.name, self.clock, self.realtime = inner.name, inner.clock, inner.realtime

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def write(self, c) -> None:
        finite = all(np.isfinite(a).all() for a in (c.q_target, c.dq_target, c.kp, c.kd, c.tau_ff))
        self.written.append((bool(c.enable), float(c.kp.max()), float(c.kd.max()), finite))
        self.inner.write(c)


def _runtime(bundle, segments, on_tick, hold=True, max_s=None, sinks=()):
    task = parse_task({"name": "lifetime", "segments": segments}, "<test>", bundle.control_dt)
    be = WriteLog(MujocoBackend(elastic_band=ElasticBand()))
    inputs = OperatorInputs(be.clock.now)
    operator = inputs.source("remote-like", cmd_vel_timeout_s=None)
    rt = Runtime(be, bundle, task, operators=[ScriptedOperator(on_run=be.release_elastic_band), inputs],
                 sinks=[*sinks], config=RunConfig(hold=hold, max_s=max_s), on_tick=on_tick)
    return rt, be, operator


def test_on_the_robot_it_stands_after_the_task_until_select_then_holds_damp_until_a_second(bundle) -> None:
    seen = {}

    def on_tick(rt: Runtime) -> None:
        t = float(rt.rec["t"])
        if rt.task_done_t is not None and "done" not in seen:
            seen["done"] = t
        done = seen.get("done")
        if done is None:
            return
        if t - done < 5.0:  # five seconds after the task: still standing on the stable controller
            seen.setdefault("after", []).append((rt.sm.mode, rt.switcher.active, rt.command.kp.max(),
                                                 float(np.abs(rt.ctx.command.vel).max())))
        elif "select" not in seen:
            seen["select"] = t
            op.press("stop")  # select: DAMP
        elif t - seen["select"] < 4.0:
            seen.setdefault("damp", []).append((rt.sm.mode, len(be.written)))
        elif "exit" not in seen:
            seen["exit"] = t
            op.press("stop")  # the second select exits

    rt, be, op = _runtime(bundle, [{"kind": "stand", "duration_s": 1.0}], on_tick)
    rt.run()
    assert all(m == Mode.RUN and a == Slot.STABLE and kp > 0 and v == 0.0 for m, a, kp, v in seen["after"])
    assert len(seen["after"]) >= 240  # ~5 s at 50 Hz: nothing ended the run
    assert {m for m, _ in seen["damp"]} == {Mode.DAMP} and len(seen["damp"]) >= 190
    damp_writes = be.written[seen["damp"][0][1]:]
    assert damp_writes and all(e and kp == 0.0 and kd == 8.0 and ok for e, kp, kd, ok in damp_writes)
    assert rt.stop_reason == "task complete, then operator exit in DAMP (operator_stop)"


def test_reset_works_in_a_live_process_and_never_restarts_motion(bundle) -> None:
    marks = {}

    def on_tick(rt: Runtime) -> None:
        t = float(rt.rec["t"])
        if rt.sm.mode == Mode.RUN and "stop" not in marks:
            marks["stop"] = t
            op.press("stop")
        elif rt.sm.mode == Mode.DAMP and "reset" not in marks and t - marks["stop"] > 1.0:
            marks["reset"] = t
            op.press("reset")
        elif "reset" in marks and t - marks["reset"] > 2.0 and "exit" not in marks:
            marks["exit"] = rt.sm.mode
            op.press("stop")  # select in PASSIVE exits

    rt, be, op = _runtime(bundle, [{"kind": "stand", "duration_s": 30.0}], on_tick)
    rt.run()
    assert marks["exit"] == Mode.PASSIVE
    assert [(a, b) for _, a, b, _ in rt.sm.transitions][-2:] == [("RUN", "DAMP"), ("DAMP", "PASSIVE")]
    assert rt.stop_reason == "operator exit in PASSIVE"
    assert not be.written[-1][0]  # zero torque after the reset, to the end


def test_unattended_simulation_still_ends_after_its_task(bundle) -> None:
    rt, _, _ = _runtime(bundle, [{"kind": "stand", "duration_s": 1.0}], None, hold=False)
    rt.run()
    assert rt.stop_reason == "task complete"


def test_max_s_counts_from_run(bundle) -> None:
    trace = TraceSink(29, 2000)
    rt, _, _ = _runtime(bundle, [{"kind": "stand", "duration_s": 30.0}], None, max_s=2.0, sinks=[trace])
    rt.run()
    rows = trace.data
    t_run = rows["t"][rows["mode"] == Mode.RUN]
    assert rt.stop_reason == "time limit 2 s after RUN"
    assert t_run[-1] - t_run[0] == pytest.approx(2.0, abs=0.03) and rows["t"][-1] - rows["t"][0] > 4.0


class FailingSink:
    """A sink that breaks during RUN (a full disk, a bug); it records the events it still gets."""

    def __init__(self) -> None:
        self.events = []
        self.armed = False

    def on_start(self, meta) -> None:
        pass

    def on_tick(self, rec) -> None:
        if rec["mode"] == Mode.RUN and rec["tick"] > 200:
            raise OSError("sink failed")

    def on_event(self, event) -> None:
        self.events.append(event)

    def close(self) -> None:
        pass


def test_an_exception_in_the_loop_sends_damping_first_and_tells_the_sinks(bundle) -> None:
    sink = FailingSink()
    rt, be, _ = _runtime(bundle, [{"kind": "stand", "duration_s": 30.0}], None, sinks=[sink])
    with pytest.raises(OSError, match="sink failed"):
        rt.run()
    enable, kp, kd, finite = be.written[-1]
    assert enable and kp == 0.0 and kd == 8.0 and finite  # the last command before close: damping
    exits = [e for e in sink.events if e["kind"] == "exit"]
    assert exits and exits[0]["damping"] and exits[0]["reason"] == "error: OSError: sink failed"
    assert rt.stop_reason == "error: OSError: sink failed"
