"""Wireless-remote decoding and the operator mapping (start, A, select, e-stop L1+R1)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from bat_deploy.backends.dds.remote import decode_remote, encode_remote
from bat_deploy.core.state import RemoteState
from bat_deploy.operators.remote import ESTOP_KEYS, Key, RemoteEdges, parse_keys


def unitree_frame(keys: int, lx: float, ly: float, rx: float, ry: float) -> bytes:
    """A frame laid out as the protocol facts describe (independent of encode_remote)."""
    frame = bytearray(40)
    frame[0:2] = b"\x55\x51"  # head bytes are ignored
    struct.pack_into("<H", frame, 2, keys)
    struct.pack_into("<ffff", frame, 4, lx, rx, ry, 0.0)
    struct.pack_into("<f", frame, 20, ly)
    return bytes(frame)


def test_decode_keys_and_sticks() -> None:
    out = RemoteState()
    decode_remote(unitree_frame(int(Key.START | Key.A), 0.25, -0.5, 0.75, -1.0), out)
    assert out.keys == (1 << 2) | (1 << 8)
    np.testing.assert_array_equal(out.sticks, [0.25, -0.5, 0.75, -1.0])


def test_encode_roundtrips_through_the_protocol_layout() -> None:
    frame = np.zeros(40, np.uint8)
    encode_remote(int(Key.SELECT), (0.5, 0.25, -0.25, 1.0), frame)
    assert frame.tobytes()[2:4] == (1 << 3).to_bytes(2, "little")
    out = RemoteState()
    decode_remote(frame.tobytes(), out)
    assert out.keys == 1 << 3
    np.testing.assert_array_equal(out.sticks, [0.5, 0.25, -0.25, 1.0])


def test_bit_order_matches_the_facts() -> None:
    names = ["R1", "L1", "START", "SELECT", "R2", "L2", "F1", "F2", "A", "B", "X", "Y", "UP", "RIGHT", "DOWN",
             "LEFT"]
    assert [int(Key[n]) for n in names] == [1 << i for i in range(16)]


def test_parse_keys() -> None:
    assert parse_keys("start") == 1 << 2
    assert parse_keys("L1+R1") == ESTOP_KEYS == parse_keys("estop")
    with pytest.raises(ValueError, match="valid"):
        parse_keys("Z")


def test_edges_fire_once_and_estop_wins() -> None:
    edges = RemoteEdges()
    fired = []
    chord = Key.L1 | Key.R1
    for keys in [0, Key.START, Key.START, 0, Key.A, Key.L1, chord | Key.A, chord, Key.SELECT]:
        edges.update(int(keys))
        fired.append(tuple(n for n in ("start", "run", "stop", "estop") if getattr(edges, n)))
    assert fired == [(), ("start",), (), (), ("run",), (), ("estop",), (), ("stop",)]


def test_remote_operator_feeds_the_runtime_request() -> None:
    from bat_deploy.core.state import RobotState
    from bat_deploy.operators.remote import RemoteOperator
    from bat_deploy.operators.request import OperatorRequest

    op, state, req = RemoteOperator(), RobotState(29), OperatorRequest()
    seen = []
    for keys in [0, Key.START, Key.START, Key.A, Key.SELECT, Key.L1 | Key.R1]:
        state.remote.keys = int(keys)
        op.poll(state, 0, 0.0, req)
        seen.append((req.start, req.run, req.stop, req.estop))
        req.clear()
    assert seen == [(False,) * 4, (True, False, False, False), (False,) * 4, (False, True, False, False),
                    (False, False, True, False), (False, False, False, True)]


def test_sticks_drive_velocity_with_a_dead_band_and_the_remote_wins() -> None:
    from bat_deploy.core.state import RobotState
    from bat_deploy.operators.remote import RemoteOperator, StickMapping
    from bat_deploy.operators.request import OperatorRequest

    op, state, req = RemoteOperator(StickMapping(vx_max=0.6, vy_max=0.3, yaw_max=0.6, dead_band=0.1)), \
        RobotState(29), OperatorRequest()
    state.remote.sticks[:] = (0.05, -0.08, 0.02, 0.9)  # inside the dead band (ry is unused)
    op.poll(state, 0, 0.0, req)
    assert not req.cmd_vel_active
    state.remote.sticks[:] = (-1.0, 1.0, 0.55, 0.0)  # full forward, full left, right stick half right
    op.poll(state, 0, 0.0, req)
    assert req.cmd_vel_active
    np.testing.assert_allclose(req.cmd_vel, [0.6, 0.3, -0.3])
    req.clear()
    req.cmd_vel[:] = (0.1, 0.0, 0.0)
    req.cmd_vel_active = True  # an earlier source already set a velocity this tick
    op.poll(state, 0, 0.0, req)
    np.testing.assert_allclose(req.cmd_vel, [0.1, 0.0, 0.0])
    req.clear()
    state.remote.sticks[:] = (np.nan, 2.0, 0.0, 0.0)  # garbage from a corrupt frame moves nothing
    op.poll(state, 0, 0.0, req)
    assert not req.cmd_vel_active
