"""The hot loop keeps no memory per tick: over 400 ticks of walking and dancing with both controllers
running, traced allocations that survive are bounded by a few KB (Python's transient floats aside)."""

from __future__ import annotations

import sys
import tracemalloc

import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand


@pytest.mark.parametrize("with_switcher", [False, True], ids=["schedule", "bat"])
def test_loop_memory_flat_over_400_ticks(with_switcher, request):
    """With a learned switcher (``bat``) its observations are built every tick and its graphs run at 5 Hz
    inside the same window: still nothing kept."""
    bundle = load_bundle(request.getfixturevalue("switcher_bundle" if with_switcher else "no_switcher_bundle"))
    task = parse_task({"segments": [{"kind": "walk", "duration_s": 6, "vx": 0.4},
                                    {"kind": "dance", "frames": [0, 300]}, {"kind": "stand", "duration_s": 3}]},
                      "<t>", 0.02, 6574)
    be = MujocoBackend(elastic_band=ElasticBand())
    snaps = {}

    def on_tick(rt):
        if rt.tick == 300:
            tracemalloc.start()
            snaps["a"] = tracemalloc.take_snapshot()
        elif rt.tick == 700:
            snaps["b"] = tracemalloc.take_snapshot()
            tracemalloc.stop()

    rt = Runtime(be, bundle, task, operators=[ScriptedOperator(on_run=be.release_elastic_band)],
                 config=RunConfig(max_s=30), on_tick=on_tick)
    rt.run()
    assert rt.switches, "the window covers a switch into the dance tracker"
    assert (rt.learned is not None and rt.learned.decisions >= 40) == with_switcher
    diffs = [s for s in snaps["b"].compare_to(snaps["a"], "lineno") if s.size_diff > 0]
    growth = sum(s.size_diff for s in diffs)
    kept_per_tick = sum(s.size_diff for s in diffs if s.count_diff >= 40)  # kept at least every 10th tick
    assert kept_per_tick < 1024, f"loop keeps memory every few ticks: {kept_per_tick} B over 400 ticks"
    # CPython 3.10 keeps one heap frame per function after its first call under tracing (3.11 moved frames onto
    # a per-thread stack): a one-off bounded by the functions the loop calls, not growth per tick
    one_off_bound = 8192 if sys.version_info >= (3, 11) else 32768
    assert growth < one_off_bound, f"loop kept {growth} B over 400 ticks"
