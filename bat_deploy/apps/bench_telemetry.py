"""Benchmark: what the operator link costs the 50 Hz loop (for ``bat-deploy bench``).

Runs the paced synthetic loop (``telemetry.synthetic.run_paced``: policy-sized matmuls, an operator poll,
a record fill, the sinks) in interleaved blocks:

* ``off`` — no sinks;
* ``telemetry`` — a ``TelemetrySink`` publishing every tick to a live ``bat-monitor`` in another process;
* ``slow_subscriber`` — telemetry with a second subscriber process whose callback takes 200 ms per sample;
* ``telemetry+record`` — the same plus the ``McapRecorder``;
* ``flood`` — telemetry plus commands enabled while another process sends ``flood`` cmd_vel messages.

and prints p50/p99 of the tick time (wake-up to end of tick), of the sinks' ``on_tick`` calls, of
``OperatorInputs.poll`` and of the wake-up lateness. The target is a p99 tick-time difference
(telemetry - off) below 50 us. Figures only; nothing here asserts timings.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import bat_deploy
from bat_deploy.apps.synthetic import LoopTimings, PolicyLikeWork, SyntheticRun, run_paced
from bat_deploy.core.tick_record import RunSink
from bat_deploy.io.recording.mcap_recorder import McapRecorder
from bat_deploy.io.telemetry.client import TelemetryClient
from bat_deploy.io.telemetry.config import TelemetryConfig, free_loopback_endpoint
from bat_deploy.io.telemetry.link import RobotLink
from bat_deploy.io.telemetry.publisher import TelemetrySink
from bat_deploy.operators.inputs import OperatorInputs
from bat_deploy.operators.zenoh_commands import ZenohCommands

TARGET_P99_DIFF_US = 50.0
SCENARIOS = ("off", "telemetry", "slow_subscriber", "telemetry+record", "flood")


def _python_env() -> dict[str, str]:
    root = str(Path(bat_deploy.__file__).resolve().parents[1])
    return dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))


def _spawn(args: list[str]) -> subprocess.Popen[bytes]:
    quiet = subprocess.DEVNULL
    return subprocess.Popen([sys.executable, "-m", *args], stdout=quiet, stderr=quiet, stdin=quiet,
                            env=_python_env())


def _stats(x: np.ndarray) -> dict[str, float]:
    p50, p99 = np.percentile(x, [50, 99])
    return {"p50": float(p50), "p99": float(p99), "max": float(x.max())}


def _summarize(timings: list[LoopTimings]) -> dict[str, Any]:
    cat = {k: np.concatenate([getattr(t, k) for t in timings]) for k in ("tick_us", "on_tick_us", "poll_us",
                                                                         "late_us")}
    return {"ticks": len(cat["tick_us"]), **{k: _stats(v) for k, v in cat.items()}}


def flood_main(endpoint: str, count: int) -> int:
    """Send ``count`` cmd_vel commands to a runtime as fast as possible (the flood scenario's sender)."""
    client = TelemetryClient(endpoint=endpoint).start()
    try:
        if not client.wait_connected(10.0):
            return 1
        for i in range(count):
            client.send_command("cmd_vel", [1e-4 * (i % 1000), 0.0, 0.0])
        time.sleep(0.2)
        return 0
    finally:
        client.close()


def slow_subscriber_main(endpoint: str, seconds: float) -> int:
    """Subscribe to the runtime's ticks with a callback that takes 200 ms (the slow-subscriber scenario)."""
    import zenoh

    from bat_deploy.io.telemetry.config import client_session_config

    session = zenoh.open(client_session_config(endpoint))
    sub = session.declare_subscriber("bat/g1/tick", lambda sample: time.sleep(0.2))
    time.sleep(seconds)
    sub.undeclare()
    session.close()
    return 0


def bench_telemetry(seconds: float = 4.0, blocks: int = 2, flood: int = 10_000, dt: float = 0.02,
                    record_dir: Path | None = None) -> dict[str, Any]:
    """Measure the scenarios of the module docstring, interleaved ``blocks`` times for ``seconds`` each.

    Returns:
        ``{"scenarios": {name: {ticks, tick_us, on_tick_us, poll_us, late_us}}, "p99_tick_diff_us",
        "p99_late_diff_us", "target_us", "flood_accepted"}`` with p50/p99/max per timing (us).
    """
    ticks = max(10, round(seconds / dt))
    endpoint = free_loopback_endpoint()
    inputs = OperatorInputs()
    link = RobotLink(TelemetryConfig(endpoint=endpoint, commands_enabled=True))
    commands = ZenohCommands(link, inputs.source("zenoh"))
    monitor = _spawn(["bat_deploy.apps.monitor", "--endpoint", endpoint, "--once", "3600"])  # terminated below
    work = PolicyLikeWork()
    producer = SyntheticRun(dt=dt)
    results: dict[str, list[LoopTimings]] = {name: [] for name in SCENARIOS}
    tmp = tempfile.TemporaryDirectory() if record_dir is None else None
    rec_root = Path(tmp.name) if tmp is not None else Path(record_dir)  # type: ignore[arg-type]
    try:
        time.sleep(1.0)  # let the monitor connect
        for b in range(blocks):
            for name in SCENARIOS:
                sinks: list[RunSink] = []
                sender = None
                if name != "off":
                    sinks.append(TelemetrySink(link, 29))
                if name == "telemetry+record":
                    sinks.append(McapRecorder(rec_root / f"bench_{b}.mcap", 29))
                if name == "flood":
                    sender = _spawn(["bat_deploy.apps.bench_telemetry", "--flood-sender", endpoint, str(flood)])
                    time.sleep(0.3)  # connected and sending before the block starts
                if name == "slow_subscriber":
                    sender = _spawn(["bat_deploy.apps.bench_telemetry", "--slow-subscriber", endpoint,
                                     str(seconds + 1.0)])
                    time.sleep(0.5)
                meta = {"task": f"bench {name}", "control_dt": dt}
                results[name].append(run_paced(sinks, ticks, dt=dt, producer=producer, inputs=inputs,
                                               work=work, meta=meta))
                for s in sinks:
                    s.close()
                if sender is not None:
                    sender.wait(timeout=60)
    finally:
        monitor.terminate()
        monitor.wait(timeout=10)
        commands.close()
        link.close()
        if tmp is not None:
            tmp.cleanup()
    out = {name: _summarize(t) for name, t in results.items()}
    return {
        "scenarios": out,
        "p99_tick_diff_us": out["telemetry"]["tick_us"]["p99"] - out["off"]["tick_us"]["p99"],
        "p99_late_diff_us": out["telemetry"]["late_us"]["p99"] - out["off"]["late_us"]["p99"],
        "target_us": TARGET_P99_DIFF_US,
        "flood_accepted": commands.accepted,
    }


def print_bench(result: dict[str, Any]) -> None:
    """Print a benchmark result as a table."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title="operator link cost per 50 Hz tick (us; p50 / p99)")
    for col in ("scenario", "ticks", "tick time", "sinks on_tick", "poll()", "wake lateness"):
        t.add_column(col, justify="right" if col != "scenario" else "left")
    for name, s in result["scenarios"].items():
        t.add_row(name, str(s["ticks"]), *(f"{s[k]['p50']:.1f} / {s[k]['p99']:.1f}"
                                            for k in ("tick_us", "on_tick_us", "poll_us", "late_us")))
    c = Console()
    c.print(t)
    ok = result["p99_tick_diff_us"] < result["target_us"]
    c.print(f"p99 tick time, telemetry - off: {result['p99_tick_diff_us']:+.1f} us "
            f"(target < {result['target_us']:.0f} us: {'met' if ok else 'NOT met'}); "
            f"p99 wake lateness difference {result['p99_late_diff_us']:+.1f} us; "
            f"flood commands accepted {result['flood_accepted']}")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bat_deploy.apps.bench_telemetry",
                                description="What the operator link costs the 50 Hz loop.")
    p.add_argument("--seconds", type=float, default=4.0, help="seconds per block")
    p.add_argument("--blocks", type=int, default=2, help="interleaved repetitions of every scenario")
    p.add_argument("--flood", type=int, default=10_000, help="commands sent in the flood scenario")
    p.add_argument("--flood-sender", nargs=2, metavar=("ENDPOINT", "COUNT"), help=argparse.SUPPRESS)
    p.add_argument("--slow-subscriber", nargs=2, metavar=("ENDPOINT", "SECONDS"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.flood_sender:
        return flood_main(args.flood_sender[0], int(args.flood_sender[1]))
    if args.slow_subscriber:
        return slow_subscriber_main(args.slow_subscriber[0], float(args.slow_subscriber[1]))
    print_bench(bench_telemetry(args.seconds, args.blocks, args.flood))
    return 0


if __name__ == "__main__":
    sys.exit(main())
