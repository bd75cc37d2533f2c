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
    switcher: null                       # or the learned switcher (below)

Switcher section (optional; written by ``bat-export switcher``)::

    switcher:
      schema: bat-deploy/switcher@1
      decision_period_ticks: 10          # decide every 10 control ticks (5 Hz at 50 Hz)
      pi_sw:                             # switching policy: obs -> 2 logits (pi_d, pi_c)
        onnx: {path: pi_sw.onnx, sha256: <hex>}
        spec: {...}                      # reference: switcher (e.g. paper_pi_sw, 650-d)
        logits_output: logits
      option_model:                      # Op-VQ-VAE encoder + codebook + option head p_phi, one graph
        onnx: {path: option_model.onnx, sha256: <hex>}
        spec: {...}                      # reference: switcher; obs = causal window of reference frames
        codebook_size: 64                # K
        tokens_output: tokens            # [1, N_z] float32 holding codebook indices 0..K-1
        logits_output: option_logits     # [1, 2] logits of p_phi(c | z)
      fusion:
        calibration: {path: fusion_calibration.json, sha256: <hex>}   # see bat_deploy.switching.fusion

Other files a bundle lists (e.g. ``reports: [{path: parity_pi_d.json, sha256: <hex>}]``) are checked by
``bat-deploy check``. Every file carries a ``sha256`` that is checked; a ``package:`` file pinned by
:mod:`bat_deploy.config.policy_cache` (the default pair) may leave it to the pin. ``package:`` files resolve
inside the installed package or that module's per-user cache (fetched on first use).

Loading is composed of small steps (:func:`read_manifest`, :func:`parse_header`, :func:`load_controller`,
:func:`load_switcher`, and the per-item checks they call) so ``bat-deploy check`` can run every step on its
own and list every problem instead of stopping at the first.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bat_deploy.config.contract import read_contract, verify_contract
from bat_deploy.config.policy_cache import PACKAGE_PREFIX, pinned_sha256, resolve_package_file
from bat_deploy.config.policy_cache import sha256_file as sha256_of
from bat_deploy.core.enums import SLOTS
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.spec import (
    ControllerSpec,
    builtin_spec,
    load_controller_spec,
    load_yaml,
    parse_controller_spec,
)
from bat_deploy.switching.fusion import FusionCalibration, load_calibration
from robot_configs import get_robot

if TYPE_CHECKING:
    from bat_deploy.policy.onnx_runner import OnnxPolicy

BUNDLE_SCHEMA = "bat-deploy/bundle@1"
"""Schema tag of a bundle manifest."""
SWITCHER_SCHEMA = "bat-deploy/switcher@1"
"""Schema tag of a manifest's ``switcher`` section."""
MANIFEST_NAME = "bundle.yaml"
DEFAULT_MANIFEST = Path(__file__).resolve().parents[1] / "data" / "default_bundle.yaml"
"""The embedded default bundle (holosoma-inference pair)."""
CONTROLLER_SLOTS = SLOTS


@dataclass(frozen=True)
class ControllerEntry:
    """One controller of a loaded bundle.

    Attributes:
        slot: ``pi_d`` or ``pi_c``.
        onnx_path: Resolved ONNX file.
        spec: Validated controller spec.
        kp, kd: PD gains (Nm/rad, Nm s/rad), motor order, shape (n,).
        clip_frames: Length of the motion clip baked into a motion graph (frames), or None.
        opened: The graph as loading opened it to validate it (see :meth:`take_policy`).
    """

    slot: str
    onnx_path: Path
    spec: ControllerSpec
    kp: np.ndarray
    kd: np.ndarray
    clip_frames: int | None
    opened: list[OnnxPolicy] = field(default_factory=list, repr=False, compare=False)

    def take_policy(self) -> OnnxPolicy | None:
        """The graph loading opened, handed to the first controller built from this entry (each ONNX file
        is opened once per run); None afterwards, so a second runtime from the same bundle opens its own."""
        if not self.opened:
            return None
        policy = self.opened.pop()
        policy.reset_buffers()
        return policy


