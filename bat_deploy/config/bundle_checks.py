"""The bundle validation pipeline: one ordered list of named check steps over a manifest, its files, its
graphs and the robot, run two ways (:class:`Checks`).

``load_bundle`` runs it stopping at the first failure (nothing moves on a bad bundle); ``bat-deploy check``
runs the same steps collecting every finding. Steps: manifest header (schema, robot, control_dt); every file
and its SHA-256; per graph its inputs/outputs against the spec, the observation layout, terms that need
simulator-only state (an error for the real robot), the embedded contract, the joint order, finite outputs
on probe inputs (zeros, random); per controller the control period its spec was trained for, gains within
plausible ranges (kp 0..500 Nm/rad, kd 0..50 Nm s/rad, kp > 0), action plausibility (default pose within
limits, one unit of action not sweeping more than a joint's range), the motion clip length and targets
inside the limits at the nominal standing state; the switcher section; the motion library (format, shapes,
finite values, joint names, frame rate) and where each reference-reading graph gets its reference from (a
library, or the clip baked into the tracker, which the library's default motion must then equal).
``bat-deploy check`` also measures each graph's inference latency.
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bat_deploy.config.bundle_files import checked_file, file_refs, read_manifest, resolve_file
from bat_deploy.config.contract import read_contract, verify_contract
from bat_deploy.config.manifest import (
    BUNDLE,
    BUNDLE_SCHEMA,
    CONTROLLER_SLOTS,
    SWITCHER_SCHEMA,
    Bundle,
    ControllerEntry,
    SwitcherEntry,
)
from bat_deploy.config.motions import MotionLibrary, load_library
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.spec import ControllerSpec, builtin_spec, load_controller_spec, parse_controller_spec
from bat_deploy.switching.fusion import FusionCalibration, load_calibration
from robot_configs import get_robot

if TYPE_CHECKING:
    from bat_deploy.policy.onnx_runner import OnnxPolicy

KP_RANGE = (0.0, 500.0)
"""Plausible position gains (Nm/rad)."""
KD_RANGE = (0.0, 50.0)
"""Plausible velocity gains (Nm s/rad)."""
NOMINAL_MARGIN_RAD = 0.1
"""How far outside a joint's limits a nominal-state target may lie (rad) before it is an error."""
OK, WARN, FAIL = "ok", "warn", "FAIL"


@dataclass(frozen=True)
class Finding:
    """One row of the report: what was checked, on what, the verdict and the detail (or the problem)."""

    subject: str
    check: str
    status: str
    detail: str


class Checks:
    """Runs the named check steps of the pipeline, in one of two ways: ``collect`` (``bat-deploy check``)
    records every finding and turns a ConfigError into a FAIL row; otherwise (loading) the first failing
    step raises its ConfigError and nothing after it runs."""

    def __init__(self, collect: bool = False) -> None:
        self.collect = collect
        self.findings: list[Finding] = []

    def add(self, subject: str, check: str, status: str, detail: str) -> None:
        self.findings.append(Finding(subject, check, status, detail))

    def step(self, subject: str, check: str, fn: Callable[[], Any], ok: Callable[[Any], str] | str = "") -> Any:
        """Run ``fn``; record OK with ``ok`` (text or function of the result) or FAIL with the error (which
        is raised unless collecting)."""
        try:
            result = fn()
        except ConfigError as exc:
            if not self.collect:
                raise
            self.add(subject, check, FAIL, str(exc))
            return None
        text = ok(result) if callable(ok) else ok or (result if isinstance(result, str) else "")
        self.add(subject, check, OK, text)
        return result

    @property
    def problems(self) -> list[Finding]:
        return [f for f in self.findings if f.status == FAIL]


def _float_array(v: Any, src: Path, field: str) -> np.ndarray:
    if not isinstance(v, list) or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        raise ConfigError(src, field, f"is {v!r}; expected a list of numbers (one per joint)")
    return np.asarray(v, dtype=np.float64)


def entry_gains(entry: dict, policy_meta: dict[str, str], robot: JointTable, src: Path, where: str) -> tuple:
    """kp, kd (motor order, (n,)) of a controller entry: explicit, or from the graph's metadata."""
    gains = entry.get("gains", "from_metadata")
    n = robot.num_joints
    if gains == "from_metadata":
        if "kp" not in policy_meta or "kd" not in policy_meta:
            raise ConfigError(src, f"{where}.gains", "is 'from_metadata' but the ONNX file has no kp/kd "
                                                     "metadata; give {kp: [...], kd: [...]}")
        vals = {}
        for name in ("kp", "kd"):
            try:
                vals[name] = json.loads(policy_meta[name])
            except json.JSONDecodeError:
                raise ConfigError(src, f"{where}.gains", f"ONNX metadata {name} is not valid JSON; expected a list "
                                                         "of numbers") from None
        kp = _float_array(vals["kp"], src, f"{where}.gains (metadata kp)")
        kd = _float_array(vals["kd"], src, f"{where}.gains (metadata kd)")
    elif isinstance(gains, dict):
        kp = _float_array(gains.get("kp", []), src, f"{where}.gains.kp")
        kd = _float_array(gains.get("kd", []), src, f"{where}.gains.kd")
    else:
        raise ConfigError(src, f"{where}.gains", f"is {gains!r}; expected 'from_metadata' or {{kp: [...], kd: [...]}}")
    for name, g in (("kp", kp), ("kd", kd)):
        if g.shape != (n,):
            raise ConfigError(src, f"{where}.gains.{name}", f"has {g.size} values; expected {n} (one per joint)")
        if not np.isfinite(g).all() or (g < 0).any():
            raise ConfigError(src, f"{where}.gains.{name}", "must be finite and non-negative")
    return kp, kd


