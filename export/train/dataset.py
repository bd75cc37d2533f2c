"""D_Op sequences -> the inputs the runtime's observation builder would give the switcher's graphs.

Both switcher graphs read observation terms every control tick (50 Hz; their histories advance with each
``ObservationBuilder.build``) and are evaluated every decision period. Offline, the row of tick ``t`` is
rebuilt from the D_Op trace exactly as the runtime would compute it online when the switcher's builders
run in the switch stage of the tick, just before ``Switcher.step`` (after the state read and after the
tracker's reference of this tick was captured into the motion context), and are reset at the first RUN
tick (``tests/test_switcher_training.py`` checks this against a real closed-loop run):

* Option-model window (spec ``paper_op_vqvae``, 16 frames oldest first, 36 values a frame): the runtime's
  :class:`~bat_deploy.observations.context.MotionFrame` holds only the tracker's previous reference joint
  positions (D_Op ``motion_q``; during walk and stand segments the pose at the tracker's resting time step,
  i.e. the first frame of the next phrase). Nothing fills the root terms, so ``ref_base_height``,
  ``ref_roll_pitch``, ``ref_lin_vel_b`` and ``ref_yaw_rate`` read their defaults (0 m, identity
  orientation -> 0, 0, zero velocity, 0 rad/s): the first 7 values of every frame are 0 at runtime, and
  they are 0 here. (When the runtime starts to fill them, the windows and the model must be rebuilt.)
* pi_sw observation (spec ``bat_pi_sw``, 5 steps newest first, 127 values a step): omega, projected
  gravity, q, dq are this tick's state; q_ref is this tick's motion context; c_prev, a_prev and p were
  written by the runtime at the end of the previous tick, so they are the D_Op values of tick ``t - 1``
  (tick 0 uses pi_D / its own values: the start-up tick before RUN is not in D_Op).
* Histories before the first RUN tick hold the first frame (as ``ObservationBuilder.reset`` at RUN).
  (Built where pi_D observes instead, at the start of the tick, q_ref would be one tick older.)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim2sim.eval.oracle import read_dop

WINDOW = 16
"""Frames in an option-model window (spec ``paper_op_vqvae``)."""
FRAME_DIM = 36
"""Values of one window frame: height 1, roll/pitch 2, linear velocity 3, yaw rate 1, joints 29."""
ROOT_DIM = 7
"""Leading root values of a frame that the runtime leaves at their defaults (zeros)."""
SW_HISTORY = 5
"""Steps stacked in the pi_sw observation (spec ``bat_pi_sw``), newest first."""
SW_STEP_DIM = 127
"""Values of one pi_sw step: omega 3, gravity 3, q_ref 29, q 29, dq 29, c_prev 2, a_prev 29, p 3."""
DECISION_TICKS = 10
"""Control ticks per decision (5 Hz at 50 Hz)."""


@dataclass
class Sequence:
    """One D_Op sequence prepared for training.

    Attributes:
        name: Sequence name. split: ``train``, ``val`` or ``heldout``.
        frames: Window frames per tick, (T, FRAME_DIM) float32.
        sw_steps: pi_sw per-step observation per tick, (T, SW_STEP_DIM) float32.
        label: Oracle label per tick (smoothed; 0 pi_D, 1 pi_C), (T,) int64.
        p_soft: Smoothed soft targets per tick, (T, 2) float32.
        kind: Segment kind per tick (0 stand, 1 walk, 2 dance), (T,) int8.
    """

    name: str
    split: str
    frames: np.ndarray
    sw_steps: np.ndarray
    label: np.ndarray
    p_soft: np.ndarray
    kind: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def ticks(self) -> int:
        return int(self.label.size)

    def decision_ticks(self, period: int = DECISION_TICKS) -> np.ndarray:
        """RUN ticks at which a decision is taken, (N,)."""
        return np.arange(0, self.ticks, period)


def window_frames(motion_q: np.ndarray) -> np.ndarray:
    """Runtime window frames (T, FRAME_DIM) from the motion context joint positions (T, 29)."""
    out = np.zeros((motion_q.shape[0], FRAME_DIM), dtype=np.float32)
    out[:, ROOT_DIM:] = motion_q
    return out


def sw_step_features(a: dict[str, np.ndarray], default_pose: np.ndarray) -> np.ndarray:
    """pi_sw per-step observation per tick (T, SW_STEP_DIM), in the spec's term order (see module doc)."""
    t = a["q"].shape[0]
    prev = np.r_[0, np.arange(t - 1)]  # tick t reads what the runtime wrote at the end of tick t - 1
    active_prev = np.where(np.arange(t) == 0, 0, a["active"][prev]).astype(np.int64)
    sel = np.eye(2, dtype=np.float32)[active_prev]
    return np.concatenate([a["gyro"], a["projected_gravity"], a["motion_q"], a["q"] - default_pose.astype(np.float32),
                           a["dq"], sel, a["action"][prev], a["policy_state"][prev]], axis=1).astype(np.float32)


