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


def test_offline_switcher_inputs_equal_what_the_runtime_builds_online(monkeypatch: pytest.MonkeyPatch) -> None:
    """A real closed-loop run (stand, a dance phrase, a walk) with the switcher's two observation builders
    (specs ``bat_pi_sw`` and ``paper_op_vqvae``) built online where the switcher decides (just before the
    switcher's step; reset at the first RUN tick): the offline rows rebuilt from the recorded trace are
    the same numbers at every tick (pi_sw from tick 5 on: its first steps hold the start-up tick's action
    and policy state, which the trace does not record)."""
    from bat_deploy.observations.builder import ObservationBuilder
    from bat_deploy.observations.context import ControllerState
    from bat_deploy.runtime import Runtime
    from bat_deploy.spec import builtin_spec
    from export.train.dataset import motion_windows, sw_observations, sw_step_features, window_frames
    from sim2sim.eval import runner

    online: list[tuple[np.ndarray, np.ndarray]] = []

    class Hooked(Runtime):
        def __init__(self, *args: object, **kw: object) -> None:
            super().__init__(*args, **kw)
            builders = [ObservationBuilder(builtin_spec(n), self.joints, self.ctx, ControllerState(29, {}, 0.0))
                        for n in ("bat_pi_sw", "paper_op_vqvae")]
            step = self.switcher.step

            def observe_then_step(desired: int) -> int | None:
                for b in builders:
                    b.reset() if not online else b.build()
                online.append((builders[0].out.copy(), builders[1].out.copy()))
                return step(desired)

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
    from bat_deploy.bundle import load_bundle

    sw_off = sw_observations(sw_step_features(a, load_bundle().robot.default_pose), t)
    win_off = motion_windows(window_frames(a["motion_q"]), t)
    np.testing.assert_allclose(win_off, win_on, atol=1e-6)
    np.testing.assert_allclose(sw_off[5:], sw_on[5:], atol=1e-5)
    assert np.abs(win_on[:, :7]).max() == 0.0  # the root terms the runtime leaves at their defaults
