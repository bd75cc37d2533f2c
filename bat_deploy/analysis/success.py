"""When a task segment counts as done: the one set of rules that ``bat-deploy``'s end-of-run summary and
``bat-eval``'s metrics both apply.

Each caller measures what it can (:class:`SegmentEvidence`; a figure it cannot measure is None and its rule
is skipped with a note, e.g. pelvis drift on the robot) and :func:`judge_segment` decides. A segment's
``status`` is one of:

* ``ok`` — every rule below held;
* ``not reached`` — it never ran (rule ``reached``);
* ``not completed`` — it started but the run left it before its end (a fault, ``--max-s``, an operator's
  stop: rule ``completed``; a fault or fall inside it also breaks ``no_fault`` / ``no_fall``);
* ``failed`` — it ran to its end and broke at least one rule.

Rules (each failure is reported as ``{"rule": name, "detail": what was measured against what}``):

* ``no_fall``: no fall while it ran, nor after a fault tripped inside it (the fall the fault began);
* ``no_fault``: no fault tripped DAMP inside it (an operator's stop or e-stop is not a fault);
* ``live_state``: the robot's state never froze for ``frozen_max_s`` or longer (the same reading tick after
  tick, or a lowstate tick that stood still) and never went backwards;
* stand — ``stand_drift``: pelvis drift after a settle <= ``stand_max_drift_m`` (needs a position: sim only);
* walk — ``walk_velocity``: mean planar velocity error, measured each tick in the robot's heading frame,
  <= ``walk_vel_err_max_mps + walk_vel_err_rel * |v_cmd|`` (needs a velocity: sim only), and
  ``walk_yaw_rate``: mean yaw-rate error <= ``walk_yaw_err_max_rps`` (the IMU's yaw: robot and sim);
* dance — ``dance_played``: the phrase reached its last frame, and ``dance_tracking``: mean |q - q_ref| <=
  ``dance_joint_err_max_rad``.

Velocities come from :func:`heading_frame_velocity` (planar velocity rotated into the heading of the same
tick, so a walk that also turns scores 100% when it tracks perfectly) and are reduced by
:func:`velocity_errors`; both callers use these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

STATUSES = ("ok", "failed", "not completed", "not reached")
"""The values of a segment's ``status``."""


@dataclass(frozen=True)
class SuccessCriteria:
    """Thresholds of the success rules (see the module docstring).

    Attributes:
        dance_joint_err_max_rad: Largest mean abs joint error (all joints) of a dance segment (rad).
        walk_vel_err_max_mps: Allowed mean planar velocity error of a walk segment at zero command (m/s).
        walk_vel_err_rel: ... plus this fraction of the commanded planar speed (pi_D reaches ~80% of it).
        walk_yaw_err_max_rps: Largest mean yaw-rate error of a walk segment (rad/s).
        push_survival_s: A push is survived when no fall follows within this time (s; evaluation only).
        stand_max_drift_m: Largest pelvis drift of a stand segment after its settle (m).
        frozen_max_s: A state that stays bit-identical (or a lowstate tick that stands still) this long
            breaks ``live_state`` (s).
    """

    dance_joint_err_max_rad: float = 0.2
    walk_vel_err_max_mps: float = 0.1
    walk_vel_err_rel: float = 0.5
    walk_yaw_err_max_rps: float = 0.3
    push_survival_s: float = 2.0
    stand_max_drift_m: float = 0.15
    frozen_max_s: float = 0.1


STAND_SETTLE_S = 1.0
"""A stand's drift is measured from this long after its start (at most half the segment): a stand that
follows a walk first has to stop."""


