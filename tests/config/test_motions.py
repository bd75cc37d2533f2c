"""Motion libraries: the file format is validated at load with errors naming the file and the field, and
``bat-export motions`` converts BeyondMimic-style .npz and retargeted LAFAN1 CSV files (made here, no
download) to the control rate."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from bat_deploy.config.motions import load_library, save_library
from bat_deploy.config.tasks import parse_task
from bat_deploy.core.errors import ConfigError
from bat_deploy.observations.rotations import quat_from_rpy
from export.cli import main as bat_export
from export.motions import from_lafan_csv, from_npz
from robot_configs import G1_29DOF as JT


def write(tmp_path, motions, joint_names=JT.names):
    path = tmp_path / "motions.npz"
    save_library(path, {m.name: m for m in motions}, joint_names)
    return path


def test_a_library_round_trips_exactly(tmp_path, make_motion):
    a, b = make_motion("wave", 80), make_motion("spin", 120, phase=1.0)
    lib = load_library(write(tmp_path, [a, b]), JT, 0.02, "spin")
    assert list(lib.motions) == ["wave", "spin"] and lib.default == "spin" and lib[None].name == "spin"
    np.testing.assert_array_equal(lib["wave"].joint_pos, a.joint_pos)
    np.testing.assert_array_equal(lib["spin"].yaw_rate, b.yaw_rate)
    assert lib.frames == {"wave": 80, "spin": 120}


def _tamper(tmp_path, make_motion, **change):
    path = write(tmp_path, [make_motion("wave", 40)])
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    for k, v in change.items():
        key = k.replace("__", "/")
        if v is None:
            d.pop(key)
        else:
            d[key] = v
    np.savez(path, **d)
    return path


@pytest.mark.parametrize(("change", "field", "words"), [
    ({"wave__fps": np.array(30.0)}, "wave/fps", ["30 Hz", "expected 50 Hz", "resamples"]),
    ({"wave__joint_vel": None}, "wave/joint_vel", ["is missing"]),
    ({"wave__root_pos": np.zeros((40, 2))}, "wave/root_pos", ["shape (40, 2)", "(T, 3)"]),
    ({"wave__yaw_rate": np.zeros(39)}, "wave/yaw_rate", ["39 frames", "has 40"]),
    ({"wave__root_quat_wxyz": np.tile([2.0, 0, 0, 0], (40, 1))}, "wave/root_quat_wxyz", ["unit quaternions"]),
    ({"format": np.array("something@2")}, "format", ["bat-deploy/motions@1"]),
    ({"joint_names": np.array([*JT.names[1:], "left_hip_pitch_joint"])}, "joint_names[0]",
     ["left_hip_roll_joint", "motor order"]),
])
def test_bad_libraries_name_the_file_and_field(tmp_path, make_motion, change, field, words):
    path = _tamper(tmp_path, make_motion, **change)
    with pytest.raises(ConfigError) as exc:
        load_library(path, JT, 0.02)
    assert exc.value.field == field and exc.value.source == str(path)
    for w in words:
        assert w in exc.value.problem


def test_non_finite_and_out_of_limit_frames_are_refused(tmp_path, make_motion):
    m = make_motion("wave", 40)
    jp = m.joint_pos.copy()
    jp[7, 3] = np.nan
    with pytest.raises(ConfigError, match="frame 7 is not finite"):
        load_library(_tamper(tmp_path, make_motion, wave__joint_pos=jp), JT, 0.02)
    jp[7, 3] = JT.pos_upper[3] + 0.5
    with pytest.raises(ConfigError, match=r"frame 7: left_knee_joint is .* within its limits"):
        load_library(_tamper(tmp_path, make_motion, wave__joint_pos=jp), JT, 0.02)


def test_not_a_library_and_unknown_default(tmp_path, make_motion):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="cannot be read as a motion library"):
        load_library(junk, JT, 0.02)
    with pytest.raises(ConfigError) as exc:
        load_library(write(tmp_path, [make_motion("wave", 40)]), JT, 0.02, "dance", tmp_path / "bundle.yaml")
    assert exc.value.field == "motions.default" and "wave" in exc.value.problem


def lafan_csv(path, frames=31, fps=30.0):
    """A retargeted-LAFAN1-layout CSV: root moving at 0.6 m/s forward, yawing at 0.3 rad/s, a knee bending
    at 0.9 rad/s (values linear in time, so resampling must reproduce them exactly)."""
    t = np.arange(frames) / fps
    rows = []
    q = np.zeros(4)
    for ti in t:
        quat_from_rpy(0.0, 0.0, 0.3 * ti, q)
        joints = JT.default_pose.copy()
        joints[3] = 0.2 + 0.9 * ti
        rows.append([0.6 * ti, 0.0, 0.78, q[1], q[2], q[3], q[0], *joints])
    np.savetxt(path, np.asarray(rows), delimiter=",")
    return t


def test_lafan_csv_is_resampled_from_30_to_50_hz(tmp_path):
    lafan_csv(tmp_path / "walk1_subject1.csv")  # 1 s
    m = from_lafan_csv(tmp_path / "walk1_subject1.csv", JT, 50.0)
    assert m.name == "walk1_subject1" and m.fps == 50.0 and m.frames == 51
    t = np.arange(51) / 50.0
    np.testing.assert_allclose(m.joint_pos[:, 3], 0.2 + 0.9 * t, atol=1e-9)
    np.testing.assert_allclose(m.joint_vel[:, 3], 0.9, atol=1e-6)
    np.testing.assert_allclose(m.root_pos[:, 0], 0.6 * t, atol=1e-9)
    np.testing.assert_allclose(m.root_rpy[:, 2], 0.3 * t, atol=1e-9)  # slerp of a constant-rate yaw
    np.testing.assert_allclose(m.yaw_rate, 0.3, atol=1e-6)
    # the root moves along world x while it turns: in its heading frame that is (0.6 cos(yaw), -0.6 sin(yaw))
    np.testing.assert_allclose(m.root_lin_vel_b[5:-5, 0], 0.6 * np.cos(0.3 * t[5:-5]), atol=1e-3)
    np.testing.assert_allclose(m.root_lin_vel_b[5:-5, 1], -0.6 * np.sin(0.3 * t[5:-5]), atol=1e-3)


def test_lafan_csv_with_a_wrong_row_names_the_line(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("0,0,0.78,0,0,0,1\n")
    with pytest.raises(ConfigError) as exc:
        from_lafan_csv(p, JT, 50.0)
    assert exc.value.field == "line 1" and "expected 36" in exc.value.problem


def test_beyondmimic_npz_reorders_named_joints_and_takes_the_root_body(tmp_path, make_motion):
    ref = make_motion("x", 101)  # 2 s at 50 Hz; written at 50 Hz, read back at the control rate
    order = np.random.default_rng(0).permutation(29)
    bodies = np.zeros((101, 3, 3))
    bodies[:, 0] = ref.root_pos
    quats = np.tile([1.0, 0, 0, 0], (101, 3, 1))
    quats[:, 0] = ref.root_quat_wxyz
    np.savez(tmp_path / "dance2.npz", fps=np.array([50]), joint_pos=ref.joint_pos[:, order],
             joint_vel=ref.joint_vel[:, order], joint_names=np.array(JT.names)[order], body_pos_w=bodies,
             body_quat_w=quats, body_lin_vel_w=np.zeros_like(bodies), body_ang_vel_w=np.zeros_like(bodies))
    m = from_npz(tmp_path / "dance2.npz", JT, 50.0)
    assert m.name == "dance2" and m.frames == 101
    np.testing.assert_allclose(m.joint_pos, ref.joint_pos, atol=1e-12)
    np.testing.assert_allclose(m.joint_vel, ref.joint_vel, atol=1e-12)
    np.testing.assert_allclose(m.root_pos, ref.root_pos, atol=1e-12)
    np.testing.assert_allclose(m.root_quat_wxyz, ref.root_quat_wxyz, atol=1e-12)


def test_cli_builds_a_library_into_a_bundle_folder_and_tasks_name_its_motions(tmp_path):
    lafan_csv(tmp_path / "walk1.csv")
    assert bat_export(["motions", "--lafan-csv", str(tmp_path / "walk1.csv"), "--out", str(tmp_path / "b")]) == 0
    from bat_deploy.config.motions import library_frames

    frames = library_frames(tmp_path / "b")
    assert frames == {None: 51, "walk1": 51}
    task = parse_task({"segments": [{"kind": "dance", "motion": "walk1", "frames": [0, 50]}]}, "t.yaml",
                      motions=frames)
    assert task.segments[0].motion == "walk1"
    with pytest.raises(ConfigError) as exc:
        parse_task({"segments": [{"kind": "dance", "motion": "walk2", "frames": [0, 50]}]}, "t.yaml", motions=frames)
    assert exc.value.field == "segments[0].motion" and "walk1" in exc.value.problem
    with pytest.raises(ConfigError, match="motion 'walk1' has 51 frames"):
        parse_task({"segments": [{"kind": "dance", "motion": "walk1", "frames": [0, 60]}]}, "t.yaml", motions=frames)


def test_cli_refuses_a_motion_file_that_is_not_one(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"nope")
    r = subprocess.run([sys.executable, "-m", "export.cli", "motions", "--npz", str(tmp_path / "x.npz"), "--out",
                        str(tmp_path / "b")], capture_output=True, text=True)
    assert r.returncode == 2 and "x.npz" in r.stderr and "expected a motion file" in r.stderr
    assert not (tmp_path / "b").exists()
