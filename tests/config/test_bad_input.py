"""Bad input gets one paragraph naming the file, field and expected value, exit code 2, no traceback,
and nothing moves (the errors happen before any backend is created)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from bat_deploy.apps.cli import main
from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.bundle_files import DEFAULT_MANIFEST, resolve_file
from bat_deploy.core.errors import ConfigError


def write_bundle(tmp_path: Path, edit) -> Path:
    m = yaml.safe_load(DEFAULT_MANIFEST.read_text())
    for slot in ("pi_d", "pi_c"):
        src = resolve_file(m["controllers"][slot]["onnx"]["path"], DEFAULT_MANIFEST.parent, DEFAULT_MANIFEST, "")
        shutil.copy(src, tmp_path / f"{slot}.onnx")
        m["controllers"][slot]["onnx"] = {"path": f"{slot}.onnx"}
        from bat_deploy.config.bundle_files import sha256_of

        m["controllers"][slot]["onnx"]["sha256"] = sha256_of(tmp_path / f"{slot}.onnx")
    edit(m, tmp_path)
    (tmp_path / "bundle.yaml").write_text(yaml.safe_dump(m))
    return tmp_path


def run_cli(capsys, *args) -> tuple[int, str]:
    code = main(["--sim", "mujoco", "--quiet", "--no-record", *args])
    err = capsys.readouterr().err
    return code, err


def test_copied_bundle_loads(tmp_path):
    b = load_bundle(write_bundle(tmp_path, lambda m, d: None))
    assert set(b.controllers) == {"pi_d", "pi_c"}


def _wrong_dim(m, d):
    spec = yaml.safe_load((Path(__file__).parents[2] / "robot_configs/specs/holosoma_loco.yaml").read_text())
    spec["inputs"][0]["shape"] = [1, 101]
    m["controllers"]["pi_d"]["spec"] = spec


def _joint_mismatch(m, d):
    from robot_configs import G1_29DOF

    names = list(G1_29DOF.names)
    names[3], names[9] = names[9], names[3]
    m["controllers"]["pi_c"]["joint_names"] = names


def _missing_onnx(m, d):
    (d / "pi_d.onnx").unlink()


@pytest.mark.parametrize(("edit", "must_say"), [
    (_wrong_dim, ["inputs.actor_obs", "[1, 100]", "[1, 101]"]),
    (_joint_mismatch, ["controllers.pi_c.joint_names", "joint 3", "left_knee_joint"]),
    (_missing_onnx, ["controllers.pi_d.onnx.path", "pi_d.onnx", "does not exist"]),
])
def test_bad_bundle_exits_2_with_precise_message(tmp_path, capsys, edit, must_say):
    bundle = write_bundle(tmp_path, edit)
    code, err = run_cli(capsys, "--bundle", str(bundle), "--runs", str(tmp_path / "runs"))
    assert code == 2
    assert "Traceback" not in err
    assert str(bundle / "bundle.yaml") in err
    for text in must_say:
        assert text in err, f"{text!r} missing from: {err}"
    assert not (tmp_path / "runs").exists(), "nothing may start (no run folder) on bad input"


@pytest.mark.parametrize(("body", "must_say"), [
    ("segments: [{kind: stand, duration_s: 2}, {kind: jump}]", ["segments[1].kind", "stand, walk, dance"]),
    ("segments: [{kind: dance, frames: [0, 9000]}]", ["segments[0].frames", "6574"]),
    ("segments: [{kind: walk, duration_s: 2, vx: 3.0}]", ["segments[0].vx", "[-1, 1]"]),
    ("segments: [{kind: stand, duration_s: 2}\n  - oops", ["not valid YAML", "line"]),
])
def test_malformed_task_exits_2(tmp_path, capsys, body, must_say):
    task = tmp_path / "task.yaml"
    task.write_text(body)
    code, err = run_cli(capsys, "--task", str(task), "--runs", str(tmp_path / "runs"))
    assert code == 2 and "Traceback" not in err and str(task) in err
    for text in must_say:
        assert text in err, f"{text!r} missing from: {err}"


def test_spec_errors_name_field():
    from bat_deploy.core.spec import parse_controller_spec

    with pytest.raises(ConfigError, match=r"observation.groups\[0\].terms\[1\].clip"):
        parse_controller_spec({"name": "x", "reference": "velocity", "inputs": [{"name": "o", "shape": [1, 3]}],
                               "outputs": {"a": [1, 29]}, "action": {"output": "a", "dim": 29},
                               "observation": {"groups": [{"name": "g", "terms": [
                                   {"name": "w", "fn": "base_ang_vel"}, {"name": "g2", "fn": "projected_gravity",
                                                                          "clip": -1}]}]}})


def test_unknown_term_lists_choices(tmp_path):
    from bat_deploy.core.spec import parse_controller_spec
    from bat_deploy.core.state import RobotState
    from bat_deploy.observations.builder import ObservationBuilder
    from bat_deploy.observations.context import ControllerState, ObsContext
    from robot_configs import G1_29DOF

    spec = parse_controller_spec({"name": "x", "reference": "velocity", "inputs": [{"name": "o", "shape": [1, 3]}],
                                  "outputs": {"a": [1, 29]}, "action": {"output": "a", "dim": 29},
                                  "observation": {"groups": [{"name": "g", "terms": [{"name": "w", "fn": "gyro"}]}]}},
                                 "spec.yaml")
    ctx = ObsContext(RobotState(29), G1_29DOF)
    with pytest.raises(ConfigError, match=r"unknown term function 'gyro'.*base_ang_vel"):
        ObservationBuilder(spec, G1_29DOF, ctx, ControllerState(29, {}, 0.1))


def test_robot_refuses_bundle_needing_sim_only_state(tmp_path, capsys):
    def sim_only(m, d):
        spec = yaml.safe_load((Path(__file__).parents[2] / "robot_configs/specs/holosoma_loco.yaml").read_text())
        for term in spec["observation"]["groups"][0]["terms"]:
            if term["fn"] == "base_ang_vel":  # same width (3) and zero at rest: the graph still fits
                term["fn"] = "base_lin_vel"
        m["controllers"]["pi_d"]["spec"] = spec

    bundle = write_bundle(tmp_path, sim_only)
    load_bundle(bundle)  # fine for simulation
    code = main(["--robot", "g1", "--interface", "lo", "--quiet", "--bundle", str(bundle),
                 "--runs", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert "controllers.pi_d.spec" in err and "actor_obs.base_ang_vel" in err and "simulator-only" in err
    assert not (tmp_path / "runs").exists()


def test_builtin_task_names_and_the_robot_default_moves_nothing_by_itself(tmp_path, monkeypatch):
    from bat_deploy.config.tasks import load_task

    stand = load_task("stand")
    assert [s.kind for s in stand.segments] == ["stand"] and all(s.vel == (0.0, 0.0, 0.0) for s in stand.segments)
    assert load_task("demo").name == "default-demo"
    (tmp_path / "demo").write_text("schema: bat-deploy/task@1\nname: mine\nsegments:\n"
                                   "  - {kind: stand, duration_s: 1}\n")
    monkeypatch.chdir(tmp_path)
    assert load_task("demo").name == "mine"  # a file of that name wins over the built-in
