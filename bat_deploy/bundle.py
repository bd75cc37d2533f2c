"""Deployment bundles: a versioned manifest naming the controllers, their ONNX files (with SHA-256),
specs and gains, validated against the graphs and the robot config before anything moves.

Manifest (``bundle.yaml``)::

    schema: bat-deploy/bundle@1
    name: my-bundle
    robot: g1_29dof
    control_dt: 0.02                     # s
    controllers:
      pi_d:                              # the stable controller
        onnx: {path: pi_d.onnx, sha256: <hex>}   # relative to the bundle folder, or package:<pkg>/<path>
        spec: holosoma_loco              # built-in spec name, a spec file in the bundle, or a mapping
        joint_names: [...]               # optional: the policy's joint order (must equal the robot's)
        gains: from_metadata             # or {kp: [...], kd: [...]} (Nm/rad, Nm s/rad, motor order)
      pi_c: {...}                        # the agile controller
    switcher: null                       # or the learned switcher's files

A missing ``sha256`` is allowed only for ``package:`` files (their integrity is the package manager's);
files inside a bundle folder must carry one.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.errors import ConfigError
from bat_deploy.spec import (
    ControllerSpec,
    builtin_spec,
    load_controller_spec,
    load_yaml,
    parse_controller_spec,
)
from robot_configs import get_robot
from robot_configs.g1_29dof import JointTable

BUNDLE_SCHEMA = "bat-deploy/bundle@1"
"""Schema tag of a bundle manifest."""
MANIFEST_NAME = "bundle.yaml"
DEFAULT_MANIFEST = Path(__file__).with_name("data") / "default_bundle.yaml"
"""The embedded default bundle (holosoma-inference pair)."""
CONTROLLER_SLOTS = ("pi_d", "pi_c")


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of a loaded bundle.

    Attributes:
        slot: ``pi_d`` or ``pi_c``.
        onnx_path: Resolved ONNX file.
        spec: Validated controller spec.
        kp, kd: PD gains (Nm/rad, Nm s/rad), motor order, shape (n,).
        clip_frames: Length of the motion clip baked into a motion graph (frames), or None.
    """

    slot: str
    onnx_path: Path
    spec: ControllerSpec
    kp: np.ndarray
    kd: np.ndarray
    clip_frames: int | None


@dataclass(frozen=True)
class Bundle:
    """A validated bundle: robot, control period, the two controllers and the raw manifest."""

    name: str
    manifest_path: Path
    robot: JointTable
    control_dt: float
    controllers: dict[str, ControllerEntry]
    manifest: dict[str, Any]


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def resolve_file(ref: str, base: Path, src: Path, field: str) -> Path:
    """Resolve a manifest file reference: relative to the bundle folder or ``package:<pkg>/<path>``."""
    if ref.startswith("package:"):
        pkg, _, rel = ref.removeprefix("package:").partition("/")
        spec = importlib.util.find_spec(pkg) if pkg else None
        if spec is None or not spec.submodule_search_locations:
            raise ConfigError(src, field, f"refers to package {pkg!r}, which is not installed; install it "
                                          f"(for the default pair: pip install 'bat-deploy[policies]')")
        path = Path(next(iter(spec.submodule_search_locations))) / rel
    else:
        path = (base / ref).resolve()
    if not path.is_file():
        raise ConfigError(src, field, f"file {str(path)!r} does not exist; expected the ONNX file named here")
    return path


def _gains(entry: dict, policy_meta: dict[str, str], robot: JointTable, src: Path, where: str) -> tuple:
    gains = entry.get("gains", "from_metadata")
    n = robot.num_joints
    if gains == "from_metadata":
        try:
            kp = np.asarray(json.loads(policy_meta["kp"]), dtype=np.float64)
            kd = np.asarray(json.loads(policy_meta["kd"]), dtype=np.float64)
        except KeyError:
            raise ConfigError(src, f"{where}.gains", "is 'from_metadata' but the ONNX file has no kp/kd "
                                                     "metadata; give {kp: [...], kd: [...]}") from None
    elif isinstance(gains, dict):
        kp = np.asarray(gains.get("kp", []), dtype=np.float64)
        kd = np.asarray(gains.get("kd", []), dtype=np.float64)
    else:
        raise ConfigError(src, f"{where}.gains", f"is {gains!r}; expected 'from_metadata' or {{kp: [...], kd: [...]}}")
    for name, g in (("kp", kp), ("kd", kd)):
        if g.shape != (n,):
            raise ConfigError(src, f"{where}.gains.{name}", f"has {g.size} values; expected {n} (one per joint)")
        if not np.isfinite(g).all() or (g < 0).any():
            raise ConfigError(src, f"{where}.gains.{name}", "must be finite and non-negative")
    return kp, kd


def _spec(entry: dict, base: Path, src: Path, where: str) -> ControllerSpec:
    spec = entry.get("spec")
    if isinstance(spec, dict):
        return parse_controller_spec(spec, f"{src} ({where}.spec)")
    if isinstance(spec, str):
        path = base / spec
        if spec.endswith((".yaml", ".yml")) and path.is_file():
            return load_controller_spec(path)
        if spec.endswith((".yaml", ".yml")):
            raise ConfigError(src, f"{where}.spec", f"spec file {str(path)!r} does not exist")
        return builtin_spec(spec)
    raise ConfigError(src, f"{where}.spec", f"is {spec!r}; expected a built-in spec name, a spec file or a mapping")


