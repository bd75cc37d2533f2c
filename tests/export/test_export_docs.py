"""The worked example in docs/export.md runs as written (a reader's copy-paste), end to end."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")
pytest.importorskip("onnx")

DOC = Path(__file__).resolve().parents[2] / "docs" / "export.md"


def block(tag: str) -> str:
    m = re.search(rf"```{re.escape(tag)}\n(.*?)```", DOC.read_text(), re.S)
    assert m, f"no ```{tag} block in {DOC}"
    return m.group(1)


def test_worked_example_runs_and_the_bundle_checks_clean(tmp_path):
    (tmp_path / "make_actor.py").write_text(block("python make_actor.py"))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
           "COLUMNS": "200"}
    r = subprocess.run(["bash", "-e", "-c", block("bash worked-example")], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert re.search(r"pi_d\.onnx: max \|onnx - torch\| [0-9.e-]+ \(tolerance 1e-05\); random \(201\): "
                     r"[0-9.e-]+, recorded \(64\)", r.stdout)
    assert "bundle is not complete yet" in r.stdout and "bundle OK" in r.stdout
    assert r.stdout.count("median") >= 2  # per-model latency rows
    from bat_deploy.config.bundle import load_bundle

    b = load_bundle(tmp_path / "my_bundle")
    assert b.controllers["pi_d"].spec.name == "paper_pi_d" and b.controllers["pi_c"].clip_frames == 6574
