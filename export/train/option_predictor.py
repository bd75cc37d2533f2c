"""LSTM option predictors of the switching-accuracy table: one architecture, three feature types.

Per decision (5 Hz) a feature vector enters an LSTM that predicts the oracle's label c(t) (D_Op
``label_smooth``) at that decision:

* ``op_vqvae`` / ``vqvae``: the window's N_z codebook tokens, each embedded (learned, 16 values) and
  concatenated;
* ``raw``: the normalised raw window (W*F values) through a linear layer to the same width.

Everything after the input layer (LSTM of 64 units, linear to 2 logits) is shared, as in the paper
("all predictors share the same LSTM architecture").
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as nnf
from torch import nn

from export.train.common import norm_stats, progress, seed_everything


@dataclass(frozen=True)
class LSTMConfig:
    """Option-predictor hyper-parameters. Attributes: hidden (LSTM units), width (input layer output),
    epochs, batch (sequences), lr."""

    hidden: int = 64
    width: int = 64
    epochs: int = 30
    batch: int = 16
    lr: float = 3e-3


class OptionLSTM(nn.Module):
    """(B, T, F) features -> (B, T, 2) logits. ``codebook_size`` given: F = N_z integer tokens."""

    def __init__(self, cfg: LSTMConfig, in_dim: int, codebook_size: int | None = None,
                 mean: np.ndarray | None = None, std: np.ndarray | None = None) -> None:
        super().__init__()
        self.tokens = codebook_size is not None
        if self.tokens:
            self.embed = nn.Embedding(codebook_size, cfg.width // in_dim)
            self.proj = nn.Linear((cfg.width // in_dim) * in_dim, cfg.width)
        else:
            self.register_buffer("mean", torch.as_tensor(mean).float())
            self.register_buffer("std", torch.as_tensor(std).float())
            self.proj = nn.Linear(in_dim, cfg.width)
        self.lstm = nn.LSTM(cfg.width, cfg.hidden, batch_first=True)
        self.out = nn.Linear(cfg.hidden, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.tokens:
            b, t = x.shape[:2]
            x = self.embed(x.long()).reshape(b, t, -1)
        else:
            x = (x - self.mean) / self.std
        h, _ = self.lstm(torch.relu(self.proj(x)))
        return self.out(h)


def _pad(seqs: list[np.ndarray], labels: list[np.ndarray]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    t = max(len(s) for s in seqs)
    x = np.zeros((len(seqs), t, seqs[0].shape[1]), dtype=seqs[0].dtype)
    y = np.zeros((len(seqs), t), dtype=np.int64)
    m = np.zeros((len(seqs), t), dtype=bool)
    for i, (s, lab) in enumerate(zip(seqs, labels, strict=True)):
        x[i, : len(s)] = s
        y[i, : len(s)] = lab
        m[i, : len(s)] = True
    return torch.as_tensor(x), torch.as_tensor(y), torch.as_tensor(m)


@torch.no_grad()
def predict(model: OptionLSTM, feats: list[np.ndarray]) -> list[np.ndarray]:
    """Per sequence, the predicted label at each decision (whole sequences, from a zero state)."""
    model.eval()
    return [model(torch.as_tensor(f)[None]).argmax(-1)[0].numpy() for f in feats]


def accuracy(model: OptionLSTM, feats: list[np.ndarray], labels: list[np.ndarray]) -> float:
    """Fraction of decisions (all sequences pooled) whose predicted label equals the oracle's."""
    pred = predict(model, feats)
    return float(np.mean(np.concatenate([p == y for p, y in zip(pred, labels, strict=True)])))


def train_lstm(feats: list[np.ndarray], labels: list[np.ndarray], val_feats: list[np.ndarray],
               val_labels: list[np.ndarray], cfg: LSTMConfig, seed: int, codebook_size: int | None = None,
               name: str = "lstm") -> tuple[OptionLSTM, dict]:
    """Train on whole sequences (padded batches; loss masked); keeps the epoch with the best validation
    accuracy. Returns the model and its history."""
    gen = seed_everything(seed)
    in_dim = feats[0].shape[1]
    mean = std = None
    if codebook_size is None:
        mean, std = norm_stats(np.concatenate(feats))
    model = OptionLSTM(cfg, in_dim, codebook_size, mean, std)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    hist: dict = {"epoch": [], "train_loss": [], "val_acc": []}
    best, best_state = -1.0, None
    t0 = time.perf_counter()
    with progress(f"{name} (seed {seed})", cfg.epochs) as advance:
        for ep in range(cfg.epochs):
            model.train()
            order = torch.randperm(len(feats), generator=gen).tolist()
            tot, cnt = 0.0, 0
            for i in range(0, len(order), cfg.batch):
                idx = order[i : i + cfg.batch]
                x, y, m = _pad([feats[j] for j in idx], [labels[j] for j in idx])
                logits = model(x)
                loss = nnf.cross_entropy(logits[m], y[m])
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                opt.step()
                tot += float(loss.detach()) * int(m.sum())
                cnt += int(m.sum())
            acc = accuracy(model, val_feats, val_labels)
            hist["epoch"].append(ep + 1)
            hist["train_loss"].append(tot / max(cnt, 1))
            hist["val_acc"].append(acc)
            if acc > best:
                best, best_state = acc, {k: v.clone() for k, v in model.state_dict().items()}
            advance(1, f"loss {tot / max(cnt, 1):.3f} val acc {acc:.3f}")
    model.load_state_dict(best_state)
    hist["best_val_acc"] = best
    hist["wall_s"] = round(time.perf_counter() - t0, 1)
    return model, hist
