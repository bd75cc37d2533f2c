"""The G1 wireless remote as carried in ``LowState_.wireless_remote`` (40 bytes), byte layout.

Frame layout (little-endian): bytes 0-1 head; 2-3 ``u16`` key mask; ``f32`` at 4 ``lx``, 8 ``rx``,
12 ``ry``, 16 L2 analog, 20 ``ly``; bytes 24-39 idle. Key bits 0..15: R1, L1, start, select, R2, L2, F1,
F2, A, B, X, Y, up, right, down, left. Sticks are in [-1, 1] (``ly`` > 0 pushed forward, ``lx`` > 0 right).

The meaning of the keys to an operator (chords, edges, sticks) is :mod:`bat_deploy.operators.remote`.
"""

from __future__ import annotations

import struct

import numpy as np

from bat_deploy.core.state import RemoteState
from bat_deploy.operators.remote import Key

REMOTE_BYTES = 40
"""Size of the raw frame."""
KEYS_OFFSET = 2
"""Byte offset of the u16 key mask."""
STICK_OFFSETS: tuple[int, int, int, int] = (4, 20, 8, 12)
"""Byte offsets of the f32 sticks in :attr:`RemoteState.sticks` order (lx, ly, rx, ry)."""
L2_ANALOG_OFFSET = 16
"""Byte offset of the f32 analog L2 trigger."""


_STICKS = struct.Struct("<ffff")


def decode_remote(frame: bytes | bytearray | memoryview, out: RemoteState) -> None:
    """Decode a 40-byte frame into ``out`` (keys mask and sticks lx, ly, rx, ry) in place."""
    if len(frame) != REMOTE_BYTES:
        raise ValueError(f"wireless_remote frame must be {REMOTE_BYTES} bytes, got {len(frame)}")
    out.keys = int.from_bytes(frame[KEYS_OFFSET:KEYS_OFFSET + 2], "little")
    lx, rx, ry, _l2 = _STICKS.unpack_from(frame, 4)
    ly = struct.unpack_from("<f", frame, 20)[0]
    out.sticks[:] = (lx, ly, rx, ry)


def encode_remote(keys: int, sticks: np.ndarray | tuple[float, float, float, float], out: np.ndarray) -> None:
    """Write a frame for ``keys`` and sticks (lx, ly, rx, ry) into ``out`` (uint8, shape (40,)); the
    simulator's side. Head and idle bytes are zero; L2 analog is 1.0 when L2 is held."""
    out[:] = 0
    out[KEYS_OFFSET:KEYS_OFFSET + 2] = np.frombuffer(int(keys & 0xFFFF).to_bytes(2, "little"), np.uint8)
    f = np.asarray(sticks, dtype="<f4")
    for off, v in zip(STICK_OFFSETS, f, strict=True):
        out[off:off + 4] = np.frombuffer(v.tobytes(), np.uint8)
    l2 = np.float32(1.0 if keys & Key.L2 else 0.0)
    out[L2_ANALOG_OFFSET:L2_ANALOG_OFFSET + 4] = np.frombuffer(l2.tobytes(), np.uint8)


__all__ = ["KEYS_OFFSET", "L2_ANALOG_OFFSET", "REMOTE_BYTES", "STICK_OFFSETS", "decode_remote", "encode_remote"]
