"""Decision modes of the evaluation that need more context than ``propose(desired_by_task, active)`` gives.

Both modes implement :class:`bat_deploy.switching.switcher.DecisionMode` and are bound to the running
:class:`~bat_deploy.runtime.loop.Runtime` (``mode.bind(rt)``) to read the task and the reference; the runtime's
:class:`~bat_deploy.switching.switcher.Switcher` still applies its guards (minimum dwell, the stability gate for
hand-backs) to whatever they propose.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from bat_deploy.switching.modes import FixedMode, ScheduleMode
from bat_deploy.switching.switcher import AGILE, STABLE
from sim2sim.eval.reference import ClipReference

MODE_NAMES = ("fixed_d", "fixed_c", "schedule", "heuristic", "oracle", "oracle_blind")
"""Decision modes ``bat-eval`` knows (learned modes join later)."""


@dataclass
class HeuristicMode:
    """A human operator's rule: the agile tracker while the reference is dynamic, the stable controller
    otherwise.

    During a dance segment the reference's joint-speed norm (rad/s, all joints) is looked at over the next
    ``lookahead_s``: above ``on_rps`` -> pi_C; pi_C is kept until the whole look-ahead window is below
    ``off_rps`` (hysteresis). Outside dance segments (stand, walk, the task's end) -> pi_D.
    """

    clip: ClipReference
    clips: Mapping[str | None, ClipReference] | None = None  # per library motion (a segment's ``motion``)
    on_rps: float = 10.0
    off_rps: float = 7.0
    lookahead_s: float = 0.5
    name: str = "heuristic"
    period_ticks: int = 1
    _rt: Any = field(default=None, repr=False)

    def bind(self, rt: Any) -> None:
        """Attach to the runtime whose task and reference this mode reads."""
        self._rt = rt

    def propose(self, desired_by_task: int, active: int) -> int:
        tr = self._rt.task_runner
        if tr.done or tr.segment.frames is None:
            return STABLE
        clip = self.clip if self.clips is None else self.clips.get(tr.segment.motion, self.clip)
        f = clip.index(tr.frame)
        n = max(1, round(self.lookahead_s / clip.dt))
        window = clip.joint_speed[f:min(f + n, tr.segment.frames[1], clip.frames)]
        peak = float(window.max()) if window.size else 0.0
        if active == AGILE:
            return AGILE if peak >= self.off_rps else STABLE
        return AGILE if peak > self.on_rps else STABLE


@dataclass
class LabelMode:
    """Proposes whatever label an outside decider (the sliding-horizon oracle) last set."""

    name: str = "oracle"
    period_ticks: int = 1
    label: int = STABLE

    def bind(self, rt: Any) -> None:
        """Nothing to read from the runtime; the oracle writes :attr:`label`."""

    def propose(self, desired_by_task: int, active: int) -> int:
        return self.label


def make_eval_mode(name: str, clip: ClipReference, clips: Mapping[str | None, ClipReference] | None = None) -> Any:
    """A decision mode by name (see :data:`MODE_NAMES`); unknown names list the choices."""
    if name == "fixed_d":
        return FixedMode(STABLE, "fixed_d")
    if name == "fixed_c":
        return FixedMode(AGILE, "fixed_c")
    if name == "schedule":
        return ScheduleMode()
    if name == "heuristic":
        return HeuristicMode(clip, clips)
    if name == "oracle":
        return LabelMode()
    if name == "oracle_blind":
        return LabelMode(name="oracle_blind")
    raise ValueError(f"unknown decision mode {name!r}; choose from {', '.join(MODE_NAMES)}")


__all__ = ["MODE_NAMES", "HeuristicMode", "LabelMode", "make_eval_mode"]
