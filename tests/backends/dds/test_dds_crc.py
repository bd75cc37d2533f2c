"""Unitree's CRC32: the three verified test vectors, and the fast gather form against a bit-by-bit
reference of the definition on random messages."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bat_deploy.backends.dds.crc import GatherCrc, crc32_c_layout


def reference_crc(words: list[int]) -> int:
    """The definition, one bit at a time: non-reflected, poly 0x04C11DB7, init 0xFFFFFFFF, no final XOR,
    each 32-bit word MSB first."""
    crc, poly = 0xFFFFFFFF, 0x04C11DB7
    for word in words:
        for bit in range(31, -1, -1):
            top = (crc >> 31) ^ ((word >> bit) & 1)
            crc = (crc << 1) & 0xFFFFFFFF
            if top:
                crc ^= poly
    return crc


def test_vector_all_zero_lowcmd() -> None:
    assert crc32_c_layout(bytes(1004)) == 0xFE172F9F


def test_vector_all_zero_lowstate() -> None:
    assert crc32_c_layout(bytes(2092)) == 0xD64BB04A


def test_vector_lowcmd_one_motor() -> None:
    c = bytearray(1004)
    c[1] = 5  # mode_machine
    c[4] = 1  # motor_cmd[0].mode
    struct.pack_into("<f", c, 8, 0.5)  # q
    struct.pack_into("<f", c, 20, 60.0)  # kp
    struct.pack_into("<f", c, 24, 1.0)  # kd
    struct.pack_into("<I", c, 1000, 0xDEADBEEF)  # the crc field's own value does not matter
    assert crc32_c_layout(c) == 0xEA62DB25


@settings(max_examples=40, deadline=None)
@given(st.binary(min_size=4, max_size=1004).filter(lambda b: len(b) % 4 == 0))
def test_fast_crc_equals_definition(c_bytes: bytes) -> None:
    words = list(struct.unpack(f"<{len(c_bytes) // 4}I", c_bytes))[:-1]
    assert crc32_c_layout(c_bytes) == reference_crc(words)


def test_gather_reads_c_padding_as_zero() -> None:
    # Source half-words that hold padding in the C layout must not leak into the CRC.
    rng = np.random.default_rng(1)
    c = rng.integers(0, 256, size=16, dtype=np.uint8)
    c[1] = 0  # byte 1 is padding in this made-up layout
    source = np.zeros(18, dtype=np.uint8)
    source[:16] = c
    source[1] = 0xAB  # garbage where the C layout has padding
    c_map = np.arange(16)
    c_map[1] = source.size - 1
    assert GatherCrc(source, c_map).compute() == crc32_c_layout(c.tobytes())
