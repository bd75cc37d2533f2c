"""Metric functions on synthetic trajectories with known answers, and the success rules of a run."""

from __future__ import annotations

import numpy as np
import pytest

from sim2sim.eval.metrics import aggregate, jerkiness, mean_abs_error, push_outcomes, run_metrics, segment_tracking
from sim2sim.eval.runner import RunOutput
from sim2sim.eval.suite import SuccessCriteria

N = 29


def test_mean_abs_error_per_joint_group() -> None:
    T = 10
    q_ref = np.zeros((T, N))
    q = np.zeros((T, N), np.float32)
    q[:, 0:12] = 0.2      # legs off by 0.2 rad
    q[:, 15:29] = -0.1    # arms off by 0.1 rad
    mask = np.ones(T, bool)
    assert mean_abs_error(q, q_ref, mask, slice(0, 12)) == pytest.approx(0.2)
    assert mean_abs_error(q, q_ref, mask, slice(15, 29)) == pytest.approx(0.1)
    assert mean_abs_error(q, q_ref, mask) == pytest.approx((12 * 0.2 + 14 * 0.1) / 29)
    mask[:] = False
    assert np.isnan(mean_abs_error(q, q_ref, mask))


def test_jerkiness_of_a_constant_acceleration_is_accel_times_dt() -> None:
    dt, acc = 0.02, 3.0           # rad/s^2
    dq = np.outer(np.arange(50) * acc * dt, np.ones(N))
    assert jerkiness(dq) == pytest.approx(acc * dt)
    valid = np.ones(50, bool)
    dq[30:] += 100.0              # a jump after a fall ...
    valid[30:] = False            # ... is excluded
    assert jerkiness(dq, valid) == pytest.approx(acc * dt)


def test_push_survival_window() -> None:
    assert push_outcomes([1.0, 5.0, 9.0], [6.5], 2.0) == [True, False, True]
    assert push_outcomes([1.0], [], 2.0) == [True]


def _run(T: int = 200, dance_err: float = 0.05, vel: float = 0.5, falls: list | None = None,
         completed: bool = True) -> RunOutput:
    """Two segments: walk (vx 0.5) for T/2 ticks, dance for T/2 ticks."""
    h = T // 2
    a = {"t": np.arange(T) * 0.02, "segment": np.r_[np.zeros(h), np.ones(T - h)].astype(np.int16),
         "kind": np.r_[np.ones(h), 2 * np.ones(T - h)].astype(np.int8),
         "q": np.zeros((T, N), np.float32), "dq": np.zeros((T, N), np.float32),
         "q_ref": np.zeros((T, N), np.float32), "cmd_vel": np.zeros((T, 3), np.float32),
         "vel": np.zeros((T, 3), np.float32), "reward": np.ones(T, np.float32), "fallen": np.zeros(T, bool),
         "active": np.zeros(T, np.int8), "label": np.zeros(T, np.int8)}
    a["q_ref"][:h] = np.nan
    a["q"][h:] = dance_err
    a["cmd_vel"][:h, 0] = 0.5
    a["vel"][:h, 0] = vel
    return RunOutput("s", "m", a, [(2.0, "pi_d", "pi_c")], falls or [], [], [0.0, 2.0], [2.0, 4.0],
                     ["walk", "dance"], [(0.5, 0.0, 0.0), (0.0, 0.0, 0.0)], completed, "", 4.0)


def test_run_success_rules() -> None:
    crit = SuccessCriteria()
    good = run_metrics(_run(), crit)
    assert good["success"], good["why"]
    assert good["err_all"] == pytest.approx(0.05)
    assert good["reward"] == pytest.approx(200.0)
    assert good["switches"] == 1
    seg = segment_tracking(_run(vel=0.1).arrays, 2)
    assert seg[0]["vel_err"] == pytest.approx(0.4)
    # a controller that stands still instead of walking at 0.5 m/s fails the walk (allowed 0.1 + 0.25)
    stand = run_metrics(_run(vel=0.1), crit)
    assert not stand["success"] and "walk velocity" in stand["why"][0]
    assert not run_metrics(_run(dance_err=0.4), crit)["success"]
    fell = run_metrics(_run(falls=[{"t_s": 3.0, "cause": "x", "kind": "dance", "active": "pi_c"}]), crit)
    assert not fell["success"] and "fell at 3.0 s" in fell["why"][0]
    assert not run_metrics(_run(completed=False), crit)["success"]


def test_aggregate_over_runs() -> None:
    crit = SuccessCriteria()
    runs = [run_metrics(_run(), crit), run_metrics(_run(dance_err=0.4), crit)]
    agg = aggregate(runs)
    assert agg["n"] == 2 and agg["successes"] == 1 and agg["success_rate"] == 0.5
    assert agg["err_all"] == pytest.approx(0.225)
    assert agg["err_all_std"] == pytest.approx(0.175)
    assert agg["switches"] == 1.0 and agg["pushes_total"] == 0
