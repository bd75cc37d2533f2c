"""Fast LowState_/LowCmd_ codecs over the raw wire bytes.

A wire sample is the 4-byte XCDR1 little-endian encapsulation header followed by the fixed-size payload
(LowCmd_ 1000 bytes, LowState_ 2088 bytes). Every offset comes from :func:`bat_deploy.backends.dds.layout.flatten`
of the IDL classes in :mod:`bat_deploy.backends.dds.unitree_hg`, so the codecs and the DDS type identity cannot
drift apart; ``tests/test_dds_codec.py`` shows both directions byte-identical to cyclonedds' own IDL
serializer for random messages.

Each codec owns one preallocated sample buffer (plus two trailing zero bytes the CRC gather reads for the
C layout's padding) and numpy views over it built once. A decode or encode is a handful of gathers /
scatters plus the CRC (:class:`bat_deploy.backends.dds.crc.GatherCrc`): no per-field Python, no array allocation.
Motor slots are selected by ``motor_index`` (joint ``i`` of the robot state lives in slot
``motor_index[i]``); slots not in it are commanded disabled with zero gains.
"""

from __future__ import annotations

import numpy as np

from bat_deploy.backends.dds import remote
from bat_deploy.backends.dds.crc import GatherCrc
from bat_deploy.backends.dds.layout import ENCAPSULATION_HEADER, HEADER_BYTES, StructLayout, c_from_cdr_map, flatten
from bat_deploy.backends.dds.unitree_hg import NUM_MOTORS, LowCmd_, LowState_
from bat_deploy.core.state import RobotCommand, RobotState

LOWSTATE_LAYOUT: StructLayout = flatten(LowState_)
LOWCMD_LAYOUT: StructLayout = flatten(LowCmd_)
LOWSTATE_SAMPLE_BYTES = HEADER_BYTES + LOWSTATE_LAYOUT.cdr_size
"""Bytes of one rt/lowstate sample on the wire (2092)."""
LOWCMD_SAMPLE_BYTES = HEADER_BYTES + LOWCMD_LAYOUT.cdr_size
"""Bytes of one rt/lowcmd sample on the wire (1004)."""


def _check_motor_index(motor_index: np.ndarray) -> np.ndarray:
    idx = np.asarray(motor_index, dtype=np.intp)
    bad_range = idx.size == 0 or idx.min() < 0 or idx.max() >= NUM_MOTORS
    if idx.ndim != 1 or bad_range or np.unique(idx).size != idx.size:
        raise ValueError(f"motor_index must be distinct motor slots in [0, {NUM_MOTORS}), got {idx.tolist()}")
    return idx


def _word(layout: StructLayout, path: str, itemsize: int) -> int:
    """Index of the field at ``path`` in an ``itemsize``-byte view of the whole sample."""
    off = HEADER_BYTES + layout.leaf(path).cdr_offset
    if off % itemsize:
        raise ValueError(f"{path} at sample byte {off} is not {itemsize}-byte aligned")
    return off // itemsize


def _split(buf: np.ndarray, sizes: tuple[int, ...]) -> list[np.ndarray]:
    """Consecutive views of ``buf`` with the given sizes (built once at start-up)."""
    ends = np.cumsum(sizes)
    return [buf[e - k:e] for k, e in zip(sizes, ends, strict=True)]


def _words(layout: StructLayout, pattern: str, slots: np.ndarray | range, itemsize: int = 4) -> list[int]:
    return [_word(layout, pattern.format(i), itemsize) for i in slots]


