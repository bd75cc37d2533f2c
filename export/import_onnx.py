"""``bat-export import-onnx`` and ``bat-export default-bundle``: wrap existing ONNX policies with a spec.

What the graph's metadata says is reconciled with the declared spec and the robot, and any conflict
refuses the import with the metadata key, the joint and both values named:

* ``dof_names`` (holosoma, mjlab ``joint_names``) must be the robot's motor order (or, for a policy driving
  a joint subset, the spec's ``action.joints``);
* ``kp``/``kd`` (mjlab ``stiffness``/``damping``) are the gains, and must equal ``--gains`` when both exist;
* ``action_scale`` must equal the spec's action scale, ``default_joint_pos`` the robot's default pose;
* a motion graph's baked clip length is measured (outputs clamp at the last frame) and must equal
  ``--clip-frames`` when given.

The ONNX file is copied byte for byte (its SHA-256 stays the upstream one, recorded under ``origin``).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.config.bundle import load_bundle, load_controller
from bat_deploy.config.bundle_checks import check_layout, measure_clip_frames
from bat_deploy.config.bundle_files import DEFAULT_MANIFEST, MANIFEST_NAME, resolve_file
from bat_deploy.config.contract import read_contract, verify_contract
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.spec import ControllerSpec, load_yaml
from bat_deploy.policy.onnx_runner import OnnxPolicy
from export.manifest import commit_bundle, file_ref, load_spec, read_gains
from robot_configs import get_robot

_NAME_KEYS = ("dof_names", "joint_names")
_KP_KEYS = ("kp", "stiffness")
_KD_KEYS = ("kd", "damping")


def _meta_json(meta: dict[str, str], keys: tuple[str, ...], label: str) -> tuple[str | None, Any]:
    for k in keys:
        if k in meta:
            try:
                return k, json.loads(meta[k])
            except json.JSONDecodeError:
                # mjlab writes comma-separated lists without brackets
                try:
                    return k, json.loads(f"[{meta[k]}]")
                except json.JSONDecodeError:
                    raise ConfigError(label, f"metadata {k}", f"is {meta[k][:60]!r}; expected a JSON list") from None
    return None, None


def _numbers(v: Any, label: str, key: str, n: int) -> np.ndarray:
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, int | float) and not isinstance(x, bool)
                                                         for x in v):
        raise ConfigError(label, f"metadata {key}", f"expected {n} numbers (one per joint)")
    return np.asarray(v, dtype=np.float64)


def _first_conflict(a: np.ndarray, b: np.ndarray, tol: float) -> int | None:
    bad = np.flatnonzero(np.abs(a - b) > tol * np.maximum(1.0, np.abs(b)))
    return int(bad[0]) if bad.size else None


def reconcile(meta: dict[str, str], spec: ControllerSpec, robot: JointTable, label: str,
              gains: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray, str]:
    """Check the metadata against spec and robot; return (kp, kd, where they came from)."""
    key, names = _meta_json(meta, _NAME_KEYS, label)
    if names is not None:
        expected = list(robot.names)
        if spec.action is not None and spec.action.joints is not None and len(names) == spec.action.dim:
            expected = list(spec.action.joints)
        if not isinstance(names, list) or len(names) != len(expected):
            raise ConfigError(label, f"metadata {key}", f"lists {len(names) if isinstance(names, list) else names!r} "
                                                        f"joints; expected the {len(expected)} joints in motor order")
        for i, (a, b) in enumerate(zip(names, expected, strict=True)):
            if a != b:
                raise ConfigError(label, f"metadata {key}", f"joint {i} is {a!r}; the spec/robot order expects {b!r} "
                                                            "(policy and robot joint orders must match)")
    n = robot.num_joints
    kp_key, kp_raw = _meta_json(meta, _KP_KEYS, label)
    kd_key, kd_raw = _meta_json(meta, _KD_KEYS, label)
    meta_gains = None
    if kp_raw is not None and kd_raw is not None:
        meta_gains = (_numbers(kp_raw, label, str(kp_key), n), _numbers(kd_raw, label, str(kd_key), n))
    if meta_gains is not None and gains is not None:
        for name, mine, theirs in (("kp", gains[0], meta_gains[0]), ("kd", gains[1], meta_gains[1])):
            i = _first_conflict(mine, theirs, 1e-6)
            if i is not None:
                raise ConfigError(label, f"metadata {name}", f"joint {i} ({robot.names[i]}) is {theirs[i]:g} in the "
                                                             f"graph but {mine[i]:g} in --gains; remove --gains or "
                                                             "fix it")
    if meta_gains is None and gains is None:
        raise ConfigError(label, "metadata kp/kd", "are absent; give the training gains with --gains FILE (kp/kd "
                                                   "lists) or --gains robot")
    kp, kd = meta_gains if meta_gains is not None else gains  # type: ignore[misc]
    _, scale = _meta_json(meta, ("action_scale",), label)
    if scale is not None and spec.action is not None:
        want = np.broadcast_to(np.asarray(spec.action.scale, dtype=np.float64), (spec.action.dim,))
        vals = scale if isinstance(scale, list) else [scale]
        if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in vals) or len(vals) not in (
                1, spec.action.dim):
            raise ConfigError(label, "metadata action_scale", f"is {scale!r}; expected 1 or {spec.action.dim} numbers")
        got = np.broadcast_to(np.asarray(vals, dtype=np.float64), want.shape)
        i = _first_conflict(want, got, 1e-6)
        if i is not None:
            raise ConfigError(label, "metadata action_scale", f"action {i} is scaled by {got[i]:g} in the graph; the "
                                                              f"spec '{spec.name}' scales it by {want[i]:g}")
    _, default = _meta_json(meta, ("default_joint_pos",), label)
    if default is not None:
        d = _numbers(default, label, "default_joint_pos", n)
        i = _first_conflict(d, robot.default_pose, 1e-4)
        if i is not None:
            raise ConfigError(label, "metadata default_joint_pos", f"joint {i} ({robot.names[i]}) is {d[i]:g}; the "
                                                                   f"robot's default pose is {robot.default_pose[i]:g}")
    return kp, kd, "metadata" if meta_gains is not None else "--gains"


def import_onnx(onnx_path: Path, spec_ref: str | dict, slot: str, out_dir: Path, *, gains: str | None = None,
                robot: str = "g1_29dof", clip_frames: int | None = None, role: str | None = None,
                origin: str | None = None) -> Path:
    """Wrap ``onnx_path`` with a spec into slot ``slot`` of the bundle at ``out_dir``; returns the manifest."""
    if slot not in ("pi_d", "pi_c"):
        raise ConfigError(str(onnx_path), "--slot", f"is {slot!r}; expected pi_d or pi_c")
    if isinstance(spec_ref, dict):
        from bat_deploy.core.spec import parse_controller_spec

        mapping, spec = spec_ref, parse_controller_spec(spec_ref, "<spec>")
    else:
        mapping, spec = load_spec(spec_ref)
    if spec.action is None:
        raise ConfigError(spec.source, "reference", f"spec '{spec.name}' is a switcher spec; expected a controller")
    table = get_robot(robot)
    label = str(onnx_path)
    check_layout(spec, table, Path(spec.source), "spec")
    policy = OnnxPolicy(onnx_path, spec, label=label)
    meta = policy.metadata
    given = None
    if gains is not None:
        kp_g, kd_g, _ = read_gains(gains, robot)
        given = (kp_g, kd_g)
    kp, kd, gains_from = reconcile(meta, spec, table, label, given)
    contract = read_contract(meta, label)
    if contract is not None:
        verify_contract(contract, spec, kp, kd, label, "spec", onnx_path.name)
    measured = measure_clip_frames(policy)
    if clip_frames is not None and measured is not None and clip_frames != measured:
        raise ConfigError(label, "--clip-frames", f"is {clip_frames}; the clip baked into the graph has {measured} "
                                                  "frames (outputs clamp after that)")
    clip = clip_frames if clip_frames is not None else measured
    with tempfile.TemporaryDirectory(prefix="bat-import-") as tmp:
        staged = Path(tmp) / f"{slot}.onnx"
        shutil.copyfile(onnx_path, staged)
        entry: dict[str, Any] = {"role": role or ("agile" if slot == "pi_c" else "stable"), "onnx": file_ref(staged),
                                 "spec": mapping}
        entry["gains"] = "from_metadata" if gains_from == "metadata" else {"kp": kp.tolist(), "kd": kd.tolist()}
        if clip is not None:
            entry["clip_frames"] = clip
        entry["origin"] = {"file": origin or str(onnx_path), "sha256": entry["onnx"]["sha256"]}
        load_controller(slot, entry, Path(tmp), Path(tmp) / MANIFEST_NAME, table)
        return commit_bundle(out_dir, {staged.name: staged}, {"controllers": {slot: entry}}, robot=table.robot)


def default_bundle(out_dir: Path) -> Path:
    """The default pair (``bat_deploy/data/default_bundle.yaml``) as a self-contained folder: each
    ``package:`` ONNX file imported with its spec; the switcher section is copied as is (null)."""
    m = load_yaml(DEFAULT_MANIFEST)
    for slot in ("pi_d", "pi_c"):
        e = m["controllers"][slot]
        src = resolve_file(e["onnx"]["path"], DEFAULT_MANIFEST.parent, DEFAULT_MANIFEST,
                           f"controllers.{slot}.onnx.path")
        spec_ref = str(Path(__file__).resolve().parents[1] / "robot_configs" / "specs" / f"{e['spec']}.yaml")
        import_onnx(src, spec_ref if Path(spec_ref).is_file() else e["spec"], slot, out_dir,
                    clip_frames=e.get("clip_frames"), role=e.get("role"), origin=e["onnx"]["path"])
    manifest = commit_bundle(out_dir, {}, {}, robot=str(m.get("robot", "g1_29dof")),
                             control_dt=float(m.get("control_dt", 0.02)), name=str(m.get("name", out_dir.name)))
    load_bundle(out_dir)
    return manifest
