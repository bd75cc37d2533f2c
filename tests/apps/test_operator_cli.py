"""The operator link as a user starts it: ``bat-deploy --sim mujoco --telemetry/--commands`` in its own
process, driven over zenoh on loopback by the monitor's client (velocity command, task selection, e-stop,
refusals)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from bat_deploy.io.recording.reader import read_run
from bat_deploy.io.telemetry.client import TelemetryClient
from bat_deploy.io.telemetry.config import free_loopback_endpoint
from bat_deploy.safety.state_machine import FAULT_CODE, RUN


def _task(path: Path, name: str, segments: list[str]) -> Path:
    path.write_text("schema: bat-deploy/task@1\nname: " + name + "\nsegments:\n"
                    + "".join(f"  - {s}\n" for s in segments))
    return path


@contextmanager
def _runtime_and_client(tmp_path: Path, *extra: str) -> Iterator[tuple[subprocess.Popen, TelemetryClient, str]]:
    """``bat-deploy --sim mujoco`` on a private loopback endpoint, a connected monitor client, the endpoint."""
    ep = free_loopback_endpoint()
    client = TelemetryClient(endpoint=ep, retry_s=0.05).start()
    cmd = [sys.executable, "-m", "bat_deploy.apps.cli", "--sim", "mujoco", "--zenoh-endpoint", ep, "--quiet",
           "--runs", str(tmp_path / "runs"), "--summary", str(tmp_path / "summary.json"), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert client.wait_connected(30.0), client.last_error
        yield proc, client, ep
    finally:
        if proc.poll() is None:
            proc.kill()
        client.close()


def _send(ep: str, *command: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bat_deploy.apps.cli", "send", *command, "--endpoint", ep],
                          capture_output=True, text=True, timeout=60)


def _wait(pred, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return False


def test_network_velocity_task_selection_and_estop(tmp_path: Path) -> None:
    a = _task(tmp_path / "a.yaml", "task-a", ["{name: stand, kind: stand, duration_s: 20}"])
    b = _task(tmp_path / "b.yaml", "task-b", ["{name: idle, kind: stand, duration_s: 20}"])
    with _runtime_and_client(tmp_path, "--commands", "--realtime", "--task", str(a), "--task", str(b)) as (
            proc, client, _ep):
        assert client.send_command("task", "task-b")  # before RUN: accepted, nothing moves because of it
        assert _wait(lambda: client.model.snapshot().mode == "RUN", 20.0)
        assert client.send_command("task", "task-a")  # during RUN: refused
        t_cmd = time.monotonic()
        while time.monotonic() - t_cmd < 3.0:  # an operator holding the stick: 0.4 m/s forward
            client.send_command("cmd_vel", [0.4, 0.0, 0.0])
            time.sleep(0.1)
        time.sleep(1.0)  # released: the command times out, the task's stand resumes
        assert client.send_command("estop")
        out, _ = proc.communicate(timeout=30.0)
    assert proc.returncode == 1, out  # an e-stopped run is not a success
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["task"] == "task-b"
    assert summary["stop_reason"] == "DAMP: operator_estop: from zenoh"
    run = read_run(next((tmp_path / "runs").glob("*/run.mcap")))
    acks = [e for e in run.events if e.get("kind") == "command"]  # who commanded what is in the record
    assert {"cmd_vel", "estop"} <= {e["name"] for e in acks} and all(e["accepted"] for e in acks)
    task_events = [e for e in run.events if e.get("kind") == "task"]
    assert [(e["name"], e["accepted"]) for e in task_events] == [("task-b", True), ("task-a", False)]
    assert "outside RUN" in task_events[1]["reason"]
    ticks = run.ticks
    in_run = ticks["mode"] == RUN
    vx = ticks["cmd_vel"][:, 0]
    driven = in_run & (vx > 0.39)
    assert 2.0 < driven.sum() * 0.02 < 3.6  # ~3 s of operator velocity, then back to the task's zero
    assert np.allclose(vx[in_run & ~driven], 0.0)
    first, last = np.flatnonzero(driven)[[0, -1]]
    walked = ticks["base_pos_w"][last, 0] - ticks["base_pos_w"][first, 0]
    assert walked > 0.5  # the robot actually walked forward under the network command
    assert ticks["fault"][-1] == FAULT_CODE["operator_estop"]


def test_commands_refused_unless_enabled_but_estop_always_honoured(tmp_path: Path) -> None:
    a = _task(tmp_path / "a.yaml", "short", ["{name: stand, kind: stand, duration_s: 30}"])
    with _runtime_and_client(tmp_path, "--telemetry", "--realtime", "--task", str(a)) as (proc, client, ep):
        assert _wait(lambda: client.model.snapshot().mode == "RUN", 20.0)
        sent = _send(ep, "stop")  # the command-line sender reports the refusal and exits 1
        assert sent.returncode == 1 and "refused: operator commands are not enabled" in sent.stdout
        assert _wait(lambda: client.model.snapshot().mode == "RUN", 20.0)
        for name, value in (("stop", None), ("cmd_vel", [0.5, 0.0, 0.0])):
            assert client.send_command(name, value)
            assert _wait(lambda n=name: any(e.get("kind") == "command" and e.get("name") == n
                                            and e.get("accepted") is False
                                            for e in client.model.snapshot().events), 5.0), name
            time.sleep(0.1)  # acks are rate-limited to 20/s
        time.sleep(0.5)
        assert client.model.snapshot().mode == "RUN"  # the refused stop did nothing
        assert client.send_command("estop")
        out, _ = proc.communicate(timeout=30.0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"].startswith("DAMP: operator_estop"), out
    run = read_run(next((tmp_path / "runs").glob("*/run.mcap")))
    assert not np.any(run.ticks["cmd_vel"][:, 0])  # the refused velocity never reached the loop
    refused = {e["name"] for e in run.events if e.get("kind") == "command" and not e["accepted"]}
    assert refused == {"stop", "cmd_vel"}


def test_manual_start_waits_for_the_operator(tmp_path: Path) -> None:
    """``--manual-start``: the simulation rehearses the robot procedure: nothing moves until start, no
    policy until run, both sent over zenoh here."""
    a = _task(tmp_path / "a.yaml", "rehearsal", ["{name: stand, kind: stand, duration_s: 30}"])
    with _runtime_and_client(tmp_path, "--commands", "--manual-start", "--realtime", "--task", str(a)) as (
            proc, client, ep):
        time.sleep(1.5)
        assert client.model.snapshot().mode == "PASSIVE"  # the command line did not start it
        sent = _send(ep, "start")  # from a second terminal: bat-deploy send start
        assert sent.returncode == 0 and "start: accepted" in sent.stdout, sent.stdout + sent.stderr
        assert _wait(lambda: client.model.snapshot().mode == "HOLD", 10.0)
        time.sleep(1.0)
        assert client.model.snapshot().mode == "HOLD"  # no policy without run
        assert client.send_command("run")
        assert _wait(lambda: client.model.snapshot().mode == "RUN", 5.0)
        time.sleep(1.0)
        assert client.send_command("estop")
        proc.communicate(timeout=30.0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["stop_reason"] == "DAMP: operator_estop: from zenoh"


def test_replies_carry_the_runtimes_verdict_and_commands_need_the_run_secret(tmp_path: Path) -> None:
    """``bat-deploy send`` reports what the runtime really did (exit 1 with the reason on a refusal); a local
    process without the run's secret cannot start the robot; the secret file is the runtime user's only."""
    import os
    import stat

    import zenoh

    from bat_deploy.io.telemetry.config import client_session_config, secret_path

    a = _task(tmp_path / "a.yaml", "rehearsal", ["{name: stand, kind: stand, duration_s: 30}"])
    with _runtime_and_client(tmp_path, "--commands", "--manual-start", "--realtime", "--task", str(a)) as (
            proc, client, ep):
        secret = secret_path(ep)
        assert stat.S_IMODE(os.stat(secret).st_mode) == 0o600
        for command, why in ((("task", "nosuch"), "refused: unknown task 'nosuch'"),
                             (("run",), "refused: run acts only in HOLD (now PASSIVE)"),
                             (("reset",), "refused: reset acts only in DAMP (now PASSIVE)")):
            sent = _send(ep, *command)
            assert sent.returncode == 1 and why in sent.stdout, sent.stdout + sent.stderr
        intruder = zenoh.open(client_session_config(ep))  # any local process, without the secret
        try:
            time.sleep(0.3)  # its session is routed
            intruder.put("bat/g1/cmd/start", b"")
            time.sleep(0.1)  # replies are rate-limited to 20/s
            intruder.put("bat/g1/cmd/cmd_vel", b"[20, 0, -30]")
            assert _wait(lambda: sum(e.get("kind") == "command" and "run secret" in e.get("reason", "")
                                     for e in client.model.snapshot().events) == 2, 5.0)
        finally:
            intruder.close()
        time.sleep(0.5)
        assert client.model.snapshot().mode == "PASSIVE"  # nothing moved
        sent = _send(ep, "start")
        assert sent.returncode == 0 and "start: accepted (RAMP to the default pose)" in sent.stdout, sent.stdout
        assert _wait(lambda: client.model.snapshot().mode == "HOLD", 10.0)
        sent = _send(ep, "cmd_vel", "20", "0", "-30")
        assert sent.returncode == 0 and "clamped to [0.6, 0, -0.6]" in sent.stdout, sent.stdout
        assert client.send_command("estop")
        proc.communicate(timeout=30.0)
    assert not secret.exists()  # removed with the run
