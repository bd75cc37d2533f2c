"""The learned switcher (pi_sw, option model, fusion) as the runtime runs it: hand-set graph outputs pick the
branch the paper's rule says, the percentile normalisation behaves at the table edges, decisions come every
decision period and the dwell guard still holds, and a switcher that does not fit its files is refused."""

from __future__ import annotations

import itertools
import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.bundle_files import MANIFEST_NAME, sha256_of
from bat_deploy.core.enums import Slot
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.state import RobotState
from bat_deploy.observations.context import ObsContext
from bat_deploy.switching.fusion import FusionCalibration, kl_divergence, smoothed_histogram
from bat_deploy.switching.gate import OpenGate
from bat_deploy.switching.learned import LearnedSwitcher, softmax_entropy
from bat_deploy.switching.modes import LearnedMode, make_mode
from bat_deploy.switching.switcher import Switcher
from robot_configs import G1_29DOF

K = 16  # the fixture's codebook


def _cal(**kw) -> FusionCalibration:
    """Three-point percentile tables: pi_sw and p_phi entropy 0.1 / 0.4 / 0.6 nats, token KL 0.2 / 0.5 / 1."""
    args = {"percentiles": np.array([0.0, 50.0, 100.0]),
            "tables": {"pi_sw_entropy": np.array([0.1, 0.4, 0.6]), "token_kl": np.array([0.2, 0.5, 1.0]),
                       "option_entropy": np.array([0.1, 0.4, 0.6])},
            "weights": np.ones(3), "p_train": np.full(K, 1.0 / K), "kl_window": 4, "kl_smoothing": 0.5,
            "delta": 0.5}
    return FusionCalibration(**{**args, **kw})


@pytest.fixture()
def learned(switcher_bundle: Path) -> LearnedSwitcher:
    entry = replace(load_bundle(switcher_bundle).switcher, calibration=_cal())
    ctx = ObsContext(RobotState(29), G1_29DOF)
    ctx.state.q[:] = G1_29DOF.default_pose
    ctx.update()
    return LearnedSwitcher(entry, G1_29DOF, ctx)


def _set(ls: LearnedSwitcher, sw: tuple[float, float], opt: tuple[float, float], tokens: tuple[int, ...]) -> None:
    e = ls.entry
    ls.sw_policy.outputs[e.pi_sw_logits].reshape(-1)[:] = sw
    ls.option_policy.outputs[e.option_logits].reshape(-1)[:] = opt
    ls.option_policy.outputs[e.tokens_output].reshape(-1)[:] = tokens


def test_confident_in_distribution_decision_trusts_pi_sw(learned: LearnedSwitcher) -> None:
    """pi_sw sure of pi_C, the recent tokens spread like P_train, p_phi sure of pi_D: Omega 0 -> pi_sw wins."""
    for first in (0, 4, 8, 12):  # four decisions cover the codebook once: the histogram is P_train
        _set(learned, (0.0, 6.0), (5.0, 0.0), tuple(range(first, first + 4)))
        learned.fuse()
    assert learned.raw[1] == pytest.approx(0.0, abs=1e-12)
    assert learned.raw[0] == pytest.approx(softmax_entropy(np.array([0.0, 6.0])))
    assert list(learned.signals) == [0.0, 0.0, 0.0] and learned.omega == 0.0
    assert learned.pi_sw_choice == Slot.AGILE and learned.option_choice == Slot.STABLE
    assert learned.branch == 0 and learned.choice == Slot.AGILE


def test_uncertain_out_of_distribution_decision_trusts_the_option_predictor(learned: LearnedSwitcher) -> None:
    """pi_sw undecided (ln 2 nats), every recent token the same, p_phi fairly sure of pi_D -> Omega > delta
    -> p_phi's choice; Omega equals the calibration's own formula on the raw signals (as in training)."""
    for _ in range(3):
        _set(learned, (0.0, 0.0), (2.0, 0.0), (5, 5, 5, 5))
        learned.fuse()
    counts = np.zeros(K)
    counts[5] = 12
    assert learned.raw[1] == pytest.approx(kl_divergence(smoothed_histogram(counts, 0.5), np.full(K, 1 / K)))
    assert learned.signals[0] == 1.0 and learned.signals[1] == 1.0
    h_opt = softmax_entropy(np.array([2.0, 0.0]))
    assert learned.signals[2] == pytest.approx(np.interp(h_opt, [0.1, 0.4, 0.6], [0, 50, 100]) / 100)
    assert learned.omega == pytest.approx(learned.cal.omega(tuple(learned.raw)))
    assert learned.omega > learned.delta
    assert learned.pi_sw_choice == Slot.STABLE  # a tie goes to pi_D, as numpy's argmax in training
    assert learned.branch == 1 and learned.choice == Slot.STABLE
    # the same outputs with a looser threshold trust pi_sw again
    learned.delta = 0.99
    learned.fuse()
    assert learned.branch == 0


