"""Where a trained actor comes from: a Python factory, a TorchScript file, or a training checkpoint.

Checkpoints (``torch.save`` dicts) are read with ``weights_only=True`` (no pickled code runs). Supported
layouts, found by key:

* rsl_rl: ``model_state_dict`` with ``actor.<i>.weight/bias`` (``nn.Sequential`` Linear layers), the
  empirical normalizer either in ``obs_norm_state_dict`` (``_mean``, ``_var``, ``_std``, ``count``) or
  inside the model as ``actor_obs_normalizer.*``; normalised obs = (x - mean) / (std + eps), eps = 0.01.
* HumanoidVerse-style: ``actor_model_state_dict`` with ``actor_module.module.<i>.weight/bias``; a
  normalizer under ``obs_normalizer`` / ``actor_obs_normalizer`` as above, or running statistics
  (``running_mean``, ``running_var``) normalised as (x - mean) / sqrt(var + eps), eps = 1e-5.

The MLP's widths are read from the weights; ``--arch`` (hidden widths) is checked against them.
"""

from __future__ import annotations

import importlib.util
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from bat_deploy.core.errors import ConfigError

ACTIVATIONS: dict[str, type[nn.Module]] = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "silu": nn.SiLU,
                                           "leaky_relu": nn.LeakyReLU, "gelu": nn.GELU}
"""Activation names accepted by ``--activation``."""
_STATE_KEYS = ("model_state_dict", "actor_model_state_dict", "actor_state_dict", "policy_state_dict", "state_dict",
               "model")
_NORM_KEYS = ("obs_norm_state_dict", "actor_obs_normalizer", "obs_normalizer", "actor_obs_norm_state_dict",
              "normalizer")


@dataclass(frozen=True)
class Normalizer:
    """Empirical observation normalizer: normalised = (x - mean) / denom.

    Attributes:
        mean: Per-dimension mean, shape (D,).
        denom: Per-dimension divisor (std + eps, or sqrt(var + eps)), shape (D,).
        kind: ``rsl_rl`` or ``running_mean_std``.
        eps: The epsilon used.
        count: Samples the statistics were estimated from (None when not stored).
    """

    mean: torch.Tensor
    denom: torch.Tensor
    kind: str
    eps: float
    count: float | None

    def describe(self) -> dict[str, Any]:
        """Summary written into the graph contract."""
        return {"kind": self.kind, "eps": self.eps, "count": self.count, "dim": int(self.mean.numel())}


class NormalizedActor(nn.Module):
    """``actor((x - mean) / denom)``: the normalizer folded in front of the actor (it becomes part of the
    exported graph; further inputs, e.g. a motion time step, pass through unchanged)."""

    def __init__(self, actor: nn.Module, normalizer: Normalizer | None) -> None:
        super().__init__()
        self.actor = actor
        self.normalize = normalizer is not None
        if normalizer is not None:
            self.register_buffer("mean", normalizer.mean.reshape(1, -1).float().clone())
            self.register_buffer("denom", normalizer.denom.reshape(1, -1).float().clone())

    def forward(self, obs: torch.Tensor, *rest: torch.Tensor) -> Any:
        if self.normalize:
            obs = (obs - self.mean) / self.denom
        return self.actor(obs, *rest)