def history_index(ticks: np.ndarray, length: int, newest_first: bool) -> np.ndarray:
    """(N, length) tick indices of each tick's history, clamped at tick 0 (the reset fill)."""
    k = np.arange(length)
    idx = ticks[:, None] - (k if newest_first else (length - 1 - k))[None, :]
    return np.maximum(idx, 0)


def motion_windows(frames: np.ndarray, ticks: np.ndarray) -> np.ndarray:
    """Option-model inputs (N, WINDOW * FRAME_DIM) at ``ticks``: oldest first."""
    return frames[history_index(ticks, WINDOW, newest_first=False)].reshape(len(ticks), -1)


def sw_observations(steps: np.ndarray, ticks: np.ndarray) -> np.ndarray:
    """pi_sw inputs (N, SW_HISTORY * SW_STEP_DIM) at ``ticks``: newest first."""
    return steps[history_index(ticks, SW_HISTORY, newest_first=True)].reshape(len(ticks), -1)


def sequence_from_arrays(name: str, split: str, a: dict[str, np.ndarray], default_pose: np.ndarray,
                         meta: dict | None = None) -> Sequence:
    """A :class:`Sequence` from one D_Op file's arrays."""
    if "motion_q" not in a:
        raise KeyError(f"{name}: D_Op without 'motion_q' (made before it was recorded); regenerate it")
    return Sequence(name, split, window_frames(a["motion_q"]), sw_step_features(a, default_pose),
                    a["label_smooth"].astype(np.int64), a["p_smooth"].astype(np.float32), a["kind"].astype(np.int8),
                    meta or {})


def val_split(names: list[str], every: int = 5) -> set[str]:
    """Validation sequences carved from train: every ``every``-th in name order (the last of each block)."""
    names = sorted(names)
    return {n for i, n in enumerate(names) if i % every == every - 1}


def load_dop(folder: Path, default_pose: np.ndarray, split: str | None = None, val_every: int = 5,
             limit: int | None = None) -> list[Sequence]:
    """Every sequence of a D_Op folder. ``split=None`` carves a validation split from it (``val_every``);
    otherwise every sequence gets ``split``."""
    files = sorted(p for p in Path(folder).glob("*.npz") if not p.name.endswith(".tmp.npz"))
    if limit is not None:
        files = files[:limit]
    val = val_split([f.stem for f in files], val_every) if split is None else set()
    out = []
    for f in files:
        a, meta = read_dop(f)
        out.append(sequence_from_arrays(f.stem, split or ("val" if f.stem in val else "train"), a, default_pose, meta))
    return out


def dop_summary(seqs: list[Sequence]) -> dict:
    """Counts per split (sequences, ticks, decisions, fraction labelled pi_C)."""
    out = {}
    for split in sorted({s.split for s in seqs}):
        ss = [s for s in seqs if s.split == split]
        ticks = sum(s.ticks for s in ss)
        out[split] = {"sequences": len(ss), "ticks": ticks, "decisions": sum(len(s.decision_ticks()) for s in ss),
                      "frac_pi_c": round(float(np.mean(np.concatenate([s.label for s in ss]))), 4) if ss else 0.0}
    return out


def save_json(path: Path, doc: dict) -> None:
    """Write ``doc`` as indented JSON (folders created)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1))
