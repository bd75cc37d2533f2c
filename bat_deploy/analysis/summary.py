"""End-of-run summary: per-segment success and tracking figures, falls, switches, real-time factor, and
a PNG timeline of the active controller over joint tracking error.

Segment success criteria (a user's reading of "it did what it was asked"):

* every segment: no fall while it ran;
* stand: pelvis drift <= ``STAND_MAX_DRIFT_M`` after a 1 s settle (sim ground truth; skipped on the robot);
* walk: mean speed along the command (after a 1 s run-up) >= ``WALK_MIN_RATIO`` of the command, and yaw
  rate within ``YAW_TOL`` rad/s of the command;
* dance: the phrase was played to its last frame and mean |q - q_ref| <= ``DANCE_MAX_ERR_RAD``.

``joint_error_rad`` is mean |q - q_ref| over the segment's ticks and joints: q_ref is the reference
motion while the tracker drives a dance, the default pose otherwise.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.analysis.series import CONTROLLER_COLORS
from bat_deploy.config.tasks import Task
from bat_deploy.safety.state_machine import RUN

STAND_MAX_DRIFT_M = 0.15
WALK_MIN_RATIO = 0.6
YAW_TOL = 0.25
DANCE_MAX_ERR_RAD = 0.2


@dataclass
class RunFacts:
    """What the summary needs besides the trace: the task, the outcome and timing."""

    task: Task
    stop_reason: str
    falls: list[tuple[float, str]]
    switches: list[tuple[float, str, str]]
    wall_s: float
    sim_s: float
    backend: str
    frames_done: list[bool]


def _yaw(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    return np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def segment_metrics(rows: np.ndarray, task: Task, falls: list[tuple[float, str]], dt: float,
                    frames_done: list[bool]) -> list[dict[str, Any]]:
    """Per-segment figures and success from the tick records ``rows`` (structured array)."""
    out = []
    run = rows[rows["mode"] == RUN]
    for i, seg in enumerate(task.segments):
        r = run[run["segment"] == i]
        item: dict[str, Any] = {"name": seg.name, "kind": seg.kind, "duration_s": round(seg.duration_s, 3)}
        if r.size == 0:
            item.update(success=False, joint_error_rad=None, note="not reached")
            out.append(item)
            continue
        t0, t1 = float(r["t"][0]), float(r["t"][-1])
        fell = any(t0 <= t <= t1 + dt for t, _ in falls)
        err = float(np.nanmean(np.abs(r["q"] - r["q_ref"])))
        item["joint_error_rad"] = round(err, 4)
        ok = not fell
        pos = r["base_pos_w"].astype(np.float64)
        has_pos = bool(np.isfinite(pos).all())
        if seg.kind == "stand" and has_pos:
            # after a 1 s settle: a stand that follows a walk first has to stop
            k = np.flatnonzero(r["t"] >= t0 + min(1.0, 0.5 * seg.duration_s))
            k0 = int(k[0]) if k.size else 0
            drift = float(np.linalg.norm(pos[-1, :2] - pos[k0, :2]))
            item["drift_m"] = round(drift, 4)
            ok = ok and drift <= STAND_MAX_DRIFT_M
        elif seg.kind == "walk":
            k = r["t"] >= t0 + 1.0
            vx, vy, wz = seg.vel
            yaw = _yaw(r["imu_quat_wxyz"].astype(np.float64))
            if k.sum() > 2:
                span = float(r["t"][k][-1] - r["t"][k][0])
                yaw_rate = float(yaw[k][-1] - yaw[k][0]) / span
                item["yaw_rate_rad_s"] = round(yaw_rate, 4)
                cmd_speed = math.hypot(vx, vy)
                if has_pos and cmd_speed > 0.05:
                    disp = pos[k][-1, :2] - pos[k][0, :2]
                    heading = yaw[k][0]
                    fwd = np.array([math.cos(heading), math.sin(heading)])
                    left = np.array([-fwd[1], fwd[0]])
                    cmd_dir = (vx * fwd + vy * left) / cmd_speed
                    speed = float(disp @ cmd_dir) / span
                    item["speed_mps"] = round(speed, 4)
                    item["commanded_mps"] = round(cmd_speed, 4)
                    ok = ok and speed >= WALK_MIN_RATIO * cmd_speed
                if abs(wz) > 0.05 or abs(yaw_rate) > YAW_TOL:
                    ok = ok and abs(yaw_rate - wz) <= YAW_TOL
        elif seg.kind == "dance":
            agile = r[r["active"] == 1]
            if agile.size:
                item["joint_error_rad"] = round(float(np.nanmean(np.abs(agile["q"] - agile["q_ref"]))), 4)
            item["completed"] = bool(frames_done[i])
            ok = ok and bool(frames_done[i]) and item["joint_error_rad"] <= DANCE_MAX_ERR_RAD
        item["success"] = bool(ok)
        out.append(item)
    return out


def build_summary(rows: np.ndarray, facts: RunFacts, dt: float, run_dir: Path | None) -> dict[str, Any]:
    """The summary dict written to ``summary.json`` (keys: success, falls, switches, real_time_factor,
    run_dir, segments, ...)."""
    segs = segment_metrics(rows, facts.task, facts.falls, dt, facts.frames_done)
    total = rows["stage_us"][:, -1] if rows.size else np.zeros(1)
    return {
        "success": bool(all(s["success"] for s in segs) and not facts.falls),
        "falls": len(facts.falls),
        "fall_details": [{"t": round(t, 3), "cause": c} for t, c in facts.falls],
        "switches": len(facts.switches),
        "switch_details": [{"t": round(t, 3), "from": a, "to": b} for t, a, b in facts.switches],
        "real_time_factor": round(facts.sim_s / facts.wall_s, 2) if facts.wall_s > 0 else None,
        "sim_s": round(facts.sim_s, 3),
        "wall_s": round(facts.wall_s, 3),
        "stop_reason": facts.stop_reason,
        "backend": facts.backend,
        "task": facts.task.name,
        "tick_us": {"p50": round(float(np.percentile(total, 50)), 1), "p99": round(float(np.percentile(total, 99)), 1)},
        "run_dir": str(run_dir) if run_dir else None,
        "segments": segs,
    }


def plot_timeline(rows: np.ndarray, task: Task, path: Path) -> None:
    """PNG: joint tracking error over time with the active controller shaded and segments marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = rows[rows["mode"] == RUN]
    fig, ax = plt.subplots(figsize=(11, 4.0), dpi=110)
    if run.size:
        t = run["t"] - run["t"][0]
        err = np.nanmean(np.abs(run["q"] - run["q_ref"]), axis=1)
        agile = run["active"] == 1
        ax.fill_between(t, 0, 1, where=agile, transform=ax.get_xaxis_transform(), color=CONTROLLER_COLORS["pi_c"],
                        alpha=0.2,
                        step="post", label="pi_C (agile) active")
        ax.fill_between(t, 0, 1, where=~agile, transform=ax.get_xaxis_transform(), color=CONTROLLER_COLORS["pi_d"],
                        alpha=0.12,
                        step="post", label="pi_D (stable) active")
        ax.plot(t, err, color="k", lw=0.8, label="mean |q - q_ref| (rad)")
        for i, s in enumerate(task.segments):
            m = run["segment"] == i
            if m.any():
                ts = float(t[m][0])
                ax.axvline(ts, color="gray", lw=0.6, ls=":")
                ax.text(ts, 0.98, f" {s.name}", transform=ax.get_xaxis_transform(), va="top", fontsize=8)
    ax.set_xlabel("time since RUN (s)")
    ax.set_ylabel("joint tracking error (rad)")
    ax.set_title(f"{task.name}: active controller over joint tracking error")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=8, ncol=3, frameon=False)
    else:
        ax.text(0.5, 0.5, "the run never reached RUN", transform=ax.transAxes, ha="center", color="gray")
    ax.set_ylim(bottom=0)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_summary(summary: dict[str, Any], path: Path) -> None:
    """Write the summary as pretty JSON."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(summary, indent=2) + "\n")
