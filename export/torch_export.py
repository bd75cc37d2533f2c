"""torch -> ONNX for one graph of a bundle: trace, embed the contract, prove parity.

The graph's inputs and outputs are named and shaped as the spec declares (static batch of 1, the runtime's
shapes). Export uses the TorchScript-based exporter at opset :data:`OPSET` (it needs no extra packages);
the contract (spec, gains, joint names) goes into ``metadata_props`` (see ``bat_deploy.config.contract``).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch

from bat_deploy.config.contract import contract_metadata
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import ControllerSpec
from export import EXPORTER
from export.parity import DEFAULT_TOLERANCE, ParityReport, compare, random_inputs, recorded_inputs, torch_reference

OPSET = 17
"""ONNX opset of exported graphs."""


def add_metadata(path: Path, meta: dict[str, str]) -> None:
    """Set (replace) ``metadata_props`` entries of an ONNX file in place."""
    model = onnx.load(str(path))
    keep = [p for p in model.metadata_props if p.key not in meta]
    del model.metadata_props[:]
    model.metadata_props.extend(keep)
    for k, v in meta.items():
        model.metadata_props.add(key=k, value=v)
    onnx.save(model, str(path))


def export_graph(model: torch.nn.Module, spec: ControllerSpec, path: Path) -> None:
    """Trace ``model`` (called with the spec's inputs, in order) into ``path``; outputs named as the spec's."""
    model.eval()
    example = tuple(torch.zeros(i.shape) for i in spec.inputs)
    try:
        with torch.no_grad():
            out = model(*example)
    except Exception as exc:  # whatever the user's forward raises, report it against the spec's shapes
        shapes = ", ".join(f"{i.name} {list(i.shape)}" for i in spec.inputs)
        raise ConfigError(spec.source, "inputs", f"the model fails on the spec's inputs ({shapes}): "
                                                 f"{str(exc).splitlines()[0]}") from None
    outs = out if isinstance(out, tuple | list) else (out,)
    if len(outs) != len(spec.outputs):
        raise ConfigError(spec.source, "outputs", f"the model returns {len(outs)} tensors; the spec declares "
                                                  f"{len(spec.outputs)} outputs {list(spec.outputs)}")
    for (name, shape), o in zip(spec.outputs.items(), outs, strict=True):
        if int(np.prod(shape)) != o.numel():
            raise ConfigError(spec.source, f"outputs.{name}", f"the model returns {list(o.shape)}; the spec expects "
                                                              f"{list(shape)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation and tracer warnings
        torch.onnx.export(model, example, str(path), input_names=[i.name for i in spec.inputs],
                          output_names=list(spec.outputs), opset_version=OPSET, dynamo=False, do_constant_folding=True)
    onnx.checker.check_model(onnx.load(str(path)))


def export_with_parity(model: torch.nn.Module, spec: ControllerSpec, spec_mapping: dict[str, Any], path: Path, *,
                       slot: str, robot: str, kp: np.ndarray | None, kd: np.ndarray | None,
                       joint_names: tuple[str, ...] | None, recorded: Path | None = None, n_random: int = 200,
                       seed: int = 0, tolerance: float = DEFAULT_TOLERANCE, obs_mean: np.ndarray | None = None,
                       obs_std: np.ndarray | None = None, extra: dict[str, Any] | None = None) -> ParityReport:
    """Export ``model`` to ``path`` with its contract and return the parity report (the caller refuses a
    failed one). Random cases are drawn around ``obs_mean``/``obs_std`` when given (the training
    distribution of a normalizer)."""
    export_graph(model, spec, path)
    add_metadata(path, contract_metadata(slot, robot, spec_mapping, kp, kd, joint_names,
                                         {"exporter": EXPORTER, "opset": OPSET, **(extra or {})}))
    cases: list[tuple[str, list, str | None]] = [("random", random_inputs(spec, n_random, seed, obs_mean, obs_std),
                                                  None)]
    if recorded is not None:
        cases.append(("recorded", recorded_inputs(recorded, spec), str(recorded)))
    return compare(path, spec, torch_reference(model, spec), cases, tolerance)
