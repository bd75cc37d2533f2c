"""``bat-deploy report RUN --compare OTHER`` on real recorded MuJoCo runs: identical runs do not diverge,
a different command diverges exactly where it differs, and the comparison plot is written."""

from __future__ import annotations

from pathlib import Path

import pytest

from bat_deploy.analysis.compare import compare_runs
from bat_deploy.analysis.report import main_report
from bat_deploy.apps.cli import main


def _run(tmp_path: Path, name: str, vx: float) -> Path:
    task = tmp_path / f"{name}.yaml"
    task.write_text("schema: bat-deploy/task@1\nname: cmp\nsegments:\n  - {kind: stand, duration_s: 1.0}\n"
                    f"  - {{kind: walk, duration_s: 2.0, vx: {vx}}}\n")
    runs = tmp_path / name
    code = main(["--sim", "mujoco", "--task", str(task), "--runs", str(runs), "--quiet", "--no-keyboard"])
    assert code in (0, 1)  # a slow walk may miss the walk criterion; the record is what matters here
    return next(runs.iterdir())


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("cmp")
    return {"a": _run(tmp, "a", 0.4), "a2": _run(tmp, "a2", 0.4), "slow": _run(tmp, "slow", 0.1)}


def test_identical_runs_do_not_diverge(runs) -> None:
    cmp = compare_runs(runs["a"], runs["a2"])
    assert cmp["divergence_rad"]["max"] == 0.0  # lockstep simulation is deterministic
    assert [s["a_s"] for s in cmp["segments"]] == [s["b_s"] for s in cmp["segments"]]
    assert cmp["switches"]["a"] == cmp["switches"]["b"]


def test_a_different_command_diverges_where_it_differs(runs, tmp_path: Path, capsys) -> None:
    cmp = compare_runs(runs["a"], runs["slow"])
    stand, walk = cmp["segments"]
    assert stand["divergence_max_rad"] == 0.0  # same command: same motion
    assert walk["divergence_mean_rad"] > 0.01 and walk["divergence_max_rad"] > 0.03  # 0.4 vs 0.1 m/s gaits
    assert main_report([str(runs["a"]), "--compare", str(runs["slow"]), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "per segment" in out and (tmp_path / "compare.png").stat().st_size > 10_000