def entry_spec(entry: dict, base: Path, src: Path, where: str) -> ControllerSpec:
    """The spec of an entry: a mapping, a spec file in the bundle, or a built-in name."""
    spec = entry.get("spec")
    if isinstance(spec, dict):
        return parse_controller_spec(spec, f"{src} ({where}.spec)")
    if isinstance(spec, str):
        path = base / spec
        if spec.endswith((".yaml", ".yml")) and path.is_file():
            return load_controller_spec(path)
        if spec.endswith((".yaml", ".yml")):
            raise ConfigError(src, f"{where}.spec", f"spec file {str(path)!r} does not exist")
        if not spec.isidentifier():
            raise ConfigError(src, f"{where}.spec", f"is {spec!r}; expected a built-in spec name, a spec file or a "
                                                    "mapping")
        return builtin_spec(spec)
    raise ConfigError(src, f"{where}.spec", f"is {spec!r}; expected a built-in spec name, a spec file or a mapping")


def check_joint_names(entry: dict, meta: dict[str, str], robot: JointTable, src: Path, where: str,
                      file_name: str) -> None:
    """The policy's joint order (manifest ``joint_names``, else metadata ``dof_names``) must be the robot's."""
    names = entry.get("joint_names")
    names_src = f"{where}.joint_names"
    if names is None and "dof_names" in meta:
        names_src = f"{file_name} metadata dof_names"
        try:
            names = json.loads(meta["dof_names"])
        except json.JSONDecodeError:
            raise ConfigError(src, names_src, "is not valid JSON; expected a list of joint names") from None
    if names is None:
        return
    if not isinstance(names, list):
        raise ConfigError(src, names_src, f"is {names!r}; expected a list of {robot.num_joints} joint names")
    if names != list(robot.names):
        names = [str(x) for x in names]
        if len(names) != robot.num_joints:
            raise ConfigError(src, names_src, f"lists {len(names)} joints; {robot.robot} has {robot.num_joints} "
                                              f"(expected, in motor order: {', '.join(robot.names)})")
        diff = next(i for i, (a, b) in enumerate(zip(names, robot.names, strict=True)) if a != b)
        raise ConfigError(src, names_src, f"joint {diff} is {names[diff]!r}; the {robot.robot} motor order expects "
                                          f"{robot.names[diff]!r} (policy and robot joint orders must match)")


def check_layout(spec: ControllerSpec, robot: JointTable, src: Path, where: str) -> list[str]:
    """Build the spec's observation once: its terms must exist and fill the obs input exactly. Returns the
    terms that need simulator-only state (``group.term``)."""
    from bat_deploy.core.state import RobotState
    from bat_deploy.observations.builder import ObservationBuilder
    from bat_deploy.observations.context import ControllerState, ObsContext

    dim = spec.action.dim if spec.action is not None else robot.num_joints
    ctx = ObsContext(RobotState(robot.num_joints), robot)
    obs = np.zeros(spec.obs_input.shape, dtype=np.float32)
    outputs = {k: np.zeros(v, dtype=np.float32) for k, v in spec.outputs.items()}
    try:
        builder = ObservationBuilder(spec, robot, ctx, ControllerState(dim, outputs, 0.0), out=obs)
    except ConfigError as exc:
        raise ConfigError(src, f"{where}.spec.{exc.field}".rstrip("."), exc.problem) from None
    except (TypeError, ValueError) as exc:  # malformed term params (e.g. joints: 5)
        raise ConfigError(src, f"{where}.spec.observation", f"terms could not be built ({exc}); check their "
                                                            "params") from None
    return builder.sim_only_terms


def check_action(spec: ControllerSpec, robot: JointTable, src: Path, where: str) -> None:
    """The action decoding must fit the robot (driven joints exist, offset has one value per joint)."""
    from bat_deploy.policy.action import ActionDecoder

    try:
        ActionDecoder(spec.action, robot, spec.source)
    except ConfigError as exc:
        raise ConfigError(src, f"{where}.spec.{exc.field}", exc.problem) from None


