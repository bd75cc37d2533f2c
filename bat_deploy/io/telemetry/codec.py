"""Wire encoding of the operator link.

Tick records travel as their raw bytes: a payload is ``k`` consecutive records (``k * itemsize`` bytes,
little-endian, numpy structured layout, ~830 B per record for 29 joints), so a subscriber decodes a batch
with one ``np.frombuffer``. The layout is published once through the ``info/dtype`` queryable as JSON
(``dtype_to_json``), and the zenoh encoding carries the schema name ``bat_tick/<itemsize>`` so a
mismatched reader notices. Events, decisions and query replies are JSON objects (NaN -> null).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from bat_deploy.core.enums import FAULTS

TICK_SCHEMA = "bat_tick"
"""Schema name in the zenoh encoding of tick payloads (``application/octet-stream;bat_tick/<itemsize>``)."""


def dtype_to_json(dtype: np.dtype) -> str:
    """JSON of a structured dtype: ``{"descr": [[name, type, shape], ...], "itemsize": n}``."""
    fields = dtype.fields
    descr = [[name, fields[name][0].base.str, list(fields[name][0].shape)] for name in dtype.names]
    return json.dumps({"descr": descr, "itemsize": dtype.itemsize})


def dtype_from_json(text: str | bytes) -> np.dtype:
    """Inverse of :func:`dtype_to_json`; raises ValueError when the itemsize does not match."""
    doc = json.loads(text)
    dtype = np.dtype([(name, base, tuple(shape)) for name, base, shape in doc["descr"]])
    if dtype.itemsize != doc["itemsize"]:
        raise ValueError(f"tick dtype itemsize {dtype.itemsize} != advertised {doc['itemsize']}")
    return dtype


def decode_ticks(payload: bytes, dtype: np.dtype) -> np.ndarray:
    """Records of one tick payload, shape (k,); raises ValueError when the size is not a multiple."""
    if len(payload) % dtype.itemsize:
        raise ValueError(f"tick payload of {len(payload)} B is not a multiple of the record size "
                         f"{dtype.itemsize} B")
    return np.frombuffer(payload, dtype=dtype)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, str | int | bool) or value is None:
        return value
    return str(value)


def to_json(obj: Any) -> str:
    """Strict JSON of an event/meta object: numpy values unpacked, NaN/inf -> null, unknown types -> str."""
    return json.dumps(_jsonable(obj), allow_nan=False, separators=(",", ":"))


def fault_name(code: int, meta: dict[str, Any]) -> str:
    """Name of a fault code (0 -> ""): from the run metadata's ``faults`` (list, or {code: name}), else from
    ``bat_deploy.safety.state_machine.FAULTS``, else ``fault <code>``."""
    if code == 0:
        return ""
    names = meta.get("faults")
    if names is None:
        names = {str(k): v for k, v in FAULTS.items()}
    if isinstance(names, dict):
        return str(names.get(str(code), names.get(code, f"fault {code}")))  # type: ignore[call-overload]
    if isinstance(names, list) and 0 <= code < len(names):
        return str(names[code])
    return f"fault {code}"


def wrap_payload(value: object, secret: str | None) -> bytes:
    """The payload a client puts: the value as JSON, wrapped with the run's secret when there is one."""
    if secret is None:
        return to_json(value) if value is not None else b""
    return to_json({"secret": secret, "value": value})


def unwrap_payload(payload: bytes) -> tuple[str | None, bytes]:
    """``(secret or None, the value's JSON bytes)`` of a command payload (see :func:`wrap_payload`)."""
    try:
        doc = json.loads(payload) if payload else None
    except ValueError:
        return None, payload
    if isinstance(doc, dict) and "secret" in doc:
        secret = doc["secret"] if isinstance(doc["secret"], str) else None
        return secret, json.dumps(doc.get("value")).encode()
    return None, payload
