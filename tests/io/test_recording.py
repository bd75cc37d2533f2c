"""MCAP recording: round trip, Foxglove-readable schemas, and crash safety with a real SIGKILL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from bat_deploy.apps.synthetic import SyntheticRun
from bat_deploy.core.tick_record import new_tick_record
from bat_deploy.io.recording.channels import TICK_CHANNELS
from bat_deploy.io.recording.mcap_recorder import McapRecorder
from bat_deploy.io.recording.reader import read_run

REPO = Path(__file__).resolve().parents[2]


def _record_synthetic(path: Path, ticks: int, fault_at_s: float | None = None) -> list[np.ndarray]:
    rec_sink = McapRecorder(path, 29, capacity=ticks + 8)
    rec_sink.on_start({"task": "roundtrip", "control_dt": 0.02, "bundle": "test"})
    producer, rec = SyntheticRun(seed=3, fault_at_s=fault_at_s), new_tick_record(29)
    written = []
    for i in range(ticks):
        for e in producer.fill(rec, i, i * 0.02):
            rec_sink.on_event(e)
        rec_sink.on_tick(rec)
        written.append(rec.copy())
    rec_sink.close()
    return written


def _conforms(value: Any, schema: dict[str, Any]) -> bool:
    """Minimal JSON-schema check for the subset the channels use (type/enum/properties/items/required)."""
    types = schema.get("type")
    types = types if isinstance(types, list) else [types]
    py = {"number": (int, float), "integer": (int,), "string": (str,), "object": (dict,), "array": (list,),
          "null": (type(None),)}
    if not any(isinstance(value, py[t]) and not (t != "null" and isinstance(value, bool)) for t in types):
        return False
    if "enum" in schema and value not in schema["enum"]:
        return False
    if isinstance(value, dict):
        if set(schema.get("required", [])) - set(value):
            return False
        return all(_conforms(value[k], s) for k, s in schema.get("properties", {}).items() if k in value)
    if isinstance(value, list):
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", 10**9):
            return False
        return all(_conforms(v, schema["items"]) for v in value)
    return True


def test_round_trip_and_foxglove_readable_file(tmp_path: Path) -> None:
    path = tmp_path / "run" / "run.mcap"
    written = _record_synthetic(path, 400, fault_at_s=6.0)
    run = read_run(path.parent)
    assert not run.truncated and run.incomplete_ticks == 0
    assert run.meta["task"] == "roundtrip"
    assert len(run.ticks) == 400
    ref = np.stack(written)
    np.testing.assert_array_equal(run.ticks["tick"], ref["tick"])
    np.testing.assert_array_equal(run.ticks["active"], ref["active"])
    np.testing.assert_array_equal(run.ticks["mode"], ref["mode"])
    np.testing.assert_array_equal(run.ticks["fault"], ref["fault"])
    np.testing.assert_allclose(run.ticks["q"], ref["q"], atol=1e-6)
    np.testing.assert_allclose(run.ticks["stage_us"], ref["stage_us"], atol=1e-3)
    # NaN (no reference before RUN, no Omega) survives as NaN through JSON null
    assert np.isnan(run.ticks["q_ref"][0]).all() and np.isnan(run.ticks["omega"][0])
    np.testing.assert_array_equal(np.isnan(run.ticks["omega"]), np.isnan(ref["omega"]))
    kinds = [e["kind"] for e in run.events]
    assert kinds.count("transition") == 4 and kinds.count("fault") == 1
    assert run.decisions and all(d["kind"] == "decision" for d in run.decisions)

    # What Foxglove relies on: a summary, JSON channels with jsonschema schemas, messages that match them.
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 400 * len(TICK_CHANNELS)
        topics = {c.topic for c in summary.channels.values()}
        assert {c.topic for c in TICK_CHANNELS} | {"/bat/events", "/bat/decisions"} == topics
        schemas = {}
        for ch in summary.channels.values():
            sc = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "json" and sc.encoding == "jsonschema"
            schemas[ch.id] = json.loads(sc.data)
        n = 0
        for _, channel, message in reader.iter_messages():
            assert _conforms(json.loads(message.data), schemas[channel.id]), channel.topic
            n += 1
        assert n == summary.statistics.message_count


def _spawn_recorder(path: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    proc = subprocess.Popen(
        [sys.executable, "-m", "bat_deploy.apps.telemetry_demo", "--no-telemetry", "--seconds", "60",
         "--record", str(path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        stdin=subprocess.DEVNULL)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("started"), line
    return proc


def test_sigkill_loses_at_most_about_a_second(tmp_path: Path) -> None:
    path = tmp_path / "killed" / "run.mcap"
    proc = _spawn_recorder(path)
    time.sleep(3.0)
    kill_ns = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    run = read_run(path)
    assert run.truncated  # no footer: the process never closed the file
    lost_s = (kill_ns - int(run.log_time_ns[-1])) * 1e-9
    print(f"\n[sigkill] {len(run.ticks)} ticks survived, last record {lost_s * 1000:.0f} ms before the kill")
    assert 0.0 <= lost_s < 1.0
    assert len(run.ticks) >= 100  # ~3 s at 50 Hz, minus at most one second
    assert (np.diff(run.ticks["tick"]) == 1).all()

    from bat_deploy.analysis.report import report

    summary = report(path, tmp_path / "report")
    assert summary["truncated"] and summary["ticks"] == len(run.ticks)
    assert all(Path(p).stat().st_size > 10_000 for p in summary["plots"].values())


def test_ctrl_c_closes_the_record_cleanly(tmp_path: Path) -> None:
    path = tmp_path / "interrupted" / "run.mcap"
    proc = _spawn_recorder(path)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0, out
    run = read_run(path)
    assert not run.truncated and run.incomplete_ticks == 0
    assert 30 <= len(run.ticks) <= 80
    with open(path, "rb") as f:
        assert make_reader(f).get_summary() is not None


def test_unreadable_paths_are_clear_errors(tmp_path: Path) -> None:
    from bat_deploy.core.errors import ConfigError

    (tmp_path / "taken.mcap").write_bytes(b"")
    with pytest.raises(ConfigError, match="already exists"):
        McapRecorder(tmp_path / "taken.mcap", 29)

    with pytest.raises(ConfigError, match="not found"):
        read_run(tmp_path / "missing.mcap")
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"definitely not mcap")
    with pytest.raises(ConfigError, match="not an MCAP file"):
        read_run(bogus)
    two = tmp_path / "two"
    two.mkdir()
    (two / "a.mcap").write_bytes(b"")
    (two / "b.mcap").write_bytes(b"")
    with pytest.raises(ConfigError, match=r"expected one \.mcap"):
        read_run(two)
