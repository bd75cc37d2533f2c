"""Metrics of evaluation runs, in the shapes of the BAT paper's tables.

Per run (from a :class:`~sim2sim.eval.runner.RunOutput`):

* success: no fall, the task finished, every dance segment tracked within ``dance_joint_err_max_rad``
  (mean abs joint error, all joints) and every walk segment within ``walk_vel_err_max_mps +
  walk_vel_err_rel * |v_cmd|`` (mean planar velocity error) and ``walk_yaw_err_max_rps`` (mean yaw-rate
  error);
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

from sim2sim.eval.rewards import ARMS, LEGS
from sim2sim.eval.suite import SuccessCriteria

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
        dv = arrays["cmd_vel"][m].astype(float) - arrays["vel"][m]
        out.append({"ticks": int(m.sum()), "joint_err": je, "vel_err": float(np.mean(np.hypot(dv[:, 0], dv[:, 1]))),
                    "yaw_err": float(np.mean(np.abs(dv[:, 2])))})
    return out


def push_outcomes(push_t: list[float], fall_t: list[float], window_s: float) -> list[bool]:
    """For each push time (s): True when no fall happened in [t, t + window_s]."""
    return [not any(t <= f <= t + window_s for f in fall_t) for t in push_t]


def run_metrics(out: Any, crit: SuccessCriteria) -> dict[str, Any]:
    """The per-run metrics (see the module docstring) of a RunOutput as a JSON-ready dict."""
    a = out.arrays
    dance = (a["kind"] == 2) & ~a["fallen"]
    segs = segment_tracking(a, len(out.seg_kinds))
    reasons = []
    if out.falls:
        f = out.falls[0]
        reasons.append(f"fell at {f['t_s']:.1f} s ({f['kind']}, {f['active']})")
    elif not out.completed:
        reasons.append("task not finished")
    for i, (kind, s) in enumerate(zip(out.seg_kinds, segs, strict=True)):
        if out.falls or not out.completed:
            break
        if kind == "dance" and not s["joint_err"] <= crit.dance_joint_err_max_rad:
            reasons.append(f"segment {i} dance error {s['joint_err']:.2f} rad")
        if kind == "walk":
            vx, vy, _ = out.seg_vel[i]
            allowed = crit.walk_vel_err_max_mps + crit.walk_vel_err_rel * float(np.hypot(vx, vy))
            if not s["vel_err"] <= allowed:
                reasons.append(f"segment {i} walk velocity error {s['vel_err']:.2f} m/s > {allowed:.2f}")
        if kind == "walk" and not s["yaw_err"] <= crit.walk_yaw_err_max_rps:
            reasons.append(f"segment {i} walk yaw-rate error {s['yaw_err']:.2f} rad/s")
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
