"""Interop with a peer nobody here wrote: Unitree's C++ SDK (PyPI ``far-unitree-sdk``), in its own
process, on loopback (domain 0, multicast off, a port base private to this test run).

* lowstate we publish is read back by the SDK with identical values, and a corrupted CRC is rejected;
* lowcmd we publish is accepted by the SDK's CRC check (and a corrupted one rejected);
* lowstate and lowcmd the SDK writes are decoded by us identically, with valid CRCs, and we reject them
  once corrupted.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bat_deploy.backends.dds.codec import LowCmdDecoder, LowCmdEncoder, LowStateDecoder, LowStateEncoder
from bat_deploy.backends.dds.config import private_port_base
from bat_deploy.backends.dds.transport import RawReader, RawWriter, open_participant
from bat_deploy.backends.dds.unitree_hg import TOPIC_LOWCMD, TOPIC_LOWSTATE, LowCmd_, LowState_
from bat_deploy.core.state import RobotCommand, RobotState
from robot_configs.g1_29dof import G1_29DOF

pytest.importorskip("unitree_interface", reason="far-unitree-sdk (dev extra) provides the C++ SDK peer")

PEER = Path(__file__).with_name("dds_unitree_peer.py")
PORT_BASE = private_port_base()  # parallel runs never discover each other
N = G1_29DOF.num_joints


@pytest.fixture(scope="module")
def participant():
    return open_participant("lo", 0, PORT_BASE)


def start_peer(mode: str, seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(PEER), mode, str(PORT_BASE), str(seconds)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_until(predicate, timeout_s: float) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def f32(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def test_sdk_reads_our_lowstate_and_lowcmd_and_rejects_bad_crc(participant) -> None:
    state_w = RawWriter(participant, TOPIC_LOWSTATE, LowState_)
    cmd_w = RawWriter(participant, TOPIC_LOWCMD, LowCmd_)
    peer = start_peer("listen", 20.0)
    try:
        found = wait_until(lambda: state_w.matched_readers() and cmd_w.matched_readers(), 20.0)
        assert found, "the SDK's readers never matched"
        enc = LowStateEncoder()
        enc.q[:N] = np.linspace(-1.0, 1.0, N)
        enc.dq[:N] = np.linspace(2.0, -2.0, N)
        enc.tau_est[:N] = np.linspace(-20.0, 30.0, N)
        enc.quat_wxyz[:] = (0.8, 0.2, -0.4, 0.4)
        enc.gyro[:], enc.acc[:], enc.rpy[:] = (0.3, -0.6, 0.9), (0.5, -0.25, 9.75), (0.1, 0.2, -0.3)
        cmd = RobotCommand(N)
        cmd.q_target[:], cmd.dq_target[:] = np.linspace(0.5, -0.5, N), np.linspace(-0.1, 0.1, N)
        cmd.kp[:], cmd.kd[:] = np.linspace(20, 100, N), np.linspace(1, 3, N)
        cmd.tau_ff[:] = np.linspace(-2, 2, N)
        cmd.enable = True
        cmd_enc = LowCmdEncoder(G1_29DOF.motor_index)
        good_state = {"q": enc.q[:N].copy(), "dq": enc.dq[:N].copy(), "tau_est": enc.tau_est[:N].copy(),
                      "quat": enc.quat_wxyz.copy(), "omega": enc.gyro.copy(), "accel": enc.acc.copy(),
                      "rpy": enc.rpy.copy()}
        good_cmd = {"q": f32(cmd.q_target), "dq": f32(cmd.dq_target), "kp": f32(cmd.kp), "kd": f32(cmd.kd),
                    "tau": f32(cmd.tau_ff)}

        def publish(seconds: float, marker: float | None, corrupt: bool) -> None:
            if marker is not None:
                enc.q[0] = cmd.q_target[0] = marker
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                for writer, wire in ((state_w, bytearray(enc.encode(7, 5))),
                                     (cmd_w, bytearray(cmd_enc.encode(cmd, 0, 5)))):
                    if corrupt:
                        wire[-1] ^= 0x5A  # crc field
                    writer.write(wire)
                time.sleep(0.01)

        publish(0.8, None, corrupt=False)
        publish(0.5, 2.5, corrupt=True)
        publish(0.6, 3.5, corrupt=False)
    finally:
        peer.terminate()
        out, _ = peer.communicate(timeout=10)
    snaps = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    states = [s["state"] for s in snaps]
    cmds = [s["cmd"] for s in snaps]
    # Phase A arrived intact: every field identical (float32 on the wire).
    match = [s for s in states if s["mode_machine"] == 5 and f32(s["q"])[0] == good_state["q"][0]]
    assert match, f"SDK never reported our lowstate; its output:\n{out[-2000:]}"
    for key, expected in good_state.items():
        np.testing.assert_array_equal(f32(match[-1][key]), expected, err_msg=key)
    cmd_match = [c for c in cmds if f32(c["q"])[0] == good_cmd["q"][0]]
    assert cmd_match, f"SDK never accepted our lowcmd; its output:\n{out[-2000:]}"
    for key, expected in good_cmd.items():
        np.testing.assert_array_equal(f32(cmd_match[-1][key]), expected, err_msg=key)
    # Phase B (bad CRC) was rejected by the SDK, phase C accepted.
    assert not any(f32(s["q"])[0] == np.float32(2.5) for s in states), "SDK accepted a bad-CRC lowstate"
    assert not any(f32(c["q"])[0] == np.float32(2.5) for c in cmds), "SDK accepted a bad-CRC lowcmd"
    assert f32(states[-1]["q"])[0] == np.float32(3.5) and f32(cmds[-1]["q"])[0] == np.float32(3.5)
    assert "low_state CRC Error" in out and "low_cmd CRC Error" in out


def test_we_decode_what_the_sdk_writes_and_reject_bad_crc(participant) -> None:
    state_r = RawReader(participant, TOPIC_LOWSTATE, LowState_, depth=4)
    cmd_r = RawReader(participant, TOPIC_LOWCMD, LowCmd_, depth=4)
    peer = start_peer("talk", 20.0)
    try:
        assert peer.stdout is not None
        line = peer.stdout.readline()
        while line and not line.startswith("{"):
            line = peer.stdout.readline()
        sent = json.loads(line)
        got: dict[str, bytes] = {}

        echo = LowCmdDecoder()

        def poll() -> bool:
            for name, reader in (("state", state_r), ("cmd", cmd_r)):
                samples = reader.take()
                if samples:
                    got[name] = samples[-1]
            # The SDK echoes mode_machine once it has received a lowstate (its first commands carry 0).
            return len(got) == 2 and echo.decode(got["cmd"]) and echo.mode_machine != 0

        assert wait_until(poll, 20.0), f"no lowstate/lowcmd with an echoed mode_machine from the SDK: {got.keys()}"
    finally:
        peer.terminate()
        peer.communicate(timeout=10)
    dec = LowStateDecoder(G1_29DOF.motor_index)
    state = RobotState(N)
    assert dec.load(got["state"]) and dec.crc_ok(), "rejected the SDK's lowstate CRC"
    dec.decode_into(state)
    exp = sent["state"]
    np.testing.assert_array_equal(f32(state.q), f32(exp["q"]))
    np.testing.assert_array_equal(f32(state.dq), f32(exp["dq"]))
    np.testing.assert_array_equal(f32(state.tau_est), f32(exp["tau_est"]))
    np.testing.assert_array_equal(f32(state.imu_quat_wxyz), f32(exp["quat"]))
    np.testing.assert_array_equal(f32(state.gyro), f32(exp["omega"]))
    np.testing.assert_array_equal(f32(state.acc), f32(exp["accel"]))
    assert state.mode_machine == exp["mode_machine"]
    cmd = LowCmdDecoder()
    assert cmd.decode(got["cmd"]), "rejected the SDK's lowcmd (size, header or CRC)"
    for key in ("q", "dq", "kp", "kd", "tau"):
        np.testing.assert_array_equal(getattr(cmd, key)[:N], f32(sent["cmd"][key]), err_msg=key)
    assert cmd.mode_machine == exp["mode_machine"], "SDK did not echo mode_machine"
    assert (cmd.mode[:N] == 1).all()
    for raw, check in ((got["state"], lambda b: dec.load(b) and dec.crc_ok()), (got["cmd"], cmd.decode)):
        bad = bytearray(raw)
        bad[-3] ^= 0x01
        assert not check(bad)


def test_motion_switcher_rpc_talks_to_unitrees_service(participant) -> None:
    # The SDK's simulated MotionSwitcher service (its C++ RPC server): our Request_/Response_ types match
    # Unitree's, and CheckMode / ReleaseMode round-trip.
    from bat_deploy.backends.dds.motion_switcher import MotionSwitcherClient, release_builtin_controller

    peer = start_peer("switcher", 20.0)
    try:
        client = MotionSwitcherClient(participant, timeout_s=8.0)
        assert client.check_mode().name == ""
        assert client.release_mode() == 0
        said: list[str] = []
        assert release_builtin_controller(participant, said.append).name == ""
        assert said == ["motion_switcher: no built-in controller active; nothing to release"]
    finally:
        peer.terminate()
        peer.communicate(timeout=10)
