"""``bat-monitor``: the aggregation model, the rendered view, and its e-stop key, against a live link."""

from __future__ import annotations

import threading
import time

import numpy as np
from rich.console import Console

from bat_deploy.apps.monitor import MonitorApp, main, render
from bat_deploy.apps.synthetic import SyntheticRun, run_paced
from bat_deploy.core.tick_record import STAGES, tick_dtype
from bat_deploy.io.telemetry.client import MonitorModel, TelemetryClient
from bat_deploy.io.telemetry.config import TelemetryConfig, free_loopback_endpoint
from bat_deploy.operators.inputs import OperatorInputs
from bat_deploy.operators.operator_link import OperatorLink


def _batch(ticks: list[int], active: list[int], total_us: list[float]) -> np.ndarray:
    b = np.zeros(len(ticks), dtype=tick_dtype(29))
    b["tick"] = ticks
    b["t"] = np.asarray(ticks) * 0.02
    b["active"] = active
    b["mode"] = 3
    b["stage_us"][:, STAGES.index("total")] = total_us
    b["omega"] = 0.25
    return b


def test_model_counts_gaps_dwell_and_latency() -> None:
    now = [100.0]
    m = MonitorModel(clock=lambda: now[0])
    m.add_ticks(_batch([0, 1, 2], [0, 0, 1], [300, 600, 25_000]))
    m.add_ticks(_batch([5, 6], [1, 1], [900, 1500]))  # ticks 3 and 4 never arrived
    now[0] += 0.1
    s = m.snapshot()
    assert s.ticks_received == 5 and s.ticks_missing == 2
    assert s.active == "pi_c" and abs(s.dwell_s - 0.08) < 1e-9  # pi_c since tick 2 (t 0.04 s)
    assert s.mode == "RUN" and s.omega == 0.25
    assert s.latency_counts == (0, 1, 2, 1, 0, 0, 0, 1)  # the 25 ms tick is in the missed-deadline bin
    assert s.latency_max_us == 25_000
    assert abs(s.last_tick_age_s - 0.1) < 1e-9


def _text(renderable) -> str:
    console = Console(record=True, width=120, color_system=None)
    console.print(renderable)
    return console.export_text()


def test_view_shows_state_switcher_latency_and_link() -> None:
    m = MonitorModel()
    m.set_link(connected=True, alive=True)
    m.add_ticks(_batch([0, 1], [0, 1], [400, 30_000]))
    m.add_event({"t": 0.02, "kind": "fault", "fault": "excessive_tilt: pelvis tilt 1.1 rad"})
    m.add_event({"t": 0.02, "kind": "decision", "omega": 0.25, "signals": [0.1, 0.2, 0.3], "source": "pi_sw",
                 "choice": "pi_c", "delta": 0.6, "proposals": {"pi_sw": "pi_c", "p_phi": "pi_d"}})
    text = _text(render(m.snapshot(), "g1", "tcp/127.0.0.1:7450"))
    for expected in ("mode    RUN", "active  pi_c", "Omega", "token_kl", "pi_c via pi_sw", ">= 20 ms",
                     "excessive_tilt", "ALIVE", "E-STOP", "overruns 0", "delta", "0.600",
                     "pi_sw pi_c", "p_phi pi_d"):
        assert expected in text, expected
    m.set_link(alive=False)
    assert "RUNTIME GONE" in _text(render(m.snapshot(), "g1", "x"))
    # a gated hand-back shows the gate's inputs and how long it has waited (the runtime's decision events)
    m.add_event({"t": 0.2, "kind": "decision", "omega": None, "signals": [None] * 3, "source": "schedule",
                 "choice": "pi_d", "active": "pi_c", "gated": True, "waited_s": 0.24,
                 "gate": {"open": False, "feet_dz_m": 0.061, "pelvis_speed": None, "joint_speed_rms": 1.7}})
    text = _text(render(m.snapshot(), "g1", "x"))
    for expected in ("pi_d via schedule  (gated)", "closed", "feet dz 0.06 m", "pelvis - m/s", "waited 0.2 s"):
        assert expected in text, expected


def test_estop_key_reaches_the_runtime_poll() -> None:
    ep = free_loopback_endpoint()
    inputs = OperatorInputs()
    link = OperatorLink(TelemetryConfig(endpoint=ep), 29, inputs)
    client = TelemetryClient(endpoint=ep, retry_s=0.05).start()
    try:
        assert client.wait_connected(5.0)
        app = MonitorApp(client, ep)
        app.on_key("e")
        assert "E-STOP SENT" in app.notice
        deadline = time.monotonic() + 5.0
        while link.commands.accepted == 0 and time.monotonic() < deadline:
            time.sleep(0.005)
        req = inputs.poll()
        assert req.estop and req.estop_source == "zenoh"
        app.on_key("q")
        assert app.quit
    finally:
        client.close()
        link.close()


def test_bat_monitor_once_renders_a_live_run(capsys) -> None:
    ep = free_loopback_endpoint()
    link = OperatorLink(TelemetryConfig(endpoint=ep), 29, OperatorInputs())
    producer = threading.Thread(target=run_paced, args=([link.sink], 150),
                                kwargs={"producer": SyntheticRun()})
    producer.start()
    try:
        assert main(["--endpoint", ep, "--once", "2.5"]) == 0  # RUN from t = 1.8 s
    finally:
        producer.join()
        link.close()
    out = capsys.readouterr().out
    assert "bat-monitor" in out and "ALIVE" in out and "mode    RUN" in out


def test_a_new_run_starts_fresh_statistics() -> None:
    m = MonitorModel()
    m.add_ticks(_batch([100, 101], [0, 0], [30_000, 400]))
    m.add_event({"kind": "fault", "fault": "stale_state"})
    m.add_event({"kind": "run_start", "meta": {"task": "second"}})  # may arrive before or after ticks
    assert m.snapshot().ticks_received == 2
    m.add_ticks(_batch([0, 1], [1, 1], [300, 300]))  # ticks went back: the runtime restarted
    s = m.snapshot()
    assert s.ticks_received == 2 and s.ticks_missing == 0 and s.latency_counts[-1] == 0
    assert s.meta == {"task": "second"} and not s.faults