@dataclass
class SegmentEvidence:
    """What was measured of one segment (None: not measurable with this backend).

    Attributes:
        kind: ``stand``, ``walk`` or ``dance``. duration_s: Its planned length (s).
        ran_s: How long it ran (s of RUN ticks); 0 when never reached.
        completed: The task runner ran it to its end.
        fall: ``(t_s, cause)`` of the fall charged to it (t in s since RUN), or None.
        fault: ``(t_s, reason)`` of a fault that tripped DAMP inside it, or None.
        stopped_by: What cut it short when it is not completed ("" unknown), e.g. "time limit 5 s".
        frozen_s: Longest stretch of frozen state (s). backwards: Times the lowstate tick went backwards.
        cmd_speed_mps: Commanded planar speed (m/s). cmd_yaw_rps: Commanded yaw rate (rad/s).
        vel_err_mps, yaw_err_rps: Mean planar velocity / yaw-rate errors (:func:`velocity_errors`).
        speed_mps: Mean speed along the command in the heading frame (m/s). yaw_rate_rps: Mean yaw rate.
        drift_m: Pelvis drift after the settle (m). joint_err_rad: Mean |q - q_ref| (rad).
        frames_done: A dance phrase reached its last frame (None: not a dance).
    """

    kind: str
    duration_s: float
    ran_s: float = 0.0
    completed: bool = False
    fall: tuple[float, str] | None = None
    fault: tuple[float, str] | None = None
    stopped_by: str = ""
    frozen_s: float = 0.0
    backwards: int = 0
    cmd_speed_mps: float = 0.0
    cmd_yaw_rps: float = 0.0
    vel_err_mps: float | None = None
    yaw_err_rps: float | None = None
    speed_mps: float | None = None
    yaw_rate_rps: float | None = None
    drift_m: float | None = None
    joint_err_rad: float | None = None
    frames_done: bool | None = None
    pushed: bool = False


