"""BAT decision fusion: the three uncertainty signals, their training-time calibration, and Omega.

Every decision (5 Hz) the fusion looks at

1. ``pi_sw_entropy`` — entropy of the switching policy's softmax, H(pi_sw(. | o_t)) (nats, 0..ln 2);
2. ``token_kl`` — KL(P_cb || P_train) between the histogram of the Op-VQ-VAE codebook tokens of the last
   ``kl_window`` decisions and the codebook's training histogram (nats);
3. ``option_entropy`` — entropy of the option head's softmax, H(p_phi(. | z_t)) (nats).

Each signal is mapped to s_i in [0, 1] by its training-time percentile table (the empirical CDF of the
signal over the training decisions), and fused as Omega = sum_i w_i s_i / sum_i w_i. The controller is
argmax pi_sw when Omega <= delta, else argmax p_phi.

The calibration file (JSON, schema :data:`CALIBRATION_SCHEMA`) holds the percentile grid, the three
tables, the weights, P_train, the KL window and smoothing, and delta. ``bat-export switcher`` computes it;
the runtime validates it here when a bundle is loaded.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.snapshot import Stateful

CALIBRATION_SCHEMA = "bat-deploy/fusion-calibration@1"
"""Schema tag of the fusion calibration JSON."""
SIGNALS = ("pi_sw_entropy", "token_kl", "option_entropy")
"""The three fusion signals, in the order of ``TickRecord['signals']``."""


def entropy_of_logits(logits: np.ndarray) -> np.ndarray:
    """Entropy (nats) of softmax(logits) along the last axis; shape (...,) for logits (..., C)."""
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=-1, keepdims=True)
    logp = z - np.log(np.exp(z).sum(axis=-1, keepdims=True))
    return -(np.exp(logp) * logp).sum(axis=-1)


def smoothed_histogram(counts: np.ndarray, smoothing: float) -> np.ndarray:
    """Normalised histogram with additive smoothing: (counts + eps) / sum, shape (K,)."""
    c = np.asarray(counts, dtype=np.float64) + smoothing
    return c / c.sum()


def kl_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """KL(p || q) in nats for strictly positive histograms of equal length."""
    return float(np.sum(p * (np.log(p) - np.log(q))))


class TokenWindow(Stateful):
    """Histogram of the codebook tokens of the last ``window`` decisions, updated in place.

    Args:
        codebook_size: K, number of codebook entries.
        tokens_per_decision: N_z, tokens the encoder emits per decision.
        window: Decisions the histogram spans.
    """

    STATE_FIELDS = ("counts", "_ring", "_filled", "_i")

    def __init__(self, codebook_size: int, tokens_per_decision: int, window: int) -> None:
        self.counts = np.zeros(codebook_size, dtype=np.int64)
        self._ring = np.zeros((window, tokens_per_decision), dtype=np.int64)
        self._filled = 0
        self._i = 0

    def reset(self) -> None:
        """Forget every decision (start of an episode)."""
        self.counts[:] = 0
        self._filled = 0
        self._i = 0

    def push(self, tokens: np.ndarray) -> None:
        """Add one decision's tokens (N_z,) (integer-valued), dropping the oldest beyond the window."""
        if self._filled == len(self._ring):
            np.subtract.at(self.counts, self._ring[self._i], 1)
        else:
            self._filled += 1
        self._ring[self._i] = tokens
        np.add.at(self.counts, self._ring[self._i], 1)
        self._i = (self._i + 1) % len(self._ring)


@dataclass(frozen=True)
class FusionCalibration:
    """Validated fusion calibration.

    Attributes:
        percentiles: Percentile grid (0..100, increasing), shape (P,).
        tables: Per signal, its training-time values at those percentiles (non-decreasing), shape (P,).
        weights: Fusion weights of the three signals, shape (3,).
        p_train: Codebook training histogram (sums to 1, all > 0), shape (K,).
        kl_window: Decisions in the recent-token histogram.
        kl_smoothing: Additive smoothing of the recent-token histogram (counts).
        delta: Decision threshold on Omega (0..1).
        source: File it was read from.
    """

    percentiles: np.ndarray
    tables: dict[str, np.ndarray]
    weights: np.ndarray
    p_train: np.ndarray
    kl_window: int
    kl_smoothing: float
    delta: float
    source: str = "<calibration>"

    def normalise(self, signal: str, value: float) -> float:
        """s_i in [0, 1]: the training-time percentile of ``value`` for ``signal``."""
        return float(np.interp(value, self.tables[signal], self.percentiles) / 100.0)

    def omega(self, values: dict[str, float] | tuple[float, float, float]) -> float:
        """Omega = weighted mean of the normalised signals (values in :data:`SIGNALS` order or by name)."""
        vals = [values[s] for s in SIGNALS] if isinstance(values, dict) else list(values)
        s = [self.normalise(name, v) for name, v in zip(SIGNALS, vals, strict=True)]
        return float(np.dot(self.weights, s) / self.weights.sum())

    def to_json(self) -> dict[str, Any]:
        """The JSON document (schema :data:`CALIBRATION_SCHEMA`)."""
        return {"schema": CALIBRATION_SCHEMA, "signals": list(SIGNALS), "percentiles": self.percentiles.tolist(),
                "tables": {k: self.tables[k].tolist() for k in SIGNALS}, "weights": self.weights.tolist(),
                "p_train": self.p_train.tolist(), "kl_window": self.kl_window, "kl_smoothing": self.kl_smoothing,
                "delta": self.delta}


