"""Closed-loop runs of the real default policy pair in MuJoCo (seconds each): what a user would see."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.io.trace import TraceSink
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.safety.state_machine import RUN
from bat_deploy.switching.modes import make_mode
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand


@pytest.fixture(scope="module")
def bundle():
    return load_bundle()


def run_task(bundle, segments, mode="schedule", on_tick=None):
    task = parse_task({"name": "t", "segments": segments}, "<test>", bundle.control_dt, 6574)
    be = MujocoBackend(elastic_band=ElasticBand())
    trace = TraceSink(29, int((task.duration_s + 20) / bundle.control_dt))
    rt = Runtime(be, bundle, task, mode=make_mode(mode), operators=[ScriptedOperator(on_run=be.release_elastic_band)],
                 sinks=[trace], config=RunConfig(max_s=task.duration_s + 15), on_tick=on_tick)
    rt.run()
    return rt, trace.data[trace.data["mode"] == RUN]


def test_loco_stands_then_walks_forward(bundle):
    rt, run = run_task(bundle, [{"kind": "stand", "duration_s": 3}, {"kind": "walk", "duration_s": 5, "vx": 0.5}])
    assert rt.falls == [] and rt.stop_reason == "task complete"
    stand, walk = run[run["segment"] == 0], run[run["segment"] == 1]
    drift = np.linalg.norm(stand["base_pos_w"][-1, :2] - stand["base_pos_w"][0, :2])
    assert drift < 0.08, f"standing drifted {drift:.3f} m"
    late = walk[walk["t"] > walk["t"][0] + 1.5]
    speed = (late["base_pos_w"][-1, 0] - late["base_pos_w"][0, 0]) / (late["t"][-1] - late["t"][0])
    assert 0.3 < speed < 0.6, f"walked at {speed:.2f} m/s for a 0.5 m/s command"
    assert np.all(run["base_pos_w"][:, 2] > 0.6)


def test_dance_phrase_completes_and_hands_back_on_both_feet(bundle):
    contacts_at_switch = []

    def on_tick(rt):
        if rt.switches and len(contacts_at_switch) < len(rt.switches):
            contacts_at_switch.append(rt.state.sim.foot_contact.copy())

    rt, run = run_task(bundle, [{"kind": "stand", "duration_s": 1.5}, {"kind": "dance", "frames": [0, 400]},
                                {"kind": "stand", "duration_s": 2}], on_tick=on_tick)
    assert rt.falls == []
    assert [s[1:] for s in rt.switches] == [("pi_d", "pi_c"), ("pi_c", "pi_d")]
    dance = run[(run["segment"] == 1) & (run["active"] == 1)]
    assert dance.shape[0] >= 399  # every frame of the phrase was played by the tracker
    err = np.mean(np.abs(dance["q"] - dance["q_ref"]))
    assert err < 0.15, f"dance tracking error {err:.3f} rad"
    # the hand-back to the stable controller happened with both feet on the floor (ground truth)
    assert contacts_at_switch[-1].all()


def test_gate_blocks_hand_back_in_single_support(bundle):
    """Through a dance stretch with steps, the gate (estimated from proprioception only) stays closed
    whenever the simulator's ground truth says a foot is in the air, so no hand-back can happen there."""
    seen = {"single_support_open": 0, "single_support": 0}

    def on_tick(rt):
        c = rt.state.sim.foot_contact
        if rt.sm.mode == RUN and rt.switcher.active == 1 and c.sum() == 1:
            seen["single_support"] += 1
            seen["single_support_open"] += int(rt.gate.open)

    # a dance stretch with steps (single support), then the task asks for pi_D right away
    rt, _run = run_task(bundle, [{"kind": "stand", "duration_s": 1.0}, {"kind": "dance", "frames": [500, 800]},
                                {"kind": "stand", "duration_s": 4}], on_tick=on_tick)
    assert seen["single_support"] > 10, "the phrase should contain single-support moments"
    assert seen["single_support_open"] / seen["single_support"] < 0.05
    hand_back = [t for t, a, b in rt.switches if b == "pi_d"]
    assert hand_back, "the hand-back eventually happened"


def test_default_task_succeeds_via_cli(tmp_path):
    import json

    from bat_deploy.apps.cli import main

    out = tmp_path / "s.json"
    code = main(["--sim", "mujoco", "--summary", str(out), "--runs", str(tmp_path / "runs"), "--quiet"])
    s = json.loads(out.read_text())
    assert code == 0, s
    # the default bundle ships the learned switcher: BAT fusion decides, into the dance and back
    assert s["success"] and s["falls"] == 0 and s["switch_mode"] == "bat"
    assert s["switches"] >= 2 and s["switches"] % 2 == 0 and s["stop_reason"] == "task complete"
    assert {x["kind"] for x in s["segments"]} == {"stand", "walk", "dance"}
    walk = next(x for x in s["segments"] if x["kind"] == "walk")
    assert 0.32 <= walk["speed_mps"] <= 0.48  # reference facts: 0.39-0.41 m/s, +-20%
    dance = next(x for x in s["segments"] if x["kind"] == "dance")
    assert dance["joint_error_rad"] <= 0.115  # reference facts: 0.096 rad, +20%
    assert (tmp_path / "runs").exists() and (
        next((tmp_path / "runs").iterdir()) / "timeline.png").stat().st_size > 10_000


def test_viewer_without_a_display_runs_headless_at_wall_clock_pace(tmp_path, monkeypatch, capsys):
    import json
    import time

    from bat_deploy.apps.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t0 = time.monotonic()
    code = main(["--sim", "mujoco", "--viewer", "--max-s", "2", "--no-record", "--quiet", "--no-keyboard",
                 "--runs", str(tmp_path), "--summary", str(tmp_path / "s.json")])
    assert code == 1  # cut at 2 s: the task did not finish
    assert "--viewer skipped: no display" in capsys.readouterr().err
    assert json.loads((tmp_path / "s.json").read_text())["backend"] == "mujoco (realtime)"
    assert time.monotonic() - t0 > 1.8  # paced, not lockstep-fast
