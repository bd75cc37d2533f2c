"""Parity: the exported graph, run by ONNX Runtime exactly as the runtime runs it (one thread, full graph
optimisation), against the torch model on the same inputs. An export is refused unless the maximum
absolute difference over every output and every case is within the tolerance (1e-5 by default)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import ControllerSpec
from bat_deploy.policy.onnx_runner import make_session

PARITY_SCHEMA = "bat-export/parity@1"
"""Schema tag of a parity report."""
DEFAULT_TOLERANCE = 1e-5
"""Maximum absolute ONNX-vs-torch difference accepted (output units)."""


@dataclass
class ParityCase:
    """One set of inputs and its worst differences per output."""

    name: str
    samples: int
    max_abs_err: dict[str, float] = field(default_factory=dict)
    source: str | None = None

    @property
    def worst(self) -> float:
        return max(self.max_abs_err.values(), default=0.0)


@dataclass
class ParityReport:
    """The parity verdict of one graph."""

    graph: str
    tolerance: float
    cases: list[ParityCase]

    @property
    def worst(self) -> float:
        return max((c.worst for c in self.cases), default=0.0)

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.worst)) and self.worst <= self.tolerance

    def to_json(self) -> dict[str, Any]:
        return {"schema": PARITY_SCHEMA, "graph": self.graph, "tolerance": self.tolerance, "passed": self.passed,
                "max_abs_err": self.worst, "onnxruntime": ort.__version__, "torch": torch.__version__,
                "cases": [{"name": c.name, "samples": c.samples, "source": c.source, "max_abs_err": c.max_abs_err}
                          for c in self.cases]}

    def summary(self) -> str:
        parts = [f"{c.name} ({c.samples}): {c.worst:.2e}" for c in self.cases]
        return f"{self.graph}: max |onnx - torch| {self.worst:.2e} (tolerance {self.tolerance:g}); " + ", ".join(parts)


def recorded_inputs(path: Path, spec: ControllerSpec) -> list[dict[str, np.ndarray]]:
    """Recorded observations: ``.npy`` (N, D) or (N, 1, D) for the obs input (other inputs zero), or ``.npz``
    with one (N, ...) array per graph input name."""
    if not path.is_file():
        raise ConfigError(path, "--recorded", "does not exist; expected a .npy or .npz of recorded observations")
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ConfigError(path, "--recorded", f"is not a numpy .npy/.npz file ({exc})") from None
    arrays = {spec.obs_input.name: data} if isinstance(data, np.ndarray) else {k: data[k] for k in data.files}
    n = None
    for inp in spec.inputs:
        if inp.name not in arrays:
            if inp.source == "obs":
                raise ConfigError(path, "--recorded", f"has no array {inp.name!r}; has {sorted(arrays)}")
            continue
        a = np.asarray(arrays[inp.name], dtype=np.float32)
        per = int(np.prod(inp.shape))
        if a.ndim < 1 or a.size % per or a.size // per != a.shape[0]:
            raise ConfigError(path, "--recorded", f"array {inp.name!r} has shape {list(a.shape)}; expected (N, {per}) "
                                                  f"for input shape {list(inp.shape)}")
        if not np.isfinite(a).all():
            raise ConfigError(path, "--recorded", f"array {inp.name!r} holds NaN/Inf; expected finite observations")
        arrays[inp.name] = a.reshape((a.shape[0], *inp.shape))
        n = a.shape[0] if n is None else min(n, a.shape[0])
    assert n is not None
    return [{inp.name: arrays[inp.name][i] if inp.name in arrays else np.zeros(inp.shape, np.float32)
             for inp in spec.inputs} for i in range(n)]


def random_inputs(spec: ControllerSpec, n: int, seed: int, mean: np.ndarray | None = None,
                  std: np.ndarray | None = None) -> list[dict[str, np.ndarray]]:
    """Zeros, then ``n`` standard-normal draws (around the normalizer's statistics when given) for the obs
    input; a time-step input gets integer frames 0..999."""
    rng = np.random.default_rng(seed)
    cases: list[dict[str, np.ndarray]] = [{i.name: np.zeros(i.shape, np.float32) for i in spec.inputs}]
    for _ in range(n):
        case = {}
        for inp in spec.inputs:
            if inp.source == "time_step":
                case[inp.name] = np.full(inp.shape, rng.integers(0, 1000), dtype=np.float32)
                continue
            x = rng.standard_normal(inp.shape)
            if mean is not None and std is not None:
                x = mean.reshape(inp.shape) + std.reshape(inp.shape) * x
            case[inp.name] = x.astype(np.float32)
        cases.append(case)
    return cases


def compare(onnx_path: Path, spec: ControllerSpec, reference: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]],
            named_cases: list[tuple[str, list[dict[str, np.ndarray]], str | None]],
            tolerance: float = DEFAULT_TOLERANCE) -> ParityReport:
    """Run every case through ONNX Runtime and ``reference`` (torch); collect the worst error per output."""
    sess = make_session(onnx_path)
    out_names = [o.name for o in sess.get_outputs()]
    report = ParityReport(onnx_path.name, tolerance, [])
    for name, cases, source in named_cases:
        case = ParityCase(name, len(cases), {o: 0.0 for o in out_names}, source)
        for inputs in cases:
            got = dict(zip(out_names, sess.run(out_names, inputs), strict=True))
            want = reference(inputs)
            for o in out_names:
                a, b = np.asarray(got[o], np.float64), np.asarray(want[o], np.float64)
                err = float(np.max(np.abs(a - b))) if a.shape == b.shape else float("inf")
                if not np.isfinite(err):
                    err = float("inf")
                case.max_abs_err[o] = max(case.max_abs_err[o], err)
        report.cases.append(case)
    return report


def torch_reference(model: torch.nn.Module, spec: ControllerSpec) -> Callable[[dict[str, np.ndarray]],
                                                                               dict[str, np.ndarray]]:
    """Run the torch model on named numpy inputs (spec input order), outputs named in spec output order."""
    names = list(spec.outputs)

    def run(inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        with torch.no_grad():
            out = model(*(torch.from_numpy(np.asarray(inputs[i.name], np.float32)) for i in spec.inputs))
        outs = out if isinstance(out, tuple | list) else (out,)
        return {n: o.detach().cpu().numpy().reshape(spec.outputs[n]) for n, o in zip(names, outs, strict=False)}

    return run