def measure_clip_frames(policy: OnnxPolicy, output: str = "joint_pos") -> int | None:
    """Frames of the motion clip baked into a graph with a ``time_step`` input: the first time step whose
    reference output equals the clamped end of the clip, plus one (None when the graph has no such
    output or does not clamp)."""
    ts = [i.name for i in policy.spec.inputs if i.source == "time_step"]
    if not ts or output not in policy.outputs:
        return None

    def at(t: float) -> np.ndarray:
        policy.inputs[ts[0]].fill(t)
        policy.run()
        return policy.outputs[output].copy()

    final = at(1e7)
    lo, hi = 0, 1 << 22
    if not np.array_equal(at(hi), final):
        return None
    while lo < hi:
        mid = (lo + hi) // 2
        if np.array_equal(at(mid), final):
            hi = mid
        else:
            lo = mid + 1
    return lo + 1


def open_policy(path: Path, spec: ControllerSpec, src: Path, where: str) -> OnnxPolicy:
    """Open a graph checked against its spec (inputs/outputs by name and size)."""
    from bat_deploy.policy.onnx_runner import OnnxPolicy  # lazy: onnxruntime import is slow

    return OnnxPolicy(path, spec, label=f"{src} ({where}, {path.name})")


def parse_header(m: Any, src: Path) -> tuple[JointTable, float]:
    """Schema, robot and control period of a manifest."""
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
    BUNDLE.validate(m, str(src))
    return robot, float(dt)


def controller_section(m: dict, src: Path) -> dict[str, Any]:
    """The ``controllers`` mapping, which must hold exactly the two slots."""
    ctrls = m.get("controllers")
    if not isinstance(ctrls, dict) or set(ctrls) != set(CONTROLLER_SLOTS):
        got = sorted(map(str, ctrls)) if isinstance(ctrls, dict) else ctrls
        raise ConfigError(src, "controllers", f"has {got!r}; expected exactly the slots {list(CONTROLLER_SLOTS)}")
    return ctrls


def _output_name(e: dict, key: str, default: str | None, spec: ControllerSpec, size: int | None, src: Path,
                 where: str) -> str:
    name = e.get(key, default)
    if not isinstance(name, str) or name not in spec.outputs:
        raise ConfigError(src, f"{where}.{key}", f"is {name!r}; expected one of the spec's outputs "
                                                 f"{sorted(spec.outputs)}")
    n = int(np.prod(spec.outputs[name]))
    if size is not None and n != size:
        raise ConfigError(src, f"{where}.{key}", f"output {name!r} has {n} values; expected {size}")
    return name


def latency_us(policy: Any, runs: int) -> tuple[float, float]:
    """(median, p99) wall time of ``policy.run()`` in microseconds over ``runs`` calls after a warm-up."""
    for _ in range(20):
        policy.run()
    t = np.empty(runs)
    for i in range(runs):
        t0 = time.perf_counter_ns()
        policy.run()
        t[i] = time.perf_counter_ns() - t0
    return float(np.median(t) / 1e3), float(np.percentile(t, 99) / 1e3)


def _probe(policy: Any, rng: np.random.Generator, src: Path, where: str) -> str:
    """Finite outputs on zero and random inputs (time steps stay 0); raises ConfigError otherwise."""
    for case in ("zeros", "random"):
        for _ in range(1 if case == "zeros" else 8):
            for spec_in in policy.spec.inputs:
                buf = policy.inputs[spec_in.name]
                buf[...] = 0.0 if case == "zeros" or spec_in.source == "time_step" else rng.standard_normal(buf.shape)
            try:
                policy.run()
            except Exception as exc:  # ORT raises several unrelated types for a graph that cannot run
                raise ConfigError(src, f"{where}.onnx", f"{policy.path.name} fails to run on {case} inputs: "
                                                        f"{exc}") from None
            bad = [n for n, o in policy.outputs.items() if not np.isfinite(o).all()]
            if bad:
                what = "a zero input" if case == "zeros" else "random inputs"
                raise ConfigError(src, f"{where}.onnx", f"{policy.path.name} outputs {bad} are not finite on {what} "
                                                        "(NaN/Inf weights?); expected finite outputs")
    return "finite on zeros and 8 random inputs"


def _plausible_gains(e: dict, meta: dict[str, str], robot: JointTable, src: Path, where: str) -> tuple:
    """The entry's gains, which must lie in the plausible ranges with kp > 0 on every joint."""
    kp, kd = entry_gains(e, meta, robot, src, where)
    problems = []
    for name, g, (lo, hi), unit in (("kp", kp, KP_RANGE, "Nm/rad"), ("kd", kd, KD_RANGE, "Nm s/rad")):
        bad = np.flatnonzero((g < lo) | (g > hi))
        problems += [f"{name} {robot.names[i]} = {g[i]:g} {unit} outside {lo:g}..{hi:g}" for i in bad]
    problems += [f"kp {robot.names[i]} = 0 (no position control)" for i in np.flatnonzero(kp == 0)]
    if problems:
        raise ConfigError(src, f"{where}.gains", "; ".join(problems))
    return kp, kd


