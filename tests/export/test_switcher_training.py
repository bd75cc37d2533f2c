"""The learned switcher's data and training: the push-blind oracle, offline windows and observations that
equal the runtime's, and the training pieces on tiny synthetic data."""

from __future__ import annotations

import numpy as np
import pytest

from sim2sim.eval.oracle import OracleConfig
from sim2sim.eval.runner import run_sequence
from sim2sim.eval.suite import parse_sequence

STAND = {"name": "stand", "segments": [{"kind": "stand", "duration_s": 3.0}]}
PUSH = {"segment": 0, "after_s": 2.0, "force_n": [400.0, 0.0, 0.0], "duration_s": 0.1, "body": "torso_link"}
CFG = OracleConfig(horizon=25, stride=10)


def _run(doc: dict, mode: str) -> dict[str, np.ndarray]:
    seq = parse_sequence(doc, "test", "sequences[0]", 0.02, 6574)
    return run_sequence(seq, mode, oracle_cfg=CFG, slack_s=0.5).arrays


def test_blind_oracle_equals_the_oracle_without_pushes_and_ignores_pushes_until_they_fire() -> None:
    """No pushes: both oracles label and value every evaluation identically. A push at 2 s: the sighted
    oracle's rollouts feel it up to a horizon (0.5 s) ahead, so its values before 2 s differ from a run
    without the push; the blind oracle's values up to the push are those of the push-free run."""
    quiet_seen, quiet_blind = _run(STAND, "oracle"), _run(STAND, "oracle_blind")
    for k in ("label", "label_raw", "p_soft", "values", "label_smooth"):
        np.testing.assert_array_equal(quiet_seen[k], quiet_blind[k])
    pushed = {**STAND, "pushes": [PUSH]}
    seen, blind = _run(pushed, "oracle"), _run(pushed, "oracle_blind")
    t = quiet_seen["t"]
    m = int(np.searchsorted(t, t[0] + 2.0 - 0.03))  # ticks before the push fires
    t, ev = t[:m], ~np.isnan(quiet_seen["values"][:m, 0])
    quiet, seen_v, blind_v = quiet_seen["values"][:m], seen["values"][:m], blind["values"][:m]
    np.testing.assert_array_equal(blind_v[ev], quiet[ev])
    ahead = ev & (t > t[-1] - 0.45)  # the push is within the sighted oracle's horizon
    assert ahead.sum() >= 2
    assert not np.allclose(seen_v[ahead], quiet[ahead])
    far = ev & (t < t[-1] - 0.6)  # beyond the horizon neither sees it
    assert far.sum() >= 5
    np.testing.assert_array_equal(seen_v[far], quiet[far])


def test_dop_needs_exactly_one_oracle_mode() -> None:
    from bat_deploy.core.errors import ConfigError
    from sim2sim.eval.cli import _parser, evaluate
    from sim2sim.eval.oracle import oracle_config_for

    args = _parser().parse_args(["--suite", "train", "--modes", "oracle,oracle_blind", "--dop", "/tmp/x"])
    with pytest.raises(ConfigError, match="exactly one of oracle, oracle_blind"):
        evaluate(args, None)  # type: ignore[arg-type]
    base = OracleConfig()
    assert oracle_config_for("oracle", base).digest() == base.digest()  # old D_Op keeps its digest
    assert oracle_config_for("oracle_blind", base).digest() != base.digest()


def test_offline_switcher_inputs_equal_what_the_runtime_builds_online(monkeypatch: pytest.MonkeyPatch) -> None:
    """A real closed-loop run (stand, a dance phrase, a walk) with the switcher's two observation builders
    (specs ``bat_pi_sw`` and ``paper_op_vqvae``) built online where the switcher decides (just before the
    switcher's step; reset at the first RUN tick): the offline rows rebuilt from the recorded trace are
    the same numbers at every tick (pi_sw from tick 5 on: its first steps hold the start-up tick's action
    and policy state, which the trace does not record)."""
    from bat_deploy.core.spec import builtin_spec
    from bat_deploy.observations.builder import ObservationBuilder
    from bat_deploy.observations.context import ControllerState
    from bat_deploy.runtime.loop import Runtime
    from export.train.dataset import motion_windows, sw_observations, sw_step_features, window_frames
    from sim2sim.eval import runner

    online: list[tuple[np.ndarray, np.ndarray]] = []

    class Hooked(Runtime):
        def __init__(self, *args: object, **kw: object) -> None:
            super().__init__(*args, **kw)
            builders = [ObservationBuilder(builtin_spec(n), self.joints, self.ctx, ControllerState(29, {}, 0.0))
                        for n in ("bat_pi_sw", "paper_op_vqvae")]
            step = self.switcher.step

            def observe_then_step(desired: int, task_done: bool = False) -> int | None:
                for b in builders:
                    b.reset() if not online else b.build()
                online.append((builders[0].out.copy(), builders[1].out.copy()))
                return step(desired, task_done)

            self.switcher.step = observe_then_step

    monkeypatch.setattr(runner, "Runtime", Hooked)
    doc = {"name": "mix", "segments": [{"kind": "stand", "duration_s": 0.6}, {"kind": "dance", "frames": [900, 960]},
                                       {"kind": "walk", "duration_s": 0.8, "vx": 0.4}]}
    out = run_sequence(parse_sequence(doc, "test", "sequences[0]", 0.02, 6574), "schedule", slack_s=0.3)
    a = out.arrays
    t = np.arange(a["t"].size)
    assert len(online) == t.size > 100 and set(a["kind"].tolist()) == {0, 1, 2}
    sw_on = np.stack([o[0] for o in online])
    win_on = np.stack([o[1] for o in online])
    from bat_deploy.config.bundle import load_bundle

    sw_off = sw_observations(sw_step_features(a, load_bundle().robot.default_pose), t)
    win_off = motion_windows(window_frames(a["motion_q"]), t)
    np.testing.assert_allclose(win_off, win_on, atol=1e-6)
    np.testing.assert_allclose(sw_off[5:], sw_on[5:], atol=1e-5)
    assert np.abs(win_on[:, :7]).max() == 0.0  # the root terms the runtime leaves at their defaults


