"""`bat-deploy check`: a clean report with per-model latency for the default bundle, and every problem of a
broken bundle listed at once (nothing stops at the first)."""

from __future__ import annotations

import io
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from rich.console import Console

from bat_deploy.apps.check import check_main
from bat_deploy.apps.cli import main as bat_deploy
from bat_deploy.config.bundle_checks import check_bundle
from bat_deploy.config.bundle_files import MANIFEST_NAME, sha256_of
from export.import_onnx import default_bundle
from robot_configs import G1_29DOF


def run_check(bundle, robot=None, runs=50) -> tuple[int, str]:
    buf = io.StringIO()
    code = check_main(None if bundle is None else str(bundle), robot, console=Console(file=buf, width=240),
                      runs=runs)
    return code, buf.getvalue()


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("check") / "bundle"
    default_bundle(out)
    return out


def test_default_bundle_is_clean_with_latency(capsys):
    code = check_main(None, None)
    out = capsys.readouterr().out
    assert code == 0, out
    assert "FAIL" not in out and "bundle OK" in out
    lat = re.findall(r"(controllers\.pi_[dc]) +│ latency +│ ok +│ median (\d+) us, p99 (\d+) us", out)
    assert [s for s, _, _ in lat] == ["controllers.pi_d", "controllers.pi_c"]
    for _, med, p99 in lat:
        assert 0 < int(med) <= int(p99)
    assert "graph clamps after 6574 frames" in out


def test_exported_default_folder_is_clean_for_the_robot(folder):
    code, out = run_check(folder, "g1")
    assert code == 0, out
    assert "pi_d.onnx sha256 ok" in out and "pi_c.onnx sha256 ok" in out
    assert out.count("every term is measurable on the robot") == 2


def test_cli_check_subcommand(folder, capsys):
    assert bat_deploy(["check", str(folder), "--robot", "g1"]) == 0
    assert "bundle OK" in capsys.readouterr().out


def test_every_problem_is_listed(folder, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(folder, b)
    m = yaml.safe_load((b / MANIFEST_NAME).read_text())
    d, c = m["controllers"]["pi_d"], m["controllers"]["pi_c"]
    d["onnx"]["sha256"] = "f" * 64                                   # 1 wrong hash
    names = list(G1_29DOF.names)
    names[0], names[6] = names[6], names[0]
    c["joint_names"] = names                                          # 2 swapped joints
    kp = [600.0 if i == 3 else 40.0 for i in range(29)]
    d["gains"] = {"kp": kp, "kd": [2.0] * 29}                         # 3 implausible kp
    c["spec"]["action"]["scale"] = 5.0                                # 4 scale > ranges, 5 nominal targets
    d["spec"]["observation"]["groups"][0]["terms"][1]["fn"] = "base_lin_vel"   # 6 sim-only (3 dims, like gyro)
    c["clip_frames"] = 100                                            # 7 clip length
    (b / MANIFEST_NAME).write_text(yaml.safe_dump(m, sort_keys=False))
    code, out = run_check(b, "g1")
    assert code == 1
    summary = " ".join(out[out.index("problem(s)"):].split())  # the table wraps long lines
    for text in ["controllers.pi_d.onnx.sha256", "hashes to",
                 "joint 0 is 'right_hip_pitch_joint'",
                 "kp left_knee_joint = 600 Nm/rad outside 0..500",
                 "scale 5 rad/unit on left_ankle_roll_joint exceeds its whole range 0.524 rad",
                 "at the nominal standing state",
                 "actor_obs.base_ang_vel (base_lin_vel) — unavailable on the robot",
                 "controllers.pi_c.clip_frames': is 100; the clip baked into pi_c.onnx has 6574 frames"]:
        assert text in summary, f"{text!r} missing from:\n{summary}"
    n = int(re.search(r"(\d+) problem\(s\)", out).group(1))
    assert n == 7  # exactly the seven planted problems, nothing spurious
    # without --robot the sim-only term is a warning, not an error
    _, report = check_bundle(str(b), None, runs=5)
    sim = [f for f in report.findings if f.check == "robot availability" and "base_lin_vel" in f.detail]
    assert [f.status for f in sim] == ["warn"]


def test_missing_bundle_is_one_clear_problem(tmp_path):
    code, out = run_check(tmp_path / "nowhere")
    assert code == 1 and "no bundle manifest here" in out


def test_switcher_sim_only_state_fails_for_the_robot(folder, tmp_path):
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnx")
    from export.switcher import OptionModel, export_switcher

    b = tmp_path / "b"
    shutil.copytree(folder, b)
    rng = np.random.default_rng(0)
    np.savez(tmp_path / "cal.npz", sw_obs=rng.standard_normal((40, 650)).astype(np.float32),
             motion_windows=rng.standard_normal((40, 576)).astype(np.float32))
    lin = torch.nn.Linear
    export_switcher(lin(650, 2), OptionModel(lin(576, 64), torch.randn(8, 16), lin(64, 2)), b, tmp_path / "cal.npz",
                    n_random=5)
    code, out = run_check(b)
    assert code == 0, out
    assert re.search(r"switcher\.pi_sw +│ latency +│ ok +│ median \d+ us", out)
    assert re.search(r"switcher\.option_model +│ latency +│ ok +│ median \d+ us", out)
    code, out = run_check(b, "g1")
    assert code == 1 and "o_bar.v (base_lin_vel) — unavailable on the robot" in " ".join(out.split())
    # a calibration file edited after export: its hash no longer matches
    cal = b / "fusion_calibration.json"
    cal.write_text(cal.read_text().replace('"delta": ', '"delta": 0.0001 + '))
    code, out = run_check(b)
    assert code == 1 and "switcher.fusion.calibration.sha256" in out and "not valid JSON" in out
    assert sha256_of(cal) not in (b / MANIFEST_NAME).read_text()


def test_runtime_side_never_imports_torch_or_onnx():
    import subprocess
    import sys

    code = ("import sys\n"
            "from bat_deploy.config.bundle_checks import check_bundle\n"
            "from bat_deploy.config.bundle import load_bundle\n"
            "import export.import_onnx, export.cli\n"
            "label, report = check_bundle(None, 'g1', runs=5)\n"
            "load_bundle(None)\n"
            "assert not report.problems, report.problems\n"
            "bad = [m for m in ('torch', 'onnx') if m in sys.modules]\n"
            "assert not bad, bad\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
