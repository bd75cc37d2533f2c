"""The MCAP channels of a run: which tick-record fields go to which channel, their JSON schemas, and the
conversion between a batch of tick records and per-channel JSON messages (and back, for the reader).

Every channel is JSON-encoded with a ``jsonschema`` schema so Foxglove decodes and plots it directly
(e.g. ``/bat/state.q[3]``, ``/bat/timing.stage_us.total``, ``/bat/switch.signals.token_kl``). Floats are
rounded to 6 decimals; NaN (e.g. no reference, no decision yet) is written as ``null``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from bat_deploy.core.enums import MODES, SLOTS
from bat_deploy.core.tick_record import STAGES

SIGNAL_NAMES: tuple[str, ...] = ("pi_sw_entropy", "token_kl", "option_entropy")
"""The three normalised switcher signals in ``TickRecord['signals']`` order (entropy of pi_sw,
KL(codebook-token histogram || P_train), entropy of the option head p_phi)."""

NAMED_VECTORS: dict[str, tuple[str, ...]] = {"stage_us": STAGES, "signals": SIGNAL_NAMES}
"""Vector fields written as JSON objects keyed by these names."""

ENUMS: dict[str, tuple[str, ...]] = {"mode": MODES, "active": SLOTS}
"""Index fields written as their name, with the index in ``<field>_index``."""


@dataclass(frozen=True)
class TickChannel:
    """One per-tick channel: topic, schema name, and the record fields it carries besides ``t``, ``tick``."""

    topic: str
    schema_name: str
    fields: tuple[str, ...]
    description: str


TICK_CHANNELS: tuple[TickChannel, ...] = (
    TickChannel("/bat/state", "bat.State", ("robot_tick", "q", "dq", "imu_quat_wxyz", "gyro", "base_pos_w"),
                "Measured state, motor order: q rad, dq rad/s, IMU quat wxyz, gyro rad/s (pelvis), "
                "base_pos_w m (sim only)"),
    TickChannel("/bat/command", "bat.Command", ("mode", "segment", "q_target", "q_ref", "cmd_vel"),
                "State-machine mode, task segment, written PD targets q_target rad, task reference q_ref "
                "rad, cmd_vel (vx m/s, vy m/s, yaw rate rad/s)"),
    TickChannel("/bat/actions", "bat.Actions", ("active", "action_d", "action_c"),
                "Raw actions of both controllers (29-d after remap) and the active one"),
    TickChannel("/bat/switch", "bat.Switch", ("active", "omega", "signals"),
                "Active controller, fusion value Omega and its three normalised signals"),
    TickChannel("/bat/timing", "bat.Timing", ("stage_us", "overruns"),
                "Per-stage tick timings (us) and missed deadlines so far"),
    TickChannel("/bat/fault", "bat.Fault", ("fault",), "Fault code (0 none)"),
)

EVENTS_TOPIC = "/bat/events"
DECISIONS_TOPIC = "/bat/decisions"
RUN_METADATA = "bat_run"
"""Name of the MCAP metadata record holding ``meta_json`` (on_start metadata) and ``dtype_json``."""


def _field_schema(dtype: np.dtype, name: str) -> dict[str, Any]:
    sub = dtype.fields[name][0]
    number = {"type": ["number", "null"]} if sub.base.kind == "f" else {"type": "integer"}
    if name in NAMED_VECTORS:
        names = NAMED_VECTORS[name]
        return {"type": "object", "properties": dict.fromkeys(names, number), "required": list(names)}
    if name in ENUMS:
        return {"type": "string", "enum": list(ENUMS[name])}
    if sub.shape:
        return {"type": "array", "items": number, "minItems": sub.shape[0], "maxItems": sub.shape[0]}
    return number


def channel_schema(channel: TickChannel, dtype: np.dtype) -> bytes:
    """JSON schema (draft 2020-12) of one tick channel's messages."""
    props: dict[str, Any] = {"t": {"type": "number", "description": "runtime clock (s)"},
                             "tick": {"type": "integer"}}
    for name in channel.fields:
        props[name] = _field_schema(dtype, name)
        if name in ENUMS:
            props[f"{name}_index"] = {"type": "integer"}
    return json.dumps({"$schema": "https://json-schema.org/draft/2020-12/schema",
                       "title": channel.schema_name, "description": channel.description, "type": "object",
                       "properties": props, "required": list(props)}).encode()


EVENT_SCHEMA = json.dumps({
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "bat.Event", "type": "object",
    "description": "A rare event: state-machine transition, fault, switch, command acknowledgement",
    "properties": {"t": {"type": ["number", "null"]}, "kind": {"type": "string"}}, "required": ["kind"],
}).encode()
DECISION_SCHEMA = json.dumps({
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "bat.Decision", "type": "object",
    "description": "One switcher decision with Omega, its three signals and the chosen controller",
    "properties": {"t": {"type": "number"}, "kind": {"type": "string"}, "omega": {"type": ["number", "null"]},
                   "signals": {"type": "array", "items": {"type": ["number", "null"]}},
                   "choice": {"type": "string"}},
    "required": ["kind"],
}).encode()


def _column(batch: np.ndarray, name: str) -> list[Any]:
    """Per-record JSON values of one field (rounded floats, NaN -> None, enums -> names)."""
    col = batch[name]
    if name in ENUMS:
        names = ENUMS[name]
        return [names[int(i)] for i in col]
    if col.dtype.kind != "f":
        return col.tolist()
    values = col.astype(np.float64).round(6) if name != "t" else col.astype(np.float64)
    lists = values.tolist()
    nan = np.isnan(values)
    if nan.any():
        rows = nan.reshape(len(col), -1).any(axis=1)
        for r in np.flatnonzero(rows):
            v = lists[r]
            lists[r] = [None if x != x else x for x in v] if isinstance(v, list) else None
    if name in NAMED_VECTORS:
        keys = NAMED_VECTORS[name]
        lists = [dict(zip(keys, v, strict=True)) for v in lists]
    return lists


def encode_batch(batch: np.ndarray, channel: TickChannel) -> list[bytes]:
    """One JSON message per record of ``batch`` for ``channel``."""
    names = ("t", "tick", *channel.fields)
    cols = {name: _column(batch, name) for name in names}
    for name in channel.fields:
        if name in ENUMS:
            cols[f"{name}_index"] = batch[name].tolist()
    keys = list(cols)
    return [json.dumps(dict(zip(keys, row, strict=True)), separators=(",", ":")).encode()
            for row in zip(*cols.values(), strict=True)]


def decode_into(rec: np.ndarray, channel: TickChannel, msg: dict[str, Any]) -> None:
    """Write one decoded channel message back into a tick record (``None`` -> NaN)."""
    rec["t"] = msg["t"]
    rec["tick"] = msg["tick"]
    for name in channel.fields:
        if name in ENUMS:
            rec[name] = msg[f"{name}_index"]
            continue
        value = msg[name]
        if name in NAMED_VECTORS:
            value = [value[k] for k in NAMED_VECTORS[name]]
        if isinstance(value, list):
            value = [np.nan if v is None else v for v in value]
        rec[name] = np.nan if value is None else value
