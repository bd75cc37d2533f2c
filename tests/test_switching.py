"""The switcher's guards: minimum dwell, the stability gate for hand-backs, and the bounded wait for the
gate (both feet down after ``relax_after``, unconditional after ``force_after``)."""

from __future__ import annotations

from dataclasses import dataclass

from bat_deploy.switching import AGILE, STABLE, FixedMode, ScheduleMode, Switcher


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