def _gains_text(gains: tuple) -> str:
    kp, kd = gains
    return f"kp {kp.min():.3g}..{kp.max():.3g} Nm/rad, kd {kd.min():.3g}..{kd.max():.3g} Nm s/rad"


def _action_plausible(spec: ControllerSpec, robot: JointTable, src: Path, where: str) -> str:
    check_action(spec, robot, src, where)
    from bat_deploy.policy.action import ActionDecoder

    dec = ActionDecoder(spec.action, robot, spec.source)
    lo, hi = robot.pos_lower, robot.pos_upper
    problems = [f"default {robot.names[i]} = {dec.offset[i]:.3f} rad outside [{lo[i]:.3f}, {hi[i]:.3f}]"
                for i in np.flatnonzero((dec.offset < lo) | (dec.offset > hi))]
    span = (hi - lo)[dec.index]
    problems += [f"scale {dec.scale[j]:g} rad/unit on {robot.names[dec.index[j]]} exceeds its whole range "
                 f"{span[j]:.3f} rad" for j in np.flatnonzero(np.abs(dec.scale) > span)]
    if problems:
        raise ConfigError(src, f"{where}.spec.action", "; ".join(problems))
    return f"{spec.action.dim} dims -> {robot.num_joints} joints, scale {dec.scale.min():.3g}..{dec.scale.max():.3g}"


def _nominal_targets(ctl: Any, robot: JointTable) -> str:
    """Targets at the nominal standing state (default pose, level, at rest) for a few ticks."""
    ctx = ctl.ctx
    ctx.state.q[:] = robot.default_pose
    ctx.state.dq[:] = 0.0
    ctx.state.imu_quat_wxyz[:] = (1.0, 0.0, 0.0, 0.0)
    ctx.state.gyro[:] = 0.0
    ctx.update()
    ctl.set_time_step(0.0)
    ctl.prime()
    ctl.activate()
    worst = 0.0
    where = ""
    for _ in range(5):
        ctl.observe()
        ctl.infer()
        if not np.isfinite(ctl.q_target).all():
            raise ConfigError(ctl.policy.path, "outputs", "targets are not finite at the nominal standing state")
        excess = np.maximum(robot.pos_lower - ctl.q_target, ctl.q_target - robot.pos_upper)
        i = int(np.argmax(excess))
        if excess[i] > worst:
            worst, where = float(excess[i]), f"{robot.names[i]} target {ctl.q_target[i]:.3f} rad"
    if worst > NOMINAL_MARGIN_RAD:
        raise ConfigError(ctl.policy.path, "action", f"at the nominal standing state {where} lies {worst:.3f} rad "
                                                     "outside its limits (wrong action scale or offset?)")
    dev = float(np.max(np.abs(ctl.q_target - robot.default_pose)))
    return f"targets within limits at the nominal standing state (max {dev:.3f} rad from default)"


def _sim_only(checks: Checks, subject: str, spec: ControllerSpec, terms: list[str], on_robot: bool, src: Path) -> None:
    if not terms:
        checks.add(subject, "robot availability", OK, "every term is measurable on the robot")
        return
    fns = {f"{g.name}.{t.name}": t.fn for g in spec.groups for t in g.terms}
    named = ", ".join(f"{t} ({fns.get(t, '?')})" for t in terms)
    text = f"needs simulator-only state: {named} — unavailable on the robot"
    if on_robot:
        checks.step(subject, "robot availability", lambda: _raise(ConfigError(src, f"{subject}.spec", text)))
    else:
        checks.add(subject, "robot availability", WARN, text + " (an error on the robot)")


def _raise(err: ConfigError) -> None:
    raise err


def raise_or_add(checks: Checks, subject: str, check: str, err: ConfigError) -> None:
    """A failed check found outside :meth:`Checks.step`: raised when loading, a FAIL row when collecting."""
    if not checks.collect:
        raise err
    checks.add(subject, check, FAIL, str(err))


