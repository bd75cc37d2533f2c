"""The end-of-run summary tells the truth: falls, faults, cut-short and frozen segments fail with the rule
they broke, walk speed is measured in the heading frame each tick, times count from RUN, and the summary
covers every tick of a run longer than the in-memory trace."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bat_deploy.analysis.segment_tally import SegmentTally
from bat_deploy.analysis.success import SuccessCriteria
from bat_deploy.analysis.summary import RunFacts, build_summary
from bat_deploy.config.tasks import parse_task
from bat_deploy.core.enums import Mode
from bat_deploy.core.tick_record import tick_dtype
from bat_deploy.io.trace import TraceSink

DT = 0.02
PRE_S = 5.0  # clock time before RUN (start-up): the summary's times must not include it


def _task(segments: list[dict]) -> object:
    return parse_task({"name": "t", "segments": segments}, "<test>", DT, 6574)


def _rows(task, run_s: float | None = None, sim: bool = True, fault_at_s: float | None = None,
          frozen: tuple[float, float] | None = None, seed: int = 0) -> np.ndarray:
    """Tick records of a start-up then a run that tracks the task's command perfectly (pelvis integrated in
    its heading frame, IMU yaw turning at the commanded rate), ending in RUN after ``run_s`` s or in DAMP at
    ``fault_at_s`` s since RUN. ``frozen``: (from, to) s since RUN where the reading repeats itself."""
    rng = np.random.default_rng(seed)
    run_s = task.duration_s if run_s is None else run_s
    n_pre, n_run = int(PRE_S / DT), round(run_s / DT)
    n_damp = 25 if fault_at_s is not None else 0
    if fault_at_s is not None:
        n_run = round(fault_at_s / DT)
    rows = np.zeros(n_pre + n_run + n_damp, dtype=tick_dtype(29))
    rows["t"] = np.arange(rows.size) * DT
    rows["tick"] = np.arange(rows.size)
    rows["robot_tick"] = 1000 + 10 * np.arange(rows.size)
    rows["mode"][:n_pre] = Mode.HOLD
    rows["mode"][n_pre:n_pre + n_run] = Mode.RUN
    rows["mode"][n_pre + n_run:] = Mode.DAMP
    rows["segment"] = -1
    rows["q"] = rng.normal(0, 0.01, (rows.size, 29))
    rows["dq"] = rng.normal(0, 0.1, (rows.size, 29))
    rows["gyro"] = rng.normal(0, 0.01, (rows.size, 3))
    rows["q_ref"] = 0.0
    pos, yaw = np.zeros(2), 0.0
    ends = np.cumsum([s.duration_s for s in task.segments])
    for k in range(rows.size):
        if rows["mode"][k] == Mode.RUN:
            ts = (k - n_pre) * DT
            i = min(int(np.searchsorted(ends, ts + 1e-9, side="right")), len(ends) - 1)
            rows["segment"][k] = i
            vx, vy, wz = task.segments[i].vel
            rows["cmd_vel"][k] = (vx, vy, wz)
            c, s = math.cos(yaw + 0.5 * wz * DT), math.sin(yaw + 0.5 * wz * DT)
            pos = pos + DT * np.array([c * vx - s * vy, s * vx + c * vy])
            yaw += wz * DT
        rows["imu_quat_wxyz"][k] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        rows["base_pos_w"][k] = (*pos, 0.78) if sim else np.nan
        if frozen is not None and k > 0 and frozen[0] <= (k - n_pre) * DT < frozen[1]:
            for f in ("q", "dq", "imu_quat_wxyz", "gyro", "robot_tick"):
                rows[f][k] = rows[f][k - 1]
    return rows


def _summary(task, rows: np.ndarray, falls=(), stop="task complete", fault_at_s: float | None = None,
             completed: list[bool] | None = None, trace_ticks: int | None = None) -> dict:
    tally = SegmentTally(DT, lambda: task)
    trace = TraceSink(29, trace_ticks or rows.size, on_block=tally.fold)
    for r in rows:
        trace.on_tick(r)
    trace.flush()
    t_run = PRE_S
    transitions = [] if fault_at_s is None else [(t_run + fault_at_s, "excessive_tilt: pelvis tilt 61 deg")]
    if completed is None:
        done_s = (rows["mode"] == Mode.RUN).sum() * DT
        completed = list(np.cumsum([s.duration_s for s in task.segments]) <= done_s + 1e-6)
    facts = RunFacts(task=task, stop_reason=stop, falls=[(t_run + t, c) for t, c in falls], switches=[],
                     wall_s=1.0, sim_s=float(rows["t"][-1]), backend="test", frames_done=[False] * len(completed),
                     completed=completed, damp_transitions=transitions)
    return build_summary(tally, facts, DT, None)


def _rules(seg: dict) -> list[str]:
    return [f["rule"] for f in seg["failures"]]


def test_a_walk_that_turns_scores_full_speed_when_tracked_perfectly() -> None:
    task = _task([{"kind": "stand", "duration_s": 2}, {"kind": "walk", "duration_s": 6, "vx": 0.5,
                                                       "yaw_rate": 0.5}])
    s = _summary(task, _rows(task))
    walk = s["segments"][1]
    # along the starting heading this walk covers ~78% of its path; in the heading frame of each tick, 100%
    assert walk["speed_mps"] == pytest.approx(0.5, rel=0.01)
    assert walk["vel_err_mps"] < 0.01 and walk["yaw_rate_rad_s"] == pytest.approx(0.5, rel=0.01)
    assert walk["status"] == "ok" and s["success"], s["failures"]


def test_a_stand_in_which_the_robot_fell_fails_naming_the_rule() -> None:
    task = _task([{"kind": "stand", "duration_s": 4}])
    # tilt fault at 0.92 s, the robot lands 1.3 s later, in DAMP (outside the segment's RUN ticks)
    s = _summary(task, _rows(task, fault_at_s=0.92), falls=[(2.2, "non-foot contact with the floor")],
                 stop="DAMP: excessive_tilt: pelvis tilt 61 deg", fault_at_s=0.92)
    stand = s["segments"][0]
    assert not s["success"] and stand["status"] == "not completed"
    assert {"no_fall", "no_fault", "completed"} <= set(_rules(stand))
    detail = {f["rule"]: f["detail"] for f in stand["failures"]}
    assert detail["completed"].startswith("not completed: ran 0.92 of 4.00 s")
    assert detail["no_fall"].startswith("fell at 2.2 s")  # s since RUN, not since the process started
    assert s["fall_details"][0]["t"] == pytest.approx(2.2) and s["time_base"] == "s since RUN"


def test_a_walk_cut_short_by_the_time_limit_is_not_completed() -> None:
    task = _task([{"kind": "walk", "duration_s": 4, "vx": 0.4}])
    s = _summary(task, _rows(task, run_s=1.5), stop="time limit 1.5 s")
    walk = s["segments"][0]
    assert walk["status"] == "not completed" and not walk["success"] and not s["success"]
    assert _rules(walk) == ["completed"] and "time limit 1.5 s" in walk["failures"][0]["detail"]


def test_on_the_robot_a_fall_fails_the_segment_and_a_frozen_state_is_reported() -> None:
    task = _task([{"kind": "stand", "duration_s": 2}, {"kind": "walk", "duration_s": 4, "vx": 0.4}])
    robot = _rows(task, sim=False, frozen=(3.0, 3.6))
    s = _summary(task, robot)
    walk = s["segments"][1]
    assert walk["status"] == "failed" and _rules(walk) == ["live_state"]
    assert walk["frozen_s"] == pytest.approx(0.6, abs=0.03)
    assert "walk_velocity: pelvis velocity not measured" in walk["notes"]  # not judged, and it says so
    fell = _summary(task, _rows(task, sim=False), falls=[(1.0, "pelvis tilt 70 deg (IMU)")])
    assert fell["segments"][0]["status"] == "failed" and _rules(fell["segments"][0]) == ["no_fall"]


def test_summary_of_a_run_longer_than_the_trace_covers_every_tick() -> None:
    task = _task([{"kind": "stand", "duration_s": 200}, {"kind": "walk", "duration_s": 200, "vx": 0.4,
                                                         "yaw_rate": 0.3}])
    rows = _rows(task)
    full = _summary(task, rows)
    bounded = _summary(task, rows, trace_ticks=1000)  # the ring holds 20 s of the run's 405 s
    assert bounded["segments"] == full["segments"]
    assert [s["ran_s"] for s in bounded["segments"]] == [200.0, 200.0]
    trace = TraceSink(29, 1000)
    for r in rows:
        trace.on_tick(r)
    assert trace.rows.size == 1000 and trace.truncated and trace.data["tick"][-1] == rows["tick"][-1]


def test_eval_and_summary_share_one_success_module() -> None:
    from sim2sim.eval import metrics, suite

    assert suite.SuccessCriteria is SuccessCriteria
    assert metrics.judge_segment.__module__ == "bat_deploy.analysis.success"


def test_the_end_table_shows_overruns_and_lateness(capsys) -> None:
    from bat_deploy.apps.cli import _print_summary

    task = _task([{"kind": "stand", "duration_s": 2}])
    s = _summary(task, _rows(task))
    s["realtime"].update(paced=True, overruns=37, overrun_pct=18.5, late_wakes=12,
                         lateness_ms={"mean": 0.8, "max": 41.0})
    _print_summary(s)
    out = capsys.readouterr().out
    assert "overruns: 37 (18.5% of ticks)" in out and "lateness mean/max: 0.8/41.0 ms" in out


def test_report_counts_time_from_run(tmp_path) -> None:
    from bat_deploy.analysis.report import report
    from bat_deploy.apps.synthetic import SyntheticRun
    from bat_deploy.core.tick_record import new_tick_record
    from bat_deploy.io.recording.mcap_recorder import McapRecorder

    rec_sink = McapRecorder(tmp_path / "run.mcap", 29, capacity=600)
    rec_sink.on_start({"task": "t", "control_dt": 0.02})
    producer, rec = SyntheticRun(seed=1, fault_at_s=6.0), new_tick_record(29)
    for i in range(400):
        for e in producer.fill(rec, i, i * 0.02):
            rec_sink.on_event(e)
        rec_sink.on_tick(rec)
    rec_sink.close()
    summary = report(tmp_path / "run.mcap", plots=False)
    assert summary["time_base"] == "s since RUN"  # RUN begins 1.8 s into the synthetic run, its fault at 6 s
    assert summary["faults"] and summary["faults"][0]["t"] == pytest.approx(6.0 - 1.8, abs=0.03)
