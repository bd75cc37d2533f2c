"""Fault matrix on the real loop in MuJoCo: each fault a user could meet mid-run ends in a damped stop
(kp 0, kd 8 Nm s/rad) that names the fault, stays latched to the end of the run, and is in the record.
An injector arms the fault during RUN and may return work to repeat every tick after that."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.io.trace import TraceSink
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.safety.state_machine import DAMP, FAULT_CODE, RUN
from bat_deploy.switching.modes import make_mode
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand

INJECT_AFTER_RUN_TICKS = 40


@pytest.fixture(scope="module")
def bundle():
    return load_bundle()


class CorruptingBackend:
    """Wraps the MuJoCo backend; ``corrupt(state)`` edits what the loop reads once armed."""

    def __init__(self, inner: MujocoBackend) -> None:
        self.inner = inner
        self.corrupt: Callable | None = None
        self.name, self.clock, self.realtime = inner.name, inner.clock, inner.realtime

    def __getattr__(self, name: str):
        return getattr(self.inner, name)

    def read(self, state) -> bool:
        fresh = self.inner.read(state)
        if self.corrupt is not None:
            self.corrupt(state)
        return fresh


def _poison(slot: int) -> Callable[[Runtime], None]:
    def arm(rt: Runtime) -> None:
        ctl = rt.controllers[slot]
        out = ctl.policy.outputs[ctl.spec.action.output]
        run = ctl.policy.run

        def poisoned() -> None:
            run()
            out.flat[3] = np.nan

        ctl.policy.run = poisoned
    return arm


def _joint_beyond_limit(rt: Runtime) -> None:
    def corrupt(state) -> None:
        state.q[3] = 3.5  # left knee far outside its range
    rt.backend.corrupt = corrupt


def _shaking(rt: Runtime) -> None:
    def corrupt(state) -> None:
        state.dq[3] = 45.0  # left knee reading far beyond its 20 rad/s limit, tick after tick
    rt.backend.corrupt = corrupt


def _overload(rt: Runtime) -> Callable[[], None]:
    """From now on every tick takes longer than the 20 ms period (a CPU hog on the robot PC)."""
    return lambda: time.sleep(0.025)


def _shove(rt: Runtime) -> None:
    rt.backend.physics.apply_push((0.0, 2000.0, 0.0), 0.3, body="torso_link")


CASES = {
    "poisoned stable policy": (_poison(0), "non_finite_action", [{"kind": "stand", "duration_s": 4}]),
    "poisoned tracker while dancing": (_poison(1), "non_finite_action",
                                       [{"kind": "stand", "duration_s": 0.5}, {"kind": "dance", "frames": [0, 300]}]),
    "joint reading out of limits": (_joint_beyond_limit, "joint_out_of_limits", [{"kind": "stand", "duration_s": 4}]),
    "joint speed far beyond its limit": (_shaking, "joint_speed_excessive", [{"kind": "stand", "duration_s": 4}]),
    "shoved over": (_shove, ("fall_detected", "excessive_tilt"), [{"kind": "stand", "duration_s": 6}]),
    "CPU overload at wall-clock pace": (_overload, "persistent_overruns", [{"kind": "stand", "duration_s": 4}]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_fault_damps_latches_and_is_recorded(bundle, case: str) -> None:
    arm, fault, segments = CASES[case]
    task = parse_task({"name": case, "segments": segments}, "<test>", bundle.control_dt, 6574)
    realtime = fault == "persistent_overruns"  # deadlines exist only at wall-clock pace
    be = CorruptingBackend(MujocoBackend(elastic_band=ElasticBand(), realtime=realtime))
    trace = TraceSink(29, 2000)
    armed = {}
    commands = []

    def on_tick(rt: Runtime) -> None:
        if rt.sm.mode == RUN:
            armed.setdefault("run", rt.tick)
            if "at" not in armed and rt.tick >= armed["run"] + INJECT_AFTER_RUN_TICKS:
                armed["at"] = rt.tick
                armed["per_tick"] = arm(rt)
        commands.append((rt.sm.mode, bool(rt.command.enable), float(rt.command.kp.max()),
                         float(rt.command.kd.min()), float(rt.command.kd.max())))
        if armed.get("per_tick") is not None and rt.sm.mode != DAMP:
            armed["per_tick"]()

    # the scripted schedule: the faults are injected while a known controller drives (pi_C in the dance)
    rt = Runtime(be, bundle, task, mode=make_mode("schedule"),
                 operators=[ScriptedOperator(on_run=be.release_elastic_band)],
                 sinks=[trace], config=RunConfig(max_s=task.duration_s + 10), on_tick=on_tick)
    rt.run()
    names = (fault,) if isinstance(fault, str) else fault
    assert "at" in armed, "the fault was injected during RUN"
    assert rt.sm.mode == DAMP and rt.sm.reason.split(":")[0] in names, rt.sm.reason
    rows = trace.data
    k = int(np.argmax(rows["mode"] == DAMP))
    assert k > armed["at"] - 1 and (rows["mode"][k:] == DAMP).all()  # latched to the end
    assert rows["fault"][-1] in {FAULT_CODE[n] for n in names}
    damped = [c for c in commands if c[0] == DAMP]
    assert damped and all(c[1] and c[2] == 0.0 and c[3] == c[4] == 8.0 for c in damped)
    assert rt.stop_reason.startswith("DAMP")
