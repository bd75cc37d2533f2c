"""Metrics of evaluation runs, in the shapes of the BAT paper's tables.

Per run (from a :class:`~sim2sim.eval.runner.RunOutput`):

* success: every segment passes the rules of :mod:`bat_deploy.analysis.success` (the ones
  ``bat-deploy``'s summary applies): reached and completed, no fall, walks within ``walk_vel_err_max_mps +
  walk_vel_err_rel * |v_cmd|`` (mean planar velocity error, heading frame, each tick) and
  ``walk_yaw_err_max_rps``, dances played to their last frame within ``dance_joint_err_max_rad``; ``why``
  names every broken rule;
* reward: total and per-tick mean of the switching reward (:mod:`sim2sim.eval.rewards`);
* switches: controller changes during RUN;
* tracking error legs / arms / all (rad): mean abs joint error against the clip over dance ticks
  (legs = joints 0-11, arms = 15-28, all = 0-28), whichever controller drove;
* jerkiness (rad/s): mean over ticks and joints of |dq_t - dq_{t-1}| (joint acceleration times the
  control period), over the ticks before any fall;
* pushes: survived / applied (survived = no fall within ``push_survival_s`` of the push);
* falls: time (s since RUN), cause, segment kind, active controller.

Per suite and mode (:func:`aggregate`): success rate, mean (std) of reward, switches, errors and
jerkiness over runs, pushes survived out of N, and all falls.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bat_deploy.analysis.success import SegmentEvidence, SuccessCriteria, judge_segment, velocity_errors
from sim2sim.eval.rewards import ARMS, LEGS

ALL = slice(0, 29)


def mean_abs_error(q: np.ndarray, q_ref: np.ndarray, mask: np.ndarray, joints: slice = ALL) -> float:
    """Mean |q - q_ref| (rad) over the ticks in ``mask`` (T,) and the joints in ``joints``; NaN if none."""
    if not mask.any():
        return float("nan")
    return float(np.mean(np.abs(q[mask, joints].astype(float) - q_ref[mask, joints])))


def jerkiness(dq: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Mean |dq_t - dq_{t-1}| (rad/s) over consecutive valid ticks and all joints; NaN if < 2 ticks."""
    if dq.shape[0] < 2:
        return float("nan")
    d = np.abs(np.diff(dq.astype(float), axis=0))
    if valid is not None:
        pair = valid[1:] & valid[:-1]
        if not pair.any():
            return float("nan")
        d = d[pair]
    return float(d.mean())


def segment_tracking(arrays: dict[str, np.ndarray], n_segments: int) -> list[dict[str, float]]:
    """Per segment: ticks, mean abs joint error (rad, vs its reference), mean planar velocity error
    (m/s) and mean yaw-rate error (rad/s) over its ticks before any fall."""
    seg, ok = arrays["segment"], ~arrays["fallen"]
    out = []
    for i in range(n_segments):
        m = (seg == i) & ok
        if not m.any():
            out.append({"ticks": 0, "joint_err": float("nan"), "vel_err": float("nan"), "yaw_err": float("nan")})
            continue
        ref = arrays["q_ref"][m]
        has_ref = ~np.isnan(ref[:, 0])
        je = float(np.mean(np.abs(arrays["q"][m][has_ref] - ref[has_ref]))) if has_ref.any() else float("nan")
        e = velocity_errors(arrays["vel"][m], arrays["cmd_vel"][m])
        out.append({"ticks": int(m.sum()), "joint_err": je, "vel_err": e["vel_err"], "yaw_err": e["yaw_err"]})
    return out


def push_outcomes(push_t: list[float], fall_t: list[float], window_s: float) -> list[bool]:
    """For each push time (s): True when no fall happened in [t, t + window_s]."""
    return [not any(t <= f <= t + window_s for f in fall_t) for t in push_t]


