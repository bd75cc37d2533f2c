"""``bat-export motions``: build a bundle's motion library (``bat-deploy/motions@1``) from motion files.

Inputs (each resampled to the bundle's control rate: joints and root position linearly, the root
orientation by slerp; velocities the file does not carry are finite differences of the resampled poses):

* **the clip baked into a tracker graph** (``--from-graph``): the bundle's pi_C with a ``time_step``
  input (holosoma's WBT dance) evaluated once per frame over its clip (its ``joint_pos``, ``joint_vel``,
  ``ref_pos_xyz``, ``ref_quat_xyzw`` outputs; already at the control rate, copied exactly);
* **BeyondMimic-style motion .npz** (``--npz``), as written by ``scripts/csv_to_npz.py`` of
  HybridRobotics/whole_body_tracking and read by its ``MotionLoader`` (and by mjlab's tracking task):
  ``fps``, ``joint_pos`` (T, J), ``joint_vel`` (T, J), ``body_pos_w`` (T, B, 3), ``body_quat_w``
  (T, B, 4, w first), ``body_lin_vel_w``, ``body_ang_vel_w``. The root is body 0 (the pelvis) unless
  ``--root-body`` says otherwise; joints are in the robot's motor order (mjlab and MuJoCo order for the
  G1) unless the file carries ``joint_names``, which are then mapped by name;
* **retargeted LAFAN1 CSV for the G1** (``--lafan-csv``), the layout of the LAFAN1 Retargeting Dataset
  (``g1/*.csv``, lvhaidong/LAFAN1_Retargeting_Dataset on Hugging Face): one frame per row, 36 columns =
  root position x y z (m), root quaternion x y z w, the 29 joint angles (rad) in the G1's motor order;
  30 fps (``--csv-fps``).
"""

from __future__ import annotations

import csv
import re
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.config.bundle_files import MANIFEST_NAME, resolve_file
from bat_deploy.config.motions import Motion, heading_velocity, load_library, save_library
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from export.manifest import commit_bundle, file_ref, read_existing
from robot_configs import get_robot

LIBRARY_NAME = "motions.npz"
"""File name of the library inside a bundle folder."""
LAFAN_FPS = 30.0
"""Frame rate of the retargeted LAFAN1 CSV files (Hz)."""
MAX_CSV_BYTES = 512 << 20
"""Largest CSV read (bytes)."""


def motion_name(path: Path) -> str:
    """A motion name from a file name: its stem with anything but letters, digits, '.', '_', '-' replaced."""
    name = re.sub(r"[^A-Za-z0-9._-]", "_", path.stem).lstrip("._-")
    return name[:64] or "motion"