class _Sample:
    """A preallocated wire sample of ``size`` bytes followed by two zero bytes, with typed views."""

    def __init__(self, layout: StructLayout) -> None:
        self.size = HEADER_BYTES + layout.cdr_size
        self.buf = np.zeros(self.size + 2, dtype=np.uint8)
        self.buf[:HEADER_BYTES] = np.frombuffer(ENCAPSULATION_HEADER, dtype=np.uint8)
        body = self.buf[: self.size]
        self.bytes = memoryview(body)  # type: ignore[arg-type]
        self.u8 = body
        self.u16 = body.view("<u2")
        self.u32 = body.view("<u4")
        self.f32 = body.view("<f4")
        self.crc = GatherCrc(self.buf, c_from_cdr_map(layout))
        self.crc_word = _word(layout, "crc", 4)

    def crc_ok(self) -> bool:
        """True when the crc field equals the CRC of the message in the buffer."""
        return self.crc.compute() == int(self.u32[self.crc_word])


class LowStateDecoder:
    """rt/lowstate wire bytes -> :class:`RobotState` (in place), with CRC verification.

    Args:
        motor_index: DDS motor slot of each robot joint, shape ``(num_joints,)``.

    Typical use: ``if dec.load(raw) and dec.crc_ok(): dec.decode_into(state)``.
    """

    def __init__(self, motor_index: np.ndarray) -> None:
        idx = _check_motor_index(motor_index)
        self.num_joints = n = idx.size
        L = LOWSTATE_LAYOUT
        self._s = _Sample(L)
        rem = "wireless_remote[{}]"
        stick_words = [_word(L, rem.format(off), 4) for off in remote.STICK_OFFSETS]
        gather = (_words(L, "motor_state[{}].q", idx) + _words(L, "motor_state[{}].dq", idx)
                  + _words(L, "motor_state[{}].tau_est", idx)
                  + _words(L, "imu_state.quaternion[{}]", range(4))
                  + _words(L, "imu_state.gyroscope[{}]", range(3))
                  + _words(L, "imu_state.accelerometer[{}]", range(3)) + stick_words)
        self._gather = np.array(gather, dtype=np.intp)
        self._floats = np.zeros(self._gather.size, dtype=np.float32)
        (self._q, self._dq, self._tau, self._quat, self._gyro, self._acc,
         self._sticks) = _split(self._floats, (n, n, n, 4, 3, 3, 4))
        self._tick = _word(L, "tick", 4)
        self._mode_machine = _word(L, "mode_machine", 1)
        self._mode_pr = _word(L, "mode_pr", 1)
        self._keys = _word(L, rem.format(remote.KEYS_OFFSET), 2)
        self._remote = HEADER_BYTES + L.leaf(rem.format(0)).cdr_offset

    @property
    def sample(self) -> memoryview:
        """The loaded sample bytes (header + payload), read-only use."""
        return self._s.bytes

    def load(self, raw: bytes | bytearray | memoryview) -> bool:
        """Copy one wire sample into the buffer. False (buffer unchanged) for a wrong size or header."""
        if len(raw) != self._s.size or raw[:HEADER_BYTES] != ENCAPSULATION_HEADER:
            return False
        self._s.bytes[:] = raw
        return True

    def crc_ok(self) -> bool:
        """True when the loaded sample's crc field matches the CRC of its C layout."""
        return self._s.crc_ok()

    @property
    def crc(self) -> int:
        """The crc field of the loaded sample as sent (0 from a simulator that computes none)."""
        return int(self._s.u32[self._s.crc_word])

    @property
    def tick(self) -> int:
        """Robot tick of the loaded sample."""
        return int(self._s.u32[self._tick])

    @property
    def mode_machine(self) -> int:
        """``mode_machine`` of the loaded sample."""
        return int(self._s.u8[self._mode_machine])

    @property
    def mode_pr(self) -> int:
        """``mode_pr`` of the loaded sample."""
        return int(self._s.u8[self._mode_pr])

    def remote_bytes(self) -> memoryview:
        """The raw 40-byte wireless-remote frame of the loaded sample."""
        return self._s.bytes[self._remote:self._remote + remote.REMOTE_BYTES]

    def decode_into(self, state: RobotState) -> None:
        """Write the loaded sample into ``state`` (q, dq, tau_est, IMU, tick, mode_machine, remote).

        Does not check the CRC (call :meth:`crc_ok` first) and does not touch ``state.stamp_s``.
        """
        self._s.f32.take(self._gather, out=self._floats, mode="clip")
        # ``a[...] = b`` copies in place like np.copyto at ~60 % of its call overhead (measured)
        state.q[...] = self._q
        state.dq[...] = self._dq
        state.tau_est[...] = self._tau
        state.imu_quat_wxyz[...] = self._quat
        state.gyro[...] = self._gyro
        state.acc[...] = self._acc
        state.remote.sticks[...] = self._sticks
        state.remote.keys = int(self._s.u16[self._keys])
        state.tick = int(self._s.u32[self._tick])
        state.mode_machine = int(self._s.u8[self._mode_machine])


