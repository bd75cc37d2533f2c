"""The fault matrix over loopback DDS against ``bat-sim`` (docs/fault-matrix.md): each injected condition
ends in its safe outcome, and a lowcmd spy (its own DDS participant, reading ``rt/lowcmd`` like the robot's
motor drivers) checks that no command on the wire ever carried a non-finite field, a gain above the caps or
a position target outside the joint table, and measures how long after the injection damping was on the
wire. The figures are printed as ``[fault-matrix] <row>: <ms>``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bat_deploy.backends.dds.codec import LowCmdDecoder, LowStateDecoder
from bat_deploy.backends.dds.config import DEFAULT_PORT_BASE, private_port_base
from bat_deploy.backends.dds.g1_backend import G1DdsBackend
from bat_deploy.backends.dds.transport import RawReader, RawWriter, close_participant, open_participant
from bat_deploy.backends.dds.unitree_hg import TOPIC_LOWCMD, TOPIC_LOWSTATE, LowCmd_, LowState_
from bat_deploy.core.enums import Mode
from bat_deploy.core.state import RobotState
from bat_deploy.io.recording.reader import read_run
from bat_deploy.io.telemetry.client import TelemetryClient
from bat_deploy.io.telemetry.config import free_loopback_endpoint
from bat_deploy.operators.remote import RemoteOperator
from robot_configs import G1_29DOF

PORT_BASE = private_port_base()
ROOT = Path(__file__).resolve().parents[2]
J = G1_29DOF
SLOTS = np.asarray(J.motor_index, dtype=np.intp)
# float32 on the wire: a target clamped to a limit may round past it by ~1e-7 rad
TOL = 1e-5


class WireSpy:
    """Every ``rt/lowcmd`` and ``rt/lowstate`` sample on a domain, with its receive time (perf_counter, to
    the 2 ms polling period). It polls from a thread of its own instead of a DDS listener: in the runtime's
    process a listener would deadlock the loop's writes (CycloneDDS delivers a local sample inside
    ``write``, which holds the GIL, and waits for a listener that waits for the GIL)."""

    def __init__(self, domain: int, port_base: int) -> None:
        self.participant = open_participant("lo", domain, port_base)
        self.commands: list[tuple[float, bool, bool, str]] = []  # (t, enabled, damping, problem or "")
        self.first_odd_state_s: float | None = None  # first lowstate that is not a healthy robot's
        self._cmd = LowCmdDecoder()
        self._state_dec = LowStateDecoder(J.motor_index)
        self._state = RobotState(J.num_joints)
        self._last_tick = -1
        self.cmd_reader = RawReader(self.participant, TOPIC_LOWCMD, LowCmd_, depth=64)
        self.state_reader = RawReader(self.participant, TOPIC_LOWSTATE, LowState_, depth=64)
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="wire-spy", daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while not self._halt.wait(0.002):
            self._on_cmd()
            self._on_state()

    def _on_cmd(self) -> None:
        for raw in self.cmd_reader.take():
            t, d = time.perf_counter(), self._cmd
            if not d.decode(raw):
                self.commands.append((t, False, False, "bad CRC"))
                continue
            enabled = d.mode[SLOTS] == 1
            q, kp, kd = d.q[SLOTS].astype(float), d.kp[SLOTS].astype(float), d.kd[SLOTS].astype(float)
            problem = ""
            if not all(np.isfinite(a).all() for a in (d.q, d.dq, d.kp, d.kd, d.tau)):
                problem = "non-finite field"
            elif kp.max() > 500.0 + TOL or kd.max() > 50.0 + TOL or kp.min() < 0 or kd.min() < 0:
                problem = f"gain out of bounds (kp {kp.max():g}, kd {kd.max():g})"
            elif enabled.any() and ((q < J.pos_lower - TOL) | (q > J.pos_upper + TOL))[enabled].any():
                k = int(np.argmax(((q < J.pos_lower - TOL) | (q > J.pos_upper + TOL)) & enabled))
                problem = f"position target outside the joint table ({J.names[k]} at {q[k]:.3f} rad)"
            damping = bool(enabled.all() and kp.max() == 0.0 and kd.min() > 0.0)
            self.commands.append((t, bool(enabled.any()), damping, problem))

    def _on_state(self) -> None:
        for raw in self.state_reader.take():
            t, d = time.perf_counter(), self._state_dec
            odd = not (d.load(raw) and d.crc_ok())
            if not odd:
                d.decode_into(self._state)
                odd = not self._state.is_finite() or d.tick <= self._last_tick or abs(self._state.q).max() > 10
                self._last_tick = max(self._last_tick, d.tick)
            if odd and self.first_odd_state_s is None:
                self.first_odd_state_s = t

    def first_damping_after(self, t0: float) -> float | None:
        """Seconds from ``t0`` to the first damping command on the wire after it (None: none)."""
        return next((t - t0 for t, _, damping, _ in self.commands if t >= t0 and damping), None)

    def problems(self) -> list[str]:
        return sorted({p for *_, p in self.commands if p})

    def close(self) -> None:
        self._halt.set()
        self._thread.join(timeout=2.0)
        self._on_cmd()
        close_participant(self.participant)


def report(row: str, seconds: float | None) -> None:
    shown = "n/a" if seconds is None else f"{seconds * 1e3:.0f} ms"
    print(f"\n[fault-matrix] {row}: {shown}")


@pytest.fixture(scope="module")
def bundle():
    from bat_deploy.config.bundle import load_bundle

    return load_bundle()


def _bat_sim(domain: int, port_base: int, remote: str, faults: str = "", duration_s: float = 40.0) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sim2sim.dds_sim", "--domain", str(domain), "--port-base",
                             str(port_base), "--elastic-band", "--remote-script", remote, "--fault-script", faults,
                             "--duration", str(duration_s)], cwd=ROOT, stderr=subprocess.DEVNULL)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        proc.wait(timeout=20)


# ------------------------------------------------------------------------------- in-process runtime, wire faults
START_AND_RUN = "start@0.5,start@1.5,A@3.5,A@4.5"  # repeated presses: a runtime that connects late still starts
INJECT_S = 6.5  # simulated seconds: the robot is in RUN


def _in_process(bundle, domain: int, faults: str = "", inject=None, remote: str = START_AND_RUN,
                max_s: float = 6.0):
    """bat-sim (own process) + the runtime on G1DdsBackend (this process) + the spy. ``inject(rt)`` runs
    once, 1 s into RUN, and returns the wall time of the injection."""
    from bat_deploy.config.tasks import parse_task
    from bat_deploy.io.trace import TraceSink
    from bat_deploy.runtime.loop import RunConfig, Runtime

    spy = WireSpy(domain, PORT_BASE)
    sim = _bat_sim(domain, PORT_BASE, remote, faults)
    marks: dict = {}

    def on_tick(rt: Runtime) -> None:
        if inject is not None and rt.sm.mode == Mode.RUN and "t" not in marks:
            marks.setdefault("run", float(rt.rec["t"]))
            if float(rt.rec["t"]) - marks["run"] >= 1.0:
                marks["t"] = inject(rt)

    try:
        task = parse_task({"name": "fault", "segments": [{"kind": "stand", "duration_s": 60}]}, "<test>",
                          bundle.control_dt)
        be = G1DdsBackend("lo", domain, bundle.robot, port_base=PORT_BASE, connect_timeout_s=15.0,
                          log=lambda msg: None)
        trace = TraceSink(J.num_joints, 3000)
        rt = Runtime(be, bundle, task, operators=[RemoteOperator()], sinks=[trace], on_tick=on_tick,
                     config=RunConfig(max_s=max_s))
        rt.run()
        time.sleep(0.1)
    finally:
        _stop(sim)
        spy.close()
    return rt, be, spy, marks.get("t"), trace.data


WIRE_FAULTS = {
    "robot tick goes backwards": ("tickback", "other_lowstate_source"),
    "robot tick freezes": ("tickfreeze", "robot_tick_frozen"),
    "9 of every 10 lowstate CRCs bad": ("crcrate", "bad_crc_rate"),
    "NaN in the accelerometer": ("nan_acc", "non_finite_state"),
    "NaN in tau_est": ("nan_tau", "non_finite_state"),
    "NaN in a joint reading": ("nan_q", "non_finite_state"),
}


@pytest.mark.parametrize("row", list(WIRE_FAULTS))
def test_wire_fault_damps_with_a_named_fault_and_nothing_bad_on_the_wire(bundle, row) -> None:
    kind, fault = WIRE_FAULTS[row]
    domain = 40 + list(WIRE_FAULTS).index(row)
    rt, _, spy, _, rows = _in_process(bundle, domain, faults=f"{kind}@{INJECT_S}")
    assert rt.sm.reason.split(":")[0] == fault, (rt.sm.reason, rt.sm.transitions)
    assert [b for _, _, b, _ in rt.sm.transitions][:3] == ["RAMP", "HOLD", "RUN"]
    assert spy.first_odd_state_s is not None or kind == "tickfreeze"
    assert spy.problems() == []
    if kind == "tickfreeze":  # frozen samples look healthy one by one: time it from the runtime's record
        frozen_from = rows["t"][np.flatnonzero(np.diff(rows["robot_tick"]) != 0)[-1] + 1]
        took = next(t for t, _, b, _ in rt.sm.transitions if b == "DAMP") - frozen_from
        report(row, took)
        assert took < 0.5
        return
    took = spy.first_damping_after(spy.first_odd_state_s)
    report(row, took)
    assert took is not None and took < 0.5


def _second_lowcmd_writer(rt) -> float:
    p = open_participant("lo", rt.backend.domain, PORT_BASE)
    rt._rogue = (p, RawWriter(p, TOPIC_LOWCMD, LowCmd_))  # another controller starts mid-run
    return time.perf_counter()


def _second_lowstate_publisher(rt) -> float:
    p = open_participant("lo", rt.backend.domain, PORT_BASE)
    # a second robot (or a stale simulator) on the network; it is not written to from this process: a local
    # write would be delivered to the backend's listener inside write(), with the GIL held (see WireSpy)
    rt._rogue = (p, RawWriter(p, TOPIC_LOWSTATE, LowState_))
    return time.perf_counter()


def _stall(rt) -> float:
    t = time.perf_counter()
    time.sleep(0.5)  # a hung call in the loop's thread (the GIL is free: the watchdog runs)
    return t


PARTICIPANT_FAULTS = {
    "a second rt/lowcmd writer starts mid-run": (_second_lowcmd_writer, "other_lowcmd_writer"),
    "a second rt/lowstate publisher appears": (_second_lowstate_publisher, "other_lowstate_source"),
    "the loop stalls for 0.5 s": (_stall, "loop_stalled"),
}


@pytest.mark.parametrize("row", list(PARTICIPANT_FAULTS))
def test_other_participants_and_a_stalled_loop_are_faults(bundle, row) -> None:
    inject, fault = PARTICIPANT_FAULTS[row]
    domain = 50 + list(PARTICIPANT_FAULTS).index(row)
    rt, be, spy, t_inject, _ = _in_process(bundle, domain, inject=inject)
    rogue = getattr(rt, "_rogue", None)
    if rogue is not None:
        close_participant(rogue[0])
    assert t_inject is not None
    assert rt.sm.reason.split(":")[0] == fault, (rt.sm.reason, be.fault)
    assert spy.problems() == []
    took = spy.first_damping_after(t_inject)
    report(row, took)
    if fault == "loop_stalled":  # damping went out while the loop was still stuck (0.5 s)
        assert took is not None and be.stall_s <= took < 0.45
    else:
        assert took is not None and took < 1.0


def test_start_is_refused_while_a_joint_reads_50_rad(bundle) -> None:
    rt, _, spy, _, rows = _in_process(bundle, 55, faults="q50@0", max_s=4.0)
    assert set(rows["mode"]) == {Mode.PASSIVE} and rt.sm.transitions == []
    assert not any(enabled and not damping for _, enabled, damping, _ in spy.commands)  # nothing but damping
    assert spy.problems() == []


# ------------------------------------------------------------------------------- the command line against bat-sim
def _cli_domain(k: int) -> int:
    return 100 + (os.getpid() + 11 * k) % 100  # the CLI uses the default port base: keep runs apart by domain


def _robot_cli(tmp_path: Path, domain: int, task: str, *extra: str) -> subprocess.Popen:
    """``bat-deploy --robot g1 --interface lo``; its output goes to ``tmp_path / "robot.log"``."""
    log = (tmp_path / "robot.log").open("w")
    return subprocess.Popen([sys.executable, "-m", "bat_deploy.apps.cli", "--robot", "g1", "--interface", "lo",
                             "--domain", str(domain), "--task", task, "--runs", str(tmp_path / "runs"), "--quiet",
                             "--summary", str(tmp_path / "robot.json"), *extra], cwd=ROOT,
                            stdout=log, stderr=subprocess.STDOUT, text=True)


def _log(tmp_path: Path) -> str:
    return (tmp_path / "robot.log").read_text()[-3000:]


def _wait(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


SIGNAL_ROWS = {
    "SIGTERM in PASSIVE": ("PASSIVE", signal.SIGTERM),
    "SIGHUP in HOLD": ("HOLD", signal.SIGHUP),
    "SIGTERM in RUN": ("RUN", signal.SIGTERM),
    "SIGTERM in DAMP (after an e-stop)": ("DAMP", signal.SIGTERM),
}


@pytest.mark.parametrize("row", list(SIGNAL_ROWS))
def test_a_signal_in_any_mode_damps_before_exit_and_completes_summary_and_record(tmp_path, row) -> None:
    mode, sig = SIGNAL_ROWS[row]
    domain = _cli_domain(list(SIGNAL_ROWS).index(row))
    task = tmp_path / "stand.yaml"
    task.write_text("name: stand-on\nsegments:\n  - {kind: stand, duration_s: 60}\n")
    ep = free_loopback_endpoint()
    # start repeated for 12 s (a runtime that connects late is still started; extra presses are refused),
    # then A (its first press also lets bat-sim's gantry go, so never before the ramp is done)
    starts = [f"start@{1 + 1.5 * k}" for k in range(8)]
    runs = [f"A@{15 + 2 * k}" for k in range(3)] if mode in ("RUN", "DAMP") else []
    remote = "" if mode == "PASSIVE" else ",".join(starts + runs)
    spy = WireSpy(domain, DEFAULT_PORT_BASE)
    sim = _bat_sim(domain, DEFAULT_PORT_BASE, remote, duration_s=90)
    robot = _robot_cli(tmp_path, domain, str(task), "--telemetry", "--zenoh-endpoint", ep)
    client = TelemetryClient(endpoint=ep, retry_s=0.05).start()
    try:
        assert client.wait_connected(60.0), client.last_error
        want = "RUN" if mode == "DAMP" else mode
        assert _wait(lambda: client.model.snapshot().mode == want, 45.0), (client.model.snapshot().faults,
                                                                           _log(tmp_path))
        if mode == "DAMP":
            assert client.send_command("estop")
            assert _wait(lambda: client.model.snapshot().mode == "DAMP", 5.0)
        time.sleep(1.0)  # in that mode for a while (DAMP: held, the robot never exits by itself)
        assert robot.poll() is None
        t_sig = time.perf_counter()
        robot.send_signal(sig)
        robot.wait(timeout=30)
    finally:
        client.close()
        if robot.poll() is None:
            robot.kill()
        _stop(sim)
        time.sleep(0.1)
        spy.close()
    assert robot.returncode == 128 + sig, _log(tmp_path)
    took = spy.first_damping_after(t_sig)
    report(row, took)
    assert took is not None and took < 0.5, "damping on the wire after the signal, before the process ended"
    assert spy.commands[-1][2], "the last lowcmd on the wire is damping"
    assert spy.problems() == []
    summary = json.loads((tmp_path / "robot.json").read_text())
    assert summary["stop_reason"].startswith(f"{sig.name}: terminated by a signal"), summary["stop_reason"]
    run = read_run(next((tmp_path / "runs").glob("*/run.mcap")))
    exits = [e for e in run.events if e.get("kind") == "exit"]
    assert exits and exits[0]["damping"] and exits[0]["mode"] == mode  # the record is complete and says so


def test_robot_demo_keeps_standing_after_the_task_until_select(tmp_path) -> None:
    """``bat-deploy --robot g1 --task demo`` against bat-sim: the demo (49 s of task) ends, the robot stands on
    the stable controller until the operator's select (the remote, at 75 s), DAMP is held with damping on the
    wire until a second select (80 s) exits: a success whose stop reason says so."""
    domain = _cli_domain(7)
    spy = WireSpy(domain, DEFAULT_PORT_BASE)
    sim = _bat_sim(domain, DEFAULT_PORT_BASE, "start@1,start@3,start@5,start@7,A@10,A@12,select@78,select@83",
                   duration_s=120)
    robot = _robot_cli(tmp_path, domain, "demo")
    try:
        robot.wait(timeout=150)
    finally:
        if robot.poll() is None:
            robot.kill()
        _stop(sim)
        time.sleep(0.1)
        spy.close()
    out = _log(tmp_path)
    assert robot.returncode == 0, out
    summary = json.loads((tmp_path / "robot.json").read_text())
    assert summary["success"] and summary["max_s"] is None
    assert summary["stop_reason"] == "task complete, then operator exit in DAMP (operator_stop)"
    assert "time limit: none" in out
    ticks = read_run(next((tmp_path / "runs").glob("*/run.mcap"))).ticks
    run, damp = ticks["mode"] == Mode.RUN, ticks["mode"] == Mode.DAMP
    after_task = run & (ticks["segment"] == -1)
    t_after = ticks["t"][after_task]
    assert t_after[-1] - t_after[0] > 10.0  # stood on for >10 s after the task, until the select
    # the learned switcher may still have pi_C driving when the task ends: it hands back through the gate
    # within a second, and the stable controller stands on with a zero command
    settled = after_task & (ticks["t"] >= t_after[0] + 1.0)
    assert (ticks["active"][settled] == 0).all() and np.abs(ticks["cmd_vel"][after_task]).max() == 0.0
    t_damp = ticks["t"][damp]
    assert 4.0 < t_damp[-1] - t_damp[0] < 6.5  # held until the second select
    t_first_damp = spy.first_damping_after(0.0)
    assert t_first_damp is not None
    held = [c for c in spy.commands if c[0] >= t_first_damp]
    assert len(held) > 150 and all(damping for _, _, damping, _ in held)  # damping kept going out
    assert spy.problems() == []