@dataclass(frozen=True)
class SwitcherEntry:
    """The learned switcher of a loaded bundle.

    Attributes:
        decision_period_ticks: Control ticks between decisions.
        pi_sw_path, pi_sw_spec, pi_sw_logits: Switching-policy graph, its spec and its logits output name.
        option_path, option_spec: Op-VQ-VAE (encoder + codebook + option head) graph and its spec.
        codebook_size: K, codebook entries.
        tokens_output: Output with the codebook indices, shape (1, N_z), float32 holding integers.
        option_logits: Output with the option head's 2 logits.
        calibration: Fusion calibration (percentile tables, P_train, delta).
    """

    decision_period_ticks: int
    pi_sw_path: Path
    pi_sw_spec: ControllerSpec
    pi_sw_logits: str
    option_path: Path
    option_spec: ControllerSpec
    codebook_size: int
    tokens_output: str
    option_logits: str
    calibration: FusionCalibration


@dataclass(frozen=True)
class Bundle:
    """A validated bundle: robot, control period, the two controllers, the switcher and the raw manifest."""

    name: str
    manifest_path: Path
    robot: JointTable
    control_dt: float
    controllers: dict[str, ControllerEntry]
    manifest: dict[str, Any]
    switcher: SwitcherEntry | None = None


def resolve_file(ref: str, base: Path, src: Path, field: str) -> Path:
    """Resolve a manifest file reference: relative to the bundle folder or ``package:<pkg>/<path>``."""
    if ref.startswith(PACKAGE_PREFIX):  # installed package or the policy cache (bat_deploy.config.policy_cache)
        path = resolve_package_file(ref, src, field)
    else:
        if "\0" in ref:
            raise ConfigError(src, field, f"is {ref!r}; expected a file name")
        path = (base / ref).resolve()
    if not path.is_file():
        raise ConfigError(src, field, f"file {str(path)!r} does not exist; expected the file named here")
    return path


def checked_file(ref: Any, base: Path, src: Path, where: str) -> Path:
    """Resolve a ``{path, sha256}`` reference and verify its hash (``where`` names the mapping)."""
    if not isinstance(ref, dict) or not isinstance(ref.get("path"), str):
        raise ConfigError(src, where, f"is {ref!r}; expected {{path: <file>, sha256: <hex>}}")
    path = resolve_file(ref["path"], base, src, f"{where}.path")
    digest = ref.get("sha256") or pinned_sha256(ref["path"])
    if digest is None:
        raise ConfigError(src, f"{where}.sha256", "is missing; bundle files (package: files too, unless "
                                                  "bat-deploy pins them) must carry their SHA-256")
    actual = sha256_of(path)
    if str(digest).lower() != actual:
        raise ConfigError(src, f"{where}.sha256", f"is {digest}; the file {path.name} hashes to {actual} "
                                                  "(file changed or wrong file)")
    return path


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


def probe_finite(policy: OnnxPolicy, src: Path, where: str) -> None:
    """Run the graph once on zero inputs; every output must be finite (catches NaN/Inf weights)."""
    for buf in policy.inputs.values():
        buf.fill(0.0)
    try:
        policy.run()
    except Exception as exc:  # ORT raises several unrelated types for a graph that cannot run
        raise ConfigError(src, f"{where}.onnx", f"{policy.path.name} fails to run on a zero input: {exc}") from None
    for name, out in policy.outputs.items():
        if not np.isfinite(out).all():
            raise ConfigError(src, f"{where}.onnx", f"{policy.path.name} output {name!r} is not finite on a zero "
                                                    "input (NaN/Inf weights?); expected finite outputs")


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


def read_manifest(path: str | Path | None) -> tuple[Path, Any]:
    """(manifest path, parsed YAML) of a bundle folder, a manifest file, or None for the default."""
    if path is None:
        manifest_path = DEFAULT_MANIFEST
    else:
        p = Path(path)
        manifest_path = p / MANIFEST_NAME if p.is_dir() else p
        if not manifest_path.is_file():
            raise ConfigError(manifest_path, "", f"no bundle manifest here; expected a folder with {MANIFEST_NAME} "
                                                 "or a manifest file")
    return manifest_path, load_yaml(manifest_path)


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
    return robot, float(dt)


