"""The user's flow in docs/motions.md runs as written: convert a motion file, export a bundle with it,
check it, run it in sim2sim; the run's tracker sees the library's frames."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")

DOC = Path(__file__).resolve().parents[2] / "docs" / "motions.md"
ROOT = Path(__file__).resolve().parents[2]


def block(tag: str) -> str:
    m = re.search(rf"```{re.escape(tag)}\n(.*?)```", DOC.read_text(), re.S)
    assert m, f"no ```{tag} block in {DOC}"
    return m.group(1)


def test_motions_flow_runs_end_to_end(tmp_path):
    (tmp_path / "make_files.py").write_text(block("python make_files.py"))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "COLUMNS": "200", "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    r = subprocess.run(["bash", "-e", "-c", block("bash motions-flow")], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "motion dance1_subject2: 101 frames at 50 Hz (2.0 s)" in r.stdout
    assert "the bundle does not load yet" in r.stderr  # step 2, as the page says
    assert re.search(r"motions\s+│ library\s+│ ok\s+│ 1 motion\(s\): dance1_subject2", r.stdout)
    assert re.search(r"reference source\s+│ ok\s+│ library motions.npz for controllers.pi_c", r.stdout)
    assert "bundle OK" in r.stdout
    run = subprocess.run(["bash", "-c", block("bash motions-run").strip() + " --quiet --no-keyboard --runs runs"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 1, run.stdout + run.stderr  # the untrained stand-in falls, as the page says
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert any(s["to"] == "pi_c" for s in summary["switch_details"]), summary["switch_details"]
    # while pi_C drove, the record's reference is the library's motion (30 -> 50 Hz resampled)
    from bat_deploy.config.motions import load_library
    from bat_deploy.core.enums import Mode
    from bat_deploy.io.recording.reader import read_run
    from robot_configs import G1_29DOF

    lib = load_library(tmp_path / "my_bundle" / "motions.npz", G1_29DOF, 0.02)["dance1_subject2"]
    ticks = read_run(tmp_path / summary["run_dir"]).ticks
    agile = (ticks["active"] == 1) & (ticks["mode"] == Mode.RUN)  # the record's q_ref is the reference there
    assert agile.sum() > 5
    rows = np.asarray(ticks["q_ref"])[agile]
    dist = np.abs(rows[:, None, :] - lib.joint_pos[None, :, :]).max(axis=2).min(axis=1)
    assert dist.max() < 1e-5, "every reference shown is a frame of the library's motion"