@dataclass
class Verdict:
    """The decision on one segment: ``success``, ``status`` (one of :data:`STATUSES`), the broken rules
    (``failures``: ``{"rule", "detail"}``) and ``notes`` (rules skipped because a figure was not measured)."""

    success: bool
    status: str
    failures: list[dict[str, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _num(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def judge_segment(ev: SegmentEvidence, crit: SuccessCriteria) -> Verdict:
    """Apply the rules of the module docstring to one segment."""
    fails: list[dict[str, str]] = []
    notes: list[str] = []

    def fail(rule: str, detail: str) -> None:
        fails.append({"rule": rule, "detail": detail})

    if ev.ran_s <= 0.0:
        fail("reached", "never ran" + (f" ({ev.stopped_by})" if ev.stopped_by else ""))
        return Verdict(False, "not reached", fails)
    if ev.fall is not None:
        fail("no_fall", f"fell at {ev.fall[0]:.1f} s ({ev.fall[1]})")
    if ev.fault is not None:
        fail("no_fault", f"fault at {ev.fault[0]:.1f} s: {ev.fault[1]}")
    if not ev.completed:
        fail("completed", f"not completed: ran {ev.ran_s:.2f} of {ev.duration_s:.2f} s"
             + (f" ({ev.stopped_by})" if ev.stopped_by else ""))
    if ev.frozen_s >= crit.frozen_max_s - 1e-9:
        fail("live_state", f"state frozen for {ev.frozen_s:.2f} s (the same reading tick after tick)")
    if ev.backwards:
        fail("live_state", f"lowstate tick went backwards {ev.backwards} time(s) (another robot or a replay?)")
    if ev.kind == "stand":
        if ev.pushed:
            notes.append("stand_drift: not judged (pushed; judged by push survival)")
        elif not _num(ev.drift_m):
            notes.append("stand_drift: pelvis position not measured")
        elif ev.drift_m > crit.stand_max_drift_m:  # type: ignore[operator]
            fail("stand_drift", f"drifted {ev.drift_m:.2f} m > {crit.stand_max_drift_m:.2f} m")
    elif ev.kind == "walk":
        allowed = crit.walk_vel_err_max_mps + crit.walk_vel_err_rel * ev.cmd_speed_mps
        if not _num(ev.vel_err_mps):
            notes.append("walk_velocity: pelvis velocity not measured")
        elif ev.vel_err_mps > allowed:  # type: ignore[operator]
            fail("walk_velocity", f"walk velocity error {ev.vel_err_mps:.2f} m/s > {allowed:.2f} m/s")
        if not _num(ev.yaw_err_rps):
            notes.append("walk_yaw_rate: yaw rate not measured")
        elif ev.yaw_err_rps > crit.walk_yaw_err_max_rps:  # type: ignore[operator]
            fail("walk_yaw_rate", f"walk yaw-rate error {ev.yaw_err_rps:.2f} rad/s > "
                 f"{crit.walk_yaw_err_max_rps:.2f} rad/s")
    elif ev.kind == "dance":
        if not ev.frames_done:
            fail("dance_played", "the phrase did not reach its last frame")
        if not _num(ev.joint_err_rad):
            fail("dance_tracking", "no tracked ticks")
        elif ev.joint_err_rad > crit.dance_joint_err_max_rad:  # type: ignore[operator]
            fail("dance_tracking", f"dance joint error {ev.joint_err_rad:.2f} rad > "
                 f"{crit.dance_joint_err_max_rad:.2f} rad")
    status = "ok" if not fails else "not completed" if not ev.completed else "failed"
    return Verdict(not fails, status, fails, notes)


def yaw_of(quat_wxyz: np.ndarray) -> np.ndarray:
    """Heading (rad, about world z) of quaternions ``(T, 4)`` wxyz, unwrapped along T."""
    q = quat_wxyz.astype(np.float64)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def heading_frame_velocity(pos_w: np.ndarray, yaw: np.ndarray, dt: float) -> np.ndarray:
    """Per-tick (vx, vy) in the heading frame of that tick (m/s) and yaw rate (rad/s), shape (T-1, 3),
    from pelvis positions ``pos_w`` (T, >=2, m, world) and unwrapped headings ``yaw`` (T,) sampled every
    ``dt`` s. Row k covers the step k -> k+1, rotated by the heading at its midpoint."""
    d = np.diff(pos_w[:, :2].astype(np.float64), axis=0) / dt
    mid = 0.5 * (yaw[1:] + yaw[:-1])
    c, s = np.cos(mid), np.sin(mid)
    out = np.empty((d.shape[0], 3))
    out[:, 0] = c * d[:, 0] + s * d[:, 1]
    out[:, 1] = -s * d[:, 0] + c * d[:, 1]
    out[:, 2] = np.diff(yaw) / dt
    return out


def velocity_errors(vel: np.ndarray, cmd: np.ndarray) -> dict[str, float]:
    """Means over ticks of a measured heading-frame velocity ``vel`` (T, 3: vx, vy m/s, yaw rate rad/s)
    against the command ``cmd`` (T, 3): ``vel_err`` (|planar error|, m/s), ``yaw_err`` (|yaw-rate error|,
    rad/s), ``speed`` (velocity along the command direction, m/s; NaN at zero command) and ``yaw_rate``.
    NaN where there are no ticks."""
    if not len(vel):
        nan = float("nan")
        return {"vel_err": nan, "yaw_err": nan, "speed": nan, "yaw_rate": nan}
    v, c = vel.astype(np.float64), cmd.astype(np.float64)
    dv = c - v
    norm = np.hypot(c[:, 0], c[:, 1])
    moving = norm > 1e-6
    along = (v[moving, 0] * c[moving, 0] + v[moving, 1] * c[moving, 1]) / norm[moving]
    return {"vel_err": float(np.mean(np.hypot(dv[:, 0], dv[:, 1]))), "yaw_err": float(np.mean(np.abs(dv[:, 2]))),
            "speed": float(along.mean()) if along.size else float("nan"), "yaw_rate": float(v[:, 2].mean())}


def failure_lines(segments: list[dict[str, Any]]) -> list[str]:
    """One line per broken rule of summary segments (``name``, ``failures``): ``"walk1: walk_velocity: ..."``."""
    return [f"{s['name']}: {f['rule']}: {f['detail']}" for s in segments for f in s.get("failures", [])]


__all__ = ["STAND_SETTLE_S", "STATUSES", "SegmentEvidence", "SuccessCriteria", "Verdict", "failure_lines",
           "heading_frame_velocity", "judge_segment", "velocity_errors", "yaw_of"]
