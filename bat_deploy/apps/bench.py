"""``bat-deploy bench``: the project's one benchmark entry. Every figure is measured in this run, next to
its baseline measured in the same run (ratios, not absolute thresholds; the machine is shared and noisy).

Sections:
* ``sim_rtf`` — the default task in lockstep MuJoCo with both controllers running every tick, against
  ``physics_rtf``, MuJoCo's physics-only rate for the same model (the ceiling);
* ``tick_us`` — per-stage tick timings (p50/p99) from that run;
* ``parallel_inference`` — the same run with the tracker's graph on a worker thread, and its speed-up over
  the inline loop (worth it only where a second core is free: measure on the robot PC);
* DDS codecs and loopback latency (``codec_*``, ``idl_*``, ``dds_state_to_cmd_us``) when the DDS layer's
  benchmark is available;
* telemetry on/off tick p99 when the telemetry benchmark is available;
* ``reference_us`` — showing the reference motion per tick from a motion library (with and without motion
  windows, during a blend) against the baked graph's copy (``bat_deploy.apps.bench_reference``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def bench_sim(task_path: str | None = None, parallel_inference: bool = False) -> dict[str, Any]:
    """Real-time factor of the default task with both controllers, and the physics-only ceiling
    (``parallel_inference``: the tracker's graph on a worker thread, see ``bat_deploy.policy.parallel``)."""
    from bat_deploy.config.bundle import load_bundle
    from bat_deploy.config.tasks import load_task
    from bat_deploy.core.tick_record import STAGES
    from bat_deploy.io.trace import TraceSink
    from bat_deploy.operators.scripted import ScriptedOperator
    from bat_deploy.runtime.loop import RunConfig, Runtime
    from sim2sim.mujoco_backend import MujocoBackend
    from sim2sim.physics import PHYSICS_DT_S, ElasticBand, measure_physics_rate

    bundle = load_bundle()
    task = load_task(task_path, bundle.control_dt, motions=bundle.motion_frames)
    physics_before = measure_physics_rate(steps=3000) * PHYSICS_DT_S
    be = MujocoBackend(elastic_band=ElasticBand())
    trace = TraceSink(bundle.robot.num_joints, int((task.duration_s + 40) / bundle.control_dt))
    rt = Runtime(be, bundle, task, operators=[ScriptedOperator(on_run=be.release_elastic_band)], sinks=[trace],
                 config=RunConfig(max_s=task.duration_s + 30, parallel_inference=parallel_inference))
    t0 = time.perf_counter()
    rt.run()
    wall = time.perf_counter() - t0
    physics_after = measure_physics_rate(steps=3000) * PHYSICS_DT_S
    rows = trace.data
    sim_s = float(rows["t"][-1] - rows["t"][0])
    physics_rtf = 0.5 * (physics_before + physics_after)
    stages = {name: {"p50": round(float(np.percentile(rows["stage_us"][:, i], 50)), 1),
                     "p99": round(float(np.percentile(rows["stage_us"][:, i], 99)), 1)}
              for i, name in enumerate(STAGES)}
    return {"sim_rtf": round(sim_s / wall, 2), "physics_rtf": round(physics_rtf, 2),
            "sim_over_physics": round(sim_s / wall / physics_rtf, 3), "sim_s": round(sim_s, 2),
            "wall_s": round(wall, 3), "task_ok": rt.stop_reason == "task complete" and not rt.falls,
            "tick_us": stages}


def main_bench(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``bat-deploy bench``."""
    p = argparse.ArgumentParser(prog="bat-deploy bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--json", type=Path, help="write the figures here")
    p.add_argument("--only", default="sim,dds,telemetry,reference", help="sections to run (comma-separated)")
    a = p.parse_args(argv)
    from rich.console import Console

    console = Console()
    sections = set(a.only.split(","))
    result: dict[str, Any] = {}
    if "sim" in sections:
        with console.status("sim2sim real-time factor (default task, both controllers)..."):
            result.update(bench_sim())
        console.print(f"sim2sim: [bold]{result['sim_rtf']}x[/] real time  (physics-only ceiling "
                      f"{result['physics_rtf']}x, ratio {result['sim_over_physics']}); tick p50/p99 "
                      f"{result['tick_us']['total']['p50']}/{result['tick_us']['total']['p99']} us")
        with console.status("the same with the tracker's graph on a worker thread..."):
            par = bench_sim(parallel_inference=True)
        result["parallel_inference"] = {k: par[k] for k in ("sim_rtf", "physics_rtf", "task_ok", "tick_us")}
        ratio = par["sim_rtf"] / result["sim_rtf"]
        result["parallel_inference"]["speedup"] = round(ratio, 3)
        console.print(f"  --parallel-inference: {par['sim_rtf']}x real time ({ratio:.2f}x the inline loop); tick "
                      f"p50/p99 {par['tick_us']['total']['p50']}/{par['tick_us']['total']['p99']} us")
    if "dds" in sections:
        try:
            from bat_deploy.apps.bench_dds import bench_dds
        except ImportError:
            bench_dds = None
        if bench_dds is not None:
            with console.status("DDS codecs and loopback latency..."):
                dds = bench_dds()
            result.update(dds)
            for k, v in dds.items():
                console.print(f"{k}: {v}")
    if "reference" in sections:
        from bat_deploy.apps.bench_reference import bench_reference

        with console.status("reference motion per tick (library vs the baked graph's copy)..."):
            result["reference_us"] = bench_reference()
        console.print(f"reference per tick (us, median): {result['reference_us']}")
    if "telemetry" in sections:
        try:
            from bat_deploy.apps.bench_telemetry import bench_telemetry
        except ImportError:
            bench_telemetry = None
        if bench_telemetry is not None:
            with console.status("telemetry on/off tick timing..."):
                tel = bench_telemetry()
            result["telemetry"] = tel
            console.print(f"telemetry: {json.dumps(tel)[:400]}")
    if a.json:
        a.json.write_text(json.dumps(result, indent=2) + "\n")
        console.print(f"wrote {a.json}")
    return 0
