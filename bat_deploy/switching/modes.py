"""Decision modes: what proposes a controller slot to the :class:`~bat_deploy.switching.switcher.Switcher`.

A mode is consulted every ``period_ticks``; the switcher's guards decide whether its proposal is taken.
Built in: the task's scripted ``schedule`` and the ``fixed_d`` / ``fixed_c`` baselines. Learned modes
(the option predictor, pi_sw, BAT fusion) implement the same protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from bat_deploy.core.enums import Slot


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


def make_mode(name: str) -> DecisionMode:
    """Decision mode by name; unknown names list the choices."""
    modes = {"schedule": ScheduleMode, "fixed_d": lambda: FixedMode(Slot.STABLE, "fixed_d"),
             "fixed_c": lambda: FixedMode(Slot.AGILE, "fixed_c")}
    try:
        return modes[name]()
    except KeyError:
        raise ValueError(f"unknown decision mode {name!r}; choose one of: {', '.join(modes)}") from None


__all__ = ["DecisionMode", "FixedMode", "ScheduleMode", "make_mode"]