class LowCmdEncoder:
    """:class:`RobotCommand` -> rt/lowcmd wire bytes with the CRC, into one preallocated buffer.

    Args:
        motor_index: DDS motor slot of each robot joint, shape ``(num_joints,)``.
    """

    def __init__(self, motor_index: np.ndarray) -> None:
        idx = _check_motor_index(motor_index)
        self.num_joints = n = idx.size
        L = LOWCMD_LAYOUT
        self._s = _Sample(L)
        scatter = (_words(L, "motor_cmd[{}].q", idx) + _words(L, "motor_cmd[{}].dq", idx)
                   + _words(L, "motor_cmd[{}].tau", idx) + _words(L, "motor_cmd[{}].kp", idx)
                   + _words(L, "motor_cmd[{}].kd", idx))
        self._scatter = np.array(scatter, dtype=np.intp)
        self._floats = np.zeros(5 * n, dtype=np.float32)
        self._q, self._dq, self._tau, self._kp, self._kd = _split(self._floats, (n,) * 5)
        self._modes = np.array(_words(L, "motor_cmd[{}].mode", idx, 1), dtype=np.intp)
        self._mode_pr = _word(L, "mode_pr", 1)
        self._mode_machine = _word(L, "mode_machine", 1)

    def encode(self, command: RobotCommand, mode_pr: int, mode_machine: int) -> memoryview:
        """Encode ``command`` and return the wire sample (a view of the internal buffer, valid until the
        next call): motor mode = ``command.enable`` for the robot's joints, targets/gains/feed-forward
        as float32, ``mode_pr`` (0 PR, 1 AB), ``mode_machine`` echoed from lowstate, and the CRC."""
        self._q[...] = command.q_target  # float64 -> float32, in place
        self._dq[...] = command.dq_target
        self._tau[...] = command.tau_ff
        self._kp[...] = command.kp
        self._kd[...] = command.kd
        s = self._s
        s.f32.put(self._scatter, self._floats, mode="clip")
        s.u8.put(self._modes, 1 if command.enable else 0, mode="clip")
        s.u8[self._mode_pr] = mode_pr
        s.u8[self._mode_machine] = mode_machine
        s.u32[s.crc_word] = s.crc.compute()
        return s.bytes