def controller_section(m: dict, src: Path) -> dict[str, Any]:
    """The ``controllers`` mapping, which must hold exactly the two slots."""
    ctrls = m.get("controllers")
    if not isinstance(ctrls, dict) or set(ctrls) != set(CONTROLLER_SLOTS):
        got = sorted(map(str, ctrls)) if isinstance(ctrls, dict) else ctrls
        raise ConfigError(src, "controllers", f"has {got!r}; expected exactly the slots {list(CONTROLLER_SLOTS)}")
    return ctrls


def load_controller(slot: str, e: Any, base: Path, src: Path, robot: JointTable) -> ControllerEntry:
    """Validate one controller entry against its graph and the robot."""
    where = f"controllers.{slot}"
    if not isinstance(e, dict):
        raise ConfigError(src, where, f"is {e!r}; expected a mapping with onnx and spec")
    opath = checked_file(e.get("onnx"), base, src, f"{where}.onnx")
    spec = entry_spec(e, base, src, where)
    if spec.reference == "switcher" or spec.action is None:
        raise ConfigError(src, f"{where}.spec", f"spec '{spec.name}' is a switcher; expected a controller")
    policy = open_policy(opath, spec, src, where)
    n_out = int(np.prod(spec.outputs[spec.action.output]))
    if n_out != spec.action.dim:
        raise ConfigError(src, f"{where}.spec.action.dim", f"is {spec.action.dim}; the action output "
                                                           f"{spec.action.output!r} has {n_out} values")
    check_layout(spec, robot, src, where)
    check_action(spec, robot, src, where)
    meta = policy.metadata
    check_joint_names(e, meta, robot, src, where, opath.name)
    kp, kd = entry_gains(e, meta, robot, src, where)
    contract = read_contract(meta, f"{src} ({where}, {opath.name})")
    if contract is not None:
        verify_contract(contract, spec, kp, kd, str(src), where, opath.name)
    probe_finite(policy, src, where)
    clip = e.get("clip_frames")
    if clip is not None and (isinstance(clip, bool) or not isinstance(clip, int) or clip < 1):
        raise ConfigError(src, f"{where}.clip_frames", f"is {clip!r}; expected a positive frame count")
    measured = measure_clip_frames(policy)
    if clip is not None and measured is not None and clip != measured:
        raise ConfigError(src, f"{where}.clip_frames", f"is {clip}; the clip baked into {opath.name} has {measured} "
                                                       "frames (its reference outputs clamp after that)")
    return ControllerEntry(slot, opath, spec, kp, kd, clip, [policy])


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


def _switcher_graph(e: Any, base: Path, src: Path, robot: JointTable, where: str) -> tuple:
    if not isinstance(e, dict):
        raise ConfigError(src, where, f"is {e!r}; expected a mapping with onnx and spec")
    path = checked_file(e.get("onnx"), base, src, f"{where}.onnx")
    spec = entry_spec(e, base, src, where)
    if spec.reference != "switcher":
        raise ConfigError(src, f"{where}.spec", f"spec '{spec.name}' has reference {spec.reference!r}; expected "
                                                "'switcher'")
    policy = open_policy(path, spec, src, where)
    check_layout(spec, robot, src, where)
    contract = read_contract(policy.metadata, f"{src} ({where}, {path.name})")
    if contract is not None:
        verify_contract(contract, spec, None, None, str(src), where, path.name)
    probe_finite(policy, src, where)
    return path, spec, policy