def _graph(checks: Checks, subject: str, e: Any, base: Path, src: Path, robot: JointTable, on_robot: bool,
           latency_runs: int, rng: np.random.Generator, controller: bool) -> tuple[Any, ControllerSpec | None]:
    """Checks common to every graph; returns (policy, spec) for the slot-specific ones (None when blocked)."""
    if not isinstance(e, dict):
        raise_or_add(checks, subject, "entry", ConfigError(src, subject, f"is {e!r}; expected a mapping with onnx "
                                                                         "and spec"))
        return None, None
    onnx = e.get("onnx")  # its SHA-256 is checked with every file reference of the manifest
    path = checks.step(subject, "file", lambda: resolve_file(onnx["path"], base, src, f"{subject}.onnx.path")
                       if isinstance(onnx, dict) and isinstance(onnx.get("path"), str)
                       else checked_file(onnx, base, src, f"{subject}.onnx"), lambda p: p.name)
    spec = checks.step(subject, "spec", lambda: entry_spec(e, base, src, subject),
                       lambda s: f"{s.name} ({s.reference})")
    if path is None or spec is None:
        checks.add(subject, "graph checks", WARN, "skipped: needs the file and a valid spec")
        return None, None
    if controller and (spec.reference == "switcher" or spec.action is None):
        err = ConfigError(src, f"{subject}.spec", f"spec '{spec.name}' is a switcher; expected a controller")
        raise_or_add(checks, subject, "spec kind", err)
        return None, None
    if not controller and spec.reference != "switcher":
        raise_or_add(checks, subject, "spec kind", ConfigError(src, f"{subject}.spec", f"spec '{spec.name}' has "
                                                               f"reference {spec.reference!r}; expected 'switcher'"))
        return None, None
    policy = checks.step(subject, "graph vs spec", lambda: open_policy(path, spec, src, subject),
                         lambda p: ", ".join(f"{i.name} {list(i.shape)}" for i in spec.inputs) + " -> " +
                         ", ".join(f"{k} {list(v)}" for k, v in spec.outputs.items()))
    if controller and policy is not None:
        checks.step(subject, "action output", lambda: _action_output(spec, src, subject),
                    f"{spec.action.dim} values")
    terms = checks.step(subject, "observation layout", lambda: check_layout(spec, robot, src, subject),
                        f"{int(np.prod(spec.obs_input.shape))} values in {len(spec.groups)} group(s)")
    if terms is not None:
        _sim_only(checks, subject, spec, terms, on_robot, src)
    if policy is None:
        return None, spec
    meta = policy.metadata
    contract = checks.step(subject, "embedded contract", lambda: read_contract(meta, f"{src} ({subject}, "
                                                                                     f"{path.name})"),
                           lambda c: "present" if c else "none (graph not exported by bat-export)")
    if controller:
        checks.step(subject, "joint order", lambda: check_joint_names(e, meta, robot, src, subject, path.name),
                    f"matches {robot.robot} motor order")
    if contract is not None:
        kp = kd = None
        if controller:
            with contextlib.suppress(ConfigError):  # a bad gains entry is reported by the gains check
                kp, kd = entry_gains(e, meta, robot, src, subject)
        checks.step(subject, "contract vs manifest",
                    lambda: verify_contract(contract, spec, kp, kd, str(src), subject, path.name),
                    "spec and gains equal the graph's")
    checks.step(subject, "probe outputs", lambda: _probe(policy, rng, src, subject))
    if latency_runs > 0:
        med, p99 = latency_us(policy, latency_runs)
        checks.add(subject, "latency", OK, f"median {med:.0f} us, p99 {p99:.0f} us ({latency_runs} runs, 1 thread)")
    return policy, spec


def _action_output(spec: ControllerSpec, src: Path, where: str) -> None:
    n_out = int(np.prod(spec.outputs[spec.action.output]))
    if n_out != spec.action.dim:
        raise ConfigError(src, f"{where}.spec.action.dim", f"is {spec.action.dim}; the action output "
                                                           f"{spec.action.output!r} has {n_out} values")


def _control_period(spec: ControllerSpec, dt: float, src: Path, where: str) -> str:
    if spec.control_dt_s is not None and abs(spec.control_dt_s - dt) > 1e-9:
        raise ConfigError(src, "control_dt", f"is {dt:g} s; {where} (spec '{spec.name}') was trained at "
                                             f"{spec.control_dt_s:g} s per tick (expected control_dt: "
                                             f"{spec.control_dt_s:g})")
    return f"{1.0 / dt:.0f} Hz" + ("" if spec.control_dt_s is not None else " (the spec does not say)")


def _clip_frames(e: dict, policy: Any, src: Path, where: str) -> tuple[int | None, int | None]:
    """(manifest clip_frames, frames the graph's baked clip has) — they must agree."""
    clip = e.get("clip_frames")
    if clip is not None and (isinstance(clip, bool) or not isinstance(clip, int) or clip < 1):
        raise ConfigError(src, f"{where}.clip_frames", f"is {clip!r}; expected a positive frame count")
    measured = measure_clip_frames(policy)
    if clip is not None and measured is not None and clip != measured:
        raise ConfigError(src, f"{where}.clip_frames", f"is {clip}; the clip baked into {policy.path.name} has "
                                                       f"{measured} frames (its reference outputs clamp after that)")
    return clip, measured


