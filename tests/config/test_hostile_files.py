"""Hostile or broken files: each gets exit 2 and one line naming the file, field and expected value; no
traceback, no hang, no memory that scales with what the file claims, nothing written outside its place."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from bat_deploy.apps.cli import main
from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.bundle_files import DEFAULT_MANIFEST, resolve_file, sha256_of
from bat_deploy.core.errors import ConfigError
from export.cli import main as bat_export
from sim2sim.eval.suite import parse_suite

BOMB = "".join(f"{chr(97 + i)}: &{chr(97 + i)} [" + ",".join([f"*{chr(96 + i)}"] * 9 if i else ['"x"'] * 9) + "]\n"
               for i in range(9)) + "segments: *i\n"


def _run(capsys, *args: str) -> tuple[int, str]:
    code = main(["--sim", "mujoco", "--quiet", "--no-record", *args])
    return code, capsys.readouterr().err


@pytest.mark.parametrize(("content", "words"), [
    (b"schema: bat-deploy/task@1\nname: \xff\xfe\n", "is not UTF-8 text"),
    (BOMB.encode(), "alias bomb"),
    (b"segments:\n" + b"  - {kind: stand, duration_s: 3600}\n" * 30, "expected a task of at most 86400 s"),
    (b"segments:\n" + b"  - {kind: stand, duration_s: 3600}\n" * 2000, "expected a list of 1 to 1000 items"),
])
def test_hostile_task_files_are_refused_in_one_line(tmp_path, capsys, content: bytes, words: str) -> None:
    task = tmp_path / "task.yaml"
    task.write_bytes(content)
    code, err = _run(capsys, "--task", str(task), "--runs", str(tmp_path / "runs"))
    assert code == 2 and "Traceback" not in err and words in err and str(task) in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "runs").exists()


def test_a_symlink_loop_is_named_not_a_traceback(tmp_path, capsys) -> None:
    (tmp_path / "a.yaml").symlink_to(tmp_path / "b.yaml")
    (tmp_path / "b.yaml").symlink_to(tmp_path / "a.yaml")
    code, err = _run(capsys, "--task", str(tmp_path / "a.yaml"))
    assert code == 2 and "symlink loop" in err and "Traceback" not in err


def _bundle(tmp_path: Path) -> tuple[Path, dict]:
    b = tmp_path / "b"
    b.mkdir(parents=True)
    m = yaml.safe_load(DEFAULT_MANIFEST.read_text())
    for slot in ("pi_d", "pi_c"):
        src = resolve_file(m["controllers"][slot]["onnx"]["path"], DEFAULT_MANIFEST.parent, DEFAULT_MANIFEST, "")
        shutil.copy(src, b / f"{slot}.onnx")
        m["controllers"][slot]["onnx"] = {"path": f"{slot}.onnx", "sha256": sha256_of(b / f"{slot}.onnx")}
    return b, m


def _refused(b: Path, m: dict) -> ConfigError:
    (b / "bundle.yaml").write_text(yaml.safe_dump(m))
    with pytest.raises(ConfigError) as exc:
        load_bundle(b)
    return exc.value


def test_bundle_references_stay_inside_the_bundle(tmp_path) -> None:
    b, m = _bundle(tmp_path)
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(b / "pi_d.onnx", outside / "evil.onnx")
    digest = sha256_of(outside / "evil.onnx")
    for ref in ("../outside/evil.onnx", str(outside / "evil.onnx")):
        m["controllers"]["pi_d"]["onnx"] = {"path": ref, "sha256": digest}
        err = _refused(b, m)
        assert err.field == "controllers.pi_d.onnx.path" and ("outside" in err.problem or "absolute" in err.problem)
    (b / "link.onnx").symlink_to(outside / "evil.onnx")
    m["controllers"]["pi_d"]["onnx"] = {"path": "link.onnx", "sha256": digest}
    assert "outside the bundle folder" in _refused(b, m).problem
    m["controllers"]["pi_d"]["onnx"] = {"path": "package:holosoma_inference/../bat_deploy/../evil.onnx"}
    assert "outside package" in _refused(b, m).problem or "does not exist" in _refused(b, m).problem


def test_every_onnx_reference_carries_a_checked_sha256(tmp_path) -> None:
    b, m = _bundle(tmp_path)
    m["controllers"]["pi_c"]["onnx"] = {"path": "package:holosoma_inference/models/wbt/ppo_g1_29dof_dancing.onnx"}
    err = _refused(b, m)
    assert err.field == "controllers.pi_c.onnx.sha256" and "SHA-256" in err.problem


def test_run_time_bounds_are_loading_rules_too(tmp_path) -> None:
    b, m = _bundle(tmp_path)
    m["controllers"]["pi_d"]["gains"] = {"kp": [1e6] * 29, "kd": [1e4] * 29}
    err = _refused(b, m)
    assert err.field == "controllers.pi_d.gains" and "outside 0..500" in err.problem
    b2, m2 = _bundle(tmp_path / "2")
    m2["control_dt"] = 0.001
    err = _refused(b2, m2)
    assert err.field == "control_dt" and "trained at 0.02 s" in err.problem


def test_suite_files_are_checked_before_anything_is_simulated() -> None:
    seq = {"segments": [{"kind": "stand", "duration_s": 1}], "pushes": [{"segment": 0, "force_n": [10, 0, 0],
                                                                         "body": "tail_link"}]}
    with pytest.raises(ConfigError) as exc:
        parse_suite({"schema": "bat-eval/suite@1", "sequences": [seq]}, "s.yaml")
    assert exc.value.field == "sequences[0].pushes[0].body" and "torso_link" in exc.value.problem
    seq = {"name": "../../escaped", "segments": [{"kind": "stand", "duration_s": 1}]}
    with pytest.raises(ConfigError) as exc:
        parse_suite({"schema": "bat-eval/suite@1", "sequences": [seq]}, "s.yaml")
    assert exc.value.field == "sequences[0].name" and "plain name" in exc.value.problem


@pytest.mark.parametrize("where", ["file", "/proc/bat"])
def test_export_out_must_be_a_folder_of_ours(tmp_path, capsys, where: str) -> None:
    out = tmp_path / "a_file" if where == "file" else Path(where)
    if where == "file":
        out.write_text("x")
    code = bat_export(["default-bundle", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--out" in err and "Traceback" not in err and err.startswith("bat-export: error:")
