"""``bat-export controller``: one trained actor -> one controller slot of a bundle.

Steps: validate the spec against the robot (its observation must fill the obs input exactly), fold the
normalizer into the graph, export, embed the contract, prove parity on random and recorded observations,
and only then copy the graph and its parity report into the bundle folder and rewrite the manifest.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from bat_deploy.config.bundle import load_bundle, load_controller
from bat_deploy.config.bundle_checks import check_layout
from bat_deploy.config.bundle_files import MANIFEST_NAME
from bat_deploy.core.errors import BatDeployError, ConfigError
from bat_deploy.core.spec import load_yaml
from export.manifest import commit_bundle, file_ref, load_spec, read_gains
from export.parity import DEFAULT_TOLERANCE, ParityReport
from export.sources import NormalizedActor, Normalizer
from export.torch_export import export_with_parity
from robot_configs import get_robot


class ParityError(BatDeployError):
    """The exported graph does not reproduce the torch model; nothing was written."""

    exit_code = 3


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote: the manifest, the graph, its parity report, and whether the bundle is complete
    (both controller slots present and loadable)."""

    manifest: Path
    onnx: Path
    report: ParityReport
    complete: bool
    load_error: str | None = None
    """Why the complete bundle does not load yet (e.g. the other slot's entry is broken), or None."""


def default_slot(reference: str) -> str:
    """``pi_d`` for a velocity-commanded controller, ``pi_c`` for a motion tracker."""
    return "pi_c" if reference == "motion" else "pi_d"


def export_controller(actor: torch.nn.Module, spec_ref: str, out_dir: Path, *, slot: str | None = None,
                      normalizer: Normalizer | None = None, gains: str | None = None, robot: str = "g1_29dof",
                      recorded: Path | None = None, n_random: int = 200, tolerance: float = DEFAULT_TOLERANCE,
                      clip_frames: int | None = None, source: dict[str, Any] | None = None) -> ExportResult:
    """Export ``actor`` (called with the spec's inputs, returning its outputs in spec order) into slot
    ``slot`` of the bundle at ``out_dir``. Raises :class:`ParityError` (nothing written) when ONNX Runtime
    and torch disagree by more than ``tolerance``."""
    mapping, spec = load_spec(spec_ref)
    if spec.action is None:
        raise ConfigError(spec.source, "reference", f"spec '{spec.name}' is a switcher spec; export it with "
                                                    "`bat-export switcher`")
    slot = slot or default_slot(spec.reference)
    table = get_robot(robot)
    check_layout(spec, table, Path(spec.source), "spec")
    kp, kd, gains_from = read_gains(gains, robot)
    model = (actor if normalizer is None else NormalizedActor(actor, normalizer)).eval()
    mean = std = None
    if normalizer is not None:
        mean, std = normalizer.mean.numpy(), normalizer.denom.numpy()
    with tempfile.TemporaryDirectory(prefix="bat-export-") as tmp:
        staged = Path(tmp) / f"{slot}.onnx"
        extra = {"normalizer": None if normalizer is None else normalizer.describe(), "source": source}
        report = export_with_parity(model, spec, mapping, staged, slot=slot, robot=table.robot, kp=kp, kd=kd,
                                    joint_names=table.names, recorded=recorded, n_random=n_random,
                                    tolerance=tolerance, obs_mean=mean, obs_std=std, extra=extra)
        if not report.passed:
            raise ParityError(f"parity failed, nothing written to {out_dir}: {report.summary()}")
        entry: dict[str, Any] = {"role": "agile" if slot == "pi_c" else "stable", "onnx": file_ref(staged),
                                 "spec": mapping, "joint_names": list(table.names),
                                 "gains": {"kp": kp.tolist(), "kd": kd.tolist()}, "gains_from": gains_from}
        if clip_frames is not None:
            entry["clip_frames"] = clip_frames
        if source:
            entry["source"] = source
        # the entry must load exactly as the runtime will load it, before anything is copied
        load_controller(slot, entry, Path(tmp), Path(tmp) / MANIFEST_NAME, table)
        rep_path = Path(tmp) / f"parity_{slot}.json"
        rep_path.write_text(json.dumps(report.to_json(), indent=2))
        manifest = commit_bundle(out_dir, {staged.name: staged, rep_path.name: rep_path},
                                 {"controllers": {slot: entry}, "reports": [file_ref(rep_path)]}, robot=table.robot)
    m = load_yaml(manifest)
    complete = set(m.get("controllers", {})) >= {"pi_d", "pi_c"}
    load_error = None
    if complete:
        try:
            load_bundle(out_dir)
        except ConfigError as exc:
            load_error = str(exc)
    return ExportResult(manifest, out_dir / f"{slot}.onnx", report, complete, load_error)
