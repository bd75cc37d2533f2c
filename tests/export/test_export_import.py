"""`bat-export import-onnx` / `default-bundle`: existing ONNX policies wrapped with a declared spec, their
metadata reconciled with the spec and the robot (conflicts refused, naming key, joint and both values),
and the default pair written as a self-contained folder that the runtime runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.bundle_files import DEFAULT_MANIFEST, MANIFEST_NAME, resolve_file, sha256_of
from export.cli import main as bat_export
from robot_configs import G1_29DOF


def upstream(slot: str) -> Path:
    m = yaml.safe_load(DEFAULT_MANIFEST.read_text())
    return resolve_file(m["controllers"][slot]["onnx"]["path"], DEFAULT_MANIFEST.parent, DEFAULT_MANIFEST, "")


def export(capsys, *args) -> tuple[int, str, str]:
    code = bat_export([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.fixture(scope="module")
def default_folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("default") / "robot_pc_bundle"
    assert bat_export(["default-bundle", "--out", str(out)]) == 0
    return out


def test_default_bundle_is_self_contained_and_byte_identical(default_folder):
    text = (default_folder / MANIFEST_NAME).read_text()
    m = yaml.safe_load(text)
    for slot in ("pi_d", "pi_c"):
        e = m["controllers"][slot]
        assert not e["onnx"]["path"].startswith("package:")
        assert e["onnx"]["sha256"] == sha256_of(default_folder / e["onnx"]["path"]) == sha256_of(upstream(slot))
        assert e["origin"]["file"].startswith("package:holosoma_inference/")
    assert sorted(p.name for p in default_folder.iterdir()) == ["bundle.yaml", "pi_c.onnx", "pi_d.onnx"]
    b = load_bundle(default_folder)
    ref = load_bundle(None)
    for slot in ("pi_d", "pi_c"):
        assert b.controllers[slot].spec == ref.controllers[slot].spec.__class__(
            **{**ref.controllers[slot].spec.__dict__, "source": b.controllers[slot].spec.source})
        np.testing.assert_array_equal(b.controllers[slot].kp, ref.controllers[slot].kp)
    assert b.controllers["pi_c"].clip_frames == 6574


def test_runtime_runs_the_exported_default_bundle(default_folder):
    from bat_deploy.config.tasks import parse_task
    from bat_deploy.operators.scripted import ScriptedOperator
    from bat_deploy.runtime.loop import RunConfig, Runtime
    from bat_deploy.switching.modes import make_mode
    from sim2sim.mujoco_backend import MujocoBackend
    from sim2sim.physics import ElasticBand

    bundle = load_bundle(default_folder)
    task = parse_task({"name": "t", "segments": [{"kind": "stand", "duration_s": 1.0},
                                                 {"kind": "dance", "frames": [0, 100]},
                                                 {"kind": "stand", "duration_s": 1.0}]},
                      "<test>", bundle.control_dt, 6574)
    be = MujocoBackend(elastic_band=ElasticBand())
    rt = Runtime(be, bundle, task, mode=make_mode("schedule"),
                 operators=[ScriptedOperator(on_run=be.release_elastic_band)], config=RunConfig(max_s=20))
    rt.run()
    assert rt.falls == [] and rt.stop_reason == "task complete"
    assert [s[1:] for s in rt.switches] == [("pi_d", "pi_c"), ("pi_c", "pi_d")]


def test_wrong_spec_for_the_graph_is_refused(tmp_path, capsys):
    code, _, err = export(capsys, "import-onnx", "--onnx", upstream("pi_c"), "--spec", "holosoma_loco", "--slot",
                          "pi_d", "--out", tmp_path / "b")
    assert code == 2 and "graph inputs are ['obs', 'time_step']" in err and "['actor_obs']" in err
    assert not (tmp_path / "b").exists()


def test_gains_conflicting_with_metadata_are_refused(tmp_path, capsys):
    kp = G1_29DOF.kp.tolist()
    kp[0] = 50.0
    (tmp_path / "gains.yaml").write_text(yaml.safe_dump({"kp": kp, "kd": G1_29DOF.kd.tolist()}))
    code, _, err = export(capsys, "import-onnx", "--onnx", upstream("pi_d"), "--spec", "holosoma_loco", "--slot",
                          "pi_d", "--out", tmp_path / "b", "--gains", tmp_path / "gains.yaml")
    assert code == 2
    assert "metadata kp" in err and "joint 0 (left_hip_pitch_joint) is 40.1792 in the graph but 50 in --gains" in err


def test_clip_length_conflict_is_refused(tmp_path, capsys):
    code, _, err = export(capsys, "import-onnx", "--onnx", upstream("pi_c"), "--spec", "holosoma_wbt_dance",
                          "--slot", "pi_c", "--out", tmp_path / "b", "--clip-frames", "6000")
    assert code == 2 and "--clip-frames" in err and "has 6574 frames" in err


def test_foreign_manifest_in_the_target_folder_is_refused(tmp_path, capsys):
    (tmp_path / MANIFEST_NAME).write_text("schema: somebody-else@3\n")
    code, _, err = export(capsys, "import-onnx", "--onnx", upstream("pi_d"), "--spec", "holosoma_loco", "--slot",
                          "pi_d", "--out", tmp_path)
    assert code == 2 and "is not a bat-deploy/bundle@1 manifest" in err
    assert (tmp_path / MANIFEST_NAME).read_text() == "schema: somebody-else@3\n"


# --- graphs with edited metadata (the onnx package writes them) ----------------------------------------------


def with_meta(tmp_path: Path, slot: str, edit) -> Path:
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(upstream(slot)))
    meta = {p.key: p.value for p in model.metadata_props}
    edit(meta)
    del model.metadata_props[:]
    for k, v in meta.items():
        model.metadata_props.add(key=k, value=v)
    path = tmp_path / f"edited_{slot}.onnx"
    onnx.save(model, str(path))
    return path


def test_swapped_dof_names_are_refused(tmp_path, capsys):
    names = list(G1_29DOF.names)
    names[15], names[22] = names[22], names[15]
    path = with_meta(tmp_path, "pi_d", lambda m: m.update(dof_names=json.dumps(names)))
    code, _, err = export(capsys, "import-onnx", "--onnx", path, "--spec", "holosoma_loco", "--slot", "pi_d",
                          "--out", tmp_path / "b")
    assert code == 2
    assert "metadata dof_names" in err and "joint 15 is 'right_shoulder_pitch_joint'" in err
    assert "expects 'left_shoulder_pitch_joint'" in err


def test_action_scale_in_metadata_must_match_the_spec(tmp_path, capsys):
    path = with_meta(tmp_path, "pi_d", lambda m: m.update(action_scale="0.5"))
    code, _, err = export(capsys, "import-onnx", "--onnx", path, "--spec", "holosoma_loco", "--slot", "pi_d",
                          "--out", tmp_path / "b")
    assert code == 2 and "metadata action_scale" in err and "by 0.5 in the graph" in err and "by 0.25" in err


def test_graph_without_gains_needs_them_given(tmp_path, capsys):
    path = with_meta(tmp_path, "pi_d", lambda m: (m.pop("kp"), m.pop("kd")))
    code, _, err = export(capsys, "import-onnx", "--onnx", path, "--spec", "holosoma_loco", "--slot", "pi_d",
                          "--out", tmp_path / "b")
    assert code == 2 and "metadata kp/kd" in err and "--gains" in err
    code, out, _ = export(capsys, "import-onnx", "--onnx", path, "--spec", "holosoma_loco", "--slot", "pi_d",
                          "--out", tmp_path / "b", "--gains", "robot")
    assert code == 0 and "imported" in out
    entry = yaml.safe_load((tmp_path / "b" / MANIFEST_NAME).read_text())["controllers"]["pi_d"]
    np.testing.assert_allclose(entry["gains"]["kp"], G1_29DOF.kp)
    # complete it with the upstream tracker and load it
    assert bat_export(["import-onnx", "--onnx", str(upstream("pi_c")), "--spec", "holosoma_wbt_dance", "--slot",
                       "pi_c", "--out", str(tmp_path / "b")]) == 0
    b = load_bundle(tmp_path / "b")
    assert b.controllers["pi_c"].clip_frames == 6574  # measured from the graph