def controller_checks(checks: Checks, slot: str, e: Any, base: Path, src: Path, robot: JointTable, dt: float,
                      on_robot: bool = False, latency_runs: int = 0,
                      rng: np.random.Generator | None = None) -> ControllerEntry | None:
    """Every check of one controller entry against its graph and the robot; the entry when all passed."""
    from bat_deploy.core.state import RobotState
    from bat_deploy.observations.context import ObsContext
    from bat_deploy.policy.controller import Controller

    rng = rng if rng is not None else np.random.default_rng(0)
    subject = f"controllers.{slot}"
    policy, spec = _graph(checks, subject, e, base, src, robot, on_robot, latency_runs, rng, controller=True)
    if spec is None or spec.action is None:
        return None
    checks.step(subject, "control period", lambda: _control_period(spec, dt, src, subject))
    meta = policy.metadata if policy is not None else {}
    gains = checks.step(subject, "gains", lambda: _plausible_gains(e, meta, robot, src, subject), _gains_text)
    checks.step(subject, "action & limits", lambda: _action_plausible(spec, robot, src, subject))
    if policy is None or gains is None:
        return None
    clips = checks.step(subject, "motion clip", lambda: _clip_frames(e, policy, src, subject),
                        lambda c: f"manifest clip_frames {c[0]}, graph clamps after {c[1]} frames")
    clip = clips[0] if clips is not None else None
    kp, kd = gains
    ctx = ObsContext(RobotState(robot.num_joints), robot)
    checks.step(subject, "nominal targets", lambda: _nominal_targets(
        Controller(slot, spec, policy.path, robot, ctx, kp, kd, dt, label=f"{src} ({subject})", policy=policy), robot))
    if checks.problems:
        return None
    return ControllerEntry(slot, policy.path, spec, kp, kd, clip, [policy])


def switcher_checks(checks: Checks, section: Any, base: Path, src: Path, robot: JointTable, on_robot: bool = False,
                    latency_runs: int = 0, rng: np.random.Generator | None = None) -> SwitcherEntry | None:
    """Every check of the optional ``switcher`` section; the entry when present and all passed."""
    rng = rng if rng is not None else np.random.default_rng(0)
    if section is None:
        checks.add("switcher", "section", OK, "none (decision modes: schedule / fixed)")
        return None
    if not isinstance(section, dict):
        raise_or_add(checks, "switcher", "section", ConfigError(src, "switcher", f"is {section!r}; expected null or a "
                                                                f"mapping (schema {SWITCHER_SCHEMA})"))
        return None
    period = checks.step("switcher", "schema & period", lambda: _switcher_header(section, src),
                         lambda p: f"decides every {p} ticks")
    graphs = {part: _graph(checks, f"switcher.{part}", section.get(part), base, src, robot, on_robot, latency_runs,
                           rng, controller=False) for part in ("pi_sw", "option_model")}
    sw_policy, sw_spec = graphs["pi_sw"]
    opt_policy, opt_spec = graphs["option_model"]
    if sw_spec is None or opt_spec is None:
        return None
    sw = section["pi_sw"]
    om = section["option_model"]
    sw_logits = checks.step("switcher.pi_sw", "logits output", lambda: _output_name(
        sw, "logits_output", next(iter(sw_spec.outputs)), sw_spec, 2, src, "switcher.pi_sw"))
    k = checks.step("switcher.option_model", "codebook", lambda: _codebook_size(om, src), lambda n: f"{n} entries")
    tokens = checks.step("switcher.option_model", "tokens output", lambda: _output_name(
        om, "tokens_output", "tokens", opt_spec, None, src, "switcher.option_model"))
    logits = checks.step("switcher.option_model", "logits output", lambda: _output_name(
        om, "logits_output", "option_logits", opt_spec, 2, src, "switcher.option_model"))
    if opt_policy is not None and k is not None and tokens is not None:
        checks.step("switcher.option_model", "token values", lambda: _token_values(opt_policy, tokens, k, src))
    cal = checks.step("switcher.fusion", "calibration", lambda: _calibration(section, base, src, k),
                      lambda c: f"K {c.p_train.size}, delta {c.delta:.3f}, KL window {c.kl_window} decisions")
    if checks.problems or sw_policy is None or opt_policy is None:
        return None
    return SwitcherEntry(decision_period_ticks=period, pi_sw_path=sw_policy.path, pi_sw_spec=sw_spec,
                         pi_sw_logits=sw_logits, option_path=opt_policy.path, option_spec=opt_spec, codebook_size=k,
                         tokens_output=tokens, option_logits=logits, calibration=cal)


def _switcher_header(section: dict, src: Path) -> int:
    if section.get("schema") != SWITCHER_SCHEMA:
        raise ConfigError(src, "switcher.schema", f"is {section.get('schema')!r}; expected {SWITCHER_SCHEMA!r}")
    period = section.get("decision_period_ticks")
    if isinstance(period, bool) or not isinstance(period, int) or period < 1:
        raise ConfigError(src, "switcher.decision_period_ticks", f"is {period!r}; expected a positive tick count "
                                                                 "(10 = 5 Hz at 50 Hz control)")
    return period


