"""``bat-export switcher``: pi_sw, the Op-VQ-VAE option model and the fusion calibration -> ``switcher:``.

The option model ships as ONE graph: window normalisation, encoder, nearest-codebook quantisation
(argmin of squared distances), and the option head p_phi over the quantised embeddings. It outputs the
codebook indices (float32 holding integers, so the runtime's float-bound IO works unchanged) and the
option logits. Both graphs carry the contract metadata and pass parity like the controllers.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from bat_deploy.config.bundle import load_switcher
from bat_deploy.config.bundle_checks import check_layout
from bat_deploy.config.bundle_files import MANIFEST_NAME
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import ControllerSpec
from bat_deploy.switching.fusion import FusionCalibration
from export.calibration import calibrate, load_calibration_data, run_graph
from export.controller import ParityError
from export.manifest import commit_bundle, file_ref, load_spec
from export.parity import DEFAULT_TOLERANCE, ParityReport
from export.torch_export import export_with_parity
from robot_configs import get_robot


class OptionModel(nn.Module):
    """Op-VQ-VAE inference path: window -> (tokens, option logits).

    Args:
        encoder: (1, W*F) normalised window -> (1, N_z * D) (or (1, N_z, D)) pre-quantisation latents z_e.
        codebook: (K, D) codebook entries e_k.
        head: (1, N_z * D) quantised latents -> (1, 2) option logits of p_phi(c | z).
        mean, std: Window normalisation statistics, (W*F,) each (None = identity).
    """

    def __init__(self, encoder: nn.Module, codebook: torch.Tensor, head: nn.Module,
                 mean: torch.Tensor | None = None, std: torch.Tensor | None = None) -> None:
        super().__init__()
        self.encoder = encoder
        self.head = head
        self.register_buffer("codebook", codebook.detach().float().clone())
        self.register_buffer("codebook_sq", (self.codebook**2).sum(dim=1).reshape(1, -1))
        self.normalize = mean is not None and std is not None
        if self.normalize:
            self.register_buffer("mean", mean.reshape(1, -1).float().clone())
            self.register_buffer("std", std.reshape(1, -1).float().clone())

    @property
    def codebook_size(self) -> int:
        return int(self.codebook.shape[0])

    def forward(self, window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.normalize:
            window = (window - self.mean) / self.std
        z = self.encoder(window).reshape(-1, self.codebook.shape[1])  # (N_z, D)
        dist = (z**2).sum(dim=1, keepdim=True) - 2.0 * z @ self.codebook.t() + self.codebook_sq  # (N_z, K)
        idx = torch.argmin(dist, dim=1)  # (N_z,)
        zq = torch.index_select(self.codebook, 0, idx).reshape(1, -1)
        return idx.to(torch.float32).reshape(1, -1), self.head(zq)


@dataclass(frozen=True)
class SwitcherExport:
    """What ``bat-export switcher`` wrote."""

    manifest: Path
    reports: tuple[ParityReport, ParityReport]
    calibration: FusionCalibration
    signals: dict[str, np.ndarray]


def _switcher_spec(ref: str) -> tuple[dict[str, Any], ControllerSpec]:
    mapping, spec = load_spec(ref)
    if spec.reference != "switcher":
        raise ConfigError(spec.source, "reference", f"is {spec.reference!r}; a switcher graph needs 'switcher'")
    return mapping, spec


def export_switcher(pi_sw: nn.Module, option_model: OptionModel, out_dir: Path, calibration_data: Path, *,
                    sw_spec: str = "paper_pi_sw", option_spec: str = "paper_op_vqvae", robot: str = "g1_29dof",
                    decision_period_ticks: int = 10, kl_window: int = 25, kl_smoothing: float = 0.5,
                    delta: float | None = None, delta_quantile: float = 0.9, n_random: int = 200,
                    tolerance: float = DEFAULT_TOLERANCE) -> SwitcherExport:
    """Export the learned switcher into the bundle at ``out_dir`` (its ``switcher:`` section)."""
    table = get_robot(robot)
    sw_map, sw = _switcher_spec(sw_spec)
    opt_map, opt = _switcher_spec(option_spec)
    for spec in (sw, opt):
        check_layout(spec, table, Path(spec.source), "spec")
    if len(sw.outputs) != 1 or int(np.prod(next(iter(sw.outputs.values())))) != 2:
        raise ConfigError(sw.source, "outputs", f"has {dict(sw.outputs)}; pi_sw has one output of 2 logits")
    if set(opt.outputs) != {"tokens", "option_logits"}:
        raise ConfigError(opt.source, "outputs", f"has {sorted(opt.outputs)}; expected tokens and option_logits")
    k = option_model.codebook_size
    with tempfile.TemporaryDirectory(prefix="bat-export-sw-") as tmp:
        t = Path(tmp)
        sw_path, opt_path = t / "pi_sw.onnx", t / "option_model.onnx"
        reports = (
            export_with_parity(pi_sw.eval(), sw, sw_map, sw_path, slot="pi_sw", robot=table.robot, kp=None, kd=None,
                               joint_names=table.names, n_random=n_random, tolerance=tolerance),
            export_with_parity(option_model.eval(), opt, opt_map, opt_path, slot="option_model", robot=table.robot,
                               kp=None, kd=None, joint_names=table.names, n_random=n_random, tolerance=tolerance,
                               extra={"codebook_size": k}),
        )
        for r in reports:
            if not r.passed:
                raise ParityError(f"parity failed, nothing written to {out_dir}: {r.summary()}")
        data = load_calibration_data(calibration_data, int(np.prod(sw.obs_input.shape)),
                                     int(np.prod(opt.obs_input.shape)))
        (sw_logits,) = run_graph(sw_path, sw.obs_input.name, data["sw_obs"], list(sw.outputs))
        tokens, opt_logits = run_graph(opt_path, opt.obs_input.name, data["motion_windows"],
                                       ["tokens", "option_logits"])
        cal, signals = calibrate(sw_logits, opt_logits, tokens, k, episode_ids=data.get("episode_ids"),
                                 kl_window=kl_window, kl_smoothing=kl_smoothing, delta=delta,
                                 delta_quantile=delta_quantile)
        cal_path = t / "fusion_calibration.json"
        cal_path.write_text(json.dumps({**cal.to_json(), "samples": len(tokens), "delta_quantile":
                                        None if delta is not None else delta_quantile,
                                        "data": {"file": str(calibration_data)}}, indent=1))
        section = {
            "schema": "bat-deploy/switcher@1",
            "decision_period_ticks": decision_period_ticks,
            "pi_sw": {"onnx": file_ref(sw_path), "spec": sw_map, "logits_output": next(iter(sw.outputs))},
            "option_model": {"onnx": file_ref(opt_path), "spec": opt_map, "codebook_size": k,
                             "tokens_output": "tokens", "logits_output": "option_logits"},
            "fusion": {"calibration": file_ref(cal_path)},
        }
        load_switcher(section, t, t / MANIFEST_NAME, table)
        rep_files = {}
        for name, r in (("pi_sw", reports[0]), ("option_model", reports[1])):
            p = t / f"parity_{name}.json"
            p.write_text(json.dumps(r.to_json(), indent=2))
            rep_files[p.name] = p
        manifest = commit_bundle(out_dir, {sw_path.name: sw_path, opt_path.name: opt_path, cal_path.name: cal_path,
                                           **rep_files},
                                 {"switcher": section, "reports": [file_ref(p) for p in rep_files.values()]},
                                 robot=table.robot)
    return SwitcherExport(manifest, reports, cal, signals)