def test_recent_token_window_forgets_after_kl_window_decisions(learned: LearnedSwitcher) -> None:
    """After kl_window (4) decisions of new tokens the old ones no longer count; restart forgets at once."""
    for _ in range(4):
        _set(learned, (0.0, 1.0), (1.0, 0.0), (5, 5, 5, 5))
        learned.fuse()
    high = learned.raw[1]
    for first in (0, 4, 8, 12):
        _set(learned, (0.0, 1.0), (1.0, 0.0), tuple(range(first, first + 4)))
        learned.fuse()
    assert high > 1.0 and learned.raw[1] == pytest.approx(0.0, abs=1e-12)
    learned.restart()
    assert math.isnan(learned.omega) and np.isnan(learned.signals).all() and learned.tokens.counts.sum() == 0


def test_percentile_normalisation_at_the_table_edges() -> None:
    """Below the 0th percentile -> 0, at or above the 100th -> 1, on a plateau -> its top (the empirical
    CDF, as the calibration computed delta with), in between -> linear."""
    cal = _cal(tables={"pi_sw_entropy": np.array([0.1, 0.4, 0.6]), "token_kl": np.array([0.0, 0.0, 2.0]),
                       "option_entropy": np.array([0.1, 0.4, 0.4])})
    assert cal.normalise("pi_sw_entropy", 0.0) == 0.0
    assert cal.normalise("pi_sw_entropy", 0.1) == 0.0
    assert cal.normalise("pi_sw_entropy", 0.6) == 1.0
    assert cal.normalise("pi_sw_entropy", math.log(2)) == 1.0
    assert cal.normalise("pi_sw_entropy", 0.25) == pytest.approx(0.25)
    assert cal.normalise("token_kl", 0.0) == 0.5  # half the training decisions had KL exactly 0
    assert cal.normalise("option_entropy", 0.4) == 1.0
    assert cal.normalise("option_entropy", 0.39) < 0.5


def test_non_finite_or_impossible_outputs_propose_the_stable_controller(learned: LearnedSwitcher) -> None:
    """NaN logits or a token outside the codebook make the decision unusable: no Omega, pi_D proposed by
    every branch, counted as invalid."""
    _set(learned, (0.0, 5.0), (0.0, 5.0), (1, 2, 3, 4))
    learned.fuse()
    assert learned.choice == Slot.AGILE
    for sw, tokens in (((math.nan, 0.0), (1, 2, 3, 4)), ((0.0, 5.0), (1, 2, 3, K))):
        _set(learned, sw, (0.0, 5.0), tokens)
        learned.fuse()
        assert math.isnan(learned.omega) and learned.branch == -1
        assert learned.choice == learned.pi_sw_choice == learned.option_choice == Slot.STABLE
    assert learned.invalid == 2 and learned.decisions == 3


def _states_with_both_choices(ls: LearnedSwitcher) -> dict[int, np.ndarray]:
    """Two joint configurations for which the real pi_sw graph proposes pi_D and pi_C respectively."""
    rng = np.random.default_rng(3)
    found: dict[int, np.ndarray] = {}
    st = ls.sw_obs.ctx.state
    for _ in range(200):
        q = G1_29DOF.default_pose + rng.normal(0, 0.6, 29)
        st.q[:] = q
        ls.sw_obs.ctx.update()
        ls.restart()
        ls.observe()
        ls.decide()
        found.setdefault(ls.pi_sw_choice, q)
        if len(found) == 2:
            return found
    pytest.fail("no robot state made the random pi_sw propose both controllers")


