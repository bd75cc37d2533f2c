"""The sliding-horizon oracle: whole-simulation snapshots restore exactly, labels pick the controller that
does not fail, gating and smoothing behave, and D_Op files round-trip and resume."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.tasks import parse_task
from bat_deploy.runtime.loop import RunConfig, Runtime
from sim2sim.eval.metrics import run_metrics
from sim2sim.eval.oracle import OracleConfig, dop_done, read_dop, smooth_labels, write_dop, write_dop_index
from sim2sim.eval.runner import BandReleasingOperator, run_sequence
from sim2sim.eval.snapshot import Snapshot
from sim2sim.eval.suite import SuccessCriteria, parse_sequence
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import ElasticBand

TASK = {"segments": [{"kind": "stand", "duration_s": 1.0}, {"kind": "dance", "frames": [0, 100]},
                     {"kind": "walk", "duration_s": 1.0, "vx": 0.5}]}


def _learned(rt: Runtime) -> np.ndarray:
    """The learned switcher's inputs and its latest decision (empty without one)."""
    ls = rt.learned
    if ls is None:
        return np.zeros(0)
    return np.r_[ls.sw_obs.out, ls.window.out, ls.omega, ls.signals, ls.tokens.counts, ls.choice]


@pytest.mark.parametrize("with_switcher", [False, True], ids=["default", "switcher"])
def test_snapshot_restores_the_whole_closed_loop_exactly(with_switcher: bool, request) -> None:
    """Branch at a tick (run 40 ticks, restore, run again): both branches and the main trajectory after
    the restores are bit-identical to an undisturbed run; with a learned switcher (``bat`` by default) its
    histories, token window and decisions are part of the restored state."""
    bundle = load_bundle(request.getfixturevalue("switcher_bundle" if with_switcher else "no_switcher_bundle"))
    task = parse_task(TASK, "test", bundle.control_dt, 6574)

    def run(branch_at: int | None) -> tuple[dict[int, np.ndarray], list[np.ndarray]]:
        be = MujocoBackend(elastic_band=ElasticBand())
        main: dict[int, np.ndarray] = {}
        branches: list[np.ndarray] = []

        def on_tick(rt: Runtime) -> None:
            main[rt.tick] = np.r_[rt.state.q, rt.controllers[0].obs.out, rt.controllers[1].obs.out, _learned(rt)]
            if rt.tick == branch_at:
                snap = Snapshot([rt])
                for _ in range(2):
                    log = []
                    for _ in range(40):
                        rt.wait_next()
                        rt.step()
                        log.append(np.r_[rt.state.q, rt.controllers[1].obs.out, _learned(rt), rt.switcher.active])
                    branches.append(np.array(log))
                    snap.restore()

        rt = Runtime(be, bundle, task, operators=[BandReleasingOperator(backend=be)], on_tick=on_tick,
                     config=RunConfig(max_s=8.0))
        rt.run()
        assert (rt.learned is not None) == with_switcher and rt.switcher.mode.name == (
            "bat" if with_switcher else "schedule")
        return main, branches

    plain, _ = run(None)
    branched, branches = run(170)   # inside the dance, pi_C driving
    assert len(branches) == 2 and branches[0].shape[0] == 40
    np.testing.assert_array_equal(branches[0], branches[1])
    assert plain.keys() == branched.keys()
    for k in plain:
        np.testing.assert_array_equal(plain[k], branched[k])


def test_oracle_labels_the_controller_that_does_not_fail_the_task() -> None:
    """Stand, a 2.5 s dance phrase, stand. In the dance pi_D does not track the clip at all (it stands), so
    pi_C must win every evaluation there (except near the phrase end, where the horizon sees the stand);
    in the opening stand pi_D must win."""
    doc = {"name": "hand-built", "segments": [{"kind": "stand", "duration_s": 1.5},
                                              {"kind": "dance", "frames": [0, 125]},
                                              {"kind": "stand", "duration_s": 1.0}]}
    seq = parse_sequence(doc, "test", "sequences[0]", 0.02, 6574)
    out = run_sequence(seq, "oracle", oracle_cfg=OracleConfig(horizon=25, stride=10), slack_s=1.0)
    a = out.arrays
    stand0 = (a["segment"] == 0) & (a["t"] > 0.2) & (a["t"] < 1.0)  # before the horizon sees the dance
    t_dance = a["t"][a["segment"] == 1]
    dance = (a["segment"] == 1) & (a["t"] > t_dance[0] + 0.5) & (a["t"] < t_dance[-1] - 0.6)
    ev = ~np.isnan(a["values"][:, 0])
    assert ev.sum() >= 10
    # in the dance, pi_C's pose tracking beats pi_D's stance
    assert np.all(a["values"][dance & ev, 1] > a["values"][dance & ev, 0])
    assert np.all(a["label_raw"][stand0] == 0)
    assert np.all(a["label"][dance] == 1)
    assert np.all(a["active"][dance] == 1)
    assert not out.falls
    # the counterfactual: pi_D alone stays up but obviously fails the dance; the oracle's run succeeds
    crit = SuccessCriteria()
    fixed_d = run_metrics(run_sequence(seq, "fixed_d", slack_s=1.0), crit)
    assert not fixed_d["success"] and fixed_d["segments"][1]["joint_err"] > 0.25
    assert run_metrics(out, crit)["success"]


def test_smoothing_removes_flicker_and_keeps_distributions() -> None:
    T, dt = 200, 0.02
    soft = np.tile([0.9, 0.1], (T, 1))
    soft[100:] = [0.2, 0.8]
    soft[40:45] = [0.1, 0.9]                 # a 0.1 s flicker
    p, labels = smooth_labels(soft, OracleConfig(smooth_s=0.2, min_run_s=0.3), dt)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert labels[:95].max() == 0 and labels[110:].min() == 1


def test_dop_files_round_trip_and_resume(tmp_path) -> None:
    cfg = OracleConfig(horizon=20)
    arrays = {"label_smooth": np.array([0, 0, 1, 1], np.int8), "p_soft": np.zeros((4, 2), np.float32)}
    path = tmp_path / "seq-000.npz"
    assert not dop_done(path, cfg.digest())
    write_dop(path, arrays, {"sequence": "seq-000", "oracle_digest": cfg.digest(), "success": True,
                             "metrics": {"success": True}})
    back, meta = read_dop(path)
    assert meta["sequence"] == "seq-000"
    np.testing.assert_array_equal(back["label_smooth"], arrays["label_smooth"])
    assert dop_done(path, cfg.digest())
    assert not dop_done(path, OracleConfig(horizon=30).digest())   # another config: redo
    index = write_dop_index(tmp_path, "unit", cfg)
    assert index["sequences"][0]["frac_pi_c"] == pytest.approx(0.5)
    assert "label_smooth" in index["fields"]
