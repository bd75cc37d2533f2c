"""``bat-deploy report``: summary numbers a user reads, and the PNG plots."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bat_deploy.analysis.report import main_report, report
from bat_deploy.apps.synthetic import SyntheticRun
from bat_deploy.core.tick_record import STAGES, new_tick_record
from bat_deploy.io.recording.mcap_recorder import McapRecorder


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray]:
    root = tmp_path_factory.mktemp("report") / "run"
    sink = McapRecorder(root / "run.mcap", 29, capacity=2000)
    sink.on_start({"task": "report test", "control_dt": 0.02, "bundle": "synthetic"})
    producer, rec = SyntheticRun(seed=7, fault_at_s=25.0), new_tick_record(29)
    written = []
    for i in range(1500):  # 30 s at 50 Hz
        for e in producer.fill(rec, i, i * 0.02):
            sink.on_event(e)
        sink.on_tick(rec)
        written.append(rec.copy())
    sink.close()
    return root, np.stack(written)


def test_summary_matches_what_was_run(run_dir, tmp_path: Path) -> None:
    root, ref = run_dir
    s = report(root, tmp_path / "plots")
    assert s["ticks"] == 1500 and not s["truncated"] and s["missing_ticks"] == 0
    assert s["duration_s"] == pytest.approx(30.0)
    assert s["switches"] == int((np.diff(ref["active"]) != 0).sum()) > 0
    run_s = s["mode_s"]["RUN"]
    assert sum(s["controller_run_s"].values()) == pytest.approx(run_s)
    assert s["mode_s"]["DAMP"] == pytest.approx(5.0)  # fault at 25 s of 30 s
    err = s["tracking_error_rad"]
    assert err["pi_c"] < err["pi_d"]  # the synthetic agile controller tracks better
    total = ref["stage_us"][:, STAGES.index("total")]
    assert s["tick_us"]["max"] == pytest.approx(float(total.max()), rel=1e-5)
    assert s["deadline_misses"] == int((total > 20_000).sum()) >= 1
    assert s["overruns"] == int(ref["overruns"][-1])
    assert [f["fault"].split(":")[0] for f in s["faults"]] == ["excessive_tilt"]
    assert s["fault_codes"] == [4]
    for name in ("switching_timeline", "tick_latency", "fault_timeline"):
        png = Path(s["plots"][name])
        assert png.parent == tmp_path / "plots"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_main_report_prints_and_exits(run_dir, tmp_path: Path, capsys) -> None:
    root, _ = run_dir
    assert main_report([str(root / "run.mcap"), "--json", "--no-plots"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] == 1500 and out["plots"] == {}
    assert main_report([str(root), "--out", str(tmp_path / "p")]) == 0
    assert "switches" in capsys.readouterr().out
    assert main_report([str(tmp_path / "nope.mcap")]) == 2
    assert "not found" in capsys.readouterr().err
