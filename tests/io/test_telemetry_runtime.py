"""End to end with the real runtime loop in lockstep MuJoCo: telemetry reaches the monitor's data layer,
an e-stop sent over zenoh damps the robot on the tick after it arrives, and the run is recorded."""

from __future__ import annotations

import time
from pathlib import Path

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import load_task
from bat_deploy.io.recording.mcap_recorder import McapRecorder
from bat_deploy.io.recording.reader import read_run
from bat_deploy.io.telemetry.client import TelemetryClient
from bat_deploy.io.telemetry.config import TelemetryConfig, free_loopback_endpoint
from bat_deploy.operators.inputs import OperatorInputs
from bat_deploy.operators.operator_link import OperatorLink
from bat_deploy.operators.scripted import ScriptedOperator
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.safety.state_machine import DAMP, FAULT_CODE, RUN
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand


def test_zenoh_estop_damps_a_sim_run_within_one_tick(tmp_path: Path) -> None:
    bundle = load_bundle()
    task = load_task(None, bundle.control_dt, bundle.controllers["pi_c"].clip_frames)
    ep = free_loopback_endpoint()
    inputs = OperatorInputs()
    link = OperatorLink(TelemetryConfig(endpoint=ep), bundle.robot.num_joints, inputs)
    recorder = McapRecorder(tmp_path / "run.mcap", bundle.robot.num_joints, lossless=True)
    client = TelemetryClient(endpoint=ep, retry_s=0.05).start()
    be = MujocoBackend(elastic_band=ElasticBand())  # the start-up gantry, released when run is pressed
    arrival: dict[str, int] = {}

    def on_tick(rt: Runtime) -> None:
        if "sent" not in arrival and rt.sm.mode == RUN and rt.run_t0 is not None \
                and float(rt.rec["t"]) - rt.run_t0 > 1.0:
            assert client.send_command("estop")
            deadline = time.monotonic() + 5.0  # lockstep: the sim waits here until zenoh delivered it
            while link.commands.accepted == 0 and time.monotonic() < deadline:
                time.sleep(0.001)
            arrival["sent"] = int(rt.rec["tick"])
        elif "sent" in arrival and "damp" not in arrival and rt.sm.mode == DAMP:
            arrival["damp"] = int(rt.rec["tick"])

    rt = Runtime(be, bundle, task, operators=[ScriptedOperator(on_run=be.release_elastic_band), inputs],
                 sinks=[link.sink, recorder], config=RunConfig(max_s=20.0), on_tick=on_tick)
    try:
        assert client.wait_connected(5.0)
        rt.run()
        deadline = time.monotonic() + 5.0
        while client.model.snapshot().mode != "DAMP" and time.monotonic() < deadline:
            time.sleep(0.01)
        snap = client.model.snapshot()
    finally:
        client.close()
        link.close()
    # the e-stop arrived during tick k (after its poll); tick k+1 polled it and damped
    assert arrival["damp"] == arrival["sent"] + 1
    assert rt.sm.fault == FAULT_CODE["operator_estop"]
    assert snap.mode == "DAMP" and snap.fault == FAULT_CODE["operator_estop"]
    assert snap.fault_name == "operator_estop"
    assert any(e.get("kind") == "fault" for e in snap.events)
    assert snap.ticks_received == rt.tick and snap.ticks_missing == 0
    run = read_run(tmp_path / "run.mcap")
    assert not run.truncated and len(run.ticks) == rt.tick
    assert run.ticks["mode"][arrival["damp"]] == DAMP and run.ticks["mode"][arrival["sent"]] == RUN