def _codebook_size(om: dict, src: Path) -> int:
    k = om.get("codebook_size")
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise ConfigError(src, "switcher.option_model.codebook_size", f"is {k!r}; expected the number of codebook "
                                                                      "entries (>= 2)")
    return k


def _token_values(policy: Any, tokens: str, k: int, src: Path) -> str:
    for buf in policy.inputs.values():
        buf.fill(0.0)
    policy.run()
    tok = policy.outputs[tokens]
    if (tok != np.round(tok)).any() or (tok < 0).any() or (tok >= k).any():
        raise ConfigError(src, "switcher.option_model.tokens_output",
                          f"output {tokens!r} gave {tok.ravel()[:4]} on a zero window; expected integer indices "
                          f"0..{k - 1}")
    return f"integer indices 0..{k - 1}"


def _calibration(section: dict, base: Path, src: Path, k: int | None) -> FusionCalibration:
    fusion = section.get("fusion")
    if not isinstance(fusion, dict):
        raise ConfigError(src, "switcher.fusion", f"is {fusion!r}; expected {{calibration: {{path, sha256}}}}")
    ref = fusion.get("calibration")  # its SHA-256 is checked with every file reference of the manifest
    if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
        raise ConfigError(src, "switcher.fusion.calibration", f"is {ref!r}; expected {{path: <file>, sha256: <hex>}}")
    cal = load_calibration(resolve_file(ref["path"], base, src, "switcher.fusion.calibration.path"))
    if k is not None and cal.p_train.size != k:
        raise ConfigError(cal.source, "p_train", f"has {cal.p_train.size} values; the codebook has {k} entries")
    return cal


BAKED_MATCH_RAD = 1e-5
"""How closely a library's default motion must equal the clip baked into the tracker (rad, joint positions)."""


def reads_reference(spec: ControllerSpec) -> list[str]:
    """The terms of ``spec`` that read the reference motion (``ref_*`` terms and motion windows), as
    ``group.term``."""
    return [f"{g.name}.{t.name}" for g in spec.groups for t in g.terms
            if t.fn.startswith("ref_") or g.window != "ticks"]


def _library(m: dict, base: Path, src: Path, robot: JointTable, dt: float) -> MotionLibrary:
    ref = m["motions"]  # its SHA-256 is checked with every file reference
    if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
        raise ConfigError(src, "motions", f"is {ref!r}; expected {{path: <library.npz>, sha256: <hex>, default: NAME}}")
    path = resolve_file(ref["path"], base, src, "motions.path")
    return load_library(path, robot, dt, ref.get("default"), src)