def test_decisions_every_period_and_the_dwell_guard_holds(learned: LearnedSwitcher) -> None:
    """Mode pi_sw with the real graphs: the robot state flips so that pi_sw's proposal alternates at every
    decision. The graphs run only at the run's first tick and every 10th after; switches happen only at
    decisions, never closer than the minimum dwell (25 ticks), so some proposals are refused."""
    states = _states_with_both_choices(learned)
    mode = make_mode("pi_sw")
    assert isinstance(mode, LearnedMode)
    mode.attach(learned)
    sw = Switcher(mode, OpenGate(), min_dwell_ticks=25)
    learned.restart()
    sw.begin_run()
    st, ctx = learned.sw_obs.ctx.state, learned.sw_obs.ctx
    consulted, switches, refused = [], [], 0
    n0 = learned.decisions
    for tick in range(120):
        # the state of the next decision is in place 5 ticks before it: pi_sw's whole history sees it
        st.q[:] = states[Slot.AGILE if ((tick + 5) // 10) % 2 else Slot.STABLE]
        ctx.update()
        learned.observe()
        new = sw.step(Slot.STABLE)
        if sw.consulted:
            consulted.append(tick)
            refused += new is None and sw.last_want != sw.active
        if new is not None:
            switches.append(tick)
    assert consulted == list(range(0, 120, 10))
    assert learned.decisions - n0 == 12
    assert switches and set(switches) <= set(consulted)
    assert all(b - a >= 25 for a, b in itertools.pairwise(switches))
    assert refused >= 3


# ------------------------------------------------------------------------------------------------ refusals
def _manifest(b: Path) -> dict:
    return yaml.safe_load((b / MANIFEST_NAME).read_text())


def _write(b: Path, m: dict) -> None:
    (b / MANIFEST_NAME).write_text(yaml.safe_dump(m, sort_keys=False))


def test_calibration_for_another_codebook_size_is_refused(switcher_bundle: Path, tmp_path: Path) -> None:
    """A valid calibration histogram of 12 entries for a 16-entry codebook: the error names the calibration
    file, its p_train field and the codebook size."""
    b = tmp_path / "b"
    shutil.copytree(switcher_bundle, b)
    cal = json.loads((b / "fusion_calibration.json").read_text())
    cal["p_train"] = [1.0 / 12] * 12
    (b / "fusion_calibration.json").write_text(json.dumps(cal))
    m = _manifest(b)
    m["switcher"]["fusion"]["calibration"]["sha256"] = sha256_of(b / "fusion_calibration.json")
    _write(b, m)
    with pytest.raises(ConfigError) as e:
        load_bundle(b)
    assert "fusion_calibration.json" in e.value.source and e.value.field == "p_train"
    assert "12 values" in e.value.problem and "16 entries" in e.value.problem


def test_codebook_size_that_differs_from_the_exported_graph_is_refused(switcher_bundle: Path, tmp_path: Path) -> None:
    """Editing codebook_size in bundle.yaml (and the calibration to match) without re-exporting the option
    model: refused, naming the manifest, the field and the graph's own codebook size."""
    b = tmp_path / "b"
    shutil.copytree(switcher_bundle, b)
    m = _manifest(b)
    m["switcher"]["option_model"]["codebook_size"] = 20
    _write(b, m)
    with pytest.raises(ConfigError) as e:
        load_bundle(b)
    assert str(b / MANIFEST_NAME) in e.value.source and e.value.field == "switcher.option_model.codebook_size"
    assert "option_model.onnx was exported with a codebook of 16 entries" in e.value.problem


@pytest.mark.parametrize(("part", "edit", "field", "says"), [
    ("pi_sw", lambda s: s["inputs"][0].update(shape=[1, 635]), "inputs.obs", ["pi_sw.onnx", "[1, 650]", "[1, 635]"]),
    ("option_model", lambda s: s["outputs"].update(tokens=[1, 8]), "outputs.tokens",
     ["option_model.onnx", "[1, 4]"]),
])
def test_graph_that_does_not_match_its_spec_is_refused(switcher_bundle: Path, tmp_path: Path, part, edit, field,
                                                       says) -> None:
    """The manifest's spec of a switcher graph edited (a different observation size, a different token
    count): refused at load naming the manifest, the graph file and the field."""
    b = tmp_path / "b"
    shutil.copytree(switcher_bundle, b)
    m = _manifest(b)
    edit(m["switcher"][part]["spec"])
    _write(b, m)
    with pytest.raises(ConfigError) as e:
        load_bundle(b)
    assert str(b / MANIFEST_NAME) in e.value.source and e.value.field == field
    for text in says:
        assert text in str(e.value)


def test_learned_mode_without_a_switcher_is_refused_before_anything_runs(no_switcher_bundle: Path) -> None:
    """A Runtime asked for ``bat`` on a bundle without a switcher names the manifest and its switcher field."""
    from bat_deploy.config.tasks import load_task
    from bat_deploy.runtime.loop import Runtime
    from sim2sim.mujoco_backend import MujocoBackend

    bundle = load_bundle(no_switcher_bundle)
    task = load_task("stand", bundle.control_dt, 6574)
    with pytest.raises(ConfigError) as e:
        Runtime(MujocoBackend(), bundle, task, mode=make_mode("bat"))
    assert e.value.field == "switcher" and str(no_switcher_bundle) in e.value.source and "'bat'" in e.value.problem
