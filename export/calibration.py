"""Fusion calibration from training-time data: P_train, the three percentile tables, and delta.

Inputs are the decisions of the training set (D_Op), in time order: the switching policy's logits, the
option model's tokens and logits, and episode ids (the recent-token histogram restarts with each episode,
as it does at runtime). Everything is computed with the runtime's own signal functions
(``bat_deploy.switching.fusion``), so a deployed Omega is normalised exactly as during calibration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bat_deploy.core.errors import ConfigError
from bat_deploy.policy.onnx_runner import make_session
from bat_deploy.switching.fusion import (
    SIGNALS,
    FusionCalibration,
    TokenWindow,
    entropy_of_logits,
    kl_divergence,
    smoothed_histogram,
)

PERCENTILES = np.arange(101, dtype=np.float64)
"""Percentile grid of the tables (0, 1, ..., 100)."""


def token_kl_series(tokens: np.ndarray, episode_ids: np.ndarray, codebook_size: int, window: int,
                    smoothing: float, p_train: np.ndarray) -> np.ndarray:
    """KL(P_cb || P_train) after each decision, P_cb over the last ``window`` decisions of its episode, (N,)."""
    hist = TokenWindow(codebook_size, tokens.shape[1], window)
    out = np.zeros(len(tokens))
    prev = None
    for i, (tok, ep) in enumerate(zip(tokens, episode_ids, strict=True)):
        if ep != prev:
            hist.reset()
            prev = ep
        hist.push(tok)
        out[i] = kl_divergence(smoothed_histogram(hist.counts, smoothing), p_train)
    return out


def calibrate(sw_logits: np.ndarray, option_logits: np.ndarray, tokens: np.ndarray, codebook_size: int, *,
              episode_ids: np.ndarray | None = None, kl_window: int = 25, kl_smoothing: float = 0.5,
              delta: float | None = None, delta_quantile: float = 0.9,
              weights: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> tuple[FusionCalibration, dict[str, np.ndarray]]:
    """The calibration, and the per-decision signals and Omega it was computed from.

    Args:
        sw_logits: pi_sw logits per decision, (N, 2).
        option_logits: Option-head logits per decision, (N, 2).
        tokens: Codebook indices per decision, (N, N_z), integers in [0, K).
        codebook_size: K.
        episode_ids: Episode of each decision, (N,) (default: one episode).
        kl_window, kl_smoothing: Recent-token histogram span (decisions) and additive smoothing (counts).
        delta: Threshold on Omega; None = the ``delta_quantile`` quantile of Omega over the training decisions
            (so that fraction of in-distribution decisions trusts pi_sw).
        weights: Fusion weights (uniform in the paper).
    """
    tokens = np.asarray(tokens)
    n = len(tokens)
    if n == 0 or sw_logits.shape != (n, 2) or option_logits.shape != (n, 2) or tokens.ndim != 2:
        raise ConfigError("<calibration>", "arrays", f"expected sw_logits (N, 2), option_logits (N, 2), tokens "
                                                     f"(N, N_z); got {sw_logits.shape}, {option_logits.shape}, "
                                                     f"{tokens.shape}")
    if (tokens != np.round(tokens)).any() or tokens.min() < 0 or tokens.max() >= codebook_size:
        raise ConfigError("<calibration>", "tokens", f"expected integer codebook indices in [0, {codebook_size})")
    tokens = tokens.astype(np.int64)
    episodes = np.zeros(n, dtype=np.int64) if episode_ids is None else np.asarray(episode_ids)
    if episodes.shape != (n,):
        raise ConfigError("<calibration>", "episode_ids", f"has shape {episodes.shape}; expected ({n},)")
    p_train = smoothed_histogram(np.bincount(tokens.ravel(), minlength=codebook_size), kl_smoothing)
    signals = {"pi_sw_entropy": entropy_of_logits(sw_logits),
               "token_kl": token_kl_series(tokens, episodes, codebook_size, kl_window, kl_smoothing, p_train),
               "option_entropy": entropy_of_logits(option_logits)}
    tables = {s: np.percentile(signals[s], PERCENTILES) for s in SIGNALS}
    cal = FusionCalibration(percentiles=PERCENTILES.copy(), tables=tables, weights=np.asarray(weights, dtype=float),
                            p_train=p_train, kl_window=kl_window, kl_smoothing=kl_smoothing, delta=0.0)
    omega = np.array([cal.omega(tuple(signals[s][i] for s in SIGNALS)) for i in range(n)])
    if delta is None:
        if not 0.0 < delta_quantile <= 1.0:
            raise ConfigError("<calibration>", "--delta-quantile", f"is {delta_quantile}; expected (0, 1]")
        delta = float(np.quantile(omega, delta_quantile))
    cal = FusionCalibration(percentiles=cal.percentiles, tables=tables, weights=cal.weights, p_train=p_train,
                            kl_window=kl_window, kl_smoothing=kl_smoothing, delta=float(delta))
    return cal, {**signals, "omega": omega}


def run_graph(path: Path, input_name: str, x: np.ndarray, outputs: list[str]) -> list[np.ndarray]:
    """Run a shipped graph over a batch of single inputs (N, D) -> per output (N, ...)."""
    sess = make_session(path)
    shape = next(i.shape for i in sess.get_inputs() if i.name == input_name)
    shape = [d if isinstance(d, int) else 1 for d in shape]
    res: list[list[np.ndarray]] = [[] for _ in outputs]
    for row in np.asarray(x, dtype=np.float32):
        for j, o in enumerate(sess.run(outputs, {input_name: row.reshape(shape)})):
            res[j].append(o.reshape(-1))
    return [np.stack(r) for r in res]


def load_calibration_data(path: Path, sw_dim: int, window_dim: int) -> dict[str, np.ndarray]:
    """``.npz`` with ``sw_obs`` (N, pi_sw obs dim), ``motion_windows`` (N, window dim), optional
    ``episode_ids`` (N,): the training decisions, aligned (row i = one decision)."""
    if not path.is_file():
        raise ConfigError(path, "--calibration-data", "does not exist; expected an .npz with sw_obs and "
                                                      "motion_windows")
    try:
        data = np.load(path, allow_pickle=False)
        arrays = {k: data[k] for k in data.files}
    except (ValueError, OSError, AttributeError) as exc:
        raise ConfigError(path, "--calibration-data", f"is not an .npz archive ({exc})") from None
    for key, dim in (("sw_obs", sw_dim), ("motion_windows", window_dim)):
        a = arrays.get(key)
        if a is None or a.ndim != 2 or a.shape[1] != dim:
            got = None if a is None else list(a.shape)
            raise ConfigError(path, key, f"has shape {got}; expected (N, {dim})")
        if not np.isfinite(a).all():
            raise ConfigError(path, key, "holds NaN/Inf; expected finite values")
    if len(arrays["sw_obs"]) != len(arrays["motion_windows"]):
        raise ConfigError(path, "motion_windows", f"has {len(arrays['motion_windows'])} rows but sw_obs has "
                                                  f"{len(arrays['sw_obs'])}; expected one row per decision in both")
    return arrays
