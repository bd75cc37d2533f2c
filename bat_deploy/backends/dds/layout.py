"""Byte layouts of the unitree_hg structs, derived from the IDL classes themselves.

Two layouts matter and they differ by padding:

* the **C layout** (little-endian C struct, natural alignment, struct padded to its alignment): what the
  CRC covers; LowCmd_ 1004 bytes, LowState_ 2092 bytes;
* the **XCDR1 payload** (what travels, after a 4-byte encapsulation header): each primitive is aligned to
  its own size relative to the payload start and structs are not padded, so a leading ``byte`` of a
  nested struct packs into the tail of the previous member; LowCmd_ 1000 bytes, LowState_ 2088 bytes.

:func:`flatten` walks an IDL class (final, sequential, fixed-size members only) and returns every primitive
leaf with both offsets, so the codecs and the CRC never carry a hand-typed offset table.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Annotated, get_args, get_origin

import numpy as np
from cyclonedds.idl import IdlStruct
from cyclonedds.idl._type_normalize import get_extended_type_hints
from cyclonedds.idl.types import array

ENCAPSULATION_HEADER = b"\x00\x01\x00\x00"
"""XCDR1 little-endian (CDR_LE) encapsulation header that precedes every sample payload."""
HEADER_BYTES = 4

_PRIMITIVES: dict[str, str] = {
    "byte": "u1", "uint8": "u1", "int8": "i1", "int16": "<i2", "uint16": "<u2", "int32": "<i4",
    "uint32": "<u4", "int64": "<i8", "uint64": "<u8", "float32": "<f4", "float64": "<f8",
}


@dataclass(frozen=True)
class Leaf:
    """One primitive element of a struct.

    Attributes:
        path: Dotted path with indices, e.g. ``motor_state[3].q``.
        dtype: numpy dtype string (little-endian).
        c_offset: Byte offset in the C layout.
        cdr_offset: Byte offset in the XCDR1 payload (header excluded).
    """

    path: str
    dtype: str
    c_offset: int
    cdr_offset: int

    @property
    def size(self) -> int:
        """Size in bytes."""
        return np.dtype(self.dtype).itemsize


@dataclass(frozen=True)
class StructLayout:
    """Both layouts of one struct.

    Attributes:
        leaves: Every primitive, in declaration order.
        c_size: Size of the C struct (bytes).
        cdr_size: Size of the XCDR1 payload (bytes, header excluded).
    """

    leaves: tuple[Leaf, ...]
    c_size: int
    cdr_size: int

    def leaf(self, path: str) -> Leaf:
        """The leaf at ``path``; raises KeyError naming it."""
        for leaf in self.leaves:
            if leaf.path == path:
                return leaf
        raise KeyError(f"no field {path!r} in this layout")

    def cdr_offsets(self, pattern: str, count: int) -> np.ndarray:
        """Payload offsets of ``pattern.format(i)`` for ``i < count``, shape ``(count,)``."""
        return np.array([self.leaf(pattern.format(i)).cdr_offset for i in range(count)], dtype=np.intp)


def _align(offset: int, alignment: int) -> int:
    return (offset + alignment - 1) // alignment * alignment


def _prim_dtype(tp: object) -> str | None:
    if get_origin(tp) is Annotated:
        meta = get_args(tp)[1:]
        for m in meta:
            if isinstance(m, str) and m in _PRIMITIVES:
                return _PRIMITIVES[m]
    return None


def _c_alignment(tp: object) -> int:
    prim = _prim_dtype(tp)
    if prim is not None:
        return np.dtype(prim).itemsize
    if isinstance(tp, array):
        return _c_alignment(tp.subtype)
    return max(_c_alignment(m) for m in get_extended_type_hints(tp).values())


def _walk(tp: object, path: str, c_off: int, cdr_off: int, out: list[Leaf]) -> tuple[int, int]:
    """Append leaves of ``tp`` laid out from (c_off, cdr_off); return the end offsets."""
    prim = _prim_dtype(tp)
    if prim is not None:
        size = np.dtype(prim).itemsize
        c_off, cdr_off = _align(c_off, size), _align(cdr_off, min(size, 8))
        out.append(Leaf(path, prim, c_off, cdr_off))
        return c_off + size, cdr_off + size
    if isinstance(tp, array):
        for i in range(tp.length):
            c_off, cdr_off = _walk(tp.subtype, f"{path}[{i}]", c_off, cdr_off, out)
        return c_off, cdr_off
    if isinstance(tp, type) and issubclass(tp, IdlStruct):
        align = _c_alignment(tp)
        c_off = _align(c_off, align)
        for name, member in get_extended_type_hints(tp).items():
            c_off, cdr_off = _walk(member, f"{path}.{name}" if path else name, c_off, cdr_off, out)
        return _align(c_off, align), cdr_off
    raise TypeError(f"unsupported IDL member type {tp!r} at {path or '<root>'} (fixed-size structs only)")


@cache
def flatten(struct: type[IdlStruct]) -> StructLayout:
    """Both layouts of a fixed-size, final IDL struct (cached per class)."""
    leaves: list[Leaf] = []
    c_size, cdr_size = _walk(struct, "", 0, 0, leaves)
    return StructLayout(tuple(leaves), c_size, cdr_size)


def c_from_cdr_map(layout: StructLayout) -> np.ndarray:
    """Index map that turns a sample (header + payload) into the C layout.

    ``c[k] = sample_ext[map[k]]`` for every C byte ``k``, where ``sample_ext`` is the sample followed by two
    zero bytes: padding bytes of the C layout map to the last one. Shape ``(c_size,)``.
    """
    zero = HEADER_BYTES + layout.cdr_size + 1
    idx = np.full(layout.c_size, zero, dtype=np.intp)
    for leaf in layout.leaves:
        n = leaf.size
        idx[leaf.c_offset:leaf.c_offset + n] = HEADER_BYTES + leaf.cdr_offset + np.arange(n)
    return idx


def _get_path(obj: object, path: str) -> object:
    for part in path.split("."):
        name, _, rest = part.partition("[")
        obj = getattr(obj, name)
        while rest:
            index, _, rest = rest.partition("]")
            obj = obj[int(index)]  # type: ignore[index]
            rest = rest.removeprefix("[")
    return obj


def c_layout_bytes(message: IdlStruct) -> bytes:
    """The C layout of an IDL message, padding zero (slow reference: tests and tools, never per tick)."""
    layout = flatten(type(message))
    out = bytearray(layout.c_size)
    for leaf in layout.leaves:
        value = _get_path(message, leaf.path)
        np.frombuffer(out, dtype=np.uint8)[leaf.c_offset:leaf.c_offset + leaf.size] = np.frombuffer(
            np.array(value).astype(leaf.dtype).tobytes(), dtype=np.uint8)
    return bytes(out)
