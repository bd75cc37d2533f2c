"""The policy contract carried inside an exported ONNX file, and its comparison with a bundle manifest.

``bat-export`` writes, into the graph's ``metadata_props``:

* ``bat_deploy.core.spec`` — versioned JSON (schema :data:`CONTRACT_SCHEMA`)::

      {"schema": "bat-deploy/onnx-contract@1", "slot": "pi_d", "robot": "g1_29dof",
       "spec": {<controller-spec mapping, as in robot_configs/specs/*.yaml>},
       "kp": [...29 Nm/rad...], "kd": [...29 Nm s/rad...], "joint_names": [...29, motor order...],
       "normalizer": {"kind": "rsl_rl", "eps": 0.01, "count": 1.2e9} | null,
       "exporter": "bat-export 0.1.0"}

* ``dof_names``, ``kp``, ``kd`` — JSON lists, the keys holosoma-inference already uses, so other tools and
  ``gains: from_metadata`` read them too.

At load time the runtime reads this through ONNX Runtime (no ``onnx`` package needed) and refuses a
manifest whose spec or gains differ from what the graph was exported with: editing a dimension, a scale
or a gain in ``bundle.yaml`` without re-exporting is caught with the first differing field named.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import ControllerSpec, parse_controller_spec

CONTRACT_KEY = "bat_deploy.spec"
"""metadata_props key of the contract JSON."""
CONTRACT_SCHEMA = "bat-deploy/onnx-contract@1"
"""Schema tag of the contract JSON."""


@dataclass(frozen=True)
class Contract:
    """A decoded contract.

    Attributes:
        slot: Bundle slot the graph was exported for (``pi_d``, ``pi_c``, ``pi_sw``, ``option_model``).
        robot: Robot name it was exported for.
        spec: The spec the graph was exported with.
        spec_mapping: The same spec as the raw mapping that was embedded.
        kp, kd: PD gains (Nm/rad, Nm s/rad), motor order, or None for a switcher graph.
        joint_names: Joint order the policy was trained with (motor order), or None.
    """

    slot: str
    robot: str
    spec: ControllerSpec
    spec_mapping: dict[str, Any]
    kp: np.ndarray | None
    kd: np.ndarray | None
    joint_names: tuple[str, ...] | None


def contract_metadata(slot: str, robot: str, spec_mapping: dict[str, Any], kp: np.ndarray | None,
                      kd: np.ndarray | None, joint_names: tuple[str, ...] | None,
                      extra: dict[str, Any] | None = None) -> dict[str, str]:
    """The metadata_props entries (key -> JSON string) to embed into an exported graph."""
    doc: dict[str, Any] = {"schema": CONTRACT_SCHEMA, "slot": slot, "robot": robot, "spec": spec_mapping,
                           "kp": None if kp is None else [float(v) for v in kp],
                           "kd": None if kd is None else [float(v) for v in kd],
                           "joint_names": None if joint_names is None else list(joint_names)}
    doc.update(extra or {})
    meta = {CONTRACT_KEY: json.dumps(doc, sort_keys=True)}
    if joint_names is not None:
        meta["dof_names"] = json.dumps(list(joint_names))
    if kp is not None and kd is not None:
        meta["kp"] = json.dumps(doc["kp"])
        meta["kd"] = json.dumps(doc["kd"])
    return meta


def _float_list(v: Any, label: str, field: str) -> np.ndarray | None:
    if v is None:
        return None
    if not isinstance(v, list) or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        raise ConfigError(label, f"metadata {CONTRACT_KEY}.{field}", "expected a list of numbers or null")
    return np.asarray(v, dtype=np.float64)


def read_contract(meta: dict[str, str], label: str) -> Contract | None:
    """Decode the contract from a graph's metadata map (None when the graph carries none)."""
    raw = meta.get(CONTRACT_KEY)
    if raw is None:
        return None
    try:
        doc = json.loads(raw)
    except (json.JSONDecodeError, TypeError) as exc:
        raise ConfigError(label, f"metadata {CONTRACT_KEY}", f"is not valid JSON ({exc}); expected the contract "
                                                             "written by bat-export") from None
    if not isinstance(doc, dict):
        raise ConfigError(label, f"metadata {CONTRACT_KEY}", "expected a JSON object")
    if doc.get("schema") != CONTRACT_SCHEMA:
        raise ConfigError(label, f"metadata {CONTRACT_KEY}.schema",
                          f"is {doc.get('schema')!r}; expected {CONTRACT_SCHEMA!r} (exported by a newer or "
                          "older bat-export? re-export with this version)")
    spec_mapping = doc.get("spec")
    spec = parse_controller_spec(spec_mapping, f"{label} (metadata {CONTRACT_KEY}.spec)")
    names = doc.get("joint_names")
    if names is not None and (not isinstance(names, list) or not all(isinstance(n, str) for n in names)):
        raise ConfigError(label, f"metadata {CONTRACT_KEY}.joint_names", "expected a list of joint names or null")
    return Contract(slot=str(doc.get("slot", "")), robot=str(doc.get("robot", "")), spec=spec,
                    spec_mapping=spec_mapping, kp=_float_list(doc.get("kp"), label, "kp"),
                    kd=_float_list(doc.get("kd"), label, "kd"),
                    joint_names=None if names is None else tuple(names))


def spec_difference(a: ControllerSpec, b: ControllerSpec) -> str | None:
    """The first field where two specs differ, as ``path: a_value != b_value`` (None when equal).

    The ``source`` file name is ignored."""
    da, db = asdict(replace(a, source="")), asdict(replace(b, source=""))

    def walk(x: Any, y: Any, path: str) -> str | None:
        if isinstance(x, dict) and isinstance(y, dict):
            for k in sorted(set(x) | set(y), key=str):
                if k not in x or k not in y:
                    return f"{path}.{k}: {x.get(k, 'missing')!r} != {y.get(k, 'missing')!r}"
                d = walk(x[k], y[k], f"{path}.{k}")
                if d:
                    return d
            return None
        if isinstance(x, list | tuple) and isinstance(y, list | tuple):
            if len(x) != len(y):
                return f"{path}: {len(x)} entries != {len(y)} entries"
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                d = walk(u, v, f"{path}[{i}]")
                if d:
                    return d
            return None
        return None if x == y else f"{path}: {x!r} != {y!r}"

    diff = walk(da, db, "")
    return diff.lstrip(".") if diff else None


def verify_contract(contract: Contract, spec: ControllerSpec, kp: np.ndarray | None, kd: np.ndarray | None,
                    src: str, where: str, file_name: str) -> None:
    """Refuse a manifest entry whose spec or gains differ from the graph's embedded contract."""
    diff = spec_difference(spec, contract.spec)
    if diff:
        raise ConfigError(src, f"{where}.spec", f"differs from the spec {file_name} was exported with at {diff} "
                                                "(manifest != graph); re-export or restore the manifest")
    for name, mine, theirs in (("kp", kp, contract.kp), ("kd", kd, contract.kd)):
        if mine is None or theirs is None:
            continue
        if mine.shape != theirs.shape or not np.allclose(mine, theirs, rtol=1e-9, atol=1e-9):
            i = int(np.argmax(np.abs(mine - theirs))) if mine.shape == theirs.shape else 0
            got = mine[i] if mine.size > i else None
            exp = theirs[i] if theirs.size > i else None
            raise ConfigError(src, f"{where}.gains.{name}", f"joint {i} is {got}; {file_name} was exported with "
                                                            f"{exp} (manifest != graph)")