def load_bundle(path: str | Path | None = None) -> Bundle:
    """Load and validate a bundle (a folder with ``bundle.yaml``, a manifest file, or None for the
    default). Checks schema, files and hashes, joint names, gains, and graph shapes against the specs
    (by opening each ONNX file). Raises ConfigError naming the file, field and expected value."""
    if path is None:
        manifest_path = DEFAULT_MANIFEST
    else:
        p = Path(path)
        manifest_path = p / MANIFEST_NAME if p.is_dir() else p
        if not manifest_path.is_file():
            raise ConfigError(manifest_path, "", f"no bundle manifest here; expected a folder with {MANIFEST_NAME} "
                                                 "or a manifest file")
    base = manifest_path.parent
    m = load_yaml(manifest_path)
    src = manifest_path
    if not isinstance(m, dict):
        raise ConfigError(src, "", f"is {type(m).__name__}; expected a mapping (a bundle manifest)")
    if m.get("schema") != BUNDLE_SCHEMA:
        raise ConfigError(src, "schema", f"is {m.get('schema')!r}; expected {BUNDLE_SCHEMA!r}")
    try:
        robot = get_robot(str(m.get("robot", "g1_29dof")))
    except KeyError as exc:
        raise ConfigError(src, "robot", str(exc.args[0])) from None
    dt = m.get("control_dt", 0.02)
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not 0.001 <= dt <= 0.1:
        raise ConfigError(src, "control_dt", f"is {dt!r}; expected seconds between 0.001 and 0.1 (0.02 = 50 Hz)")
    ctrls = m.get("controllers")
    if not isinstance(ctrls, dict) or set(ctrls) != set(CONTROLLER_SLOTS):
        got = sorted(ctrls) if isinstance(ctrls, dict) else ctrls
        raise ConfigError(src, "controllers", f"has {got!r}; expected exactly the slots {list(CONTROLLER_SLOTS)}")
    from bat_deploy.policy.onnx_runner import OnnxPolicy  # lazy: onnxruntime import is slow

    entries: dict[str, ControllerEntry] = {}
    for slot in CONTROLLER_SLOTS:
        where = f"controllers.{slot}"
        e = ctrls[slot]
        if not isinstance(e, dict):
            raise ConfigError(src, where, f"is {e!r}; expected a mapping with onnx and spec")
        onnx = e.get("onnx")
        if not isinstance(onnx, dict) or not isinstance(onnx.get("path"), str):
            raise ConfigError(src, f"{where}.onnx", "expected {path: <file>, sha256: <hex>}")
        opath = resolve_file(onnx["path"], base, src, f"{where}.onnx.path")
        digest = onnx.get("sha256")
        if digest is None and not onnx["path"].startswith("package:"):
            raise ConfigError(src, f"{where}.onnx.sha256", "is missing; bundle files must carry their SHA-256")
        if digest is not None:
            actual = sha256_of(opath)
            if str(digest).lower() != actual:
                raise ConfigError(src, f"{where}.onnx.sha256", f"is {digest}; the file {opath.name} hashes to {actual} "
                                                               "(file changed or wrong file)")
        spec = _spec(e, base, src, where)
        if spec.reference == "switcher" or spec.action is None:
            raise ConfigError(src, f"{where}.spec", f"spec '{spec.name}' is a switcher; expected a controller")
        policy = OnnxPolicy(opath, spec, label=f"{src} ({where}, {opath.name})")
        meta = policy.metadata
        names = e.get("joint_names")
        if names is None and "dof_names" in meta:
            names = json.loads(meta["dof_names"])
            names_src = f"{opath.name} metadata dof_names"
        else:
            names_src = f"{where}.joint_names"
        if names is not None and list(names) != list(robot.names):
            names = [str(x) for x in names]
            if len(names) != robot.num_joints:
                raise ConfigError(src, names_src, f"lists {len(names)} joints; {robot.robot} has {robot.num_joints} "
                                                  f"(expected, in motor order: {', '.join(robot.names)})")
            diff = next(i for i, (a, b) in enumerate(zip(names, robot.names, strict=True)) if a != b)
            raise ConfigError(src, names_src, f"joint {diff} is {names[diff]!r}; the {robot.robot} motor order expects "
                                              f"{robot.names[diff]!r} (policy and robot joint orders must match)")
        kp, kd = _gains(e, meta, robot, src, where)
        clip = e.get("clip_frames")
        if clip is not None and (isinstance(clip, bool) or not isinstance(clip, int) or clip < 1):
            raise ConfigError(src, f"{where}.clip_frames", f"is {clip!r}; expected a positive frame count")
        del policy
        entries[slot] = ControllerEntry(slot, opath, spec, kp, kd, clip)
    return Bundle(name=str(m.get("name", manifest_path.parent.name)), manifest_path=manifest_path, robot=robot,
                  control_dt=float(dt), controllers=entries, manifest=m)
