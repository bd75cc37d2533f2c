"""G1DdsBackend against a fake G1 on loopback DDS (our own encoder publishing rt/lowstate at 500 Hz):
what an operator would see — state arrives, commands carry the robot's mode_machine and a valid CRC,
and every wire fault makes ``read`` fail with a reason."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from bat_deploy.backends.dds.codec import LowCmdDecoder, LowCmdEncoder, LowStateEncoder
from bat_deploy.backends.dds.config import private_port_base
from bat_deploy.backends.dds.g1_backend import G1DdsBackend
from bat_deploy.backends.dds.transport import RawReader, RawWriter, close_participant, open_participant
from bat_deploy.backends.dds.unitree_hg import TOPIC_LOWCMD, TOPIC_LOWSTATE, LowCmd_, LowState_
from bat_deploy.core.backend import RobotBackend
from bat_deploy.core.errors import FaultError
from bat_deploy.core.state import RobotCommand, RobotState
from robot_configs.g1_29dof import G1_29DOF

PORT_BASE = private_port_base()  # parallel runs never discover each other
DOMAIN = 3
N = G1_29DOF.num_joints


class FakeG1:
    """Publishes rt/lowstate at ``rate_hz`` from a thread; records every rt/lowcmd it receives."""

    def __init__(self, rate_hz: float = 500.0, mode_machine: int = 5) -> None:
        self.participant = p = open_participant("lo", DOMAIN, PORT_BASE)
        self.writer = RawWriter(p, TOPIC_LOWSTATE, LowState_)
        self.cmd_reader = RawReader(p, TOPIC_LOWCMD, LowCmd_, depth=64)
        self.enc = LowStateEncoder()
        self.enc.q[:N] = np.linspace(-0.5, 0.5, N)
        self.enc.quat_wxyz[:] = (1.0, 0.0, 0.0, 0.0)
        self.mode_machine = mode_machine
        self.corrupt = False
        self.paused = False
        self.period = 1.0 / rate_hz
        self.tick = 0
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._halt.is_set():
            if not self.paused:
                self.tick += 1
                wire = bytearray(self.enc.encode(self.tick, self.mode_machine))
                if self.corrupt:
                    wire[-1] ^= 0xFF
                self.writer.write(wire)
            time.sleep(self.period)

    def commands(self) -> list[LowCmdDecoder]:
        out = []
        for raw in self.cmd_reader.take(64):
            dec = LowCmdDecoder()
            assert dec.decode(raw), "lowcmd with a bad CRC or layout"
            out.append(dec)
        return out

    def stop(self) -> None:
        self._halt.set()
        self._thread.join()
        close_participant(self.participant)


@pytest.fixture
def robot():
    fake = FakeG1()
    yield fake
    fake.stop()


def backend(**kw) -> G1DdsBackend:
    kw.setdefault("connect_timeout_s", 3.0)
    kw.setdefault("builtin_check_s", None)  # the fake robot runs no motion_switcher service
    # these tests write a command and then look at it for longer than the loop watchdog's 0.1 s: no watchdog
    return G1DdsBackend("lo", DOMAIN, G1_29DOF, port_base=PORT_BASE, log=lambda msg: None,
                        **{"stall_s": 0.0, **kw})


def read_until(be: G1DdsBackend, state: RobotState, want: bool, timeout_s: float = 1.0) -> float:
    """Poll ``read`` until it returns ``want``; the seconds it took."""
    t0 = time.perf_counter()
    while be.read(state) != want:
        assert time.perf_counter() - t0 < timeout_s, f"read never returned {want}: {be.fault!r}"
        time.sleep(0.002)
    return time.perf_counter() - t0


def test_is_a_robot_backend() -> None:
    assert isinstance(backend(), RobotBackend)


def test_reads_state_and_writes_crc_valid_commands(robot: FakeG1) -> None:
    be = backend()
    be.connect()
    try:
        state = RobotState(N)
        assert be.read(state) and be.fault == ""
        np.testing.assert_array_equal(state.q, np.float32(robot.enc.q[:N]))
        assert state.mode_machine == be.mode_machine == 5
        assert 0 <= be.clock.now() - state.stamp_s < 0.05
        cmd = RobotCommand(N)
        cmd.q_target[:], cmd.kp[:], cmd.kd[:], cmd.enable = 0.25, 40.0, 2.0, True
        be.write(cmd)  # inactive: nothing may reach the robot
        time.sleep(0.1)
        assert robot.commands() == []
        be.activate()
        be.write(cmd)
        time.sleep(0.1)
        got = robot.commands()
        assert len(got) == 1
        c = got[0]
        assert c.mode_machine == 5 and c.mode_pr == 0
        assert (c.mode[:N] == 1).all() and (c.q[:N] == np.float32(0.25)).all() and (c.kp[:N] == 40).all()
    finally:
        be.close()
    damp = robot.commands()[-1]
    assert (damp.kp[:N] == 0).all() and (damp.kd[:N] == G1_29DOF.damp_kd).all(), "close() must damp"
    # at the measured position, clamped to the joint table (no command leaves the robot's ranges)
    measured = np.float32(robot.enc.q[:N])[G1_29DOF.motor_index]
    expected = np.clip(measured, G1_29DOF.pos_lower, G1_29DOF.pos_upper)
    np.testing.assert_allclose(damp.q[:N][G1_29DOF.motor_index], expected, atol=1e-6)


def test_stale_state_is_reported_within_the_bound(robot: FakeG1) -> None:
    be = backend(max_age_s=0.05)
    be.connect()
    try:
        state = RobotState(N)
        read_until(be, state, True)
        robot.paused = True
        took = read_until(be, state, False)
        assert took < 0.05 + 0.1, f"stale state detected after {took:.3f} s"  # bound + scheduling slack
        assert "old" in be.fault and "bound 50 ms" in be.fault
        robot.paused = False
        read_until(be, state, True)
    finally:
        be.close()


def test_bad_crc_burst_fails_reads_and_recovers(robot: FakeG1) -> None:
    be = backend(bad_crc_limit=10, max_age_s=1.0)
    be.connect()
    try:
        state = RobotState(N)
        robot.corrupt = True
        read_until(be, state, False)
        assert "failed their CRC" in be.fault and be.bad_crc_total >= 10
        robot.corrupt = False
        read_until(be, state, True)
    finally:
        be.close()


def test_mode_machine_change_is_latched(robot: FakeG1) -> None:
    be = backend()
    be.connect()
    try:
        state = RobotState(N)
        read_until(be, state, True)
        robot.mode_machine = 6
        read_until(be, state, False)
        assert be.fault == "robot mode_machine changed from 5 to 6 mid-run"
        robot.mode_machine = 5
        time.sleep(0.05)
        assert not be.read(state), "a mode_machine change must stay latched"
        be.activate()
        be.write(RobotCommand(N))
        time.sleep(0.1)
        assert robot.commands()[-1].mode_machine == 5  # echo follows the robot
    finally:
        be.close()


def test_refuses_when_someone_else_publishes_lowcmd(robot: FakeG1) -> None:
    other_participant = open_participant("lo", DOMAIN, PORT_BASE)
    other = RawWriter(other_participant, TOPIC_LOWCMD, LowCmd_)
    other.write(LowCmdEncoder(G1_29DOF.motor_index).encode(RobotCommand(N), 0, 5))
    be = backend()
    try:
        with pytest.raises(FaultError, match="another process is already publishing rt/lowcmd"):
            be.connect()
    finally:
        close_participant(other_participant)


def test_no_lowstate_is_a_clear_fault() -> None:
    be = G1DdsBackend("lo", DOMAIN + 1, G1_29DOF, port_base=PORT_BASE, connect_timeout_s=0.3,
                      log=lambda msg: None)
    with pytest.raises(FaultError, match=r"no valid rt/lowstate on interface 'lo', domain 4"):
        be.connect()


def test_republisher_sends_at_its_rate(robot: FakeG1) -> None:
    be = backend(republish_hz=500.0)
    be.connect()
    try:
        be.activate()
        cmd = RobotCommand(N)
        cmd.enable, cmd.kd[:] = True, 1.5
        be.write(cmd)
        robot.commands()
        time.sleep(0.2)
        got = robot.commands()
        assert len(got) >= 40, f"{len(got)} lowcmd in 0.2 s at 500 Hz"
        assert all((c.kd[:N] == np.float32(1.5)).all() for c in got)
    finally:
        be.close()
