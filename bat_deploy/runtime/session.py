"""One run from the command line: build the runtime around a backend, run it with a progress bar,
record it, and summarise it into a run folder.

The same function serves ``--sim mujoco`` and ``--robot g1``; only the backend and the operator sources
differ (a scripted start in unattended simulation; remote, keyboard and network on the robot).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from bat_deploy.analysis.segment_tally import SegmentTally
from bat_deploy.analysis.summary import RunFacts, build_summary, plot_timeline, write_summary
from bat_deploy.config.bundle import Bundle
from bat_deploy.config.tasks import Task
from bat_deploy.core.backend import RobotBackend
from bat_deploy.core.tick_record import RunSink
from bat_deploy.io.trace import TraceSink
from bat_deploy.operators.request import OperatorSource
from bat_deploy.runtime.loop import RunConfig, Runtime
from bat_deploy.runtime.signals import signals_deferred
from bat_deploy.safety.state_machine import RUN
from bat_deploy.switching.modes import DecisionMode

TRACE_S = 600.0
"""The in-memory trace keeps the latest this many seconds of ticks (the timeline plot); the summary's
figures cover every tick of the run and the MCAP record keeps everything."""


@dataclass
class SessionOptions:
    """Where and how to run.

    Attributes:
        run_root: Parent folder of run folders.
        label: Suffix of the run folder name (e.g. ``sim`` or ``g1``).
        record: Write an MCAP record of every tick.
        progress: Show a progress bar.
        summary_path: Also write the summary JSON here.
        max_s: Hard limit on the run, counted from RUN (s of the backend clock). None: no limit when the
            run holds (the robot), else the task's length + 30 s.
        foxglove_port: Serve the run live to Foxglove on this loopback port and write ``foxglove.mcap``
            (None = neither; 0 = any free port).
        foxglove_host: Loopback address the Foxglove server listens on.
    """

    run_root: Path = Path("runs")
    label: str = "sim"
    record: bool = True
    progress: bool = True
    summary_path: Path | None = None
    max_s: float | None = None
    foxglove_port: int | None = None
    foxglove_host: str = "127.0.0.1"


def new_run_dir(root: Path, label: str) -> Path:
    """A fresh ``<root>/<UTC yyyymmdd-hhmmss>_<label>`` folder (suffixed when it exists)."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    path = root / f"{stamp}_{label}"
    k = 1
    while path.exists():
        k += 1
        path = root / f"{stamp}_{label}-{k}"
    path.mkdir(parents=True)
    return path


def run_session(backend: RobotBackend, bundle: Bundle, task: Task, operators: Sequence[OperatorSource],
                opts: SessionOptions, mode: DecisionMode | None = None, extra_sinks: Sequence[RunSink] = (),
                config: RunConfig | None = None, mjcf_path: str | None = None,
                tasks: dict[str, Task] | None = None) -> dict[str, Any]:
    """Run one session and return its summary (also written to ``<run_dir>/summary.json``).

    ``tasks`` are the tasks an operator may select by name before RUN (``task`` runs unless another is
    selected); the summary describes the task that ran. However the run ends (its end, Ctrl-C, a
    termination signal, an exception), the robot is damped first and the summary is written and the record
    closed; then the exception, if any, is re-raised."""
    cfg = config or RunConfig()
    max_s = opts.max_s if opts.max_s is not None else None if cfg.hold else task.duration_s + 30.0
    cfg = replace(cfg, max_s=max_s)
    run_dir = new_run_dir(opts.run_root, opts.label)
    rt: Runtime | None = None
    tally = SegmentTally(bundle.control_dt, lambda: rt.task if rt is not None else task)
    # a bounded ring (the latest TRACE_S for the timeline); the summary's sums see every tick
    trace = TraceSink(bundle.robot.num_joints, int(min(max_s or TRACE_S, TRACE_S) / bundle.control_dt) + 10,
                      on_block=tally.fold)
    sinks: list[RunSink] = [trace, *extra_sinks]
    recorder = None
    if opts.record:
        from bat_deploy.io.recording.mcap_recorder import McapRecorder, check_free_space

        check_free_space(run_dir, cfg.max_s)
        recorder = McapRecorder(run_dir / "run.mcap", bundle.robot.num_joints)
        sinks.append(recorder)
        for op in operators:  # operator sources that take commands over the network record their acks
            record_to = getattr(op, "record_to", None)
            if record_to is not None:
                record_to(recorder)
    if opts.foxglove_port is not None:
        from bat_deploy.io.foxglove.sink import FoxgloveSink
        from robot_configs import MJCF_PATH

        fox = FoxgloveSink(bundle.robot, mjcf_path or MJCF_PATH, port=opts.foxglove_port, host=opts.foxglove_host,
                           mcap_path=run_dir / "foxglove.mcap")
        sinks.append(fox)
        if opts.progress:
            print(f"bat-deploy: Foxglove: ws://{opts.foxglove_host}:{fox.port} (open connection in Foxglove; "
                  f"layout docs/foxglove_layout.json)", file=sys.stderr)
    progress_hook = None
    progress_ctx = None
    if opts.progress:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        progress_ctx = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                                TextColumn("{task.fields[info]}"), TimeElapsedColumn(), transient=False)
        bar = progress_ctx.add_task("waiting for start", total=task.duration_s, info="")

        def progress_hook(rt: Runtime) -> None:
            if rt.tick % 25:
                return
            if rt.sm.mode == RUN and rt.run_t0 is not None:
                seg = rt.task_runner.segment
                dur = rt.task.duration_s
                progress_ctx.update(bar, total=dur, completed=min(dur, float(rt.rec["t"]) - rt.run_t0),
                                    description=f"RUN {seg.name}",
                                    info=f"{rt.controllers[rt.switcher.active].name}  switches {len(rt.switches)}")
            else:
                progress_ctx.update(bar, description=rt.sm.mode_name, info=rt.sm.reason)

    rt = Runtime(backend, bundle, task, mode=mode, operators=operators, sinks=sinks, config=cfg,
                 mjcf_path=mjcf_path, on_tick=progress_hook, tasks=tasks)
    wall0 = time.perf_counter()
    failure: BaseException | None = None
    try:
        if progress_ctx is not None:
            progress_ctx.start()
        rt.run()
    except BaseException as exc:  # damped and closed by Runtime.run; summarised below, then re-raised
        failure = exc
    finally:
        if progress_ctx is not None:
            progress_ctx.stop()
    if failure is not None and rt.tick == 0:
        raise failure  # refused before the first tick (no robot, another controller): not a run to summarise
    with signals_deferred():
        summary = _summarise(rt, bundle, opts, run_dir, wall0, trace, tally, recorder)
    if failure is not None:
        raise failure
    return summary