def call_factory(ref: str, flag: str = "--module") -> Any:
    """Import ``path/to/file.py`` and return ``factory()`` for ``ref = "path/to/file.py:factory"``."""
    file, sep, fn = ref.rpartition(":")
    if not sep or not file or not fn:
        raise ConfigError(ref, flag, "expected FILE.py:FACTORY, e.g. my_actor.py:make_actor")
    path = Path(file)
    if not path.is_file():
        raise ConfigError(path, flag, "does not exist; expected a Python file defining the factory")
    spec = importlib.util.spec_from_file_location(f"_bat_export_user_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    factory = getattr(mod, fn, None)
    if not callable(factory):
        raise ConfigError(path, flag, f"defines no callable {fn!r}")
    return factory()


def load_factory(ref: str, flag: str = "--module") -> nn.Module:
    """``path/to/file.py:factory`` -> ``factory()``, which must return an ``nn.Module``."""
    model = call_factory(ref, flag)
    if not isinstance(model, nn.Module):
        raise ConfigError(ref, flag, f"returned {type(model).__name__}; expected a torch.nn.Module")
    return model


def load_torchscript(path: Path) -> nn.Module:
    """A TorchScript actor (``torch.jit.save``); any normalizer must already be inside it."""
    if not path.is_file():
        raise ConfigError(path, "--torchscript", "does not exist")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return torch.jit.load(str(path), map_location="cpu")
    except (RuntimeError, ValueError) as exc:
        raise ConfigError(path, "--torchscript", f"is not a TorchScript file ({str(exc).splitlines()[0]})") from None


def _tensor_dict(d: Any) -> bool:
    return isinstance(d, dict) and bool(d) and all(isinstance(v, torch.Tensor) for v in d.values())


def _actor_layers(sd: dict[str, torch.Tensor], path: Path) -> tuple[str, list[tuple[torch.Tensor, torch.Tensor]]]:
    chains: dict[str, dict[int, str]] = {}
    for k, v in sd.items():
        m = re.fullmatch(r"(.*?)\.?(\d+)\.weight", k)
        if m and v.ndim == 2 and f"{m.group(1)}.{m.group(2)}.bias".lstrip(".") in sd:
            chains.setdefault(m.group(1), {})[int(m.group(2))] = k
    actor = [p for p in chains if "critic" not in p and "value" not in p]
    if not actor:
        raise ConfigError(path, "--checkpoint", f"holds no actor MLP (found Linear chains {sorted(chains)}); expected "
                                                "keys like actor.0.weight")
    prefix = min(actor, key=lambda p: (0 if p == "actor" else 1 if "actor" in p else 2, len(p)))
    layers = []
    for i in sorted(chains[prefix]):
        w = sd[chains[prefix][i]]
        layers.append((w, sd[chains[prefix][i].removesuffix("weight") + "bias"]))
    for j in range(1, len(layers)):
        if layers[j][0].shape[1] != layers[j - 1][0].shape[0]:
            raise ConfigError(path, "--checkpoint", f"{prefix} layer {j} takes {layers[j][0].shape[1]} inputs but "
                                                    f"layer {j - 1} gives {layers[j - 1][0].shape[0]}")
    return prefix, layers


def _normalizer(ckpt: dict, sd: dict[str, torch.Tensor], eps: float | None) -> Normalizer | None:
    stats: dict[str, torch.Tensor] | None = None
    for key in _NORM_KEYS:
        if _tensor_dict(ckpt.get(key)):
            stats = ckpt[key]
            break
        flat = {k.removeprefix(f"{key}."): v for k, v in sd.items() if k.startswith(f"{key}.")}
        if flat:
            stats = flat
            break
    if stats is None:
        return None
    count = stats.get("count")
    n = None if count is None else float(count.reshape(-1)[0])
    if "_mean" in stats:
        e = 1e-2 if eps is None else eps
        std = stats["_std"] if "_std" in stats else torch.sqrt(stats["_var"])
        return Normalizer(stats["_mean"].reshape(-1).double(), (std.reshape(-1).double() + e), "rsl_rl", e, n)
    mean_key = "running_mean" if "running_mean" in stats else "mean"
    var_key = "running_var" if "running_var" in stats else "var"
    if mean_key in stats and var_key in stats:
        e = 1e-5 if eps is None else eps
        return Normalizer(stats[mean_key].reshape(-1).double(), torch.sqrt(stats[var_key].reshape(-1).double() + e),
                          "running_mean_std", e, n)
    raise ConfigError("<checkpoint>", "normalizer", f"has keys {sorted(stats)}; expected _mean/_var (rsl_rl) or "
                                                    "running_mean/running_var")


def load_checkpoint(path: Path, arch: list[int] | None = None, activation: str = "elu",
                    norm_eps: float | None = None) -> tuple[nn.Module, Normalizer | None]:
    """Rebuild the actor MLP (and its normalizer, if saved) from a training checkpoint."""
    if not path.is_file():
        raise ConfigError(path, "--checkpoint", "does not exist")
    if activation not in ACTIVATIONS:
        raise ConfigError(path, "--activation", f"is {activation!r}; expected one of {', '.join(ACTIVATIONS)}")
    try:
        ckpt = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for foreign or corrupt files
        raise ConfigError(path, "--checkpoint", f"cannot be read as a weights-only torch checkpoint "
                                                f"({str(exc).splitlines()[0]})") from None
    if not isinstance(ckpt, dict):
        raise ConfigError(path, "--checkpoint", f"holds a {type(ckpt).__name__}; expected a dict checkpoint")
    sd = next((ckpt[k] for k in _STATE_KEYS if _tensor_dict(ckpt.get(k))), ckpt if _tensor_dict(ckpt) else None)
    if sd is None:
        raise ConfigError(path, "--checkpoint", f"has keys {sorted(map(str, ckpt))}; expected a state dict under one "
                                                f"of {', '.join(_STATE_KEYS)}")
    prefix, layers = _actor_layers(sd, path)
    hidden = [int(w.shape[0]) for w, _ in layers[:-1]]
    if arch is not None and list(arch) != hidden:
        raise ConfigError(path, "--arch", f"is {','.join(map(str, arch))}; the checkpoint's {prefix} has hidden "
                                          f"widths {','.join(map(str, hidden))}")
    mods: list[nn.Module] = []
    for i, (w, b) in enumerate(layers):
        lin = nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.copy_(b)
        mods.append(lin)
        if i < len(layers) - 1:
            mods.append(ACTIVATIONS[activation]())
    norm = _normalizer(ckpt, sd, norm_eps)
    if norm is not None and norm.mean.numel() != layers[0][0].shape[1]:
        raise ConfigError(path, "normalizer", f"has {norm.mean.numel()} dims; the actor takes "
                                              f"{layers[0][0].shape[1]} inputs")
    return nn.Sequential(*mods).eval(), norm
