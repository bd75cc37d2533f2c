"""The sliding-horizon oracle (BAT paper, Sec. "Offline Option Guidance Data-Collection" and Alg. 1).

Every ``stride`` ticks of the closed loop the oracle saves the whole simulation (:class:`Snapshot`), runs
each controller c in {pi_D, pi_C} for ``horizon`` ticks from there through the runtime's own loop
(including scheduled pushes; the ``oracle_blind`` variant, ``future_pushes=False``, runs only a push
already in progress and none that starts later), and scores it with the switching reward (:mod:`sim2sim.eval.rewards`):

    V_c(t) = sum_{k<H} gamma^k r_{t+k}      (a fall scores -fall_penalty and 0 afterwards)
    p*(t)  = softmax(V_D / tau, V_C / tau)  (soft target)
    c(t)   = argmax_c V_c(t)   if Agg(t) <= alpha_thr   else c(t - stride)      (stability gating)

with one addition to the paper's gating: the held choice is released when its rollout falls within the
horizon and the other controller's does not (holding a doomed controller is never the stable choice).

then restores the simulation exactly and lets the loop continue with ``c(t)`` proposed to the runtime's
switcher (whose own guards still apply). ``Agg(t)`` is the RMS joint speed of the robot (rad/s), the same
signal the deployment gate uses; ``alpha_thr`` = 1.5 as in the paper. A rollout of a controller forces it
in at once (no dwell, no gate): the oracle asks "what if c drove from now on".

The labels come from the oracle's own closed-loop trajectory (there is no reset to a reference state
here, unlike the paper's motion-time restarts). :func:`smooth_labels` produces the temporally smoothed
targets ``p~`` of the paper's guidance term. :func:`write_dop` stores one sequence of D_Op.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.switching.switcher import AGILE, STABLE
from sim2sim.eval.modes import LabelMode
from sim2sim.eval.rewards import TickReward
from sim2sim.eval.snapshot import Snapshot

DOP_SCHEMA = "bat-eval/dop@1"


@dataclass(frozen=True)
class OracleConfig:
    """Sliding-horizon oracle parameters.

    Attributes:
        horizon: H, rollout length (ticks; 50 = 1 s at 50 Hz as in the paper).
        stride: s, ticks between evaluations.
        gamma: Discount per tick. temperature: tau of the soft target (reward units).
        alpha_thr: Stability gating threshold on Agg(t) = RMS joint speed (rad/s).
        smooth_s: Width of the centred moving average that smooths the soft targets offline (s).
        min_run_s: Shortest run of one label kept in the smoothed labels (s); shorter runs merge away.
        future_pushes: Whether rollouts fire the sequence's pushes that have not started at the branch
            point (True: the ``oracle`` mode, which foresees pushes up to the horizon; False: the
            ``oracle_blind`` mode, whose rollouts only continue a push already in progress, so it reacts to
            a push once felt, as a deployed switcher must).
    """

    horizon: int = 50
    stride: int = 10
    gamma: float = 0.98
    temperature: float = 5.0
    alpha_thr: float = 1.5
    smooth_s: float = 0.5
    min_run_s: float = 0.5
    future_pushes: bool = True

    def digest(self) -> str:
        """Short hash of the configuration (D_Op files record it; resumption checks it). ``future_pushes``
        enters only when False, so D_Op made before the field existed keeps its digest."""
        d = asdict(self)
        if d["future_pushes"]:
            del d["future_pushes"]
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


ORACLE_MODES = {"oracle": True, "oracle_blind": False}
"""Decision modes driven by the sliding-horizon oracle -> whether their rollouts see future pushes."""


def oracle_config_for(mode: str, cfg: OracleConfig) -> OracleConfig:
    """``cfg`` with ``future_pushes`` set as decision mode ``mode`` (a key of :data:`ORACLE_MODES`) needs."""
    return replace(cfg, future_pushes=ORACLE_MODES[mode])


class SlidingHorizonOracle:
    """Labels the closed loop with the better controller; drives a :class:`LabelMode` with the label.

    Call :meth:`bind` once the runtime exists, then :meth:`on_tick` after every main-trajectory tick (see
    the runner). A rollout drives :meth:`Runtime.step` itself, ``horizon`` times, with the same per-tick
    hooks as the main trajectory.

    Attributes:
        values: V_D, V_C of the latest evaluation. fell: whether each rollout fell (2,).
        soft: p* of the latest evaluation (2,).
        raw: argmax label of the latest evaluation. label: gated label now. agg: Agg(t) at it.
        evaluations: Number of evaluations so far.
    """

    def __init__(self, cfg: OracleConfig, reward: TickReward, mode: LabelMode) -> None:
        self.cfg = cfg
        self.reward = reward
        self.mode = mode
        self.in_rollout = False
        self.values = np.array([np.nan, np.nan])
        self.fell = np.zeros(2, dtype=bool)
        self.soft = np.array([1.0, 0.0])
        self.raw = STABLE
        self.label = STABLE
        self.agg = 0.0
        self.evaluations = 0
        self.fresh = False
        self._rt: Any = None
        self._hooks: Callable[[Any], None] = lambda rt: None
        self._roots: list[object] = []
        self._run_ticks = 0

    def bind(self, rt: Any, hooks: Callable[[Any], None], extra_roots: list[object]) -> None:
        """Attach to the runtime; ``hooks(rt)`` runs after every rollout tick (pushes, reward) as after a
        main-trajectory tick; ``extra_roots`` are stateful helpers the snapshot must also capture."""
        self._rt = rt
        self._hooks = hooks
        self._roots = [rt, *extra_roots]

    # ------------------------------------------------------------------ closed loop
    def on_tick(self, rt: Any) -> None:
        """Main-trajectory tick (RUN): every ``stride`` ticks evaluate both controllers and relabel."""
        self.fresh = False
        if rt.sm.mode_name != "RUN" or self.reward.fallen:
            self._run_ticks += 1
            return
        if self._run_ticks % self.cfg.stride == 0:
            self.evaluate(rt)
        self._run_ticks += 1

    def evaluate(self, rt: Any) -> None:
        """Roll out both controllers from the current state and update the labels."""
        snap = Snapshot(self._roots)
        for slot in (STABLE, AGILE):
            self.values[slot] = self._rollout(rt, slot)
            self.fell[slot] = self.reward.fallen
            snap.restore()
        v = self.values / self.cfg.temperature
        e = np.exp(v - v.max())
        self.soft[:] = e / e.sum()
        self.raw = int(np.argmax(self.values))
        self.agg = float(rt.gate.joint_speed_rms)
        held = self.label
        # gating holds the previous choice in aggressive motion, unless holding it means a fall within the
        # horizon that the other controller avoids
        doomed = bool(self.fell[held]) and not bool(self.fell[1 - held])
        if self.agg <= self.cfg.alpha_thr or self.evaluations == 0 or doomed:
            self.label = self.raw
        self.mode.label = self.label
        self.evaluations += 1
        self.fresh = True

    # ------------------------------------------------------------------ rollouts
    def _rollout(self, rt: Any, slot: int) -> float:
        """V_slot from here: ``slot`` forced in at once, ``horizon`` ticks of the runtime's own step."""
        rt.switcher.force(slot)
        acc, disc, last_r, k = 0.0, 1.0, 0.0, 0
        self.in_rollout = True
        try:
            while k < self.cfg.horizon:
                rt.wait_next()
                ended = rt.step()
                self._hooks(rt)
                last_r = float(self.reward.last[0])
                acc += disc * last_r
                disc *= self.cfg.gamma
                k += 1
                if self.reward.fallen or ended:
                    break
        finally:
            self.in_rollout = False
        if k < self.cfg.horizon and not self.reward.fallen:  # the task ended: bootstrap with the last r
            g = self.cfg.gamma
            acc += disc * (1.0 - g ** (self.cfg.horizon - k)) / (1.0 - g) * last_r
        return acc


