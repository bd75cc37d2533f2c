"""``bat-deploy check [BUNDLE] [--robot g1]``: validate a bundle without moving anything.

Every check runs on its own and every problem is listed (nothing stops at the first): manifest header,
every file and its SHA-256, per graph its inputs/outputs against the spec, the observation layout, terms
that need simulator-only state (unavailable on the robot: an error with ``--robot``), the joint order
against the robot config, gains and action plausibility (kp 0..500 Nm/rad, kd 0..50 Nm s/rad, default pose
within limits, one unit of action not sweeping more than a joint's range, targets at the nominal standing
state inside the limits), the embedded contract, finite outputs on probe inputs (zeros, random, nominal),
a motion graph's clip length, the switcher section, and per-model inference latency (median/p99 of
``OnnxPolicy.run`` over ``runs`` calls). Exit code 0 when clean, 1 when any check failed.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.config.bundle import (
    CONTROLLER_SLOTS,
    check_joint_names,
    check_layout,
    checked_file,
    controller_section,
    entry_gains,
    entry_spec,
    load_bundle,
    load_switcher,
    measure_clip_frames,
    open_policy,
    parse_header,
    read_manifest,
    resolve_file,
)
from bat_deploy.config.contract import read_contract, verify_contract
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.spec import ControllerSpec
from bat_deploy.switching.fusion import load_calibration
from robot_configs import get_robot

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


class Report:
    """Collects findings; :meth:`step` runs one check and turns a ConfigError into a FAIL row."""

    def __init__(self) -> None:
        self.findings: list[Finding] = []

    def add(self, subject: str, check: str, status: str, detail: str) -> None:
        self.findings.append(Finding(subject, check, status, detail))

    def step(self, subject: str, check: str, fn: Callable[[], Any], ok: Callable[[Any], str] | str = "") -> Any:
        """Run ``fn``; record OK with ``ok`` (text or function of the result) or FAIL with the error."""
        try:
            result = fn()
        except ConfigError as exc:
            self.add(subject, check, FAIL, str(exc))
            return None
        text = ok(result) if callable(ok) else ok or (result if isinstance(result, str) else "")
        self.add(subject, check, OK, text)
        return result

    @property
    def problems(self) -> list[Finding]:
        return [f for f in self.findings if f.status == FAIL]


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


def _file_refs(node: Any, where: str = "") -> list[tuple[str, dict]]:
    """Every ``{path, ...}`` mapping in the manifest with its dotted location."""
    found = []
    if isinstance(node, dict):
        if isinstance(node.get("path"), str) and ("sha256" in node or where.endswith(".onnx")):
            found.append((where, node))
        for k, v in node.items():
            if k != "origin":
                found += _file_refs(v, f"{where}.{k}".lstrip("."))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            found += _file_refs(v, f"{where}[{i}]")
    return found


def _probe(policy: Any, rng: np.random.Generator) -> str:
    """Finite outputs on zero and random inputs (time steps stay 0); raises ConfigError otherwise."""
    for case in ("zeros", "random"):
        for _ in range(1 if case == "zeros" else 8):
            for spec_in in policy.spec.inputs:
                buf = policy.inputs[spec_in.name]
                buf[...] = 0.0 if case == "zeros" or spec_in.source == "time_step" else rng.standard_normal(buf.shape)
            try:
                policy.run()
            except Exception as exc:  # ORT raises several unrelated types for a graph that cannot run
                raise ConfigError(policy.path, "graph", f"fails to run on {case} inputs: {exc}") from None
            bad = [n for n, o in policy.outputs.items() if not np.isfinite(o).all()]
            if bad:
                raise ConfigError(policy.path, "outputs", f"{bad} not finite on {case} inputs (NaN/Inf weights?)")
    return "finite on zeros and 8 random inputs"


def _sim_only(report: Report, subject: str, spec: ControllerSpec, terms: list[str], on_robot: bool) -> None:
    if not terms:
        report.add(subject, "robot availability", OK, "every term is measurable on the robot")
        return
    fns = {f"{g.name}.{t.name}": t.fn for g in spec.groups for t in g.terms}
    named = ", ".join(f"{t} ({fns.get(t, '?')})" for t in terms)
    text = f"needs simulator-only state: {named} — unavailable on the robot"
    report.add(subject, "robot availability", FAIL if on_robot else WARN,
               text + ("" if on_robot else " (an error with --robot g1)"))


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


def _action_plausible(spec: ControllerSpec, robot: JointTable) -> str:
    from bat_deploy.policy.action import ActionDecoder

    dec = ActionDecoder(spec.action, robot, spec.source)
    lo, hi = robot.pos_lower, robot.pos_upper
    problems = [f"default {robot.names[i]} = {dec.offset[i]:.3f} rad outside [{lo[i]:.3f}, {hi[i]:.3f}]"
                for i in np.flatnonzero((dec.offset < lo) | (dec.offset > hi))]
    span = (hi - lo)[dec.index]
    problems += [f"scale {dec.scale[j]:g} rad/unit on {robot.names[dec.index[j]]} exceeds its whole range "
                 f"{span[j]:.3f} rad" for j in np.flatnonzero(np.abs(dec.scale) > span)]
    if problems:
        raise ConfigError(spec.source, "action", "; ".join(problems))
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


def _graph(report: Report, subject: str, e: Any, base: Path, src: Path, robot: JointTable, on_robot: bool,
           runs: int, rng: np.random.Generator, controller: bool) -> tuple[Any, ControllerSpec | None]:
    """Checks common to every graph; returns (policy, spec) for the slot-specific ones (None when blocked)."""
    if not isinstance(e, dict):
        report.add(subject, "entry", FAIL, f"{src}, field '{subject}': is {e!r}; expected a mapping with onnx and spec")
        return None, None
    onnx = e.get("onnx")
    path = report.step(subject, "file", lambda: resolve_file(onnx["path"], base, src, f"{subject}.onnx.path")
                       if isinstance(onnx, dict) and isinstance(onnx.get("path"), str)
                       else checked_file(onnx, base, src, f"{subject}.onnx"), lambda p: p.name)
    spec = report.step(subject, "spec", lambda: entry_spec(e, base, src, subject),
                       lambda s: f"{s.name} ({s.reference})")
    if path is None or spec is None:
        report.add(subject, "graph checks", WARN, "skipped: needs the file and a valid spec")
        return None, None
    if controller and spec.action is None:
        report.add(subject, "spec kind", FAIL, f"{src}, field '{subject}.spec': spec '{spec.name}' is a switcher; "
                                               "expected a controller")
        return None, None
    if not controller and spec.reference != "switcher":
        report.add(subject, "spec kind", FAIL, f"{src}, field '{subject}.spec': spec '{spec.name}' has reference "
                                               f"{spec.reference!r}; expected 'switcher'")
        return None, None
    policy = report.step(subject, "graph vs spec", lambda: open_policy(path, spec, src, subject),
                         lambda p: ", ".join(f"{i.name} {list(i.shape)}" for i in spec.inputs) + " -> " +
                         ", ".join(f"{k} {list(v)}" for k, v in spec.outputs.items()))
    terms = report.step(subject, "observation layout", lambda: check_layout(spec, robot, src, subject),
                        f"{int(np.prod(spec.obs_input.shape))} values in {len(spec.groups)} group(s)")
    if terms is not None:
        _sim_only(report, subject, spec, terms, on_robot)
    if policy is None:
        return None, spec
    meta = policy.metadata
    contract = report.step(subject, "embedded contract", lambda: read_contract(meta, f"{src} ({subject})"),
                           lambda c: "present" if c else "none (graph not exported by bat-export)")
    if contract is not None:
        kp = kd = None
        if controller:
            with contextlib.suppress(ConfigError):  # a bad gains entry is reported by the gains check
                kp, kd = entry_gains(e, meta, robot, src, subject)
        report.step(subject, "contract vs manifest",
                    lambda: verify_contract(contract, spec, kp, kd, str(src), subject, path.name),
                    "spec and gains equal the graph's")
    report.step(subject, "probe outputs", lambda: _probe(policy, rng))
    med, p99 = latency_us(policy, runs)
    report.add(subject, "latency", OK, f"median {med:.0f} us, p99 {p99:.0f} us ({runs} runs, 1 thread)")
    if controller:
        report.step(subject, "joint order", lambda: check_joint_names(e, meta, robot, src, subject, path.name),
                    f"matches {robot.robot} motor order")
    return policy, spec


def _controller(report: Report, slot: str, e: Any, base: Path, src: Path, robot: JointTable, dt: float,
                on_robot: bool, runs: int, rng: np.random.Generator) -> None:
    from bat_deploy.core.state import RobotState
    from bat_deploy.observations.context import ObsContext
    from bat_deploy.policy.controller import Controller

    subject = f"controllers.{slot}"
    policy, spec = _graph(report, subject, e, base, src, robot, on_robot, runs, rng, controller=True)
    if spec is None or spec.action is None:
        return
    meta = policy.metadata if policy is not None else {}
    gains = report.step(subject, "gains", lambda: _plausible_gains(e, meta, robot, src, subject), _gains_text)
    report.step(subject, "action & limits", lambda: _action_plausible(spec, robot))
    if policy is None:
        return
    clip = e.get("clip_frames")
    measured = measure_clip_frames(policy)
    if measured is not None or clip is not None:
        status = OK if clip == measured or measured is None else FAIL
        report.add(subject, "motion clip", status, f"manifest clip_frames {clip}, graph clamps after {measured} frames")
    kp, kd = gains if gains is not None else (robot.kp, robot.kd)
    ctx = ObsContext(RobotState(robot.num_joints), robot)
    report.step(subject, "nominal targets", lambda: _nominal_targets(
        Controller(slot, spec, policy.path, robot, ctx, kp, kd, dt, label=f"{src} ({subject})"), robot))


def _switcher(report: Report, section: Any, base: Path, src: Path, robot: JointTable, on_robot: bool, runs: int,
              rng: np.random.Generator) -> None:
    if section is None:
        report.add("switcher", "section", OK, "none (decision modes: schedule / fixed)")
        return
    if not isinstance(section, dict):
        report.add("switcher", "section", FAIL, f"{src}, field 'switcher': is {section!r}; expected a mapping")
        return
    for part in ("pi_sw", "option_model"):
        _graph(report, f"switcher.{part}", section.get(part), base, src, robot, on_robot, runs, rng, controller=False)
    fusion = section.get("fusion")
    ref = fusion.get("calibration") if isinstance(fusion, dict) else None
    if isinstance(ref, dict) and isinstance(ref.get("path"), str):
        report.step("switcher.fusion", "calibration",
                    lambda: load_calibration(resolve_file(ref["path"], base, src, "switcher.fusion.calibration.path")),
                    lambda c: f"K {c.p_train.size}, delta {c.delta:.3f}, KL window {c.kl_window} decisions")
    report.step("switcher", "section", lambda: load_switcher(section, base, src, robot),
                lambda s: f"decides every {s.decision_period_ticks} ticks, codebook {s.codebook_size} entries")


def check_bundle(bundle: str | None, robot: str | None = None, runs: int = 200, seed: int = 0) -> tuple[str, Report]:
    """Run every check on a bundle (None = the default); returns (bundle label, report)."""
    report = Report()
    try:
        manifest_path, m = read_manifest(bundle)
    except ConfigError as exc:
        report.add("manifest", "read", FAIL, str(exc))
        return str(bundle), report
    src, base = manifest_path, manifest_path.parent
    on_robot = robot is not None
    table = get_robot("g1_29dof")
    header = report.step("manifest", "schema, robot, control_dt", lambda: parse_header(m, src),
                         lambda h: f"{h[0].robot}, {1.0 / h[1]:.0f} Hz")
    dt = 0.02
    if header is not None:
        table, dt = header
    if robot is not None:
        try:
            target = get_robot(robot)
            status = OK if target is table else FAIL
            report.add("manifest", "target robot", status, f"bundle is for {table.robot}; checking for {robot}")
        except KeyError as exc:
            report.add("manifest", "target robot", FAIL, str(exc.args[0]))
    if not isinstance(m, dict):
        return str(manifest_path), report
    for where, ref in _file_refs(m):
        report.step(where, "file & hash", lambda r=ref, w=where: checked_file(r, base, src, w),
                    lambda p: f"{p.name} sha256 ok")
    rng = np.random.default_rng(seed)
    ctrls = report.step("manifest", "controllers", lambda: controller_section(m, src), "pi_d and pi_c present")
    ctrls = ctrls if ctrls is not None else (m.get("controllers") if isinstance(m.get("controllers"), dict) else {})
    for slot in CONTROLLER_SLOTS:
        if slot in ctrls:
            _controller(report, slot, ctrls[slot], base, src, table, dt, on_robot, runs, rng)
    _switcher(report, m.get("switcher"), base, src, table, on_robot, runs, rng)
    if not report.problems:
        report.step("bundle", "loads in the runtime", lambda: load_bundle(bundle), lambda b: f"'{b.name}' loads")
    return str(manifest_path), report