def slerp(q: np.ndarray, i0: np.ndarray, i1: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Spherical interpolation between rows ``i0`` and ``i1`` of unit quaternions ``q`` (T, 4) at fractions
    ``a`` (K,) -> (K, 4)."""
    q0, q1 = q[i0], q[i1].copy()
    dot = np.sum(q0 * q1, axis=1)
    q1[dot < 0] *= -1.0
    dot = np.abs(dot).clip(max=1.0)
    theta = np.arccos(dot)
    small = theta < 1e-6
    s = np.where(small, 1.0, np.sin(theta))
    w0 = np.where(small, 1.0 - a, np.sin((1.0 - a) * theta) / s)
    w1 = np.where(small, a, np.sin(a * theta) / s)
    out = w0[:, None] * q0 + w1[:, None] * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def resample(name: str, fps_in: float, fps_out: float, joint_pos: np.ndarray, root_pos: np.ndarray,
             root_quat_wxyz: np.ndarray, joint_vel: np.ndarray | None = None) -> Motion:
    """A motion at ``fps_out`` from poses sampled at ``fps_in`` (joint velocities: interpolated when
    given, else finite differences)."""
    n_in = joint_pos.shape[0]
    duration = (n_in - 1) / fps_in
    t = np.arange(int(np.floor(duration * fps_out + 1e-9)) + 1) / fps_out
    x = t * fps_in
    i0 = np.minimum(np.floor(x).astype(int), n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    a = x - i0

    def lerp(v: np.ndarray) -> np.ndarray:
        return v[i0] + (v[i1] - v[i0]) * a[:, None]

    same = abs(fps_in - fps_out) < 1e-9
    jp = joint_pos.copy() if same else lerp(joint_pos)
    rp = root_pos.copy() if same else lerp(root_pos)
    rq = root_quat_wxyz / np.linalg.norm(root_quat_wxyz, axis=1, keepdims=True)
    rq = rq.copy() if same else slerp(rq, i0, i1, a)
    dt = 1.0 / fps_out
    jv = np.gradient(jp, dt, axis=0) if joint_vel is None else (joint_vel.copy() if same else lerp(joint_vel))
    lin, yaw_rate = heading_velocity(rp, rq, dt)
    return Motion(name, fps_out, jp, jv, rp, rq, lin, yaw_rate)


def _reorder(names: Sequence[str], robot: JointTable, src: str) -> np.ndarray:
    missing = [j for j in robot.names if j not in names]
    if missing:
        raise ConfigError(src, "joint_names", f"lacks {missing[:3]}; expected every joint of {robot.robot}")
    return np.array([list(names).index(j) for j in robot.names])


def from_npz(path: Path, robot: JointTable, fps_out: float, root_body: int = 0, name: str | None = None) -> Motion:
    """A motion from a BeyondMimic-style motion ``.npz`` (see the module docstring)."""
    src = str(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(src, "", f"cannot be read as .npz ({exc}); expected a motion file with fps, joint_pos, "
                                   "joint_vel, body_pos_w, body_quat_w") from None
    for key in ("fps", "joint_pos", "body_pos_w", "body_quat_w"):
        if key not in d:
            raise ConfigError(src, key, f"is missing; expected a BeyondMimic-style motion file (keys: {sorted(d)})")
    fps = float(np.asarray(d["fps"]).reshape(-1)[0])
    jp = np.asarray(d["joint_pos"], dtype=np.float64)
    bp, bq = np.asarray(d["body_pos_w"], dtype=np.float64), np.asarray(d["body_quat_w"], dtype=np.float64)
    t = jp.shape[0] if jp.ndim == 2 else -1
    if jp.ndim != 2 or bp.shape[:1] != (t,) or bp.ndim != 3 or bq.shape[:2] != bp.shape[:2] or bq.shape[2] != 4:
        raise ConfigError(src, "body_pos_w", f"shapes joint_pos {jp.shape}, body_pos_w {bp.shape}, body_quat_w "
                                             f"{bq.shape}; expected (T, J), (T, B, 3), (T, B, 4)")
    if not 0 <= root_body < bp.shape[1]:
        raise ConfigError(src, "--root-body", f"is {root_body}; the file has {bp.shape[1]} bodies")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(src, "fps", f"is {fps}; expected the frame rate in Hz")
    jv = np.asarray(d["joint_vel"], dtype=np.float64) if "joint_vel" in d else None
    if "joint_names" in d:
        idx = _reorder([str(x) for x in d["joint_names"]], robot, src)
        jp, jv = jp[:, idx], (jv[:, idx] if jv is not None else None)
    elif jp.shape[1] != robot.num_joints:
        raise ConfigError(src, "joint_pos", f"has {jp.shape[1]} joints and no joint_names; expected "
                                            f"{robot.num_joints} in {robot.robot}'s motor order")
    return resample(name or motion_name(path), fps, fps_out, jp, bp[:, root_body], bq[:, root_body], jv)


def from_lafan_csv(path: Path, robot: JointTable, fps_out: float, fps_in: float = LAFAN_FPS,
                   name: str | None = None) -> Motion:
    """A motion from a retargeted LAFAN1 G1 CSV (see the module docstring)."""
    src = str(path)
    if not path.is_file() or path.stat().st_size > MAX_CSV_BYTES:
        raise ConfigError(src, "", f"expected a readable CSV file of at most {MAX_CSV_BYTES >> 20} MiB")
    width = 7 + robot.num_joints
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for i, row in enumerate(csv.reader(f)):
            if len(row) != width:
                raise ConfigError(src, f"line {i + 1}", f"has {len(row)} columns; expected {width} (root x y z, "
                                                        f"quaternion x y z w, {robot.num_joints} joint angles)")
            try:
                rows.append([float(v) for v in row])
            except ValueError:
                raise ConfigError(src, f"line {i + 1}", "holds a value that is not a number; expected "
                                                        "numbers") from None
    a = np.asarray(rows)
    if a.shape[0] < 2 or not np.isfinite(a).all():
        raise ConfigError(src, "", f"has {a.shape[0]} rows (or non-finite values); expected at least 2 frames")
    quat_wxyz = a[:, [6, 3, 4, 5]]
    return resample(name or motion_name(path), fps_in, fps_out, a[:, 7:], a[:, :3], quat_wxyz)


def from_graph(bundle_dir: Path, robot: JointTable) -> Motion:
    """The clip baked into the tracker (pi_C) of the bundle in ``bundle_dir``, one graph run per frame."""
    from bat_deploy.config.bundle import load_bundle
    from bat_deploy.policy.onnx_runner import OnnxPolicy

    bundle = load_bundle(bundle_dir if (bundle_dir / MANIFEST_NAME).is_file() else None)
    e = bundle.controllers["pi_c"]
    ts = [i.name for i in e.spec.inputs if i.source == "time_step"]
    outs = ("joint_pos", "joint_vel", "ref_pos_xyz", "ref_quat_xyzw")
    if e.clip_frames is None or not ts or any(o not in e.spec.outputs for o in outs):
        raise ConfigError(bundle.manifest_path, "controllers.pi_c", f"graph {e.onnx_path.name} carries no clip "
                                                                    f"(expected a time_step input and outputs {outs})")
    pol = OnnxPolicy(e.onnx_path, e.spec)
    pol.inputs[e.spec.obs_input.name].fill(0.0)
    n, frames = robot.num_joints, int(e.clip_frames)
    got = {o: np.zeros((frames, int(np.prod(e.spec.outputs[o])))) for o in outs}
    for f in range(frames):
        pol.inputs[ts[0]][...] = f
        pol.run()
        for o in outs:
            got[o][f] = pol.outputs[o].reshape(-1)
    fps = 1.0 / bundle.control_dt
    quat = got["ref_quat_xyzw"][:, [3, 0, 1, 2]]
    lin, yaw_rate = heading_velocity(got["ref_pos_xyz"], quat, bundle.control_dt)
    assert got["joint_pos"].shape[1] == n
    return Motion("dance", fps, got["joint_pos"], got["joint_vel"], got["ref_pos_xyz"],
                  quat / np.linalg.norm(quat, axis=1, keepdims=True), lin, yaw_rate)


def _existing(out_dir: Path, m: dict[str, Any] | None, robot: JointTable, dt: float) -> dict[str, Motion]:
    ref = (m or {}).get("motions")
    if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
        return {}
    path = resolve_file(ref["path"], out_dir, out_dir / MANIFEST_NAME, "motions.path")
    return dict(load_library(path, robot, dt).motions)


def export_motions(out_dir: Path, motions: Sequence[Motion] = (), *, npz: Sequence[Path] = (),
                   lafan_csv: Sequence[Path] = (), graph: bool = False, default: str | None = None,
                   robot: str = "g1_29dof", csv_fps: float = LAFAN_FPS, root_body: int = 0,
                   name: str | None = None) -> tuple[Path, list[Motion]]:
    """Convert the inputs and add them (replacing motions of the same name) to the library of the bundle in
    ``out_dir`` (created when absent: a folder holding only the library until controllers are exported
    into it). Returns (manifest, the motions added)."""
    table = get_robot(robot)
    m = read_existing(out_dir, table.robot)
    dt = float((m or {}).get("control_dt", 0.02))
    n_in = len(npz) + len(lafan_csv) + int(graph) + len(motions)
    if n_in == 0:
        raise ConfigError("command line", "bat-export motions", "names no input; expected --npz, --lafan-csv or "
                                                                 "--from-graph")
    if name is not None and n_in != 1:
        raise ConfigError("command line", "--name", f"names one motion but {n_in} inputs were given; expected one "
                                                    "input (motions are named after their files otherwise)")
    fps = 1.0 / dt
    new = list(motions)
    new += [from_npz(p, table, fps, root_body, name) for p in npz]
    new += [from_lafan_csv(p, table, fps, csv_fps, name) for p in lafan_csv]
    if graph:
        new.append(from_graph(out_dir, table))
    library = _existing(out_dir, m, table, dt)
    library.update({mo.name: mo for mo in new})
    old_default = ((m or {}).get("motions") or {}).get("default")
    chosen = default or (old_default if old_default in library else None) or new[0].name
    with tempfile.TemporaryDirectory(prefix="bat-motions-") as tmp:
        staged = save_library(Path(tmp) / LIBRARY_NAME, library, table.names)
        load_library(staged, table, dt, chosen, staged)  # the file the runtime will read, validated as it will be
        manifest = commit_bundle(out_dir, {LIBRARY_NAME: staged},
                                 {"motions": {**file_ref(staged), "default": chosen}}, robot=table.robot)
    return manifest, new


__all__ = ["LIBRARY_NAME", "export_motions", "from_graph", "from_lafan_csv", "from_npz", "resample",
           "slerp"]
