"""Perturbations are real: a push changes the robot's momentum by its impulse, the scheduler fires pushes
at their time in a closed-loop run, the sensor model delays and corrupts the lowstate, terrain boxes are
in the simulated world."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bat_deploy.core.state import RobotState
from sim2sim.eval.perturb import SensorBackend, terrain_mjcf
from sim2sim.eval.runner import run_sequence
from sim2sim.eval.suite import SensorModel, Terrain, parse_sequence
from sim2sim.mujoco_backend import MujocoBackend
from sim2sim.physics import G1Physics


def _momentum(phys: G1Physics) -> np.ndarray:
    m, d = phys.model, phys.data
    mujoco.mj_subtreeVel(m, d)
    return d.subtree_linvel[0] * m.body_subtreemass[0]  # world body: the whole robot (N s)


@pytest.mark.parametrize("force", [(300.0, 0.0, 0.0), (0.0, -500.0, 0.0), (0.0, 100.0, 0.0)])
def test_push_changes_momentum_by_the_impulse(force: tuple[float, float, float]) -> None:
    phys = G1Physics()
    phys.model.opt.gravity[:] = 0.0           # free flight: the push is the only external force
    phys.reset(base_height=2.0)               # far from the floor, motors passive
    p0 = _momentum(phys).copy()
    duration = 0.1
    phys.apply_push(force, duration)
    phys.step(round(duration / phys.dt) + 20)  # the push ends after 20 steps; momentum then stays
    dp = _momentum(phys) - p0
    np.testing.assert_allclose(dp, np.asarray(force) * duration, atol=0.02 * np.abs(force).max() * duration)
    assert not phys.data.xfrc_applied.any()   # the push was removed when it ended


def test_scheduled_push_fires_at_its_time_and_moves_the_robot() -> None:
    doc = {"name": "push", "segments": [{"kind": "stand", "duration_s": 1.2}, {"kind": "stand", "duration_s": 0.8}],
           "pushes": [{"segment": 1, "after_s": 0.3, "force_n": [0, 150, 0], "duration_s": 0.1}]}
    seq = parse_sequence(doc, "test", "sequences[0]", 0.02, 6574)
    out = run_sequence(seq, "fixed_d", slack_s=0.5)
    assert len(out.pushes) == 1
    fired = out.pushes[0]
    assert fired["t_s"] == pytest.approx(out.seg_start_s[1] + 0.3, abs=0.021)
    a = out.arrays
    k = int(np.searchsorted(a["t"], fired["t_s"]))
    before = a["base_lin_vel_b"][max(0, k - 5):k, 1].mean()
    after = a["base_lin_vel_b"][k + 3:k + 8, 1].max()
    # 150 N for 0.1 s on a ~35 kg robot: ~0.4 m/s of sideways pelvis velocity, well above standing sway
    assert after - before > 0.15
    assert not out.falls


def test_sensor_model_delays_and_adds_noise() -> None:
    inner = MujocoBackend()
    be = SensorBackend(inner, SensorModel(q_noise_rad=0.01, latency_ticks=3), seed=1)
    be.connect()
    phys = inner.physics
    st = RobotState(29)
    truth, seen = [], []
    for _ in range(40):
        be.read(st)
        seen.append(st.q.copy())
        truth.append(phys.data.qpos[7:36].copy())
        phys.step(4)                             # passive robot: it sags, so q changes tick to tick
    truth_a, seen_a = np.array(truth), np.array(seen)
    err_delayed = seen_a[10:] - truth_a[7:-3]
    assert abs(err_delayed.std() - 0.01) < 0.002  # what remains after the 3-tick delay is the noise
    assert np.abs(seen_a[10:] - truth_a[10:]).mean() > np.abs(err_delayed).mean()


def test_terrain_boxes_are_collidable_in_the_world(tmp_path) -> None:
    path = terrain_mjcf(Terrain(boxes=25, height_m=0.03, seed=3), out_dir=tmp_path)
    phys = G1Physics(path)
    names = [phys.model.geom(i).name for i in range(phys.model.ngeom)]
    boxes = [i for i, n in enumerate(names) if n.startswith("terrain_box")]
    assert len(boxes) == 25
    assert all(phys.model.geom_contype[i] and phys.model.geom_conaffinity[i] for i in boxes)
    assert max(phys.model.geom_size[i][2] * 2 for i in boxes) <= 0.03 + 1e-9
