"""Figures of the switcher training: learning curves and the token-separation figure (PNG, matplotlib Agg)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def token_separation(tokens: np.ndarray, labels: np.ndarray) -> dict:
    """Per token sequence (the N_z tokens of a window, as a tuple): counts under each oracle label.

    Returns ``{"seqs": [(seq, n_D, n_C)], "d_only", "c_only", "shared"`` (numbers of distinct sequences),
    ``"shared_mass"`` (fraction of decisions whose sequence occurs under both labels) and ``"purity"``
    (fraction of decisions whose sequence's majority label is their label: the accuracy of a lookup table).
    """
    cd = Counter(map(tuple, tokens[labels == 0].tolist()))
    cc = Counter(map(tuple, tokens[labels == 1].tolist()))
    keys = sorted(set(cd) | set(cc))
    rows = [(k, cd.get(k, 0), cc.get(k, 0)) for k in keys]
    n = max(len(labels), 1)
    return {"seqs": rows, "d_only": sum(1 for _, d, c in rows if c == 0),
            "c_only": sum(1 for _, d, c in rows if d == 0), "shared": sum(1 for _, d, c in rows if d and c),
            "shared_mass": sum(d + c for _, d, c in rows if d and c) / n,
            "purity": sum(max(d, c) for _, d, c in rows) / n}


def plot_token_separation(panels: list[tuple[str, dict]], path: Path, n_d: int, n_c: int) -> None:
    """The paper's Fig. 4: each point one token sequence at (P(seq | pi_D), P(seq | pi_C)), size = frequency,
    coloured pi_D-only / pi_C-only / shared; one panel per model."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.8), squeeze=False)
    floor = 0.3 / max(n_d, n_c)
    biggest = max((d + c for _, sep in panels for _, d, c in sep["seqs"]), default=1)
    for ax, (title, sep) in zip(axes[0], panels, strict=True):
        for cat, color in (("d_only", "tab:blue"), ("c_only", "tab:red"), ("shared", "tab:gray")):
            pts = [(d / n_d, c / n_c, d + c) for _, d, c in sep["seqs"]
                   if (cat == "d_only" and c == 0) or (cat == "c_only" and d == 0) or (cat == "shared" and d and c)]
            if not pts:
                continue
            x, y, s = (np.array(v, dtype=float) for v in zip(*pts, strict=True))
            label = {"d_only": "pi_D only", "c_only": "pi_C only", "shared": "shared"}[cat]
            ax.scatter(np.maximum(x, floor), np.maximum(y, floor), s=8 + 400 * s / biggest, alpha=0.5, c=color,
                       edgecolors="none", label=f"{label} ({sep[cat]})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axvline(floor, color="k", lw=0.5, ls=":")
        ax.axhline(floor, color="k", lw=0.5, ls=":")
        ax.set_xlabel("P(seq | pi_D)   (dotted: never under pi_D)")
        ax.set_ylabel("P(seq | pi_C)   (dotted: never under pi_C)")
        ax.set_title(f"{title}\nshared mass {sep['shared_mass']:.2f}, lookup purity {sep['purity']:.2f}")
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("Controller-specific token sequences (train decisions, oracle_blind labels)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_learning_curves(vq: dict[str, list[dict]], lstm: dict[str, list[dict]], pi_sw: dict, path: Path) -> None:
    """One PNG: VQ-VAE losses and validation metrics per model and seed, LSTM validation accuracy, pi_sw BC."""
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))
    colors = {"op_vqvae": "tab:green", "vqvae": "tab:purple", "raw": "tab:orange"}
    for name, hists in vq.items():
        for i, h in enumerate(hists):
            lab = name if i == 0 else None
            ax[0, 0].plot(h["step"], h["train"]["recon"], color=colors[name], alpha=0.6, label=lab)
            ax[0, 1].plot(h["step"], h["train"]["option"], color=colors[name], alpha=0.6, label=lab)
            ax[0, 2].plot(h["val_step"], h["val_perplexity"], color=colors[name], alpha=0.6, label=lab)
    ax[0, 0].set_title("VQ-VAE train reconstruction (normalised MSE)")
    ax[0, 1].set_title("option-head CE (vqvae: probe on detached latents)")
    ax[0, 2].set_title("validation codebook perplexity")
    for name, hists in lstm.items():
        for i, h in enumerate(hists):
            ax[1, 0].plot(h["epoch"], h["val_acc"], color=colors[name], alpha=0.6, label=name if i == 0 else None)
    ax[1, 0].set_title("LSTM option predictor: validation accuracy")
    ax[1, 0].set_xlabel("epoch")
    ax[1, 1].plot(pi_sw["step"], pi_sw["train_bc"], label="train", alpha=0.6)
    ax[1, 1].plot(pi_sw["val_step"], pi_sw["val_bc"], label="validation")
    ax[1, 1].set_title("pi_sw behaviour cloning L_BC")
    ax[1, 2].plot(pi_sw["val_step"], pi_sw["val_acc"])
    ax[1, 2].set_title("pi_sw validation accuracy vs oracle label")
    for a in ax.ravel():
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    for a in ax[0]:
        a.set_xlabel("step")
    ax[1, 1].set_xlabel("step")
    ax[1, 2].set_xlabel("step")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_delta_sweep(sweep: dict, delta: float, path: Path) -> None:
    """Validation agreement of the fused choice against delta."""
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(sweep["delta"], sweep["val_acc"])
    ax.axvline(delta, color="k", ls="--", lw=0.8, label=f"delta = {delta:.2f}")
    ax.set_xlabel("delta (Omega threshold)")
    ax.set_ylabel("validation agreement with oracle")
    ax.set_title("fusion: delta chosen on validation")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
