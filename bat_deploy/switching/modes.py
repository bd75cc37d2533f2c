"""Decision modes: what proposes a controller slot to the :class:`~bat_deploy.switching.switcher.Switcher`.

A mode is consulted every ``period_ticks``; the switcher's guards decide whether its proposal is taken.
Built in: the task's scripted ``schedule`` and the ``fixed_d`` / ``fixed_c`` baselines, and the learned
modes of a bundle with a ``switcher:`` section (:data:`LEARNED_MODES`): ``option`` (the Op-VQ-VAE option
predictor p_phi alone), ``pi_sw`` (the switching policy alone) and ``bat`` (the confidence fusion: pi_sw
when Omega <= delta, else p_phi). A bundle with a switcher runs ``bat`` unless told otherwise
(:func:`default_mode_name`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from bat_deploy.core.enums import Slot

if TYPE_CHECKING:
    from bat_deploy.switching.learned import LearnedSwitcher

LEARNED_MODES = ("option", "pi_sw", "bat")
"""Decision modes that need the bundle's learned switcher."""
MODE_NAMES = ("schedule", "fixed_d", "fixed_c", *LEARNED_MODES)
"""Every decision mode of ``bat-deploy --mode``."""


class DecisionMode(Protocol):
    """Proposes which controller should drive the robot.

    Attributes:
        name: Mode name (``schedule``, ``fixed_d``, ``fixed_c``, ...).
        period_ticks: Decide every this many ticks.
    """

    name: str
    period_ticks: int

    def propose(self, desired_by_task: int, active: int) -> int:
        """The slot index (0 = pi_d, 1 = pi_c) this mode wants now."""
        ...


@dataclass
class ScheduleMode:
    """The task's scripted schedule: pi_C during dance segments, pi_D otherwise."""

    name: str = "schedule"
    period_ticks: int = 1

    def propose(self, desired_by_task: int, active: int) -> int:
        return desired_by_task


@dataclass
class FixedMode:
    """Always the same controller (``fixed_d`` / ``fixed_c``)."""

    slot: int
    name: str = "fixed"
    period_ticks: int = 1

    def propose(self, desired_by_task: int, active: int) -> int:
        return self.slot


@dataclass
class LearnedMode:
    """The bundle's learned switcher proposes: ``option`` -> argmax p_phi, ``pi_sw`` -> argmax pi_sw,
    ``bat`` -> the fused choice. The runtime attaches the :class:`~bat_deploy.switching.learned.LearnedSwitcher`
    (it needs the runtime's observation context); each proposal runs its graphs once."""

    name: str = "bat"
    period_ticks: int = 10
    switcher: LearnedSwitcher | None = None

    def attach(self, switcher: LearnedSwitcher) -> None:
        """Bind the switcher whose decisions this mode proposes; its decision period becomes the mode's."""
        self.switcher = switcher
        self.period_ticks = switcher.period_ticks

    @property
    def source(self) -> str:
        """What the latest proposal came from: ``pi_sw`` or ``p_phi`` (``invalid`` for an unusable decision)."""
        sw = self.switcher
        if sw is None or sw.branch < 0:
            return "invalid" if sw is not None and sw.decisions else self.name
        if self.name == "bat":
            return ("pi_sw", "p_phi")[sw.branch]
        return "pi_sw" if self.name == "pi_sw" else "p_phi"

    def propose(self, desired_by_task: int, active: int) -> int:
        sw = self.switcher
        if sw is None:
            raise RuntimeError(f"decision mode {self.name!r} has no learned switcher attached")
        sw.decide()
        if self.name == "bat":
            return sw.choice
        return sw.pi_sw_choice if self.name == "pi_sw" else sw.option_choice


def default_mode_name(has_switcher: bool) -> str:
    """The mode a run uses when none is asked for: ``bat`` with a learned switcher, else ``schedule``."""
    return "bat" if has_switcher else "schedule"


def make_mode(name: str) -> DecisionMode:
    """Decision mode by name (:data:`MODE_NAMES`); unknown names list the choices. A learned mode is
    returned unattached: the runtime binds it to the bundle's switcher."""
    modes = {"schedule": ScheduleMode, "fixed_d": lambda: FixedMode(Slot.STABLE, "fixed_d"),
             "fixed_c": lambda: FixedMode(Slot.AGILE, "fixed_c"),
             **{m: (lambda m=m: LearnedMode(m)) for m in LEARNED_MODES}}
    try:
        return modes[name]()
    except KeyError:
        raise ValueError(f"unknown decision mode {name!r}; choose one of: {', '.join(modes)}") from None


__all__ = ["LEARNED_MODES", "MODE_NAMES", "DecisionMode", "FixedMode", "LearnedMode", "ScheduleMode",
           "default_mode_name", "make_mode"]
