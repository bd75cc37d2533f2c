"""Controller specifications: the declared contract between a policy graph and the robot.

A spec says, in order, which observation terms a policy reads (dims, scales, clips, history and its
layout), which graph inputs and outputs it has, and how its action becomes PD targets (scale, offset,
clip, joint remap). Specs are YAML (``robot_configs/specs/*.yaml`` or embedded in a bundle manifest),
validated here into frozen dataclasses; every error names the file, the field and what was expected.
The ORDER OF TERMS IS THE ORDER WRITTEN IN THE SPEC — nothing is sorted behind the user's back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

import robot_configs
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.schema import Field, Schema

SPEC_SCHEMA = "bat-deploy/controller-spec@1"
"""Schema tag of a controller spec document."""

HISTORY_ORDERS = ("oldest_first", "newest_first")
WINDOWS = ("ticks", "motion_past", "motion_future")
"""What a group's history stacks: its frames of past ticks, or reference-motion frames at past / future
motion time steps (read from the bundle's motion library)."""
INPUT_SOURCES = ("obs", "time_step")
REFERENCE_KINDS = ("velocity", "motion", "switcher")


@dataclass(frozen=True)
class TermSpec:
    """One observation term.

    Attributes:
        name: Label of the term in this spec (unique within its group).
        fn: Registered term function (see ``bat_deploy.observations.terms.TERMS``).
        scale: Multiplier applied after computing the term (scalar).
        clip: Symmetric clip applied after scaling (None = no clip).
        history: Frames of this term stacked contiguously, oldest first (1 = current only). Only allowed
            in a group whose own ``history`` is 1.
        params: Term parameters (e.g. ``joints: [names]`` to select a joint subset).
    """

    name: str
    fn: str
    scale: float = 1.0
    clip: float | None = None
    history: int = 1
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class GroupSpec:
    """A group of terms forming one contiguous block of the observation vector.

    Attributes:
        name: Group name.
        terms: Terms in concatenation order.
        history: Per-step frames of the whole group that are stacked (1 = current only).
        order: ``oldest_first`` ([h_{t-H+1} ... h_t]) or ``newest_first`` ([h_t ... h_{t-H+1}]).
        window: ``ticks`` (the group's frames at the last H ticks), ``motion_past`` (the reference at motion
            frames m-H+1 .. m) or ``motion_future`` (m .. m+H-1), m the motion frame the runtime shows this
            tick; a motion window holds reference terms (``ref_*``) only.
    """

    name: str
    terms: tuple[TermSpec, ...]
    history: int = 1
    order: str = "oldest_first"
    window: str = "ticks"


@dataclass(frozen=True)
class InputSpec:
    """A graph input: its name, shape and where the runtime fills it from (``obs`` or ``time_step``)."""

    name: str
    shape: tuple[int, ...]
    source: str = "obs"


@dataclass(frozen=True)
class ActionSpec:
    """How the action output becomes joint position targets: ``q* = offset + scale * remap(clip(a))``.

    Attributes:
        output: Name of the graph output holding the action.
        dim: Action dimension (e.g. 29, or 23 for a policy remapped to 29 DoF).
        joints: Joint names the action dims drive, in action order (None = all joints in motor order).
            Unmapped joints get the offset (the default pose).
        scale: Per-action-dim scale (len == dim) or one scalar (rad per unit action).
        clip: Symmetric clip of the raw action before scaling (None = no clip).
        offset: ``default_pose`` (the robot's default) or explicit per-joint values (rad, len == robot joints).
    """

    output: str
    dim: int
    joints: tuple[str, ...] | None = None
    scale: tuple[float, ...] = (1.0,)
    clip: float | None = None
    offset: str | tuple[float, ...] = "default_pose"


@dataclass(frozen=True)
class ControllerSpec:
    """Everything the runtime needs to observe with, run and decode one policy.

    Attributes:
        name: Spec name.
        reference: What the controller is asked to do: ``velocity`` (loco command) or ``motion``
            (whole-body reference motion time step).
        inputs: Graph inputs in graph order.
        outputs: Graph output names with their shapes.
        groups: Observation groups in concatenation order (the ``obs`` input).
        action: Action decoding (None for a switcher, whose output is logits).
        phase_period_s: Gait-phase period (s) for the phase terms (velocity controllers).
        control_dt_s: Control period the policy was trained at (s per tick); None when the spec does not say.
            A bundle whose ``control_dt`` differs is refused at load.
        source: File the spec was read from (for error messages).
        control_dt_s: Control period the policy was trained at (s), or None when the spec does not say;
            the runtime refuses to run it at another period (it would see other dynamics).
    """

    name: str
    reference: str
    inputs: tuple[InputSpec, ...]
    outputs: dict[str, tuple[int, ...]]
    groups: tuple[GroupSpec, ...]
    action: ActionSpec | None
    phase_period_s: float = 1.0
    control_dt_s: float | None = None
    source: str = "<spec>"
    control_dt_s: float | None = None

    @property
    def obs_input(self) -> InputSpec:
        """The input filled from the observation builder."""
        return next(i for i in self.inputs if i.source == "obs")


# ----------------------------------------------------------------------------------------------------------
# YAML -> dataclasses, with errors naming file / field / expectation.


def _req(d: dict, key: str, src: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise ConfigError(src, f"{where}.{key}".lstrip("."), f"is missing; expected a {_kind(kind)}")
    val = d[key]
    if not isinstance(val, kind) or (isinstance(val, bool) and bool not in _tuple(kind)):
        raise ConfigError(src, f"{where}.{key}".lstrip("."), f"is {val!r}; expected a {_kind(kind)}")
    return val


def _opt(d: dict, key: str, default: Any, src: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if key not in d or d[key] is None:
        return default
    return _req(d, key, src, where, kind)


def _tuple(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def _kind(kind: type | tuple[type, ...]) -> str:
    return " or ".join(k.__name__ for k in _tuple(kind))


def _pos_int(d: dict, key: str, default: int, src: str, where: str) -> int:
    v = _opt(d, key, default, src, where, int)
    if v < 1:
        raise ConfigError(src, f"{where}.{key}", f"is {v}; expected an integer >= 1")
    return v


def _shape(v: Any, src: str, where: str) -> tuple[int, ...]:
    if not isinstance(v, list) or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in v):
        raise ConfigError(src, where, f"is {v!r}; expected a list of positive integers, e.g. [1, 100]")
    return tuple(v)


def _num(v: Any, src: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(src, where, f"is {v!r}; expected a finite number")
    return float(v)


def parse_term(d: Any, src: str, where: str) -> TermSpec:
    """Validate one term mapping."""
    if not isinstance(d, dict):
        raise ConfigError(src, where, f"is {d!r}; expected a mapping with 'name' and 'fn'")
    unknown = set(d) - {"name", "fn", "scale", "clip", "history", "params"}
    if unknown:
        raise ConfigError(src, where, f"has unknown keys {sorted(unknown)}; expected name, fn, scale, clip, "
                                      "history, params")
    name = _req(d, "name", src, where, str)
    fn = _opt(d, "fn", name, src, where, str)
    scale = _num(d.get("scale", 1.0), src, f"{where}.scale")
    clip = d.get("clip")
    if clip is not None:
        clip = _num(clip, src, f"{where}.clip")
        if clip <= 0:
            raise ConfigError(src, f"{where}.clip", f"is {clip}; expected a positive number or null")
    return TermSpec(name=name, fn=fn, scale=scale, clip=clip, history=_pos_int(d, "history", 1, src, where),
                    params=dict(_opt(d, "params", {}, src, where, dict)))


def parse_group(d: Any, src: str, where: str) -> GroupSpec:
    """Validate one observation group mapping."""
    if not isinstance(d, dict):
        raise ConfigError(src, where, f"is {d!r}; expected a mapping with 'name' and 'terms'")
    name = _req(d, "name", src, where, str)
    terms_raw = _req(d, "terms", src, where, list)
    if not terms_raw:
        raise ConfigError(src, f"{where}.terms", "is empty; expected at least one term")
    terms = tuple(parse_term(t, src, f"{where}.terms[{i}]") for i, t in enumerate(terms_raw))
    seen: set[str] = set()
    for i, t in enumerate(terms):
        if t.name in seen:
            raise ConfigError(src, f"{where}.terms[{i}].name", f"{t.name!r} appears twice; names must be unique")
        seen.add(t.name)
    history = _pos_int(d, "history", 1, src, where)
    order = _opt(d, "order", "oldest_first", src, where, str)
    if order not in HISTORY_ORDERS:
        raise ConfigError(src, f"{where}.order", f"is {order!r}; expected one of {', '.join(HISTORY_ORDERS)}")
    window = _opt(d, "window", "ticks", src, where, str)
    if window not in WINDOWS:
        raise ConfigError(src, f"{where}.window", f"is {window!r}; expected one of {', '.join(WINDOWS)}")
    if window != "ticks":
        for i, t in enumerate(terms):
            if not t.fn.startswith("ref_") or t.history != 1:
                raise ConfigError(src, f"{where}.terms[{i}]", f"is {t.fn!r} (history {t.history}) in a {window} "
                                                              "window; expected reference terms (ref_*) with history 1")
    if history > 1:
        for i, t in enumerate(terms):
            if t.history != 1:
                raise ConfigError(src, f"{where}.terms[{i}].history",
                                  f"is {t.history} inside a group with history {history}; expected 1 "
                                  "(stack either the group or its terms, not both)")
    return GroupSpec(name=name, terms=terms, history=history, order=order, window=window)


def parse_controller_spec(d: Any, src: str | Path = "<spec>") -> ControllerSpec:
    """Validate a controller-spec mapping (as read from YAML or a manifest) into a ControllerSpec."""
    src = str(src)
    if not isinstance(d, dict):
        raise ConfigError(src, "", f"is {type(d).__name__}; expected a mapping (a controller spec)")
    SPEC.validate({"schema": SPEC_SCHEMA, **d}, src)
    schema = d.get("schema", SPEC_SCHEMA)
    if schema != SPEC_SCHEMA:
        raise ConfigError(src, "schema", f"is {schema!r}; expected {SPEC_SCHEMA!r}")
    name = _req(d, "name", src, "", str)
    reference = _req(d, "reference", src, "", str)
    if reference not in REFERENCE_KINDS:
        raise ConfigError(src, "reference", f"is {reference!r}; expected one of {', '.join(REFERENCE_KINDS)}")
    inputs_raw = _req(d, "inputs", src, "", list)
    inputs = []
    for i, x in enumerate(inputs_raw):
        w = f"inputs[{i}]"
        if not isinstance(x, dict):
            raise ConfigError(src, w, f"is {x!r}; expected a mapping with name, shape, source")
        source = _opt(x, "source", "obs", src, w, str)
        if source not in INPUT_SOURCES:
            raise ConfigError(src, f"{w}.source", f"is {source!r}; expected one of {', '.join(INPUT_SOURCES)}")
        inputs.append(InputSpec(_req(x, "name", src, w, str), _shape(x.get("shape"), src, f"{w}.shape"), source))
    if sum(i.source == "obs" for i in inputs) != 1:
        raise ConfigError(src, "inputs", "expected exactly one input with source 'obs'")
    outputs_raw = _req(d, "outputs", src, "", dict)
    outputs = {str(k): _shape(v, src, f"outputs.{k}") for k, v in outputs_raw.items()}
    obs = _req(d, "observation", src, "", dict)
    groups_raw = _req(obs, "groups", src, "observation", list)
    groups = tuple(parse_group(g, src, f"observation.groups[{i}]") for i, g in enumerate(groups_raw))
    phase = _num(d.get("phase_period_s", 1.0), src, "phase_period_s")
    if phase <= 0:
        raise ConfigError(src, "phase_period_s", f"is {phase}; expected a positive gait period in seconds")
    dt = d.get("control_dt_s")
    if dt is not None:
        dt = _num(dt, src, "control_dt_s")
        if not 0.001 <= dt <= 0.1:
            raise ConfigError(src, "control_dt_s", f"is {dt}; expected the training control period in seconds "
                                                   "(0.02 = 50 Hz)")
    if reference == "switcher" and d.get("action") is None:
        return ControllerSpec(name=name, reference=reference, inputs=tuple(inputs), outputs=outputs, groups=groups,
                              action=None, phase_period_s=phase, control_dt_s=dt, source=src)
    act = _req(d, "action", src, "", dict)
    output = _req(act, "output", src, "action", str)
    if output not in outputs:
        raise ConfigError(src, "action.output", f"is {output!r}; expected one of the outputs {sorted(outputs)}")
    dim = _pos_int(act, "dim", 1, src, "action")
    joints = act.get("joints")
    if joints is not None:
        if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints) or len(joints) != dim:
            raise ConfigError(src, "action.joints", f"expected a list of {dim} joint names (one per action dim)")
        joints = tuple(joints)
    scale_raw = act.get("scale", 1.0)
    scale = (_num(scale_raw, src, "action.scale"),) if not isinstance(scale_raw, list) else tuple(
        _num(s, src, f"action.scale[{i}]") for i, s in enumerate(scale_raw))
    if len(scale) not in (1, dim):
        raise ConfigError(src, "action.scale", f"has {len(scale)} values; expected 1 or {dim}")
    clip = act.get("clip")
    clip = None if clip is None else _num(clip, src, "action.clip")
    if clip is not None and clip <= 0:
        raise ConfigError(src, "action.clip", f"is {clip}; expected a positive number or null")
    offset_raw = act.get("offset", "default_pose")
    offset: str | tuple[float, ...]
    if offset_raw == "default_pose":
        offset = "default_pose"
    elif isinstance(offset_raw, list):
        offset = tuple(_num(v, src, f"action.offset[{i}]") for i, v in enumerate(offset_raw))
    else:
        raise ConfigError(src, "action.offset", f"is {offset_raw!r}; expected 'default_pose' or a list of angles")
    return ControllerSpec(name=name, reference=reference, inputs=tuple(inputs), outputs=outputs, groups=groups,
                          action=ActionSpec(output=output, dim=dim, joints=joints, scale=scale, clip=clip,
                                            offset=offset),
                          phase_period_s=phase, control_dt_s=dt, source=src)


SPEC = Schema("controller spec", {
    "schema": Field("string", "File format tag.", enum=(SPEC_SCHEMA,), default=SPEC_SCHEMA),
    "name": Field("string", "Spec name.", required=True),
    "reference": Field("string", "What the policy is asked to do.", required=True,
                       enum=("velocity", "motion", "switcher")),
    "control_dt_s": Field("number", "Control period the policy was trained at (s).", minimum=0.001, maximum=0.1),
    "phase_period_s": Field("number", "Gait-phase period (s).", minimum=0.0),
    "inputs": Field("array", "Graph inputs in graph order.", required=True,
                    items=Schema("input", {"name": Field("string", "Input name.", required=True),
                                           "shape": Field("array", "Shape.", required=True,
                                                          items=Field("integer", "Dimension.", minimum=1)),
                                           "source": Field("string", "What fills it.",
                                                           enum=("obs", "time_step"))})),
    "outputs": Field("object", "Graph outputs with their shapes.", required=True, schema=Schema("outputs", open=True)),
    "observation": Field("object", "Observation groups in concatenation order.", required=True,
                         schema=Schema("observation", open=True)),
    "action": Field("object", "Action decoding (absent for a switcher).", schema=Schema("action", open=True)),
})
"""A controller spec file; ``docs/schemas/spec.schema.json`` is generated from it."""


MAX_YAML_BYTES = 64 << 20
"""Largest YAML file read (bytes); suites and manifests are far smaller."""
MAX_YAML_NODES = 1_000_000
"""Most YAML nodes a file may expand to, aliases counted at their full size: a 500-byte alias bomb
expands to billions."""


class _BoundedLoader(yaml.SafeLoader):
    """The safe loader with a cap on the expanded size of the document (aliases counted in full)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._nodes = 0
        self._sizes: dict[int, int] = {}

    def _size(self, node: yaml.Node) -> int:
        key = id(node)
        if key not in self._sizes:
            self._sizes[key] = 1  # a recursive alias counts once
            if isinstance(node, yaml.SequenceNode):
                self._sizes[key] = 1 + sum(self._size(v) for v in node.value)
            elif isinstance(node, yaml.MappingNode):
                self._sizes[key] = 1 + sum(self._size(k) + self._size(v) for k, v in node.value)
        return self._sizes[key]

    def compose_node(self, parent: Any, index: Any) -> Any:
        node = super().compose_node(parent, index)
        self._nodes += self._size(node) if self._last_was_alias else 1
        if self._nodes > MAX_YAML_NODES:
            raise yaml.YAMLError(f"expands to more than {MAX_YAML_NODES} nodes (an alias bomb?)")
        return node

    def check_event(self, *choices: Any) -> bool:
        hit = super().check_event(*choices)
        if choices == (yaml.AliasEvent,):
            self._last_was_alias = hit
        return hit

    _last_was_alias = False


def load_yaml(path: str | Path) -> Any:
    """Read a YAML file (UTF-8, at most :data:`MAX_YAML_BYTES`, expanding to at most :data:`MAX_YAML_NODES`);
    any problem becomes a ConfigError naming the file (and line, for syntax errors)."""
    path = Path(path)
    try:
        if not path.is_file():
            what = "is a broken link or a symlink loop" if path.is_symlink() else "does not exist"
            raise ConfigError(path, "", f"{what}; expected a readable YAML file")
        if path.stat().st_size > MAX_YAML_BYTES:
            raise ConfigError(path, "", f"is {path.stat().st_size} bytes; expected a YAML file of at most "
                                        f"{MAX_YAML_BYTES >> 20} MiB")
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(path, "", f"is not UTF-8 text (byte {exc.start}); expected a UTF-8 YAML file") from None
    except OSError as exc:
        raise ConfigError(path, "", f"cannot be read ({exc.strerror or exc}); expected a readable YAML file") from None
    try:
        return yaml.load(text, Loader=_BoundedLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(path, "", f"is not valid YAML{at}: {getattr(exc, 'problem', None) or exc}") from None
    except RecursionError:
        raise ConfigError(path, "", "nests too deeply; expected a YAML file of ordinary depth") from None


def load_controller_spec(path: str | Path) -> ControllerSpec:
    """Load and validate a controller spec YAML file."""
    return parse_controller_spec(load_yaml(path), path)


SPECS_DIR = Path(robot_configs.__file__).resolve().parent / "specs"
"""Directory of the built-in specs (holosoma pair, the paper's three layouts)."""


def builtin_spec(name: str) -> ControllerSpec:
    """A built-in spec by name (file stem in ``robot_configs/specs``); lists the choices when unknown."""
    path = SPECS_DIR / f"{name}.yaml"
    if not path.is_file():
        choices = sorted(p.stem for p in SPECS_DIR.glob("*.yaml"))
        raise ConfigError(path, "", f"no built-in spec {name!r}; choose one of: {', '.join(choices)}")
    return load_controller_spec(path)
