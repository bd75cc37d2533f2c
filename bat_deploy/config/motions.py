"""Motion libraries: reference motions as data a bundle carries (``bat-deploy/motions@1``, one ``.npz`` file).

A library holds named motions at the bundle's control rate, every frame in the robot's joint order. Per
motion ``NAME`` the file has (``T`` frames, ``n`` joints; float32 or float64)::

    format              "bat-deploy/motions@1"
    joint_names         (n,) str    the robot's motor order (checked against the robot at load)
    names               (M,) str    the motions, in the order written
    NAME/fps            ()          frame rate (Hz); must equal 1 / control_dt of the bundle
    NAME/joint_pos      (T, n)      reference joint positions (rad, absolute)
    NAME/joint_vel      (T, n)      reference joint velocities (rad/s)
    NAME/root_pos       (T, 3)      root (pelvis) position in the motion's world frame (m); z is the height
    NAME/root_quat_wxyz (T, 4)      root orientation in the motion's world frame (unit quaternion, w first)
    NAME/root_lin_vel_b (T, 3)      root linear velocity in the root's heading frame (m/s)
    NAME/yaw_rate       (T,)        root yaw rate (rad/s)

These are the signals the built-in ``ref_*`` observation terms and the BAT paper's layouts read
(``bat_deploy.observations.context.MotionFrame``). ``bat-export motions`` writes libraries from the clip
baked in a tracker graph, from BeyondMimic-style motion ``.npz`` files and from retargeted LAFAN1 CSV files
(``docs/motions.md``). The manifest lists the library like every file::

    motions: {path: motions.npz, sha256: <hex>, default: dance}

``default`` is the motion a dance segment plays when it names none (so task files without ``motion:``
keep working). Loading validates the format, shapes, finite values, joint names against the robot and
the frame rate against the control period; errors name the file, the field and the expected value.
"""

from __future__ import annotations

import math
import re
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bat_deploy.config.bundle_files import MANIFEST_NAME, resolve_file
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.schema import Field, Schema
from bat_deploy.core.spec import load_yaml
from robot_configs import get_robot

MOTIONS_FORMAT = "bat-deploy/motions@1"
"""Format tag stored in a library file."""
MAX_LIBRARY_BYTES = 1 << 30
"""Largest uncompressed library (bytes): a few hours of motion at 50 Hz; more is a mistake or a zip bomb."""
MAX_FRAMES = 50 * 3600 * 4
"""Most frames of one motion (4 h at 50 Hz)."""
LIMIT_MARGIN_RAD = 0.1
"""How far outside a joint's limits a reference joint position may lie (rad) before it is refused."""
SIGNALS = {"joint_pos": "n", "joint_vel": "n", "root_pos": 3, "root_quat_wxyz": 4, "root_lin_vel_b": 3,
           "yaw_rate": None}
"""Per-frame arrays of a motion and their width (``n`` = joints, None = one value per frame)."""
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")

MOTIONS_REF = Schema("motion library reference", {
    "path": Field("string", "The library file (.npz, bat-deploy/motions@1), relative to the bundle folder.",
                  required=True),
    "sha256": Field("string", "Hex SHA-256 of the file.", required=True),
    "default": Field("string", "Motion a dance segment plays when it names none (default: the first motion)."),
})
"""The manifest's ``motions`` entry."""


@dataclass(frozen=True)
class Motion:
    """One reference motion at the control rate (``T`` frames, motor order, float64).

    Attributes:
        name: Name tasks use (``motion: NAME``). fps: Frame rate (Hz).
        joint_pos, joint_vel: (T, n) rad, rad/s. root_pos: (T, 3) m, motion world frame.
        root_quat_wxyz: (T, 4) unit quaternions. root_lin_vel_b: (T, 3) m/s, heading frame. yaw_rate: (T,) rad/s.
        root_rpy: (T, 3) roll, pitch, yaw of ``root_quat_wxyz`` (rad, ZYX), derived at load for blending.
        table: (T, 2n + 11) every signal of a frame in one row (the layout of ``MotionFrame.data``).
    """

    name: str
    fps: float
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    root_pos: np.ndarray
    root_quat_wxyz: np.ndarray
    root_lin_vel_b: np.ndarray
    yaw_rate: np.ndarray
    root_rpy: np.ndarray = field(init=False, repr=False, compare=False)
    table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "root_rpy", quat_to_rpy(self.root_quat_wxyz))
        # one row per frame in the layout of MotionFrame.data: joint_pos, joint_vel, root_pos, root_quat_wxyz,
        # root_lin_vel_b, yaw_rate (the runtime shows a frame with one copy)
        object.__setattr__(self, "table", np.ascontiguousarray(np.concatenate(
            [self.joint_pos, self.joint_vel, self.root_pos, self.root_quat_wxyz, self.root_lin_vel_b,
             self.yaw_rate[:, None]], axis=1)))

    @property
    def frames(self) -> int:
        """Number of frames T."""
        return int(self.joint_pos.shape[0])