def _summarise(rt: Runtime, bundle: Bundle, opts: SessionOptions, run_dir: Path, wall0: float,
               trace: TraceSink, tally: SegmentTally, recorder: Any) -> dict[str, Any]:
    """Build and write the summary (and the timeline plot) of a finished run."""
    wall = time.perf_counter() - wall0
    trace.flush()
    task = rt.task  # an operator may have selected another one
    sim_s = (tally.t_last - tally.t_first) if tally.t_first is not None and tally.t_last is not None else 0.0
    backend = rt.backend
    facts = RunFacts(task=task, stop_reason=rt.stop_reason or "interrupted",
                     falls=rt.falls, switches=rt.switches, wall_s=wall, sim_s=sim_s, backend=backend.name,
                     frames_done=_frames_done(rt, task), completed=_completed(rt, task),
                     damp_transitions=[(t, why) for t, _a, b, why in rt.sm.transitions if b == "DAMP"],
                     realtime=bool(backend.realtime), overruns=rt.overruns, late=rt.lateness.as_dict())
    summary = build_summary(tally, facts, bundle.control_dt, run_dir)
    record = recorder.status() if recorder is not None else {"complete": False, "error": "not recorded (--no-record)"}
    summary["recorded"] = bool(recorder is not None and record["complete"])
    summary["record"] = record
    if recorder is not None and not record["complete"]:
        summary["failures"].append(f"record: incomplete: {record['error']}")
        summary["success"] = False
    summary["bundle"] = bundle.name
    summary["max_s"] = rt.cfg.max_s
    summary["switch_mode"] = rt.switcher.mode.name
    if rt.learned is not None:  # the learned switcher's decisions: how often the fusion trusted pi_sw
        summary["switcher"] = {**rt.learned.counters(), "delta": rt.learned.delta}
    write_summary(summary, run_dir / "summary.json")
    if opts.summary_path is not None:
        write_summary(summary, Path(opts.summary_path))
    plot_timeline(trace.data, task, run_dir / "timeline.png", run_t0=tally.run_t0, truncated=trace.truncated)
    return summary


def _completed(rt: Runtime, task: Task) -> list[bool]:
    """Per segment: the task runner ran it to its end."""
    tr = rt.task_runner
    return [i < tr.index or (i == tr.index and tr.done) for i in range(len(task.segments))]


def _frames_done(rt: Runtime, task: Task) -> list[bool]:
    tr = rt.task_runner
    done = []
    for i, s in enumerate(task.segments):
        finished = i < tr.index or (i == tr.index and tr.done)
        done.append(bool(s.frames is not None and finished))
    return done
