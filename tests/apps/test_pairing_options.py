"""The simulator-pairing options are explicit and checked: refused where they do not apply, a rate out of
range exits 2 before anything connects, and each active option prints a loud warning (louder off lo)."""

from __future__ import annotations

from bat_deploy.apps.cli import main as bat_deploy
from bat_deploy.apps.pairing import warn_pairing


def test_pairing_options_are_refused_with_the_in_process_simulator(capsys, tmp_path):
    code = bat_deploy(["--sim", "mujoco", "--lowcmd-hz", "500", "--runs", str(tmp_path / "runs")])
    assert code == 2 and "apply to --robot g1" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_a_republish_rate_below_the_control_rate_exits_2_before_connecting(capsys, tmp_path):
    code = bat_deploy(["--robot", "g1", "--interface", "lo", "--domain", "97", "--lowcmd-hz", "20", "--runs",
                       str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2 and "--lowcmd-hz is 20; expected a rate from 50 to 1000 Hz" in err
    assert "G1 lowstate" not in err and not (tmp_path / "runs").exists()


def test_each_active_option_is_announced_and_louder_off_loopback():
    said: list[str] = []
    lines = warn_pairing({"lowstate_crc": False, "republish_hz": 500.0}, "eth0", said.append)
    assert len(lines) == 2 and all(line.startswith("WARNING:") for line in lines)
    assert "not lo: on the robot a corrupted sample would reach the policy" in lines[0]
    assert said.count("!" * 100) == 3
    assert warn_pairing({"lowstate_crc": True, "republish_hz": None}, "lo", said.append) == []
