"""Unitree's message CRC32, fast.

Definition (unitree_sdk2 ``crc32_core``): lay the message out as its little-endian C struct (padding
zero), take every 32-bit word except the last one (the ``crc`` field itself: 250 words for LowCmd_, 522 for
LowState_) and run a non-reflected CRC-32 over them, polynomial 0x04C11DB7, initial value 0xFFFFFFFF, no
final XOR, each word fed most-significant bit first. That is CRC-32/MPEG-2 over the words byte-swapped to
big-endian.

Speed: zlib's CRC-32 is the *reflected* form of the same polynomial, so feeding it bit-reversed words
and bit-reversing its register gives the non-reflected CRC. The reordering (wire layout -> C layout,
padding, bit reversal) is two ``take`` gathers and one add into preallocated buffers and zlib does the
rest in C: ~6 us for a LowState_ here vs ~100 us for a zlib-per-word formulation (``bat-deploy bench``
reports it inside ``codec_encode_us``).
"""

from __future__ import annotations

import zlib

import numpy as np

_REV16 = np.array([int(f"{i:016b}"[::-1], 2) for i in range(1 << 16)], dtype=np.uint16)
"""Bit reversal of a 16-bit value (so also of both its bytes, swapped)."""
_REV16_LIST: list[int] = _REV16.tolist()
_HALF_MASKS = (0xFFFF, 0x00FF, 0xFF00, 0x0000)
"""Which bytes of a gathered half-word belong to the message (the rest is C padding)."""
_MASKED_REV16 = np.concatenate([_REV16[np.arange(1 << 16) & m] for m in _HALF_MASKS])
"""``_MASKED_REV16[kind * 65536 + v] = bitrev16(v & _HALF_MASKS[kind])``: mask and reversal in one lookup."""


def _bitrev32(x: int) -> int:
    r = _REV16_LIST
    return (r[x & 0xFFFF] << 16) | r[x >> 16]


class GatherCrc:
    """CRC of a message whose C layout is a gather of 16-bit halves from a fixed source buffer.

    The CRC consumes each C word ``w`` most-significant bit first; reversing all 32 bits of ``w`` and
    feeding it little-endian to zlib's reflected CRC is the same thing. ``bitrev32(w)`` as two LE halves
    is ``(bitrev16(hi), bitrev16(lo))``, so one 16-bit gather (in that order) and one lookup in a table
    that also zeroes the C layout's padding bytes (whatever the source holds there) produce zlib's
    input. Built once per message type; :meth:`compute` allocates no arrays.

    Args:
        source: Preallocated byte buffer (uint8, 1-d, even length, last two bytes zero) the message is
            read from, e.g. a wire sample followed by two zero bytes.
        c_map: For each byte of the C layout, its index in ``source``; padding bytes map to
            ``source.size - 1`` (a zero byte). Shape ``(c_size,)``; ``c_size`` must be a multiple of 4 and
            the last word is the crc (excluded). Every C half-word must come from one aligned source
            half-word (or be padding), which holds for the unitree_hg layouts.
    """

    def __init__(self, source: np.ndarray, c_map: np.ndarray) -> None:
        if c_map.size % 4 or source.size % 2 or source.dtype != np.uint8:
            raise ValueError("GatherCrc needs a C layout of whole 32-bit words over an even uint8 buffer")
        zero = source.size - 1
        n_half = c_map.size // 2 - 2  # all half-words but the crc word's
        index = np.empty(n_half, dtype=np.intp)
        kind = np.empty(n_half, dtype=np.intp)
        for k in range(n_half):
            lo, hi = int(c_map[2 * k]), int(c_map[2 * k + 1])
            if lo == zero and hi == zero:
                index[k], kind[k] = zero // 2, 3
            elif lo % 2 == 0 and hi == lo + 1:
                index[k], kind[k] = lo // 2, 0
            elif lo % 2 == 0 and hi == zero:
                index[k], kind[k] = lo // 2, 1
            elif lo == zero and hi % 2 == 1:
                index[k], kind[k] = hi // 2, 2
            else:
                raise ValueError(f"C half-word {k} (source bytes {lo}, {hi}) is not an aligned half-word")
        order = (np.arange(n_half // 2)[:, None] * 2 + np.array([1, 0])).ravel()  # hi half first
        self._source16 = source.view(np.uint16)
        self._index = np.ascontiguousarray(index[order])
        self._table_base = np.ascontiguousarray(kind[order] << 16)
        self._halves = np.empty(n_half, dtype=np.uint16)
        self._lookup = np.empty(n_half, dtype=np.intp)
        self._stream = np.empty(n_half, dtype=np.uint16)

    def compute(self) -> int:
        """CRC32 of the message currently in ``source``."""
        # ndarray.take(mode="clip") skips np.take's dispatch and bounds buffering (~2 us per call here).
        self._source16.take(self._index, out=self._halves, mode="clip")
        np.add(self._halves, self._table_base, out=self._lookup)
        _MASKED_REV16.take(self._lookup, out=self._stream, mode="clip")
        return _bitrev32(~zlib.crc32(self._stream) & 0xFFFFFFFF)


def crc32_c_layout(c_bytes: bytes | bytearray | memoryview | np.ndarray) -> int:
    """CRC32 of a message given as its C layout (including the trailing crc word, which is ignored).

    Convenience form for tests and tools; the hot path uses :class:`GatherCrc`.
    """
    raw = np.frombuffer(c_bytes, dtype=np.uint8) if not isinstance(c_bytes, np.ndarray) else c_bytes
    raw = np.ascontiguousarray(raw, dtype=np.uint8).ravel()
    if raw.size % 4:
        raise ValueError(f"C layout of {raw.size} bytes is not a whole number of 32-bit words")
    source = np.zeros(raw.size + 2, dtype=np.uint8)
    source[: raw.size] = raw
    return GatherCrc(source, np.arange(raw.size)).compute()
