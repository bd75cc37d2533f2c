"""Keyboard control in the runtime's terminal (a real pseudo-terminal) and the operator-input merge rules."""

from __future__ import annotations

import os
import pty
import time

import numpy as np
import pytest

from bat_deploy.operators.inputs import KeyboardControl, OperatorInputs, TerminalKeys, parse_keys


def test_parse_keys_splits_arrows_and_characters() -> None:
    assert parse_keys("s\x1b[Aa \x1b[D") == ["s", "up", "a", " ", "left"]


def test_keys_typed_into_a_tty_become_requests() -> None:
    master, slave = pty.openpty()
    inputs = OperatorInputs()
    kb = KeyboardControl(inputs.source("keyboard", cmd_vel_timeout_s=None), tasks=("walk", "dance"))
    stream = os.fdopen(slave, "r", closefd=False)
    kb._terminal = TerminalKeys(kb.handle_key, stream)
    try:
        assert kb.start()
        os.write(master, b"s")
        deadline = time.monotonic() + 5.0
        req = inputs.poll()
        while not req.start and time.monotonic() < deadline:
            time.sleep(0.005)
            req = inputs.poll()
        assert req.start and not req.run
        os.write(master, b"\x1b[A\x1b[A\x1b[D2 ")
        while not inputs.estop_latched and time.monotonic() < deadline:
            time.sleep(0.005)
            req = inputs.poll()
        assert req.estop and req.estop_source == "keyboard"
        np.testing.assert_allclose(inputs.request.cmd_vel, [0.2, 0.0, 0.2])  # held: no timeout
    finally:
        kb.close()
        stream.close()
        os.close(master)
        os.close(slave)


def test_not_a_tty_means_no_keyboard(tmp_path) -> None:
    with open(tmp_path / "f", "w+") as f:
        assert TerminalKeys(lambda k: None, f).start() is False


def test_merge_rules_estop_wins_and_velocity_freshness() -> None:
    now = [0.0]
    inputs = OperatorInputs(clock=lambda: now[0])
    net = inputs.source("zenoh", cmd_vel_timeout_s=0.5)
    remote = inputs.source("remote", cmd_vel_timeout_s=0.1)
    net.estop()
    net.press("reset")  # same poll window as the e-stop: the e-stop wins
    req = inputs.poll()
    assert req.estop and not req.reset
    remote.press("reset")
    req = inputs.poll()
    assert req.reset and not req.estop
    net.set_cmd_vel(0.3, 0.0, 0.0)
    now[0] = 0.05
    remote.set_cmd_vel(0.0, 0.0, 0.0)  # a centred stick does not override a fresh network command
    assert inputs.poll().cmd_vel[0] == 0.3
    remote.set_cmd_vel(0.0, 0.2, 0.0)
    assert inputs.poll().cmd_vel.tolist() == [0.0, 0.2, 0.0]  # newest non-zero wins
    now[0] = 0.2
    assert inputs.poll().cmd_vel.tolist() == [0.3, 0.0, 0.0]  # remote stale after 0.1 s
    now[0] = 0.6
    assert not inputs.poll().cmd_vel.any()  # everything stale -> zero
    net.select_task("dance")
    assert inputs.poll().task == "dance" and inputs.poll().task is None
    with pytest.raises(ValueError, match="unknown operator command"):
        net.press("jump")


def test_poll_ors_into_the_runtime_request() -> None:
    from bat_deploy.operators.request import OperatorRequest as RuntimeRequest

    inputs = OperatorInputs()
    src = inputs.source("zenoh")
    out = RuntimeRequest()
    src.press("start")
    inputs.poll(None, 0, 0.0, out)
    assert out.start and not out.estop
    src.estop()
    out.clear()
    inputs.poll(None, 0, 0.0, out)
    inputs.poll(None, 0, 0.0, out)
    assert out.estop
