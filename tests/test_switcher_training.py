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
    from bat_deploy.errors import ConfigError
    from sim2sim.eval.cli import _parser, evaluate
    from sim2sim.eval.oracle import oracle_config_for

    args = _parser().parse_args(["--suite", "train", "--modes", "oracle,oracle_blind", "--dop", "/tmp/x"])
    with pytest.raises(ConfigError, match="exactly one of oracle, oracle_blind"):
        evaluate(args, None)  # type: ignore[arg-type]
    base = OracleConfig()
    assert oracle_config_for("oracle", base).digest() == base.digest()  # old D_Op keeps its digest
    assert oracle_config_for("oracle_blind", base).digest() != base.digest()
