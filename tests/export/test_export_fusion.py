"""The fusion signals and calibration the switcher ships with (bat_deploy.switching.fusion), on hand-made data."""

from __future__ import annotations

import numpy as np
import pytest

from bat_deploy.core.errors import ConfigError
from bat_deploy.switching.fusion import (
    TokenWindow,
    entropy_of_logits,
    kl_divergence,
    parse_calibration,
    smoothed_histogram,
)
from export.calibration import calibrate


def test_entropy_of_logits_bounds():
    h = entropy_of_logits(np.array([[0.0, 0.0], [50.0, -50.0], [1.0, 0.0]]))
    np.testing.assert_allclose(h[:2], [np.log(2), 0.0], atol=1e-12)
    p = 1 / (1 + np.exp(-1.0))
    assert h[2] == pytest.approx(-(p * np.log(p) + (1 - p) * np.log(1 - p)))


def test_token_window_forgets_the_oldest_decision():
    w = TokenWindow(codebook_size=4, tokens_per_decision=2, window=2)
    w.push(np.array([0, 1]))
    w.push(np.array([1, 1]))
    assert w.counts.tolist() == [1, 3, 0, 0]
    w.push(np.array([3, 3]))  # drops [0, 1]
    assert w.counts.tolist() == [0, 2, 0, 2]
    w.reset()
    assert w.counts.sum() == 0


def test_calibration_normalises_training_decisions_to_their_percentiles():
    rng = np.random.default_rng(0)
    n, k = 400, 8
    sw = rng.normal(0, 2, (n, 2))
    opt = rng.normal(0, 2, (n, 2))
    tokens = rng.integers(0, k, (n, 3))
    cal, sig = calibrate(sw, opt, tokens, k, episode_ids=np.repeat([0, 1], n // 2), kl_window=5,
                         delta_quantile=0.75)
    h = entropy_of_logits(sw)
    assert cal.normalise("pi_sw_entropy", float(np.median(h))) == pytest.approx(0.5, abs=0.01)
    assert cal.normalise("pi_sw_entropy", -1.0) == 0.0 and cal.normalise("pi_sw_entropy", 9.0) == 1.0
    assert np.mean(sig["omega"] <= cal.delta) == pytest.approx(0.75, abs=0.01)
    # the first decision of each episode sees a histogram of one decision only: the largest KL
    kl = sig["token_kl"]
    p_train = smoothed_histogram(np.bincount(tokens.ravel(), minlength=k), 0.5)
    first = smoothed_histogram(np.bincount(tokens[200], minlength=k), 0.5)
    assert kl[200] == pytest.approx(kl_divergence(first, p_train))
    assert kl[200] > np.median(kl)
    # the JSON round trip is what the runtime validates
    again = parse_calibration(cal.to_json(), "<mem>")
    assert again.omega((0.3, 0.1, 0.2)) == pytest.approx(cal.omega((0.3, 0.1, 0.2)))


def test_tokens_outside_the_codebook_are_refused():
    with pytest.raises(ConfigError, match=r"tokens.*\[0, 4\)"):
        calibrate(np.zeros((3, 2)), np.zeros((3, 2)), np.array([[0], [4], [1]]), 4)