@dataclass(frozen=True)
class MotionLibrary:
    """A validated library: its file, the joint order and the motions by name.

    Attributes:
        source: The library file. joint_names: Motor order of every frame. motions: Name -> Motion, in
        file order. default: The motion a dance segment without ``motion:`` plays.
    """

    source: Path
    joint_names: tuple[str, ...]
    motions: dict[str, Motion]
    default: str

    def __getitem__(self, name: str | None) -> Motion:
        return self.motions[self.default if name is None else name]

    @property
    def frames(self) -> dict[str, int]:
        """Name -> frame count of every motion."""
        return {k: m.frames for k, m in self.motions.items()}

    def describe(self) -> str:
        """One line: the motions and their lengths."""
        rows = ", ".join(f"{k} ({m.frames} frames, {m.frames / m.fps:.1f} s)" for k, m in self.motions.items())
        return f"{len(self.motions)} motion(s): {rows}; default {self.default}"


def quat_to_rpy(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad, ZYX Euler) of unit quaternions ``q`` (T, 4) wxyz -> (T, 3)."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=1)


def heading_velocity(root_pos: np.ndarray, root_quat_wxyz: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Root linear velocity in the heading frame (T, 3) m/s and yaw rate (T,) rad/s from root poses sampled
    every ``dt`` seconds (central differences, one-sided at the ends)."""
    yaw = quat_to_rpy(root_quat_wxyz)[:, 2]
    v_w = np.gradient(root_pos, dt, axis=0)
    c, s = np.cos(yaw), np.sin(yaw)
    lin = np.stack([c * v_w[:, 0] + s * v_w[:, 1], -s * v_w[:, 0] + c * v_w[:, 1], v_w[:, 2]], axis=1)
    return lin, np.gradient(np.unwrap(yaw), dt)


def save_library(path: Path, motions: Mapping[str, Motion], joint_names: tuple[str, ...] | list[str]) -> Path:
    """Write ``motions`` (all in ``joint_names`` order) as one library file (compressed .npz)."""
    arrays: dict[str, np.ndarray] = {"format": np.array(MOTIONS_FORMAT), "joint_names": np.array(list(joint_names)),
                                     "names": np.array(list(motions))}
    for name, m in motions.items():
        arrays[f"{name}/fps"] = np.array(float(m.fps))
        for key in SIGNALS:
            arrays[f"{name}/{key}"] = np.asarray(getattr(m, key))
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)
    return path


def _problem(src: Path, where: str, what: str) -> ConfigError:
    return ConfigError(src, where, what)


def _strings(z: Mapping[str, np.ndarray], key: str, src: Path) -> tuple[str, ...]:
    if key not in z:
        raise _problem(src, key, f"is missing; expected a list of names ({MOTIONS_FORMAT})")
    a = z[key]
    if a.dtype.kind != "U" or a.ndim != 1 or a.size == 0:
        raise _problem(src, key, f"is {a.dtype} {a.shape}; expected a non-empty list of names")
    return tuple(str(x) for x in a)


def _signal(z: Mapping[str, np.ndarray], name: str, key: str, width: int | None, frames: int | None,
            src: Path) -> np.ndarray:
    where = f"{name}/{key}"
    if where not in z:
        raise _problem(src, where, f"is missing; expected the motion's {key} per frame")
    a = z[where]
    want = "(T,)" if width is None else f"(T, {width})"
    if a.dtype.kind != "f" or a.ndim != (1 if width is None else 2) or (width is not None and a.shape[1] != width):
        raise _problem(src, where, f"is {a.dtype} of shape {a.shape}; expected floats of shape {want}")
    if frames is not None and a.shape[0] != frames:
        raise _problem(src, where, f"has {a.shape[0]} frames; {name}/joint_pos has {frames}")
    if not np.isfinite(a).all():
        bad = int(np.argwhere(~np.isfinite(a))[0][0])
        raise _problem(src, where, f"frame {bad} is not finite; expected finite values")
    return a.astype(np.float64)


def _motion(z: Mapping[str, np.ndarray], name: str, robot: JointTable, fps_want: float, src: Path) -> Motion:
    if not _NAME.fullmatch(name):
        raise _problem(src, "names", f"has {name!r}; expected plain names (letters, digits, '.', '_', '-')")
    key = f"{name}/fps"
    fps = z.get(key)
    if fps is None or fps.shape != () or fps.dtype.kind not in "fi" or not math.isfinite(float(fps)):
        raise _problem(src, key, f"is {fps!r}; expected the frame rate in Hz")
    if abs(float(fps) - fps_want) > 1e-6 * fps_want:
        raise _problem(src, key, f"is {float(fps):g} Hz; expected {fps_want:g} Hz (1 / control_dt of the bundle; "
                                 "bat-export motions resamples to the control rate)")
    n = robot.num_joints
    jp = _signal(z, name, "joint_pos", n, None, src)
    frames = jp.shape[0]
    if not 2 <= frames <= MAX_FRAMES:
        raise _problem(src, f"{name}/joint_pos", f"has {frames} frames; expected 2 to {MAX_FRAMES}")
    sig = {k: _signal(z, name, k, n if w == "n" else w, frames, src) for k, w in SIGNALS.items() if k != "joint_pos"}
    norm = np.linalg.norm(sig["root_quat_wxyz"], axis=1)
    if np.abs(norm - 1.0).max() > 1e-3:
        raise _problem(src, f"{name}/root_quat_wxyz", f"frame {int(np.argmax(np.abs(norm - 1.0)))} has norm "
                                                      f"{norm.max():.4f}; expected unit quaternions (w, x, y, z)")
    sig["root_quat_wxyz"] /= norm[:, None]
    lo, hi = robot.pos_lower - LIMIT_MARGIN_RAD, robot.pos_upper + LIMIT_MARGIN_RAD
    out = (jp < lo) | (jp > hi)
    if out.any():
        f, j = (int(v) for v in np.argwhere(out)[0])
        raise _problem(src, f"{name}/joint_pos", f"frame {f}: {robot.names[j]} is {jp[f, j]:.3f} rad; expected "
                                                 f"within its limits [{robot.pos_lower[j]:.3f}, "
                                                 f"{robot.pos_upper[j]:.3f}] (+-{LIMIT_MARGIN_RAD} rad)")
    return Motion(name, float(fps), jp, **sig)


def load_library(path: Path, robot: JointTable, control_dt: float, default: str | None = None,
                 manifest: Path | None = None) -> MotionLibrary:
    """Read and validate a library file for ``robot`` at ``control_dt`` (s); ``default`` (the manifest's
    ``motions.default``, None = the first motion) is checked against its motions (errors about it name
    ``manifest``)."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            size = sum(i.file_size for i in zf.infolist())
        if size > MAX_LIBRARY_BYTES:
            raise _problem(path, "", f"expands to {size >> 20} MiB; expected a library of at most "
                                     f"{MAX_LIBRARY_BYTES >> 20} MiB")
        with np.load(path, allow_pickle=False) as npz:
            z = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise _problem(path, "", f"cannot be read as a motion library ({exc}); expected a {MOTIONS_FORMAT} .npz "
                                 "file (bat-export motions writes one)") from None
    fmt = z.get("format")
    if fmt is None or fmt.dtype.kind != "U" or str(fmt) != MOTIONS_FORMAT:
        raise _problem(path, "format", f"is {None if fmt is None else str(fmt)!r}; expected {MOTIONS_FORMAT!r}")
    joints = _strings(z, "joint_names", path)
    if joints != robot.names:
        i = next((k for k, (a, b) in enumerate(zip(joints, robot.names, strict=False)) if a != b),
                 min(len(joints), robot.num_joints))
        got = joints[i] if i < len(joints) else "<end>"
        raise _problem(path, f"joint_names[{i}]", f"is {got!r} ({len(joints)} joints); expected {robot.robot}'s "
                                                  f"motor order ({robot.num_joints} joints, "
                                                  f"{robot.names[min(i, robot.num_joints - 1)]!r} here)")
    names = _strings(z, "names", path)
    if len(set(names)) != len(names):
        raise _problem(path, "names", f"is {list(names)}; expected unique motion names")
    motions = {name: _motion(z, name, robot, 1.0 / control_dt, path) for name in names}
    if default is not None and default not in motions:
        raise _problem(manifest or path, "motions.default", f"is {default!r}; expected one of the library's "
                                                            f"motions: {', '.join(names)}")
    return MotionLibrary(path, joints, motions, default or names[0])


def library_frames(bundle: str | Path) -> dict[str | None, int | None] | None:
    """Motion name -> frames of a bundle's library, read from its manifest without opening any graph (None
    when it lists none). For checking task and suite files before a run."""
    p = Path(bundle)
    manifest = p / MANIFEST_NAME if p.is_dir() else p
    m = load_yaml(manifest)
    ref = m.get("motions") if isinstance(m, dict) else None
    if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
        return None
    lib = load_library(resolve_file(ref["path"], manifest.parent, manifest, "motions.path"),
                       get_robot(str(m.get("robot", "g1_29dof"))), float(m.get("control_dt", 0.02)), ref.get("default"),
                       manifest)
    clip = ((m.get("controllers") or {}).get("pi_c") or {}).get("clip_frames")
    if clip is not None:  # a tracker with a baked clip plays only that (Bundle.motion_frames)
        return {None: clip, lib.default: clip}
    return {None: lib[None].frames, **lib.frames}


__all__ = [
    "MAX_FRAMES",
    "MOTIONS_FORMAT",
    "MOTIONS_REF",
    "SIGNALS",
    "Motion",
    "MotionLibrary",
    "heading_velocity",
    "library_frames",
    "load_library",
    "quat_to_rpy",
    "save_library",
]
