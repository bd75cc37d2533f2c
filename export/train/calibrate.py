"""Fusion calibration from the trained models, with delta chosen on the validation split.

The percentile tables and P_train come from the training decisions through
:func:`export.calibration.calibrate` (the runtime's own signal functions); the same tables then score the
validation decisions, and delta is the threshold on Omega whose fused choice (argmax pi_sw when
Omega <= delta, else argmax p_phi) agrees best with the oracle's labels on validation.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bat_deploy.switching.fusion import SIGNALS, FusionCalibration, entropy_of_logits
from export.calibration import calibrate, token_kl_series


@dataclass
class Decisions:
    """The switcher's inputs and outputs at the decision ticks of some sequences (row i = one decision)."""

    sw_obs: np.ndarray
    windows: np.ndarray
    sw_logits: np.ndarray
    option_logits: np.ndarray
    tokens: np.ndarray
    episode: np.ndarray
    label: np.ndarray


def signals_of(d: Decisions, cal: FusionCalibration) -> dict[str, np.ndarray]:
    """The three signals and Omega of every decision under calibration ``cal``."""
    sig = {"pi_sw_entropy": entropy_of_logits(d.sw_logits),
           "token_kl": token_kl_series(d.tokens, d.episode, cal.p_train.size, cal.kl_window, cal.kl_smoothing,
                                       cal.p_train),
           "option_entropy": entropy_of_logits(d.option_logits)}
    sig["omega"] = np.array([cal.omega(tuple(sig[s][i] for s in SIGNALS)) for i in range(len(d.label))])
    return sig


def fused_choice(d: Decisions, omega: np.ndarray, delta: float) -> np.ndarray:
    """argmax pi_sw where Omega <= delta, else argmax p_phi, (N,)."""
    return np.where(omega <= delta, d.sw_logits.argmax(1), d.option_logits.argmax(1))


def choose_delta(val: Decisions, cal: FusionCalibration) -> tuple[float, dict[str, list[float]]]:
    """delta maximising validation agreement with the oracle (grid: 0, 0.02, ..., 1). Ties: the smallest,
    which keeps the p_phi fallback for the most uncertain decisions wherever that costs nothing on
    validation (the fallback exists for out-of-distribution inputs, which validation does not hold).
    Returns delta and the sweep."""
    omega = signals_of(val, cal)["omega"]
    grid = np.round(np.linspace(0.0, 1.0, 51), 4)
    acc = [float(np.mean(fused_choice(val, omega, float(g)) == val.label)) for g in grid]
    best = max(acc)
    delta = float(min(g for g, a in zip(grid, acc, strict=True) if a >= best - 1e-12))
    return delta, {"delta": grid.tolist(), "val_acc": acc}


def fusion_report(d: Decisions, cal: FusionCalibration) -> dict[str, float]:
    """Agreement with the oracle of pi_sw alone, p_phi alone and the fusion; share of decisions trusting pi_sw."""
    omega = signals_of(d, cal)["omega"]
    return {"pi_sw": float(np.mean(d.sw_logits.argmax(1) == d.label)),
            "option_head": float(np.mean(d.option_logits.argmax(1) == d.label)),
            "fused": float(np.mean(fused_choice(d, omega, cal.delta) == d.label)),
            "trust_pi_sw": float(np.mean(omega <= cal.delta)), "decisions": len(d.label)}


def train_calibration(train: Decisions, kl_window: int, kl_smoothing: float, codebook_size: int,
                      delta: float = 0.5) -> FusionCalibration:
    """Calibration tables and P_train from the training decisions (delta set by :func:`choose_delta`)."""
    cal, _ = calibrate(train.sw_logits, train.option_logits, train.tokens, codebook_size, episode_ids=train.episode,
                       kl_window=kl_window, kl_smoothing=kl_smoothing, delta=delta)
    return cal


def write_calibration_data(path: Path, d: Decisions) -> Path:
    """The ``--calibration-data`` file of ``bat-export switcher``: sw_obs, motion_windows, episode_ids."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, sw_obs=d.sw_obs.astype(np.float32), motion_windows=d.windows.astype(np.float32),
             episode_ids=d.episode.astype(np.int64))
    return path