class LowCmdDecoder:
    """rt/lowcmd wire bytes -> per-slot arrays (the simulator's and the tests' side), CRC verified.

    Attributes (after :meth:`decode`, all shape ``(35,)`` in motor-slot order): ``mode`` (uint8), ``q``,
    ``dq``, ``tau``, ``kp``, ``kd`` (float32); ``mode_pr`` and ``mode_machine`` (int).
    """

    def __init__(self) -> None:
        L = LOWCMD_LAYOUT
        self._s = _Sample(L)
        slots = range(NUM_MOTORS)
        self._gather = np.array([w for name in ("q", "dq", "tau", "kp", "kd")
                                 for w in _words(L, "motor_cmd[{}]." + name, slots)], dtype=np.intp)
        self._floats = np.zeros(self._gather.size, dtype=np.float32)
        self.q, self.dq, self.tau, self.kp, self.kd = _split(self._floats, (NUM_MOTORS,) * 5)
        self._modes = np.array(_words(L, "motor_cmd[{}].mode", slots, 1), dtype=np.intp)
        self.mode = np.zeros(NUM_MOTORS, dtype=np.uint8)
        self._mode_pr_i = _word(L, "mode_pr", 1)
        self._mode_machine_i = _word(L, "mode_machine", 1)
        self.mode_pr = 0
        self.mode_machine = 0

    def decode(self, raw: bytes | bytearray | memoryview, check_crc: bool = True) -> bool:
        """Decode one wire sample; False (attributes unchanged) for a wrong size/header or, unless
        ``check_crc`` is False (a simulator that accepts anything), a bad CRC."""
        s = self._s
        if len(raw) != s.size or raw[:HEADER_BYTES] != ENCAPSULATION_HEADER:
            return False
        s.bytes[:] = raw
        if check_crc and not s.crc_ok():
            return False
        s.f32.take(self._gather, out=self._floats, mode="clip")
        s.u8.take(self._modes, out=self.mode, mode="clip")
        self.mode_pr = int(s.u8[self._mode_pr_i])
        self.mode_machine = int(s.u8[self._mode_machine_i])
        return True


class LowStateEncoder:
    """Per-slot arrays -> rt/lowstate wire bytes with the CRC (the simulator's and the tests' side).

    Write the public arrays (shape ``(35,)``, motor-slot order: ``q``, ``dq``, ``ddq``, ``tau_est``;
    IMU ``quat_wxyz`` (4,), ``gyro`` (3,), ``acc`` (3,), ``rpy`` (3,); ``remote`` (40,) uint8 raw frame),
    then call :meth:`encode`.
    """

    def __init__(self) -> None:
        L = LOWSTATE_LAYOUT
        self._s = _Sample(L)
        slots = range(NUM_MOTORS)
        scatter: list[int] = []
        for name in ("q", "dq", "ddq", "tau_est"):
            scatter += _words(L, "motor_state[{}]." + name, slots)
        for name, k in (("quaternion", 4), ("gyroscope", 3), ("accelerometer", 3), ("rpy", 3)):
            scatter += _words(L, "imu_state." + name + "[{}]", range(k))
        self._scatter = np.array(scatter, dtype=np.intp)
        self._floats = np.zeros(self._scatter.size, dtype=np.float32)
        (self.q, self.dq, self.ddq, self.tau_est, self.quat_wxyz, self.gyro, self.acc,
         self.rpy) = _split(self._floats, (NUM_MOTORS,) * 4 + (4, 3, 3, 3))
        self.quat_wxyz[0] = 1.0
        self.remote = np.zeros(remote.REMOTE_BYTES, dtype=np.uint8)
        self._remote_at = HEADER_BYTES + L.leaf("wireless_remote[0]").cdr_offset
        self._remote_view = self._s.u8[self._remote_at:self._remote_at + remote.REMOTE_BYTES]
        self._modes = np.array(_words(L, "motor_state[{}].mode", slots, 1), dtype=np.intp)
        self.motor_mode = np.ones(NUM_MOTORS, dtype=np.uint8)
        self._tick = _word(L, "tick", 4)
        self._mode_pr = _word(L, "mode_pr", 1)
        self._mode_machine = _word(L, "mode_machine", 1)

    def encode(self, tick: int, mode_machine: int, mode_pr: int = 0) -> memoryview:
        """The wire sample for the current arrays (a view of the internal buffer, valid until the next
        call), with ``tick`` (wrapped to 32 bits), ``mode_machine``, ``mode_pr`` and the CRC."""
        s = self._s
        s.f32.put(self._scatter, self._floats, mode="clip")
        s.u8.put(self._modes, self.motor_mode, mode="clip")
        np.copyto(self._remote_view, self.remote)
        s.u32[self._tick] = tick & 0xFFFFFFFF
        s.u8[self._mode_pr] = mode_pr
        s.u8[self._mode_machine] = mode_machine
        s.u32[s.crc_word] = s.crc.compute()
        return s.bytes