# ------------------------------------------------------------------ training pieces on tiny synthetic data
@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Training tests use one CPU thread (as ``python -m export.train --threads 1``): no oversubscription.
    Without torch (an interpreter with no CPU wheel) the tests that need it skip by themselves."""
    try:
        import torch
    except ImportError:
        yield
        return
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _synthetic_sequences(n: int = 6, ticks: int = 320, seed: int = 0) -> list:
    """Sequences whose reference alternates between a still pose (label pi_D) and a fast oscillation of
    the arms (label pi_C), in blocks of 80 ticks; the pi_sw steps carry the label in c_prev with noise."""
    from export.train.dataset import SW_STEP_DIM, Sequence, window_frames

    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        label = ((np.arange(ticks) // 80 + i) % 2).astype(np.int64)
        q = rng.normal(0, 0.01, (ticks, 29))
        q[:, 15:] += (label[:, None] * np.sin(np.arange(ticks) * 0.8)[:, None] * 0.8)
        steps = rng.normal(0, 1, (ticks, SW_STEP_DIM)).astype(np.float32)
        steps[:, 93:95] = np.eye(2)[label]
        soft = np.where(label[:, None] == 1, [0.1, 0.9], [0.9, 0.1]).astype(np.float32)
        out.append(Sequence(f"s{i}", "val" if i == n - 1 else "train", window_frames(q.astype(np.float32)), steps,
                            label, soft, np.full(ticks, 2, np.int8)))
    return out


def test_op_vqvae_lstm_and_pi_sw_learn_a_separable_toy_problem_and_export_as_a_switcher(tmp_path) -> None:
    """Op-VQ-VAE's option head and pi_sw reach > 90% on held-back toy data, the LSTM on its tokens > 80%; the
    models export through ``bat-export switcher`` into a bundle whose switcher section loads."""
    pytest.importorskip("torch")
    from bat_deploy.config.bundle import load_switcher
    from bat_deploy.config.bundle_files import MANIFEST_NAME
    from bat_deploy.core.spec import load_yaml
    from export.switcher import OptionModel, export_switcher
    from export.train.calibrate import Decisions, choose_delta, train_calibration, write_calibration_data
    from export.train.option_predictor import LSTMConfig, accuracy, train_lstm
    from export.train.pi_sw import PiSwConfig, SwRows, logits_of, train_pi_sw
    from export.train.vqvae import TickRows, VQConfig, train_vqvae
    from robot_configs import get_robot

    seqs = _synthetic_sequences()
    train = [s for s in seqs if s.split == "train"]
    val = [s for s in seqs if s.split == "val"]
    rows, vrows = TickRows(train), TickRows(val, decision_only=True)
    cfg = VQConfig(codebook_size=16, hidden=32, steps=150, batch=128, reseed_every=50)
    model, hist = train_vqvae(rows, vrows, cfg, seed=0, eval_every=50)
    assert hist["val_head_acc"][-1] > 0.9
    toks, logits = model.encode(vrows.windows())
    assert toks.shape == (len(vrows), 4) and toks.min() >= 0 and toks.max() < 16
    feats = [model.encode(TickRows([s], decision_only=True).windows())[0] for s in train]
    labels = [s.label[s.decision_ticks()] for s in train]
    vfeats, vlabels = [toks], [vrows.label]
    lstm, _ = train_lstm(feats, labels, vfeats, vlabels, LSTMConfig(epochs=15, batch=4), seed=0, codebook_size=16)
    assert accuracy(lstm, vfeats, vlabels) > 0.8  # chance is 0.5; the decision after each change lags
    sw_rows, sw_val = SwRows(train), SwRows(val, decision_only=True)
    pi_sw, _ = train_pi_sw(sw_rows, sw_val, PiSwConfig(hidden=(32,), steps=150, batch=128, eval_every=50), seed=0)
    assert float(np.mean(logits_of(pi_sw, sw_val.obs).argmax(1) == sw_val.label)) > 0.9

    dec = TickRows(train, decision_only=True)
    sw_dec = SwRows(train, decision_only=True)
    d = Decisions(sw_dec.obs, dec.windows(), logits_of(pi_sw, sw_dec.obs), *reversed(model.encode(dec.windows())),
                  dec.seq_id, dec.label)
    cal = train_calibration(d, kl_window=5, kl_smoothing=0.5, codebook_size=16)
    vd = Decisions(sw_val.obs, vrows.windows(), logits_of(pi_sw, sw_val.obs), logits, toks, vrows.seq_id, vrows.label)
    delta, _ = choose_delta(vd, cal)
    om = OptionModel(model.encoder, model.codebook.detach(), model.head, model.norm.mean.reshape(-1),
                     model.norm.std.reshape(-1))
    r = export_switcher(pi_sw, om, tmp_path / "bundle", write_calibration_data(tmp_path / "cal.npz", d),
                        sw_spec="bat_pi_sw", option_spec="paper_op_vqvae", kl_window=5, delta=delta, n_random=20)
    assert all(rep.passed for rep in r.reports)
    section = load_yaml(tmp_path / "bundle" / MANIFEST_NAME)["switcher"]
    entry = load_switcher(section, tmp_path / "bundle", tmp_path / "bundle" / MANIFEST_NAME, get_robot("g1_29dof"))
    assert entry.codebook_size == 16 and entry.calibration.delta == delta
    assert entry.pi_sw_spec.name == "bat_pi_sw" and entry.option_spec.obs_input.shape == (1, 576)


def test_delta_on_validation_trusts_pi_sw_where_it_is_sure_and_the_option_head_elsewhere() -> None:
    """Hand-set logits: pi_sw is confident and right on half the decisions and unsure and wrong on the rest;
    the option head is equally confident everywhere, wrong on the first half and right on the second. Only
    pi_sw's entropy moves Omega, and the delta chosen routes each half to the model that is right."""
    from bat_deploy.switching.fusion import FusionCalibration
    from export.train.calibrate import Decisions, choose_delta, fusion_report

    n = 200
    label = np.tile([0, 1], n // 2)
    sure = np.arange(n) < n // 2
    sw = np.where(sure[:, None], np.eye(2)[label] * 6.0, np.eye(2)[1 - label] * 0.2)
    head = np.where(sure[:, None], np.eye(2)[1 - label] * 2.0, np.eye(2)[label] * 2.0)
    tokens = np.zeros((n, 4), dtype=np.int64)
    d = Decisions(np.zeros((n, 1)), np.zeros((n, 1)), sw, head, tokens, np.zeros(n, np.int64), label)
    pct = np.arange(101.0)
    tables = {"pi_sw_entropy": np.linspace(0.0, np.log(2), 101), "token_kl": np.linspace(0.0, 1.0, 101),
              "option_entropy": np.linspace(0.0, np.log(2), 101)}
    cal = FusionCalibration(pct, tables, np.ones(3), np.full(4, 0.25), 5, 0.5, 0.5)
    delta, sweep = choose_delta(d, cal)
    rep = fusion_report(d, FusionCalibration(pct, tables, np.ones(3), np.full(4, 0.25), 5, 0.5, delta))
    assert rep["fused"] == 1.0 > rep["pi_sw"] == rep["option_head"] == 0.5
    assert rep["trust_pi_sw"] == 0.5
    assert max(sweep["val_acc"]) == 1.0


def test_token_separation_counts_controller_specific_and_shared_sequences() -> None:
    from export.train.figures import token_separation

    tokens = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [1, 1, 1, 1], [2, 2, 2, 2], [2, 2, 2, 2]])
    labels = np.array([0, 0, 1, 0, 1])
    sep = token_separation(tokens, labels)
    assert (sep["d_only"], sep["c_only"], sep["shared"]) == (1, 1, 1)
    assert sep["shared_mass"] == pytest.approx(2 / 5) and sep["purity"] == pytest.approx(4 / 5)


def test_the_shipped_switcher_loads_and_its_calibration_matches_its_codebook() -> None:
    """``bat_deploy/data/switcher`` (written by ``python -m export.train``) passes the bundle's switcher
    checks: graphs match specs ``bat_pi_sw`` / ``paper_op_vqvae``, tokens are codebook indices, the
    calibration's P_train has one entry per codebook entry."""
    from pathlib import Path

    import bat_deploy
    from bat_deploy.config.bundle import load_switcher
    from bat_deploy.config.bundle_files import MANIFEST_NAME
    from bat_deploy.core.spec import load_yaml
    from robot_configs import get_robot

    folder = Path(bat_deploy.__file__).parent / "data" / "switcher"
    manifest = folder / MANIFEST_NAME
    entry = load_switcher(load_yaml(manifest)["switcher"], folder, manifest, get_robot("g1_29dof"))
    assert entry.decision_period_ticks == 10 and entry.codebook_size == 64
    assert entry.pi_sw_spec.name == "bat_pi_sw" and entry.pi_sw_spec.obs_input.shape == (1, 635)
    assert entry.option_spec.name == "paper_op_vqvae" and entry.calibration.p_train.size == 64
    assert 0.0 <= entry.calibration.delta <= 1.0