def segment_evidence(out: Any, segs: list[dict[str, float]]) -> list[SegmentEvidence]:
    """What the run shows of each segment, for :func:`bat_deploy.analysis.success.judge_segment`: a fall is
    charged to the segment it happened in; the last segment reached is not completed when the task did not
    finish; stand drift is not measured here (pushes are judged by survival)."""
    n = len(out.seg_kinds)
    reached = [s["ticks"] > 0 for s in segs]

    def segment_of(f: dict[str, Any]) -> int:
        if "segment" in f:
            return int(f["segment"])
        started = [i for i in range(n) if reached[i] and out.seg_start_s[i] <= f["t_s"]]
        return started[-1] if started else -1

    fall_seg = [segment_of(f) for f in out.falls]
    for i in fall_seg:  # the fall's own tick is not in the (pre-fall) tracking figures: it was reached
        if 0 <= i < n:
            reached[i] = True
    last = max((i for i in range(n) if reached[i]), default=-1)
    dt = float(np.median(np.diff(out.arrays["t"]))) if len(out.arrays["t"]) > 1 else 0.02
    out_ev = []
    for i, (kind, s) in enumerate(zip(out.seg_kinds, segs, strict=True)):
        end = out.seg_end_s[i]
        done = reached[i] and end is not None and end == end and not (i == last and not out.completed)
        vx, vy, wz = out.seg_vel[i]
        fall = next(((f["t_s"], f["cause"]) for f, j in zip(out.falls, fall_seg, strict=True) if j == i), None)
        planned = out.seg_duration_s[i] if i < len(out.seg_duration_s) else float("nan")
        ev = SegmentEvidence(kind=kind, duration_s=planned,
                             ran_s=max(s["ticks"], 1 if reached[i] else 0) * dt, completed=done, fall=fall,
                             stopped_by="" if done else out.stop_reason, cmd_speed_mps=float(np.hypot(vx, vy)),
                             cmd_yaw_rps=wz, vel_err_mps=s["vel_err"], yaw_err_rps=s["yaw_err"],
                             joint_err_rad=s["joint_err"], frames_done=done if kind == "dance" else None,
                             pushed=any(p.get("segment") == i for p in out.pushes))
        out_ev.append(ev)
    return out_ev


def run_metrics(out: Any, crit: SuccessCriteria) -> dict[str, Any]:
    """The per-run metrics (see the module docstring) of a RunOutput as a JSON-ready dict."""
    a = out.arrays
    dance = (a["kind"] == 2) & ~a["fallen"]
    segs = segment_tracking(a, len(out.seg_kinds))
    reasons = [f"segment {i} ({kind}) {f['rule']}: {f['detail']}"
               for i, (kind, ev) in enumerate(zip(out.seg_kinds, segment_evidence(out, segs), strict=True))
               for f in judge_segment(ev, crit).failures]
    fall_t = [f["t_s"] for f in out.falls]
    survived = push_outcomes([p["t_s"] for p in out.pushes], fall_t, crit.push_survival_s)
    r = a["reward"].astype(float)
    return {
        "sequence": out.sequence, "mode": out.mode, "success": not reasons, "why": reasons,
        "reward": float(r.sum()), "reward_per_tick": float(r.mean()) if r.size else float("nan"),
        "switches": len(out.switches), "switch_times": out.switches,
        "err_legs": mean_abs_error(a["q"], a["q_ref"], dance, LEGS),
        "err_arms": mean_abs_error(a["q"], a["q_ref"], dance, ARMS),
        "err_all": mean_abs_error(a["q"], a["q_ref"], dance, ALL),
        "jerkiness": jerkiness(a["dq"], ~a["fallen"]),
        "pushes": len(out.pushes), "pushes_survived": int(sum(survived)),
        "push_log": [{**p, "survived": s} for p, s in zip(out.pushes, survived, strict=True)],
        "falls": out.falls, "completed": out.completed, "stop_reason": out.stop_reason, "sim_s": out.sim_s,
        "segments": [{"kind": k, "start_s": round(t0, 3), "end_s": round(t1, 3), **s}
                     for k, t0, t1, s in zip(out.seg_kinds, out.seg_start_s, out.seg_end_s, segs, strict=True)],
        "timeline": _timeline(a),
    }


def _timeline(a: dict[str, np.ndarray], step: int = 5) -> dict[str, list]:
    """Active controller (and oracle label) at 10 Hz for the switch-timeline plots."""
    return {"t": [round(float(x), 2) for x in a["t"][::step]], "active": a["active"][::step].tolist(),
            "label": a["label"][::step].tolist(), "kind": a["kind"][::step].tolist()}


def _mean_std(xs: list[float]) -> tuple[float, float]:
    v = np.array([x for x in xs if x == x], dtype=float)
    if not v.size:
        return float("nan"), float("nan")
    return float(v.mean()), float(v.std())


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Suite-level metrics of one mode's runs (JSON-ready)."""
    n = len(runs)
    out: dict[str, Any] = {"n": n, "success_rate": float(np.mean([r["success"] for r in runs])) if n else float("nan"),
                           "successes": int(sum(r["success"] for r in runs))}
    for key, name in (("reward", "mean_reward"), ("reward_per_tick", "reward_per_tick"), ("switches", "switches"),
                      ("err_legs", "err_legs"), ("err_arms", "err_arms"), ("err_all", "err_all"),
                      ("jerkiness", "jerkiness")):
        m, s = _mean_std([float(r[key]) for r in runs])
        out[name], out[f"{name}_std"] = m, s
    out["pushes_survived"] = int(sum(r["pushes_survived"] for r in runs))
    out["pushes_total"] = int(sum(r["pushes"] for r in runs))
    out["falls"] = [{"sequence": r["sequence"], **f} for r in runs for f in r["falls"]]
    out["n_falls"] = len(out["falls"])
    return out


__all__ = ["aggregate", "jerkiness", "mean_abs_error", "push_outcomes", "run_metrics", "segment_tracking"]