def load_switcher(section: Any, base: Path, src: Path, robot: JointTable) -> SwitcherEntry | None:
    """Validate the optional ``switcher`` section (None when absent)."""
    if section is None:
        return None
    if not isinstance(section, dict):
        raise ConfigError(src, "switcher", f"is {section!r}; expected null or a mapping (schema {SWITCHER_SCHEMA})")
    if section.get("schema") != SWITCHER_SCHEMA:
        raise ConfigError(src, "switcher.schema", f"is {section.get('schema')!r}; expected {SWITCHER_SCHEMA!r}")
    period = section.get("decision_period_ticks")
    if isinstance(period, bool) or not isinstance(period, int) or period < 1:
        raise ConfigError(src, "switcher.decision_period_ticks", f"is {period!r}; expected a positive tick count "
                                                                 "(10 = 5 Hz at 50 Hz control)")
    sw_path, sw_spec, _ = _switcher_graph(section.get("pi_sw"), base, src, robot, "switcher.pi_sw")
    sw = section["pi_sw"]
    sw_logits = _output_name(sw, "logits_output", next(iter(sw_spec.outputs)), sw_spec, 2, src, "switcher.pi_sw")
    opt_path, opt_spec, opt_policy = _switcher_graph(section.get("option_model"), base, src, robot,
                                                     "switcher.option_model")
    om = section["option_model"]
    k = om.get("codebook_size")
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise ConfigError(src, "switcher.option_model.codebook_size", f"is {k!r}; expected the number of codebook "
                                                                      "entries (>= 2)")
    tokens = _output_name(om, "tokens_output", "tokens", opt_spec, None, src, "switcher.option_model")
    logits = _output_name(om, "logits_output", "option_logits", opt_spec, 2, src, "switcher.option_model")
    tok = opt_policy.outputs[tokens]
    if (tok != np.round(tok)).any() or (tok < 0).any() or (tok >= k).any():
        raise ConfigError(src, "switcher.option_model.tokens_output",
                          f"output {tokens!r} gave {tok.ravel()[:4]} on a zero window; expected integer indices "
                          f"0..{k - 1}")
    fusion = section.get("fusion")
    if not isinstance(fusion, dict):
        raise ConfigError(src, "switcher.fusion", f"is {fusion!r}; expected {{calibration: {{path, sha256}}}}")
    cal = load_calibration(checked_file(fusion.get("calibration"), base, src, "switcher.fusion.calibration"))
    if cal.p_train.size != k:
        raise ConfigError(cal.source, "p_train", f"has {cal.p_train.size} values; the codebook has {k} entries")
    return SwitcherEntry(decision_period_ticks=period, pi_sw_path=sw_path, pi_sw_spec=sw_spec, pi_sw_logits=sw_logits,
                         option_path=opt_path, option_spec=opt_spec, codebook_size=k, tokens_output=tokens,
                         option_logits=logits, calibration=cal)


def load_bundle(path: str | Path | None = None) -> Bundle:
    """Load and validate a bundle (a folder with ``bundle.yaml``, a manifest file, or None for the
    default). Checks schema, files and hashes, joint names, gains, observation layouts, graph shapes
    against the specs (by opening each ONNX file), the graphs' embedded contracts, finite outputs, and
    the switcher section. Raises ConfigError naming the file, field and expected value."""
    manifest_path, m = read_manifest(path)
    src = manifest_path
    base = manifest_path.parent
    robot, dt = parse_header(m, src)
    ctrls = controller_section(m, src)
    entries = {slot: load_controller(slot, ctrls[slot], base, src, robot) for slot in CONTROLLER_SLOTS}
    switcher = load_switcher(m.get("switcher"), base, src, robot)
    return Bundle(name=str(m.get("name", manifest_path.parent.name)), manifest_path=manifest_path, robot=robot,
                  control_dt=dt, controllers=entries, manifest=m, switcher=switcher)


def require_robot_sensors(bundle: Bundle) -> None:
    """Refuse a bundle for the real robot when an observation term needs simulator-only state (e.g. base
    linear velocity): the G1 has no sensor for it, so the policy would see something it was not trained on."""
    for slot, entry in bundle.controllers.items():
        terms = check_layout(entry.spec, bundle.robot, bundle.manifest_path, f"controllers.{slot}")
        if terms:
            raise ConfigError(bundle.manifest_path, f"controllers.{slot}.spec",
                              f"spec '{entry.spec.name}' reads simulator-only state in {', '.join(terms)}; the "
                              f"{bundle.robot.robot} cannot measure it (expected terms from lowstate only)")
