"""Deployment bundles: a versioned manifest naming the controllers, their ONNX files (with SHA-256),
specs and gains, validated against the graphs and the robot config before anything moves.

Manifest (``bundle.yaml``)::

    schema: bat-deploy/bundle@1
    name: my-bundle
    robot: g1_29dof
    control_dt: 0.02                     # s
    controllers:
      pi_d:                              # the stable controller
        onnx: {path: pi_d.onnx, sha256: <hex>}   # relative to the bundle folder, or package:<pkg>/<path>
        spec: holosoma_loco              # built-in spec name, a spec file in the bundle, or a mapping
        joint_names: [...]               # optional: the policy's joint order (must equal the robot's)
        gains: from_metadata             # or {kp: [...], kd: [...]} (Nm/rad, Nm s/rad, motor order)
      pi_c: {...}                        # the agile controller
    switcher: null                       # or the learned switcher (below)

Switcher section (optional; written by ``bat-export switcher``)::

    switcher:
      schema: bat-deploy/switcher@1
      decision_period_ticks: 10          # decide every 10 control ticks (5 Hz at 50 Hz)
      pi_sw:                             # switching policy: obs -> 2 logits (pi_d, pi_c)
        onnx: {path: pi_sw.onnx, sha256: <hex>}
        spec: {...}                      # reference: switcher (e.g. paper_pi_sw, 650-d)
        logits_output: logits
      option_model:                      # Op-VQ-VAE encoder + codebook + option head p_phi, one graph
        onnx: {path: option_model.onnx, sha256: <hex>}
        spec: {...}                      # reference: switcher; obs = causal window of reference frames
        codebook_size: 64                # K
        tokens_output: tokens            # [1, N_z] float32 holding codebook indices 0..K-1
        logits_output: option_logits     # [1, 2] logits of p_phi(c | z)
      fusion:
        calibration: {path: fusion_calibration.json, sha256: <hex>}   # see bat_deploy.switching.fusion

Other files a bundle lists (e.g. ``reports: [{path: parity_pi_d.json, sha256: <hex>}]``) are checked by
``bat-deploy check``. A missing ``sha256`` is allowed only for ``package:`` files (their integrity is the
package manager's); files inside a bundle folder must carry one.

Loading runs the validation pipeline (:mod:`bat_deploy.config.bundle_checks`) and stops at the first
failure; ``bat-deploy check`` runs the same steps and lists every problem.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bat_deploy.config.bundle_checks import Checks, controller_checks, switcher_checks, validate_bundle
from bat_deploy.config.manifest import (
    BUNDLE,
    BUNDLE_SCHEMA,
    CONTROLLER_SLOTS,
    SWITCHER_SCHEMA,
    Bundle,
    ControllerEntry,
    SwitcherEntry,
)
from bat_deploy.core.joints import JointTable


def load_bundle(path: str | Path | None = None, *, target_robot: str | None = None) -> Bundle:
    """Load and validate a bundle (a folder with ``bundle.yaml``, a manifest file, or None for the default)
    through every step of the validation pipeline; ``target_robot`` (e.g. ``"g1"``) for a bundle that will
    drive that real robot (simulator-only observation terms are then refused). Raises ConfigError naming the
    file, field and expected value at the first failing step."""
    _, bundle = validate_bundle(path, Checks(), target_robot=target_robot)
    assert bundle is not None  # a strict pipeline raises instead
    return bundle


def load_controller(slot: str, e: Any, base: Path, src: Path, robot: JointTable, dt: float = 0.02) -> ControllerEntry:
    """Validate one controller entry (the pipeline's controller steps, stopping at the first failure)."""
    entry = controller_checks(Checks(), slot, e, base, src, robot, dt)
    assert entry is not None
    return entry


def load_switcher(section: Any, base: Path, src: Path, robot: JointTable) -> SwitcherEntry | None:
    """Validate the optional ``switcher`` section (None when absent), stopping at the first failure."""
    return switcher_checks(Checks(), section, base, src, robot)


__all__ = ["BUNDLE", "BUNDLE_SCHEMA", "CONTROLLER_SLOTS", "SWITCHER_SCHEMA", "Bundle", "ControllerEntry",
           "SwitcherEntry", "load_bundle", "load_controller", "load_switcher"]
