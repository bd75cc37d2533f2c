"""``bat-deploy --sim mujoco`` with a bundle that holds a learned switcher: BAT fusion runs by default, every
decision in the record carries Omega and its three signals, ``--mode schedule`` opts out, and a learned
mode on a bundle without a switcher is refused before anything moves."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from bat_deploy.apps.cli import main
from bat_deploy.core.enums import Mode
from bat_deploy.io.recording.reader import read_run

TASK = {"name": "short", "segments": [{"kind": "stand", "duration_s": 1.0}, {"kind": "dance", "frames": [900, 1000]},
                                      {"kind": "walk", "duration_s": 1.0, "vx": 0.3}]}


def _run(tmp_path: Path, bundle: Path, *extra: str) -> tuple[int, dict, Path]:
    task = tmp_path / "task.yaml"
    task.write_text(json.dumps(TASK))
    summary, runs = tmp_path / "summary.json", tmp_path / "runs"
    argv = ["--sim", "mujoco", "--task", str(task), "--runs", str(runs), "--summary", str(summary), "--quiet",
            "--no-keyboard", "--max-s", "10", *extra]
    code = main([*argv, "--bundle", str(bundle)])
    doc = json.loads(summary.read_text()) if summary.is_file() else {}
    return code, doc, runs


def test_a_bundle_with_a_switcher_runs_bat_fusion_by_default(switcher_bundle: Path, tmp_path: Path) -> None:
    code, summary, runs = _run(tmp_path, switcher_bundle)
    assert code in (0, 1)  # a random switcher need not complete the task; it must run it
    assert summary["switch_mode"] == "bat"
    run = read_run(next(runs.iterdir()))
    assert run.meta["mode"] == "bat" and run.meta["switcher"]["delta"] == pytest.approx(summary["switcher"]["delta"])
    decisions = run.decisions
    assert len(decisions) >= 20 and summary["switcher"]["decisions"] == len(decisions)
    for d in decisions:
        assert np.isfinite(d["omega"]) and 0.0 <= d["omega"] <= 1.0
        assert len(d["signals"]) == 3 and all(np.isfinite(s) and 0.0 <= s <= 1.0 for s in d["signals"])
        assert set(d["raw_signals"]) == {"pi_sw_entropy", "token_kl", "option_entropy"}
        if d["source"] == "task done":  # after the task the stable controller is wanted, whatever is proposed
            assert d["choice"] == "pi_d"
            continue
        assert d["source"] == ("pi_sw" if d["omega"] <= d["delta"] else "p_phi")
        assert d["choice"] == d["proposals"][d["source"]]
    ticks = np.array([d["tick"] for d in decisions])
    assert set(np.diff(ticks)) == {10}  # 5 Hz from the first RUN tick
    rows = run.ticks
    run_rows = rows[rows["mode"] == Mode.RUN]
    assert ticks[0] == run_rows["tick"][0]
    assert np.isfinite(run_rows["omega"]).all() and np.isfinite(run_rows["signals"]).all()
    assert np.isnan(rows["omega"][rows["mode"] != Mode.RUN]).all()
    last = rows[rows["tick"] == ticks[-1]][0]
    assert last["omega"] == pytest.approx(decisions[-1]["omega"], abs=1e-6)  # the record holds the decision's
    switch_t = [e["t"] for e in run.events if e.get("kind") == "switch"]
    assert all(b - a >= 0.5 - 1e-9 for a, b in itertools.pairwise(switch_t))  # the dwell stays


def test_mode_schedule_opts_out_of_the_learned_switcher(switcher_bundle: Path, tmp_path: Path) -> None:
    code, summary, runs = _run(tmp_path, switcher_bundle, "--mode", "schedule")
    assert code in (0, 1) and summary["stop_reason"] == "task complete"  # the script's hand-back ends it
    assert summary["switch_mode"] == "schedule" and "switcher" not in summary
    run = read_run(next(runs.iterdir()))
    assert run.decisions and all(d["omega"] is None and d["source"] == "schedule" for d in run.decisions)
    assert np.isnan(run.ticks["omega"]).all()


def test_learned_mode_without_a_switcher_exits_2_and_moves_nothing(no_switcher_bundle: Path, tmp_path: Path,
                                                                   capsys) -> None:
    code, summary, runs = _run(tmp_path, no_switcher_bundle, "--mode", "pi_sw")
    err = capsys.readouterr().err
    assert code == 2 and str(no_switcher_bundle) in err and "'switcher'" in err and "--mode pi_sw" in err
    assert not summary and not runs.exists()


def test_unknown_mode_is_refused_by_the_parser_before_loading(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--sim", "mujoco", "--mode", "fusion"])
    assert e.value.code == 2 and "choose from" in capsys.readouterr().err
