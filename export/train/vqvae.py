"""The option-aware VQ-VAE (Op-VQ-VAE) of the BAT paper and its vanilla baseline.

A causal window of the reference motion (W = 16 frames x 36 values, normalised with stored statistics) is
encoded by a temporal convolution into N_z = 4 latents (one per 4 frames, D values each), each quantised
to its nearest codebook entry (K entries); a decoder reconstructs the window from the quantised latents.

    L = ||W - W_hat||^2 + ||sg[z_e] - e||^2 + beta ||z_e - sg[e]||^2           (L_VQ)
        + lambda_opt CE(p_phi(c | z_q), c(t))                                  (option head, D_Op labels)
        + lambda_token CE(g_psi(z_q,1..N_z-1), k_N_z)                          (next-token prediction)

The vanilla VQ-VAE is the same model with lambda_opt = 0; its option head is then fitted on detached
latents (a probe that does not shape the tokens), so the two differ only by the option loss. Unused codes
are re-seeded from encoder outputs during training (a standard fix for codebook collapse).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as nnf
from torch import nn

from export.train.common import Normalize, progress, seed_everything
from export.train.dataset import FRAME_DIM, WINDOW, Sequence, history_index


@dataclass(frozen=True)
class VQConfig:
    """Op-VQ-VAE hyper-parameters (chosen on the validation split).

    Attributes:
        codebook_size: K. latent_dim: D. tokens: N_z (the window's 16 frames / 4).
        hidden: Width of the encoder/decoder layers. beta: Commitment weight.
        lambda_opt: Option-prediction weight (0 = vanilla VQ-VAE). lambda_token: Next-token weight.
        steps, batch, lr: Adam optimisation. reseed_every: Steps between re-seeding unused codes.
    """

    codebook_size: int = 64
    latent_dim: int = 16
    tokens: int = 4
    hidden: int = 128
    beta: float = 0.25
    lambda_opt: float = 1.0
    lambda_token: float = 0.1
    steps: int = 1500
    batch: int = 256
    lr: float = 1e-3
    reseed_every: int = 100


class WindowEncoder(nn.Module):
    """(B, W*F) normalised window -> (B, N_z*D) pre-quantisation latents (temporal conv, stride 4 overall)."""

    def __init__(self, cfg: VQConfig) -> None:
        super().__init__()
        h = cfg.hidden
        self.net = nn.Sequential(
            nn.Conv1d(FRAME_DIM, h, 3, padding=1), nn.ReLU(),
            nn.Conv1d(h, h, 4, stride=2, padding=1), nn.ReLU(),
            nn.Conv1d(h, h, 4, stride=2, padding=1), nn.ReLU(),
            nn.Conv1d(h, cfg.latent_dim, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        z = self.net(x.reshape(b, WINDOW, FRAME_DIM).transpose(1, 2))  # (B, D, N_z)
        return z.transpose(1, 2).reshape(b, -1)


class OptionHead(nn.Module):
    """p_phi(c | z): (B, N_z*D) quantised latents -> (B, 2) option logits."""

    def __init__(self, cfg: VQConfig) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(cfg.tokens * cfg.latent_dim, 64), nn.ReLU(), nn.Linear(64, 2))

    def forward(self, zq: torch.Tensor) -> torch.Tensor:
        return self.net(zq)


class VQVAE(nn.Module):
    """Encoder, codebook, decoder, option head p_phi and next-token predictor g_psi."""

    def __init__(self, cfg: VQConfig, mean: np.ndarray, std: np.ndarray) -> None:
        super().__init__()
        self.cfg = cfg
        self.norm = Normalize(mean, std)
        self.encoder = WindowEncoder(cfg)
        self.codebook = nn.Parameter(torch.randn(cfg.codebook_size, cfg.latent_dim) * 0.1)
        n = cfg.tokens * cfg.latent_dim
        self.decoder = nn.Sequential(nn.Linear(n, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                                     nn.Linear(256, WINDOW * FRAME_DIM))
        self.head = OptionHead(cfg)
        self.token_pred = nn.Sequential(nn.Linear((cfg.tokens - 1) * cfg.latent_dim, 64), nn.ReLU(),
                                        nn.Linear(64, cfg.codebook_size))

    def quantise(self, ze: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, N_z, D) -> nearest codebook indices (B, N_z) and entries (B, N_z, D)."""
        flat = ze.reshape(-1, ze.shape[-1])
        d = (flat**2).sum(1, keepdim=True) - 2 * flat @ self.codebook.t() + (self.codebook**2).sum(1)[None]
        idx = d.argmin(1)
        return idx.reshape(ze.shape[:-1]), self.codebook[idx].reshape(ze.shape)

    def forward(self, window: torch.Tensor) -> dict[str, torch.Tensor]:
        xn = self.norm(window)
        b = xn.shape[0]
        ze = self.encoder(xn).reshape(b, self.cfg.tokens, self.cfg.latent_dim)
        idx, zq = self.quantise(ze)
        zq_st = ze + (zq - ze).detach()
        flat = zq_st.reshape(b, -1)
        head_in = flat if self.cfg.lambda_opt > 0 else flat.detach()
        return {"xn": xn, "ze": ze, "zq": zq, "idx": idx, "recon": self.decoder(flat), "logits": self.head(head_in),
                "tok_logits": self.token_pred(zq_st[:, :-1].reshape(b, -1))}

    @torch.no_grad()
    def encode(self, windows: np.ndarray, batch: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Tokens (N, N_z) int64 and option logits (N, 2) of raw windows (N, W*F)."""
        self.eval()
        toks, logits = [], []
        for i in range(0, len(windows), batch):
            out = self(torch.as_tensor(windows[i:i + batch], dtype=torch.float32))
            toks.append(out["idx"].numpy())
            logits.append(out["logits"].numpy())
        return np.concatenate(toks), np.concatenate(logits)


def losses(model: VQVAE, out: dict[str, torch.Tensor], label: torch.Tensor) -> dict[str, torch.Tensor]:
    """The objective's terms and their weighted sum ``total``."""
    cfg = model.cfg
    rec = nnf.mse_loss(out["recon"], out["xn"])
    cb = nnf.mse_loss(out["zq"], out["ze"].detach())
    commit = nnf.mse_loss(out["ze"], out["zq"].detach())
    opt = nnf.cross_entropy(out["logits"], label)
    tok = nnf.cross_entropy(out["tok_logits"], out["idx"][:, -1])
    # the vanilla model still fits its head (on detached latents, so the tokens do not see the labels)
    w_opt = cfg.lambda_opt if cfg.lambda_opt > 0 else 1.0
    total = rec + cb + cfg.beta * commit + w_opt * opt + cfg.lambda_token * tok
    return {"total": total, "recon": rec, "codebook": cb, "commit": commit, "option": opt, "token": tok}


class TickRows:
    """All ticks of some sequences as rows: window gather indices into one frame table, labels, soft targets."""

    def __init__(self, seqs: list[Sequence], decision_only: bool = False) -> None:
        frames, hist, labels, soft, seq_id, ticks = [], [], [], [], [], []
        off = 0
        for i, s in enumerate(seqs):
            t = s.decision_ticks() if decision_only else np.arange(s.ticks)
            frames.append(s.frames)
            hist.append(history_index(t, WINDOW, newest_first=False) + off)
            labels.append(s.label[t])
            soft.append(s.p_soft[t])
            seq_id.append(np.full(len(t), i))
            ticks.append(t)
            off += s.ticks
        self.frames = np.concatenate(frames)
        self.hist = np.concatenate(hist)
        self.label = np.concatenate(labels)
        self.soft = np.concatenate(soft)
        self.seq_id = np.concatenate(seq_id)
        self.ticks = np.concatenate(ticks)

    def __len__(self) -> int:
        return len(self.label)

    def windows(self, rows: np.ndarray | slice | None = None) -> np.ndarray:
        """Raw windows (N, W*F) of ``rows`` (all when None)."""
        h = self.hist if rows is None else self.hist[rows]
        return self.frames[h].reshape(len(h), -1)


def window_stats(rows: TickRows) -> tuple[np.ndarray, np.ndarray]:
    """Window normalisation (mean, std) of shape (W*F,): per frame value over the rows' frames, tiled."""
    from export.train.common import norm_stats

    mean, std = norm_stats(rows.frames)
    return np.tile(mean, WINDOW), np.tile(std, WINDOW)


def train_vqvae(train: TickRows, val: TickRows, cfg: VQConfig, seed: int, name: str = "op_vqvae",
                eval_every: int = 100) -> tuple[VQVAE, dict]:
    """Train one model; returns it and its history (losses per step, validation metrics, wall time)."""
    gen = seed_everything(seed)
    mean, std = window_stats(train)
    model = VQVAE(cfg, mean, std)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    n = len(train)
    with torch.no_grad():  # codebook starts at encoder outputs of random windows
        rows = torch.randint(0, n, (cfg.codebook_size,), generator=gen).numpy()
        ze = model.encoder(model.norm(torch.as_tensor(train.windows(rows)))).reshape(-1, cfg.latent_dim)
        model.codebook.copy_(ze[torch.randperm(len(ze), generator=gen)[:cfg.codebook_size]])
    usage = torch.zeros(cfg.codebook_size)
    hist: dict = {"step": [], "train": {}, "val_step": [], "val_recon": [], "val_head_acc": [], "val_perplexity": []}
    val_w = torch.as_tensor(val.windows(), dtype=torch.float32)
    val_y = torch.as_tensor(val.label)
    t0 = time.perf_counter()
    with progress(f"{name} (seed {seed})", cfg.steps) as advance:
        for step in range(1, cfg.steps + 1):
            model.train()
            rows = torch.randint(0, n, (cfg.batch,), generator=gen).numpy()
            out = model(torch.as_tensor(train.windows(rows)))
            ls = losses(model, out, torch.as_tensor(train.label[rows]))
            opt.zero_grad()
            ls["total"].backward()
            opt.step()
            usage += torch.bincount(out["idx"].reshape(-1), minlength=cfg.codebook_size).float()
            if step % cfg.reseed_every == 0 and step < 0.8 * cfg.steps:
                dead = (usage == 0).nonzero().reshape(-1)
                if len(dead):
                    with torch.no_grad():
                        cand = out["ze"].detach().reshape(-1, cfg.latent_dim)
                        pick = torch.randint(0, len(cand), (len(dead),), generator=gen)
                        model.codebook[dead] = cand[pick]
                usage.zero_()
            if step % 10 == 0:
                hist["step"].append(step)
                for k, v in ls.items():
                    hist["train"].setdefault(k, []).append(float(v.detach()))
            if step % eval_every == 0 or step == cfg.steps:
                model.eval()
                with torch.no_grad():
                    vo = model(val_w)
                    rec = float(nnf.mse_loss(vo["recon"], vo["xn"]))
                    acc = float((vo["logits"].argmax(1) == val_y).float().mean())
                    p = torch.bincount(vo["idx"].reshape(-1), minlength=cfg.codebook_size).float()
                    p = p / p.sum()
                    perp = float(torch.exp(-(p[p > 0] * p[p > 0].log()).sum()))
                hist["val_step"].append(step)
                hist["val_recon"].append(rec)
                hist["val_head_acc"].append(acc)
                hist["val_perplexity"].append(perp)
                advance(0, f"val recon {rec:.3f} head acc {acc:.3f} perplexity {perp:.1f}")
            advance()
    hist["wall_s"] = round(time.perf_counter() - t0, 1)
    hist["config"] = asdict(cfg)
    model.eval()
    return model, hist
