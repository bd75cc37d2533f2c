"""The switcher's guards: minimum dwell, the stability gate for hand-backs, and the bounded wait for the
gate (both feet down after ``relax_after``, unconditional after ``force_after``)."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

from bat_deploy.switching.modes import FixedMode, ScheduleMode
from bat_deploy.switching.switcher import AGILE, STABLE, Switcher


@dataclass
class Gate:
    open: bool = False
    both_feet_down: bool = False


def _in_tracker(gate: Gate, **kw) -> Switcher:
    sw = Switcher(ScheduleMode(), gate, min_dwell_ticks=5, **kw)
    for _ in range(10):
        sw.step(AGILE)
    assert sw.active == AGILE
    return sw


def _ticks_until_stable(sw: Switcher, limit: int = 1000) -> int | None:
    for k in range(limit):
        if sw.step(STABLE) is not None:
            return k
    return None


def test_dwell_blocks_early_switches_and_entering_the_tracker_is_not_gated() -> None:
    sw = Switcher(FixedMode(AGILE), Gate(), min_dwell_ticks=5)
    assert [sw.step(STABLE) for _ in range(5)] == [None, None, None, None, AGILE]
    assert sw.last_reason == "mode"


def test_hand_back_waits_for_the_gate_without_timeouts() -> None:
    gate = Gate()
    sw = _in_tracker(gate)
    assert _ticks_until_stable(sw, 500) is None
    gate.open = True
    assert sw.step(STABLE) == STABLE and sw.last_reason == "gate"


def test_bounded_wait_relaxes_to_feet_down_then_forces() -> None:
    gate = Gate()
    sw = _in_tracker(gate, relax_after_ticks=50, force_after_ticks=100)
    assert _ticks_until_stable(sw) == 100  # feet never down: forced at the bound
    assert sw.last_reason == "gate wait: forced"

    gate2 = Gate()
    sw2 = _in_tracker(gate2, relax_after_ticks=50, force_after_ticks=100)
    for _ in range(30):
        assert sw2.step(STABLE) is None
    gate2.both_feet_down = True  # feet down early: not enough before the relax bound
    assert _ticks_until_stable(sw2) == 20
    assert sw2.last_reason == "gate wait: feet down"


class EventLog:
    """A RunSink that keeps the loop's events."""

    def __init__(self) -> None:
        self.events: list[dict] = []

    def on_start(self, meta: dict) -> None:
        pass

    def on_tick(self, record) -> None:
        pass

    def on_event(self, event: dict) -> None:
        self.events.append(event)

    def close(self) -> None:
        pass


def test_decisions_are_recorded_at_5_hz_with_the_guard_inputs() -> None:
    from bat_deploy.config.bundle import load_bundle
    from bat_deploy.config.tasks import parse_task
    from bat_deploy.operators.scripted import ScriptedOperator
    from bat_deploy.runtime.loop import RunConfig, Runtime
    from sim2sim.mujoco_backend import MujocoBackend
    from sim2sim.physics import ElasticBand

    bundle = load_bundle()
    task = parse_task({"name": "t", "segments": [{"kind": "stand", "duration_s": 1.0},
                                                 {"kind": "dance", "frames": [0, 150]},
                                                 {"kind": "stand", "duration_s": 2.0}]}, "<t>", 0.02, 6574)
    be = MujocoBackend(elastic_band=ElasticBand())
    log = EventLog()
    rt = Runtime(be, bundle, task, mode=ScheduleMode(), operators=[ScriptedOperator(on_run=be.release_elastic_band)],
                 sinks=[log], config=RunConfig(max_s=15))
    rt.run()
    decisions = [e for e in log.events if e["kind"] == "decision"]
    switches = [e for e in log.events if e["kind"] == "switch"]
    assert [(s["from"], s["to"]) for s in switches] == [("pi_d", "pi_c"), ("pi_c", "pi_d")]
    ticks = [d["tick"] for d in decisions]
    assert all(b - a == 10 for a, b in pairwise(ticks))  # every 10th tick: 5 Hz
    run_s = rt.tick * 0.02 - rt.run_t0
    assert abs(len(decisions) - run_s * 5) <= 2
    d0 = decisions[0]
    assert d0["source"] == "schedule" and d0["omega"] is None and set(d0["gate"]) >= {"open", "feet_dz_m"}
    # during the dance the schedule asks for pi_c and gets it; the hand-back reason is recorded
    assert any(d["choice"] == "pi_c" and d["active"] == "pi_c" for d in decisions)
    assert all(d["gated"] == (d["choice"] != d["active"]) for d in decisions)
    assert switches[1]["why"] in ("gate", "gate wait: feet down", "gate wait: forced")
