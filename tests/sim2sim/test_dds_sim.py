"""bat-sim: the MuJoCo G1 that speaks the G1's DDS topics, and the runtime driving it over loopback DDS
exactly as it drives the robot (G1DdsBackend + the simulated wireless remote)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bat_deploy.apps.check import check_main
from bat_deploy.backends.dds.codec import LowCmdEncoder, LowStateDecoder
from bat_deploy.backends.dds.config import private_port_base
from bat_deploy.backends.dds.g1_backend import G1DdsBackend
from bat_deploy.backends.dds.transport import RawReader, RawWriter, close_participant, open_participant
from bat_deploy.backends.dds.unitree_hg import TOPIC_LOWCMD, TOPIC_LOWSTATE, LowCmd_, LowState_
from bat_deploy.core.errors import ConfigError, FaultError
from bat_deploy.core.state import RobotCommand, RobotState
from bat_deploy.io.recording.reader import read_run
from bat_deploy.operators.remote import Key, RemoteOperator
from robot_configs import G1_29DOF
from sim2sim.dds_sim import (
    DdsSimulator,
    StickHold,
    main,
    parse_fault_script,
    parse_remote_script,
    parse_stick_script,
)

PORT_BASE = private_port_base()  # parallel runs never discover each other
ROOT = Path(__file__).resolve().parents[2]
N = G1_29DOF.num_joints


def test_remote_script_parses_and_names_bad_items() -> None:
    presses = parse_remote_script("start@2, A@5.5,L1+R1@9")
    assert [(p.keys, p.at_s) for p in presses] == [(int(Key.START), 2.0), (int(Key.A), 5.5),
                                                   (int(Key.L1 | Key.R1), 9.0)]
    with pytest.raises(ConfigError, match=r"--remote-script.*'start2'"):
        parse_remote_script("start2")
    with pytest.raises(ConfigError, match=r"--remote-script.*unknown remote button 'Z'"):
        parse_remote_script("Z@1")


def test_fault_script_parses_and_names_bad_items() -> None:
    f = parse_fault_script("silence@8+1,badcrc@9,mode_machine@10=6")
    assert [(x.kind, x.at_s, x.duration_s, x.value) for x in f] == [
        ("silence", 8.0, 1.0, 0), ("badcrc", 9.0, float("inf"), 0), ("mode_machine", 10.0, float("inf"), 6)]
    assert f[0].active(8.5) and not f[0].active(9.0)
    with pytest.raises(ConfigError, match="--fault-script"):
        parse_fault_script("mode_machine@3")


def test_cli_rejects_bad_rates(capsys) -> None:
    assert main(["--physics-hz", "100"]) == 2
    assert "--physics-hz" in capsys.readouterr().err


class SimThread:
    """A DdsSimulator running on a thread of this process (domain ``domain``)."""

    def __init__(self, domain: int, duration_s: float, **kw) -> None:
        self.sim = DdsSimulator("lo", domain, port_base=PORT_BASE, log=lambda msg: None, **kw)
        self.thread = threading.Thread(target=self.sim.run, args=(duration_s,), daemon=True)
        self.thread.start()

    def join(self) -> None:
        self.thread.join(timeout=30)
        self.sim.close()


def test_publishes_lowstate_with_valid_crc_remote_and_ms_tick() -> None:
    p = open_participant("lo", 21, PORT_BASE)
    reader = RawReader(p, TOPIC_LOWSTATE, LowState_, depth=256)
    sim = SimThread(21, 1.5, presses=parse_remote_script("start@0.5"), mode_machine=6)
    dec, state = LowStateDecoder(G1_29DOF.motor_index), RobotState(N)
    got, bad, keys = 0, 0, set()
    running = True
    while running:
        running = sim.thread.is_alive()
        time.sleep(0.05)
        for raw in reader.take():
            got += 1
            if not (dec.load(raw) and dec.crc_ok()):
                bad += 1
                continue
            dec.decode_into(state)
            keys.add(state.remote.keys)
    sim.join()
    close_participant(p)
    assert sim.sim.counters.published == round(1.5 * 500) + 1  # 500 Hz of simulated time, plus t = 0
    assert bad == 0 and got >= 0.9 * sim.sim.counters.published
    assert keys == {0, int(Key.START)} and state.mode_machine == 6
    assert state.tick == 1500  # milliseconds of simulated time
    assert state.is_finite() and state.imu_quat_wxyz[0] != 0.0


def test_applies_commands_like_the_robot_and_ignores_bad_ones() -> None:
    sim = SimThread(22, 4.0, elastic_band=True)
    be = G1DdsBackend("lo", 22, G1_29DOF, port_base=PORT_BASE, log=lambda msg: None)
    be.connect()
    state = RobotState(N)
    try:
        be.activate()
        cmd = RobotCommand(N)
        cmd.enable = True
        cmd.q_target[:], cmd.kp[:], cmd.kd[:] = G1_29DOF.default_pose, G1_29DOF.kp * 4, G1_29DOF.kd * 2
        elbow = G1_29DOF.index("left_elbow_joint")
        cmd.q_target[elbow] = 1.2
        # Commands the robot must ignore: a wrong mode_machine and a bad CRC (sent alongside).
        rogue = RawWriter(be._participant, TOPIC_LOWCMD, LowCmd_)
        wrong = RobotCommand(N)
        wrong.enable, wrong.kp[:], wrong.q_target[elbow] = True, 50.0, -1.0
        enc = LowCmdEncoder(G1_29DOF.motor_index)
        for _ in range(3):
            rogue.write(enc.encode(wrong, 0, 9))
            time.sleep(0.05)
        bad = bytearray(enc.encode(wrong, 0, 5))
        bad[-1] ^= 1
        rogue.write(bad)
        time.sleep(0.1)
        rogue.close()
        t_end = time.perf_counter() + 1.5
        while time.perf_counter() < t_end:
            assert be.read(state), be.fault
            be.write(cmd)
            time.sleep(0.02)
    finally:
        be.close()
        sim.join()
    c = sim.sim.counters
    assert c.wrong_mode_machine >= 1 and c.bad_crc_commands >= 1
    assert abs(state.q[elbow] - 1.2) < 0.15, f"elbow at {state.q[elbow]:.2f} rad for a 1.2 rad target"


# ---------------------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def bundle():
    from bat_deploy.config.bundle import load_bundle

    return load_bundle()


def run_over_dds(bundle, tmp_path: Path, domain: int, segments: list, remote: str, faults: str = "",
                 max_s: float = 20.0):
    """bat-sim in its own process + the runtime on G1DdsBackend, started by the simulated remote."""
    from bat_deploy.config.tasks import parse_task
    from bat_deploy.io.trace import TraceSink
    from bat_deploy.runtime.loop import RunConfig, Runtime
    from bat_deploy.switching.modes import make_mode

    summary = tmp_path / f"sim{domain}.json"
    sim = subprocess.Popen([sys.executable, "-m", "sim2sim.dds_sim", "--domain", str(domain), "--port-base",
                            str(PORT_BASE), "--elastic-band", "--remote-script", remote, "--fault-script", faults,
                            "--duration", str(max_s + 10), "--summary-json", str(summary)], cwd=ROOT)
    try:
        task = parse_task({"name": "dds-e2e", "segments": segments}, "<test>", bundle.control_dt)
        be = G1DdsBackend("lo", domain, bundle.robot, port_base=PORT_BASE, connect_timeout_s=15.0,
                          log=lambda msg: None)
        trace = TraceSink(N, int(max_s / bundle.control_dt) + 100)
        rt = Runtime(be, bundle, task, mode=make_mode("schedule"), operators=[RemoteOperator()], sinks=[trace],
                     config=RunConfig(max_s=max_s))
        rt.run()
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    return rt, be, trace.rows[:trace.n], json.loads(summary.read_text())


def test_runtime_drives_bat_sim_through_ramp_hold_run(bundle, tmp_path) -> None:
    rt, _, rows, sim = run_over_dds(bundle, tmp_path, 23, [{"kind": "stand", "duration_s": 1.5},
                                                          {"kind": "walk", "duration_s": 3.0, "vx": 0.4}],
                                     remote="start@1,A@4.5")
    assert [(a, b, why) for _, a, b, why in rt.sm.transitions] == [
        ("PASSIVE", "RAMP", "start"), ("RAMP", "HOLD", "ramp done"), ("HOLD", "RUN", "run")]
    assert rt.stop_reason == "task complete"
    assert sim["bad_crc_commands"] == 0 and sim["wrong_mode_machine"] == 0 and sim["commands"] > 200
    assert sim["min_base_height_controlled_m"] > 0.6, "the robot fell"
    assert sim["final_base_pos_w"][0] > 0.5, f"walked to x = {sim['final_base_pos_w'][0]:.2f} m"
    assert set(rows["segment"][rows["mode"] == 3]) - {-1} == {0, 1}  # -1: standing on after the task


@pytest.mark.parametrize(("fault", "why"), [
    ("silence@2.5", "old"),
    ("badcrc@2.5", "failed their CRC"),
    ("mode_machine@2.5=6", "mode_machine changed from 5 to 6"),
])
def test_wire_faults_damp_within_the_watchdog_bound(bundle, tmp_path, fault, why) -> None:
    rt, be, rows, _ = run_over_dds(bundle, tmp_path, 24, [{"kind": "stand", "duration_s": 30}],
                                   remote="start@0.5,start@1.5", faults=fault, max_s=8.0)  # 2nd: a late runtime
    assert rt.stop_reason.startswith("DAMP"), (rt.stop_reason, be.fault, rt.sm.transitions)
    assert why in be.fault, (be.fault, rt.stop_reason)
    damp_t = next(t for t, _, b, _ in rt.sm.transitions if b == "DAMP")
    ticks = rows["robot_tick"]  # simulated ms of the sample read that tick (unchanged when stale)
    last_good = rows["t"][ticks == ticks[ticks < 2500].max()].min()  # when the last good sample came in
    assert damp_t > last_good
    # freshness bound + the stale ticks the state machine waits + two ticks of phase and scheduling slack
    # (+ the ticks the loop missed, if the machine was overloaded)
    bound = be.max_age_s + (rt.cfg.safety.max_stale_ticks + 2 + rt.overruns) * bundle.control_dt + 0.05
    assert damp_t - last_good <= bound, f"damped {damp_t - last_good:.3f} s after the fault (bound {bound})"


def test_release_sport_mode_frees_the_motors() -> None:
    # bat-sim --sport-mode: the built-in controller owns the motors (lowcmd ignored) until released.
    sim = SimThread(25, 3.0, sport_mode=True)
    said: list[str] = []
    be = G1DdsBackend("lo", 25, G1_29DOF, port_base=PORT_BASE, release_sport_mode=True, log=said.append)
    try:
        be.connect()
        be.activate()
        state, cmd = RobotState(N), RobotCommand(N)
        cmd.enable, cmd.kd[:] = True, 1.0
        for _ in range(20):
            be.read(state)
            be.write(cmd)
            time.sleep(0.02)
    finally:
        be.close()
        sim.join()
    assert any("built-in controller 'ai'" in m and "releasing" in m for m in said)
    assert any(m.startswith("motion_switcher: released") for m in said)
    c = sim.sim.counters
    assert c.ignored_in_sport_mode == 0 and c.commands >= 15


def test_terminal_keys_press_remote_buttons() -> None:
    sim = DdsSimulator("lo", 26, port_base=PORT_BASE, elastic_band=True, log=lambda msg: None)
    try:
        sim.on_terminal_key("s")
        assert sim._keys_at(sim.physics.time_s + 0.1) == int(Key.START)
        assert sim._keys_at(sim.physics.time_s + 0.3) == 0  # a press is held 0.2 s
        sim.physics.step(round(0.3 / sim.physics.dt))
        sim.on_terminal_key("e")
        assert sim._keys_at(sim.physics.time_s) == int(Key.L1 | Key.R1)
        sim.on_terminal_key("up")
        assert sim._sticks[1] == 0.25  # ly
        sim.on_terminal_key("b")
        assert sim._band is None
    finally:
        sim.close()


def _robot_against_bat_sim(tmp_path: Path, domain: int, remote_script: str, *cli: str,
                           sim_args: tuple[str, ...] = ()) -> dict:
    """``bat-deploy --robot g1 --interface lo`` (extra ``cli`` arguments) against ``bat-sim`` (extra
    ``sim_args``) with a gantry and ``remote_script``; returns bat-sim's ground truth. The robot run must
    exit 0; its stderr is left in ``tmp_path / "robot.stderr"``."""
    sim_json = tmp_path / "sim.json"
    sim = subprocess.Popen([sys.executable, "-m", "sim2sim.dds_sim", "--domain", str(domain), "--elastic-band",
                            "--remote-script", remote_script, "--duration", "40", "--summary-json", str(sim_json),
                            *sim_args], cwd=ROOT)
    try:
        robot = subprocess.run([sys.executable, "-m", "bat_deploy.apps.cli", "--robot", "g1", "--interface", "lo",
                                "--domain", str(domain), "--summary", str(tmp_path / "robot.json"), *cli],
                               cwd=ROOT, capture_output=True, text=True, timeout=90)
    finally:
        sim.terminate()
        sim.wait(timeout=20)
    (tmp_path / "robot.stderr").write_text(robot.stderr)
    assert robot.returncode == 0, robot.stderr[-3000:]
    return json.loads(sim_json.read_text())


def test_cli_robot_g1_on_lo_matches_sim_mujoco(tmp_path) -> None:
    """``bat-deploy --robot g1 --interface lo`` against ``bat-sim``, started by the simulated remote, has
    the same per-segment success as ``bat-deploy --sim mujoco`` on the same task."""
    task = tmp_path / "task.yaml"
    task.write_text("name: dds-cli\nsegments:\n  - {kind: stand, duration_s: 1.5}\n"
                    "  - {kind: walk, duration_s: 2.5, vx: 0.4}\n")
    domain = 100 + os.getpid() % 100  # default port base (the CLI's): keep parallel runs apart by domain
    common = ["--task", str(task), "--runs", str(tmp_path / "runs"), "--quiet", "--no-record"]
    # the robot stands on after its task until the operator's select (DAMP), and a second select exits
    ground_truth = _robot_against_bat_sim(tmp_path, domain, "start@1,A@4.5,select@10.5,select@11.5", *common)
    mujoco = subprocess.run([sys.executable, "-m", "bat_deploy.apps.cli", "--sim", "mujoco", "--summary",
                             str(tmp_path / "mujoco.json"), *common], cwd=ROOT, capture_output=True, text=True,
                            timeout=90)
    assert mujoco.returncode == 0, mujoco.stderr[-3000:]
    over_dds = json.loads((tmp_path / "robot.json").read_text())
    in_proc = json.loads((tmp_path / "mujoco.json").read_text())
    assert over_dds["backend"] == f"g1-dds (lo, domain {domain})"
    assert over_dds["stop_reason"] == "task complete, then operator exit in DAMP (operator_stop)"
    assert [s["success"] for s in over_dds["segments"]] == [s["success"] for s in in_proc["segments"]]
    assert all(s["success"] for s in over_dds["segments"])
    assert ground_truth["min_base_height_controlled_m"] > 0.6 and ground_truth["final_base_pos_w"][0] > 0.5


def test_remote_stick_walks_the_robot_over_dds(tmp_path) -> None:
    """The operator's left stick on the (simulated) G1 remote walks the robot through ``bat-deploy --robot
    g1 --interface lo``: the task only stands; the stick held forward for 4 s moves the pelvis forward."""
    assert parse_stick_script("start@1,ly=0.5@6+3") == [StickHold(1, 0.5, 6.0, 3.0)]
    with pytest.raises(ConfigError, match="AXIS=VALUE@SECONDS"):
        parse_stick_script("lz=0.5@6+3")
    task = tmp_path / "task.yaml"
    task.write_text("name: stick\nsegments:\n  - {kind: stand, duration_s: 9}\n")
    ground_truth = _robot_against_bat_sim(tmp_path, 100 + (os.getpid() + 37) % 100,
                                          "start@1,A@4.5,ly=1@6+4,select@15,select@16",
                                          "--task", str(task), "--runs", str(tmp_path / "runs"), "--quiet")
    assert ground_truth["final_base_pos_w"][0] > 1.0  # ~4 s at up to 0.6 m/s, from a stand-only task
    assert ground_truth["min_base_height_controlled_m"] > 0.6
    ticks = read_run(next((tmp_path / "runs").glob("*/run.mcap"))).ticks
    assert ticks["cmd_vel"][:, 0].max() > 0.55 and ticks["cmd_vel"][-1, 0] == 0.0


def test_link_check_reports_a_healthy_link_and_publishes_nothing(capsys) -> None:
    """``bat-deploy check --interface lo`` against bat-sim (robot in its gantry): the pre-flight rows are all
    OK (the remote is pressed during the check), and the robot never received a command."""
    sim = SimThread(27, 4.0, presses=parse_remote_script("start@1.5"), elastic_band=True)  # hung in a gantry
    try:
        code = check_main(None, "g1", interface="lo", domain=27, link_s=1.5, port_base=PORT_BASE)
    finally:
        sim.join()
    out = capsys.readouterr().out
    assert code == 0, out
    for row in ("lowstate rate", "CRC", "mode_machine", "robot tick", "joint readings", "IMU", "wireless remote"):
        assert row in out
    assert "bundle and link OK" in out and "0 warning(s)" in out
    assert sim.sim.counters.commands == 0


def test_link_check_without_a_robot_names_the_problem(capsys) -> None:
    code = check_main(None, "g1", interface="lo", domain=28, link_s=0.5, port_base=PORT_BASE)
    out = capsys.readouterr().out
    assert code == 1
    assert "no valid rt/lowstate" in out and "domain 28" in out


def test_refuses_to_start_while_the_builtin_controller_owns_the_motors(capsys) -> None:
    """Without --release-sport-mode, an active built-in controller is a clear refusal (nothing published),
    and the link check says so."""
    sim = SimThread(29, 4.0, sport_mode=True)
    try:
        be = G1DdsBackend("lo", 29, G1_29DOF, port_base=PORT_BASE, log=lambda msg: None)
        with pytest.raises(FaultError, match=r"built-in controller 'ai' is active.*--release-sport-mode"):
            be.connect()
        code = check_main(None, "g1", interface="lo", domain=29, link_s=0.5, port_base=PORT_BASE)
    finally:
        sim.join()
    assert code == 1 and "'ai' controller is active" in capsys.readouterr().out
    assert sim.sim.counters.commands == 0


# ------------------------------------------------------------------- pairing with Unitree's simulators
def test_link_check_explains_a_unitree_python_simulator_and_names_what_to_pass(capsys) -> None:
    """Against what unitree_mujoco's Python simulator sends (crc 0, tick 0, mode_machine 0), ``bat-deploy check``
    fails naming ``--lowstate-crc off``; with it, the three findings are warnings that say why."""
    sim = SimThread(41, 6.0, wire="unitree-python")
    try:
        code = check_main(None, "g1", interface="lo", domain=41, link_s=0.5, port_base=PORT_BASE)
        out = " ".join(capsys.readouterr().out.split())
        assert code == 1 and "carry crc = 0" in out and "pass --lowstate-crc off" in out
        code = check_main(None, "g1", interface="lo", domain=41, link_s=1.0, port_base=PORT_BASE, lowstate_crc=False)
        out = " ".join(capsys.readouterr().out.split())
    finally:
        sim.sim.stop()
        sim.join()
    assert code == 0, out
    assert "not checked (--lowstate-crc off)" in out
    assert "stays 0: a simulator that does not count ticks" in out
    assert "0, but 29-DoF G1 units report 5 or 6" in out and "nothing to pass" in out


def test_robot_drives_a_held_torque_simulator_with_the_pairing_options(tmp_path) -> None:
    """``--lowstate-crc off --lowcmd-hz 500`` against bat-sim speaking like unitree_mujoco's Python simulator
    (no CRC, PD torque held between commands): loud warnings, commands arrive at ~500 Hz, the robot ramps,
    holds and walks without falling."""
    task = tmp_path / "task.yaml"
    task.write_text("name: unitree\nsegments:\n  - {kind: stand, duration_s: 1.5}\n"
                    "  - {kind: walk, duration_s: 2.5, vx: 0.4}\n")
    domain = 100 + (os.getpid() + 53) % 100
    truth = _robot_against_bat_sim(tmp_path, domain, "start@1,A@4.5,select@10.5,select@11.5", "--task", str(task),
                                   "--runs",
                                   str(tmp_path / "runs"), "--quiet", "--no-record", "--lowstate-crc", "off",
                                   "--lowcmd-hz", "500", sim_args=("--wire", "unitree-python"))
    err = (tmp_path / "robot.stderr").read_text()
    assert "WARNING: --lowstate-crc off" in err and "WARNING: --lowcmd-hz 500" in err
    summary = json.loads((tmp_path / "robot.json").read_text())
    assert summary["stop_reason"].startswith("task complete") and all(s["success"] for s in summary["segments"])
    assert truth["bad_crc_commands"] == 0 and truth["commands"] > 150 * 8.5  # ~8.5 s of 500 Hz (50 Hz: ~425)
    assert truth["min_base_height_controlled_m"] > 0.6 and truth["final_base_pos_w"][0] > 0.5


def test_without_the_option_a_crc_less_simulator_is_refused_naming_it(tmp_path) -> None:
    sim = SimThread(42, 8.0, wire="unitree-python")
    be = G1DdsBackend("lo", 42, G1_29DOF, port_base=PORT_BASE, connect_timeout_s=1.0, log=lambda msg: None,
                      builtin_check_s=None)
    try:
        with pytest.raises(FaultError, match=r"crc = 0.*pass --lowstate-crc off"):
            be.connect()
    finally:
        be.close()
        sim.sim.stop()
        sim.join()


def test_bat_sim_honours_mode_pr_like_the_robot() -> None:
    """A command flagged AB (mode_pr 1) drives the ankle motors A/B: a pitch-only target in PR mode becomes
    pitch and roll in AB mode; lowstate reports the mode of the applied command."""
    from sim2sim.dds_sim import MODE_AB, ab_to_pr

    cmd = RobotCommand(N)
    lp, lr = G1_29DOF.index("left_ankle_pitch_joint"), G1_29DOF.index("left_ankle_roll_joint")
    cmd.q_target[lp], cmd.q_target[lr], cmd.kp[lp], cmd.kp[lr], cmd.tau_ff[lp] = 0.2, 0.0, 20.0, 20.0, 1.0
    ab_to_pr(cmd, [(lp, lr)])
    assert (cmd.q_target[lp], cmd.q_target[lr]) == pytest.approx((0.1, 0.1))
    assert (cmd.kp[lp], cmd.kp[lr], cmd.tau_ff[lp], cmd.tau_ff[lr]) == pytest.approx((40.0, 40.0, 1.0, 1.0))

    sim = SimThread(43, 4.0, elastic_band=True)
    be = G1DdsBackend("lo", 43, G1_29DOF, port_base=PORT_BASE, log=lambda msg: None, mode_pr=MODE_AB)
    state, dec = RobotState(N), LowStateDecoder(G1_29DOF.motor_index)
    try:
        be.connect()
        be.activate()
        hold = RobotCommand(N)
        hold.enable = True
        hold.q_target[:], hold.kp[:], hold.kd[:] = G1_29DOF.default_pose, G1_29DOF.kp * 2, G1_29DOF.kd * 2
        hold.q_target[lp], hold.q_target[lr] = 0.2, 0.0  # meant as PR, sent as AB
        t_end = time.perf_counter() + 1.5
        while time.perf_counter() < t_end:
            assert be.read(state), be.fault
            be.write(hold)
            time.sleep(0.02)
        dec.load(be._inbox.latest[0])
    finally:
        be.close()
        sim.join()
    assert sim.sim.counters.ab_mode_commands > 10 and dec.mode_pr == MODE_AB
    assert abs(state.q[lr] - 0.1) < 0.05, f"ankle roll at {state.q[lr]:.2f} rad: the AB command moved it"


def test_two_lowstate_sources_on_one_domain_are_refused_naming_domain() -> None:
    sim = SimThread(44, 6.0)
    try:
        with pytest.raises(ConfigError, match=r"--domain.*other process.*publish rt/lowstate"):
            DdsSimulator("lo", 44, port_base=PORT_BASE, log=lambda msg: None)
        p = open_participant("lo", 44, PORT_BASE)  # a second simulator that did not check
        other = RawWriter(p, TOPIC_LOWSTATE, LowState_)
        be = G1DdsBackend("lo", 44, G1_29DOF, port_base=PORT_BASE, log=lambda msg: None, builtin_check_s=None)
        try:
            with pytest.raises(FaultError, match=r"2 processes publish rt/lowstate.*--domain N"):
                be.connect()
        finally:
            be.close()
            other.close()
            close_participant(p)
    finally:
        sim.sim.stop()
        sim.join()