def _baked_clip_matches(lib: MotionLibrary, entry: ControllerEntry, src: Path) -> str:
    """The library's default motion must be the clip baked into the tracker: same length, same joint
    positions (at the first, middle and last frames) within :data:`BAKED_MATCH_RAD`."""
    motion, policy = lib[None], entry.opened[0]
    if motion.frames != entry.clip_frames:
        raise ConfigError(src, "motions.default", f"motion {motion.name!r} has {motion.frames} frames; the tracker "
                                                  f"{entry.onnx_path.name} plays a baked clip of {entry.clip_frames} "
                                                  "frames (expected the same clip: bat-export motions --from-graph)")
    ts = next(i.name for i in entry.spec.inputs if i.source == "time_step")
    for f in (0, motion.frames // 2, motion.frames - 1):
        policy.inputs[ts].fill(f)
        policy.run()
        err = float(np.abs(policy.outputs["joint_pos"].reshape(-1) - motion.joint_pos[f]).max())
        if err > BAKED_MATCH_RAD:
            raise ConfigError(src, "motions.default", f"motion {motion.name!r} differs from the clip baked into "
                                                      f"{entry.onnx_path.name} by {err:.3g} rad at frame {f}; expected "
                                                      "the same clip (bat-export motions --from-graph)")
    return f"default motion {motion.name!r} equals the clip baked into {entry.onnx_path.name}"


def _reference_source(lib: MotionLibrary | None, entry: ControllerEntry | None, graphs: dict[str, ControllerSpec],
                      src: Path) -> str:
    baked = entry is not None and entry.clip_frames is not None and "joint_pos" in entry.spec.outputs
    readers = {where: terms for where, spec in graphs.items() if (terms := reads_reference(spec))}
    if lib is None and not baked and readers:
        where, terms = next(iter(readers.items()))
        raise ConfigError(src, "motions", f"is missing; {where} reads the reference motion ({', '.join(terms[:3])}) "
                                          "and no tracker graph carries a clip; expected a motion library (add one "
                                          "with bat-export motions)")
    if lib is None:
        return "the clip baked into the tracker" if baked else "none needed (no graph reads a reference)"
    if baked and entry is not None:
        return _baked_clip_matches(lib, entry, src)
    return f"library {lib.source.name}" + (f" for {', '.join(readers)}" if readers else "")


def motion_checks(checks: Checks, m: dict, base: Path, src: Path, robot: JointTable, dt: float,
                  pi_c: ControllerEntry | None, graphs: dict[str, ControllerSpec]) -> MotionLibrary | None:
    """The motion library (when listed) and where every reference-reading graph in ``graphs`` (subject ->
    spec) gets its reference from."""
    lib = None
    if m.get("motions") is not None:
        lib = checks.step("motions", "library", lambda: _library(m, base, src, robot, dt), lambda li: li.describe())
        if lib is None:
            return None
    checks.step("motions", "reference source", lambda: _reference_source(lib, pi_c, graphs, src))
    return lib


def validate_bundle(path: str | Path | None, checks: Checks, *, target_robot: str | None = None,
                    latency_runs: int = 0, seed: int = 0) -> tuple[Path | None, Bundle | None]:
    """THE bundle pipeline: every named check step, in order. ``load_bundle`` runs it stopping at the first
    failure; ``bat-deploy check`` runs it collecting every finding. ``target_robot`` (e.g. ``"g1"``): the
    bundle is meant for that real robot, so simulator-only observation terms are errors. Returns
    (manifest path, the bundle when every step passed)."""
    read = checks.step("manifest", "read", lambda: read_manifest(path), lambda r: str(r[0]))
    if read is None:
        return None, None
    manifest_path, m = read
    src, base = manifest_path, manifest_path.parent
    header = checks.step("manifest", "schema, robot, control_dt", lambda: parse_header(m, src),
                         lambda h: f"{h[0].robot}, {1.0 / h[1]:.0f} Hz")
    robot, dt = header if header is not None else (get_robot("g1_29dof"), 0.02)
    on_robot = target_robot is not None
    if target_robot is not None:
        checks.step("manifest", "target robot", lambda: _target_robot(target_robot, robot, src),
                    f"bundle is for {robot.robot}; checking for {target_robot}")
    if not isinstance(m, dict):
        return manifest_path, None
    for where, ref in file_refs(m):
        if ref["path"].startswith("package:") and ref.get("sha256") is None and not ref["path"].endswith(".onnx"):
            checks.step(where, "file & hash", lambda r=ref, w=where: resolve_file(r["path"], base, src, f"{w}.path"),
                        "package file (integrity: the package manager)")
        else:
            checks.step(where, "file & hash", lambda r=ref, w=where: checked_file(r, base, src, w),
                        lambda p: f"{p.name} sha256 ok")
    rng = np.random.default_rng(seed)
    ctrls = checks.step("manifest", "controllers", lambda: controller_section(m, src), "pi_d and pi_c present")
    ctrls = ctrls if ctrls is not None else (m.get("controllers") if isinstance(m.get("controllers"), dict) else {})
    entries = {slot: controller_checks(checks, slot, ctrls[slot], base, src, robot, dt, on_robot, latency_runs, rng)
               for slot in CONTROLLER_SLOTS if slot in ctrls}
    switcher = switcher_checks(checks, m.get("switcher"), base, src, robot, on_robot, latency_runs, rng)
    graphs = {f"controllers.{k}": e.spec for k, e in entries.items() if e is not None}
    if switcher is not None:
        graphs.update({"switcher.pi_sw": switcher.pi_sw_spec, "switcher.option_model": switcher.option_spec})
    motions = motion_checks(checks, m, base, src, robot, dt, entries.get("pi_c"), graphs)
    if checks.problems or len(entries) != len(CONTROLLER_SLOTS) or None in entries.values():
        return manifest_path, None
    bundle = Bundle(name=str(m.get("name", manifest_path.parent.name)), manifest_path=manifest_path, robot=robot,
                    control_dt=dt, controllers=entries, manifest=m, switcher=switcher,  # type: ignore[arg-type]
                    motions=motions)
    return manifest_path, bundle


def _target_robot(name: str, table: JointTable, src: Path) -> None:
    try:
        target = get_robot(name)
    except KeyError as exc:
        raise ConfigError(src, "robot", str(exc.args[0])) from None
    if target is not table:
        raise ConfigError(src, "robot", f"is {table.robot}; expected a bundle for {target.robot}")


def check_bundle(bundle: str | None, robot: str | None = None, runs: int = 200, seed: int = 0) -> tuple[str, Checks]:
    """``bat-deploy check``: every step of the pipeline on a bundle (None = the default), collecting every
    finding; ``runs`` inference calls per graph measure its latency. Returns (bundle label, checks)."""
    checks = Checks(collect=True)
    manifest_path, _ = validate_bundle(bundle, checks, target_robot=robot, latency_runs=runs, seed=seed)
    return str(manifest_path or bundle), checks
