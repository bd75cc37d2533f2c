"""Per-segment figures of a run, accumulated block by block so that memory does not grow with run length.

:class:`SegmentTally` is fed consecutive blocks of tick records (``bat_deploy.core.tick_record``) in tick
order — by :class:`bat_deploy.io.trace.TraceSink` as its bounded ring wraps, and once more at the end — and
keeps a few running sums per task segment (a 10-hour run costs what a 10-second one does). At the end
:meth:`SegmentTally.evidence` turns them, with the runtime's falls and faults, into the
:class:`~bat_deploy.analysis.success.SegmentEvidence` that :mod:`bat_deploy.analysis.success` judges.

Measured from RUN ticks only: joint error |q - q_ref| (all RUN ticks; the tracker's ticks for a dance),
heading-frame velocity from consecutive pelvis positions (simulation only) and yaw rate from the IMU
(robot and simulation) against the tick's command, pelvis drift after the stand settle, and frozen state
(a reading bit-identical to the previous tick's, or a lowstate tick that stands still) and a lowstate tick
that goes backwards.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bat_deploy.analysis.success import STAND_SETTLE_S, SegmentEvidence, heading_frame_velocity, velocity_errors, yaw_of
from bat_deploy.config.tasks import Task
from bat_deploy.core.enums import Mode, Slot

READING = ("q", "dq", "imu_quat_wxyz", "gyro")
"""The measured fields whose exact repetition from one tick to the next means a frozen state."""
TICK_US_BINS = np.geomspace(1.0, 1e6, 401)
"""Histogram edges of the whole-tick time (us): percentiles within ~3.5% however long the run."""


@dataclass
class _Sums:
    """Running sums of one segment."""

    ticks: int = 0
    t_first: float = math.nan
    t_last: float = math.nan
    err_sum: float = 0.0
    err_n: int = 0
    agile_err_sum: float = 0.0
    agile_err_n: int = 0
    vel_n: int = 0
    vel_err_sum: float = 0.0
    speed_sum: float = 0.0
    speed_n: int = 0
    yaw_n: int = 0
    yaw_err_sum: float = 0.0
    yaw_rate_sum: float = 0.0
    cmd_speed_sum: float = 0.0
    cmd_yaw_sum: float = 0.0
    settle_pos: np.ndarray | None = None
    last_pos: np.ndarray | None = None
    frozen_streak: int = 0
    frozen_max: int = 0
    frozen_ticks: int = 0
    backwards: int = 0


class SegmentTally:
    """Running per-segment sums over tick-record blocks (see the module docstring).

    Args:
        control_dt: Control period (s).
        task_of: The task that runs (read at fold time: an operator may select another before RUN).
    """

    def __init__(self, control_dt: float, task_of: Callable[[], Task]) -> None:
        self.dt = control_dt
        self.task_of = task_of
        self.sums: dict[int, _Sums] = {}
        self._prev: np.ndarray | None = None
        self.run_t0: float | None = None
        """Clock time of the first RUN tick (s): the origin of every time a user reads."""
        self.tick_us_hist = np.zeros(TICK_US_BINS.size - 1, dtype=np.int64)
        """Counts of the whole-tick time (stage ``total``, us) in :data:`TICK_US_BINS`, every tick."""
        self.ticks = 0
        self.t_first: float | None = None
        self.t_last: float | None = None

    def fold(self, block: np.ndarray) -> None:
        """Add a block of consecutive tick records (oldest first; the block that follows the previous one)."""
        if not len(block):
            return
        prev = self._prev
        rows = block if prev is None else np.concatenate([prev[None], block])
        first = 0 if prev is None else 1  # rows[first:] are new; rows[first - 1] is the carried one
        run = rows["mode"] == Mode.RUN
        total_us = np.clip(block["stage_us"][:, -1].astype(np.float64), TICK_US_BINS[0], TICK_US_BINS[-1])
        self.tick_us_hist += np.histogram(total_us, TICK_US_BINS)[0]
        self.ticks += len(block)
        self.t_first = float(block["t"][0]) if self.t_first is None else self.t_first
        self.t_last = float(block["t"][-1])
        if self.run_t0 is None and run[first:].any():
            self.run_t0 = float(rows["t"][first:][run[first:]][0])
        seg = rows["segment"].astype(np.int64)
        new = np.zeros(len(rows), dtype=bool)
        new[first:] = True
        # pairs (k-1, k) of consecutive RUN ticks of one segment: the steps velocities and freezes are read on
        pair = np.zeros(len(rows), dtype=bool)
        pair[1:] = run[1:] & run[:-1] & (seg[1:] == seg[:-1]) & (np.diff(rows["tick"]) == 1)
        same = np.ones(len(rows) - 1, dtype=bool)
        for name in READING:
            a = rows[name].reshape(len(rows), -1)
            same &= (a[1:] == a[:-1]).all(axis=1)
        rt = rows["robot_tick"]
        same |= (rt[1:] == rt[:-1]) & (rt[1:] != 0)
        frozen = np.zeros(len(rows), dtype=bool)
        frozen[1:] = same & pair[1:]
        backwards = np.zeros(len(rows), dtype=bool)
        backwards[1:] = pair[1:] & (rt[1:] < rt[:-1])
        yaw = yaw_of(rows["imu_quat_wxyz"])
        vel = np.full((len(rows), 3), np.nan)
        if len(rows) > 1:
            vel[1:] = heading_frame_velocity(rows["base_pos_w"], yaw, self.dt)
        err = np.abs(rows["q"].astype(np.float64) - rows["q_ref"]).mean(axis=1)
        durations = [s.duration_s for s in self.task_of().segments]
        for i in np.unique(seg[new & run]):
            m = new & run & (seg == i)
            s = self.sums.setdefault(int(i), _Sums())
            self._fold_segment(s, int(i), rows, m, pair, frozen, backwards, vel, err,
                               durations[i] if 0 <= i < len(durations) else math.inf)
        self._prev = rows[-1].copy()

    def _fold_segment(self, s: _Sums, i: int, rows: np.ndarray, m: np.ndarray, pair: np.ndarray,
                      frozen: np.ndarray, backwards: np.ndarray, vel: np.ndarray, err: np.ndarray,
                      duration_s: float) -> None:
        t = rows["t"]
        idx = np.flatnonzero(m)
        if s.ticks == 0:
            s.t_first = float(t[idx[0]])
        s.ticks += idx.size
        s.t_last = float(t[idx[-1]])
        ok = np.isfinite(err) & m
        s.err_sum += float(err[ok].sum())
        s.err_n += int(ok.sum())
        agile = ok & (rows["active"] == Slot.AGILE)
        s.agile_err_sum += float(err[agile].sum())
        s.agile_err_n += int(agile.sum())
        step = m & pair
        cmd = rows["cmd_vel"].astype(np.float64)
        s.cmd_speed_sum += float(np.hypot(cmd[m, 0], cmd[m, 1]).sum())
        s.cmd_yaw_sum += float(cmd[m, 2].sum())
        has_v = step & np.isfinite(vel[:, 0])
        if has_v.any():
            e = velocity_errors(vel[has_v], cmd[has_v])
            n = int(has_v.sum())
            s.vel_err_sum += e["vel_err"] * n
            moving = has_v & (np.hypot(cmd[:, 0], cmd[:, 1]) > 1e-6)
            if moving.any():
                s.speed_sum += velocity_errors(vel[moving], cmd[moving])["speed"] * int(moving.sum())
                s.speed_n += int(moving.sum())
            s.vel_n += n
        has_w = step & np.isfinite(vel[:, 2])
        if has_w.any():
            n = int(has_w.sum())
            s.yaw_err_sum += float(np.abs(cmd[has_w, 2] - vel[has_w, 2]).sum())
            s.yaw_rate_sum += float(vel[has_w, 2].sum())
            s.yaw_n += n
        pos = rows["base_pos_w"].astype(np.float64)
        settle_t = s.t_first + min(STAND_SETTLE_S, 0.5 * duration_s)
        if s.settle_pos is None:
            late = idx[t[idx] >= settle_t - 1e-9]
            if late.size and np.isfinite(pos[late[0]]).all():
                s.settle_pos = pos[late[0], :2].copy()
        if np.isfinite(pos[idx[-1]]).all():
            s.last_pos = pos[idx[-1], :2].copy()
        s.backwards += int((backwards & m).sum())
        for k in idx:  # streaks: at most one block of ticks
            if frozen[k]:
                s.frozen_streak += 1
                s.frozen_ticks += 1
                s.frozen_max = max(s.frozen_max, s.frozen_streak)
            else:
                s.frozen_streak = 0

    def tick_us_percentile(self, p: float) -> float | None:
        """The ``p``-th percentile (0-100) of the whole-tick time over every tick (us; bin centre)."""
        if not self.ticks:
            return None
        k = int(np.searchsorted(np.cumsum(self.tick_us_hist), p / 100.0 * self.ticks))
        k = min(k, self.tick_us_hist.size - 1)
        return float(np.sqrt(TICK_US_BINS[k] * TICK_US_BINS[k + 1]))

    def since_run(self, t: float) -> float:
        """Clock time ``t`` (s) as s since the first RUN tick (unchanged when the run never reached RUN)."""
        return t - self.run_t0 if self.run_t0 is not None else t

    def evidence(self, task: Task, completed: list[bool], falls: list[tuple[float, str]],
                 faults: list[tuple[float, str]], stopped_by: str, fall_after_fault_s: float = 3.0,
                 frames_done: list[bool] | None = None) -> list[SegmentEvidence]:
        """The evidence of every task segment.

        Args:
            task: The task that ran. completed: Per segment, the task runner ran it to its end.
            falls: ``(clock t s, cause)`` of every fall the runtime detected.
            faults: ``(clock t s, reason)`` of every DAMP tripped by a fault (not by an operator's stop).
            stopped_by: Why the run ended (names what cut the last segment short).
            fall_after_fault_s: A fall this soon after a fault inside a segment is charged to that segment.
            frames_done: Per segment, a dance phrase reached its last frame.
        """
        out = []
        dt = self.dt
        for i, seg in enumerate(task.segments):
            s = self.sums.get(i, _Sums())
            ev = SegmentEvidence(kind=seg.kind, duration_s=seg.duration_s, ran_s=s.ticks * dt,
                                 completed=bool(completed[i]) if i < len(completed) else False)
            ev.cmd_speed_mps = s.cmd_speed_sum / s.ticks if s.ticks else math.hypot(*seg.vel[:2])
            ev.cmd_yaw_rps = s.cmd_yaw_sum / s.ticks if s.ticks else seg.vel[2]
            if s.ticks:
                t0, t1 = s.t_first, s.t_last + dt
                fault = next(((t, why) for t, why in faults if t0 <= t <= t1), None)
                end = t1 + (fall_after_fault_s if fault is not None else 0.0)
                fall = next(((t, c) for t, c in falls if t0 <= t <= end), None)
                ev.fault = None if fault is None else (self.since_run(fault[0]), fault[1])
                ev.fall = None if fall is None else (self.since_run(fall[0]), fall[1])
                ev.stopped_by = "" if ev.completed else (fault[1] if fault else stopped_by)
                ev.frozen_s = s.frozen_max * dt
                ev.backwards = s.backwards
                if s.err_n:
                    ev.joint_err_rad = s.err_sum / s.err_n
                if seg.kind == "dance":
                    ev.joint_err_rad = s.agile_err_sum / s.agile_err_n if s.agile_err_n else None
                    ev.frames_done = bool(frames_done[i]) if frames_done else ev.completed
                if s.vel_n:
                    ev.vel_err_mps = s.vel_err_sum / s.vel_n
                if s.speed_n:
                    ev.speed_mps = s.speed_sum / s.speed_n
                if s.yaw_n:
                    ev.yaw_err_rps = s.yaw_err_sum / s.yaw_n
                    ev.yaw_rate_rps = s.yaw_rate_sum / s.yaw_n
                if s.settle_pos is not None and s.last_pos is not None:
                    ev.drift_m = float(np.linalg.norm(s.last_pos - s.settle_pos))
            else:
                ev.stopped_by = stopped_by
            out.append(ev)
        return out


__all__ = ["READING", "SegmentTally"]