# ---------------------------------------------------------------------------------------------- labels
def smooth_labels(soft: np.ndarray, cfg: OracleConfig, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Temporally smoothed targets: centred moving average of the soft targets (T, 2) over ``smooth_s``,
    and their argmax labels (T,) with runs shorter than ``min_run_s`` merged into the previous run."""
    w = max(1, round(cfg.smooth_s / dt))
    kernel = np.ones(w) / w
    p = np.stack([np.convolve(np.pad(soft[:, c], (w // 2, w - 1 - w // 2), mode="edge"), kernel, mode="valid")
                  for c in range(soft.shape[1])], axis=1)
    p /= p.sum(axis=1, keepdims=True)
    labels = np.argmax(p, axis=1).astype(np.int8)
    min_run = max(1, round(cfg.min_run_s / dt))
    i = 0
    while i < len(labels):
        j = i
        while j < len(labels) and labels[j] == labels[i]:
            j += 1
        if j - i < min_run and i > 0:
            labels[i:j] = labels[i - 1]
        i = j
    return p, labels


DOP_FIELDS = {
    "t": "s since RUN, (T,) float64",
    "segment": "task segment index, (T,) int16",
    "kind": "segment kind 0 stand / 1 walk / 2 dance, (T,) int8",
    "frame": "clip frame of the reference (-1 outside dances), (T,) int32",
    "active": "controller that drove the robot (0 pi_D, 1 pi_C), (T,) int8",
    "label_raw": "argmax_c V_c at the latest evaluation, held between evaluations, (T,) int8",
    "label": "stability-gated label c(t) (what the oracle proposed), (T,) int8",
    "label_smooth": "smoothed label (argmax of p_smooth, short runs merged), (T,) int8",
    "p_soft": "softmax(V/temperature) at the latest evaluation, held, (T, 2) float32",
    "p_smooth": "centred moving average of p_soft, (T, 2) float32",
    "values": "V_D, V_C at evaluation ticks, NaN elsewhere, (T, 2) float32",
    "agg": "Agg(t) = RMS joint speed (rad/s), (T,) float32",
    "reward": "switching reward of the tick, (T,) float32",
    "q": "joint positions (rad, motor order), (T, 29) float32",
    "dq": "joint velocities (rad/s), (T, 29) float32",
    "q_ref": "reference joint positions (rad; NaN while walking), (T, 29) float32",
    "action": "executed controller's raw action, (T, 29) float32",
    "gyro": "pelvis angular velocity (rad/s, pelvis frame), (T, 3) float32",
    "projected_gravity": "gravity direction in the pelvis frame, (T, 3) float32",
    "base_lin_vel_b": "pelvis linear velocity (m/s, pelvis frame; simulator truth), (T, 3) float32",
    "cmd_vel": "reference velocity (vx, vy m/s heading frame, yaw rate rad/s), (T, 3) float32",
    "policy_state": "runtime policy state (dwell fraction, gate open, segment progress), (T, 3) float32",
    "motion_q": "the runtime's motion context joint positions (what ref_joint_pos terms read this tick: the "
                "tracker's previous reference, rad), (T, 29) float32",
    "motion_step": "the task runner's tracker time step after this tick (clip frame), (T,) float32",
}
"""Arrays of one D_Op sequence file (``<sequence>.npz``); ``meta`` holds a JSON string (sequence, suite,
oracle config and its digest, success, falls)."""


def write_dop(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write one sequence of D_Op atomically (``path`` appears only when complete)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, meta=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)


def read_dop(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read one D_Op sequence file: (arrays, meta)."""
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    return arrays, meta


def dop_done(path: str | Path, digest: str) -> bool:
    """True when ``path`` holds a complete D_Op file made with the oracle configuration ``digest``."""
    try:
        _, meta = read_dop(path)
    except (OSError, ValueError, KeyError):
        return False
    return meta.get("oracle_digest") == digest


def write_dop_index(folder: str | Path, suite: str, cfg: OracleConfig) -> dict[str, Any]:
    """(Re)build ``index.json`` of a D_Op folder from the sequence files present."""
    folder = Path(folder)
    seqs = []
    for f in sorted(folder.glob("*.npz")):
        if f.name.endswith(".tmp.npz"):
            continue
        arrays, meta = read_dop(f)
        lab = arrays["label_smooth"]
        seqs.append({"name": meta["sequence"], "file": f.name, "ticks": int(lab.size),
                     "frac_pi_c": round(float(np.mean(lab == AGILE)), 4), "success": meta.get("success"),
                     "oracle_digest": meta.get("oracle_digest")})
    index = {"schema": DOP_SCHEMA, "suite": suite, "oracle": asdict(cfg), "oracle_digest": cfg.digest(),
             "control_dt": 0.02, "fields": DOP_FIELDS, "sequences": seqs}
    (folder / "index.json").write_text(json.dumps(index, indent=1))
    return index


__all__ = ["DOP_FIELDS", "DOP_SCHEMA", "ORACLE_MODES", "OracleConfig", "SlidingHorizonOracle", "dop_done",
           "oracle_config_for", "read_dop", "smooth_labels", "write_dop", "write_dop_index"]