def _numbers(doc: dict, key: str, src: str, n: int | None = None) -> np.ndarray:
    v = doc.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        raise ConfigError(src, key, f"is {type(v).__name__}; expected a non-empty list of numbers")
    a = np.asarray(v, dtype=np.float64)
    if not np.isfinite(a).all():
        raise ConfigError(src, key, "contains NaN or infinite values; expected finite numbers")
    if n is not None and a.size != n:
        raise ConfigError(src, key, f"has {a.size} values; expected {n}")
    return a


def parse_calibration(doc: Any, src: str | Path) -> FusionCalibration:
    """Validate a calibration document into a :class:`FusionCalibration`."""
    src = str(src)
    if not isinstance(doc, dict):
        raise ConfigError(src, "", f"is {type(doc).__name__}; expected a JSON object (a fusion calibration)")
    if doc.get("schema") != CALIBRATION_SCHEMA:
        raise ConfigError(src, "schema", f"is {doc.get('schema')!r}; expected {CALIBRATION_SCHEMA!r}")
    if doc.get("signals") != list(SIGNALS):
        raise ConfigError(src, "signals", f"is {doc.get('signals')!r}; expected {list(SIGNALS)}")
    pct = _numbers(doc, "percentiles", src)
    if pct.size < 2 or pct[0] != 0 or pct[-1] != 100 or (np.diff(pct) <= 0).any():
        raise ConfigError(src, "percentiles", "expected an increasing grid from 0 to 100")
    tables_raw = doc.get("tables")
    if not isinstance(tables_raw, dict) or set(tables_raw) != set(SIGNALS):
        got = sorted(tables_raw) if isinstance(tables_raw, dict) else tables_raw
        raise ConfigError(src, "tables", f"has {got!r}; expected one table per signal {list(SIGNALS)}")
    tables = {}
    for s in SIGNALS:
        t = _numbers(tables_raw, s, f"{src} (tables)", pct.size)
        if (np.diff(t) < 0).any():
            raise ConfigError(src, f"tables.{s}", "decreases somewhere; a percentile table must be non-decreasing")
        if t[0] < 0:
            raise ConfigError(src, f"tables.{s}", f"starts at {t[0]}; entropies and KL are >= 0")
        tables[s] = t
    weights = _numbers(doc, "weights", src, len(SIGNALS))
    if (weights < 0).any() or weights.sum() <= 0:
        raise ConfigError(src, "weights", "expected non-negative weights with a positive sum")
    p_train = _numbers(doc, "p_train", src)
    if (p_train <= 0).any() or not math.isclose(float(p_train.sum()), 1.0, abs_tol=1e-6):
        raise ConfigError(src, "p_train", f"sums to {p_train.sum():.6g} with min {p_train.min():.3g}; expected a "
                                          "smoothed histogram (all > 0, sum 1)")
    window = doc.get("kl_window")
    if isinstance(window, bool) or not isinstance(window, int) or window < 1:
        raise ConfigError(src, "kl_window", f"is {window!r}; expected a positive number of decisions")
    smoothing = doc.get("kl_smoothing")
    if isinstance(smoothing, bool) or not isinstance(smoothing, int | float) or not 0 < smoothing <= 10:
        raise ConfigError(src, "kl_smoothing", f"is {smoothing!r}; expected a count in (0, 10]")
    delta = doc.get("delta")
    if isinstance(delta, bool) or not isinstance(delta, int | float) or not 0.0 <= delta <= 1.0:
        raise ConfigError(src, "delta", f"is {delta!r}; expected a threshold on Omega in [0, 1]")
    return FusionCalibration(percentiles=pct, tables=tables, weights=weights, p_train=p_train, kl_window=window,
                             kl_smoothing=float(smoothing), delta=float(delta), source=src)


def load_calibration(path: Path) -> FusionCalibration:
    """Read and validate a calibration JSON file; bad JSON names the line."""
    try:
        doc = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(path, "", f"is not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(path, "", f"cannot be read ({exc}); expected a JSON fusion calibration") from None
    return parse_calibration(doc, path)
