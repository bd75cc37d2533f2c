"""Choosing the active controller: decision modes behind one small interface, plus deployment guards.

A decision mode proposes a controller slot; :class:`Switcher` applies the guards before anything changes:
a minimum dwell, and the stability gate for every hand-over to the stable controller (switching into
the agile tracker is not gated: from the stable controller's stance it survived 40/40 in the reference
measurements). Learned modes (pi_sw, option head, BAT fusion) plug in as further DecisionModes and are
consulted every ``period_ticks`` (5 Hz at 50 Hz control).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from bat_deploy.gate import StabilityGate

SLOTS = ("pi_d", "pi_c")
STABLE, AGILE = 0, 1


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
    modes = {"schedule": ScheduleMode, "fixed_d": lambda: FixedMode(STABLE, "fixed_d"),
             "fixed_c": lambda: FixedMode(AGILE, "fixed_c")}
    try:
        return modes[name]()
    except KeyError:
        raise ValueError(f"unknown decision mode {name!r}; choose one of: {', '.join(modes)}") from None


@dataclass
class Switcher:
    """Applies a decision mode with the deployment guards.

    Attributes:
        active: Slot driving the robot now.
        dwell_ticks: Ticks since the last switch.
        min_dwell_ticks: Minimum ticks between switches.
        blocked_by_gate: Decisions a wanted hand-over to pi_D has waited for the gate (in ticks: ``waited_ticks``).
        relax_after_ticks: After waiting this long, both feet down is enough (speeds ignored); None = never.
        force_after_ticks: After waiting this long, hand over regardless; None = never.
        last_want: The slot the mode proposed at its latest decision.
        last_reason: Why the latest switch was allowed (``mode``, ``gate``, ``gate wait: feet down``,
            ``gate wait: forced``).

    The two timeouts exist because the agile tracker holding the last frame of a phrase is not a stable
    state: with a phrase that ends mid-motion it keeps wobbling (joint-speed RMS 1.5-3 rad/s in the
    held-out suite), the full gate rarely opens and the hold ends in a fall, while a hand-back at an
    arbitrary instant survives 96-99% of the time and with both feet down 99.7% (reference facts). On the
    first 20 held-out sequences, bounds of 0.3/0.6 s beat 0.5/1.0 s and 1.0/2.0 s (schedule: 17 falls vs
    19 and 19; mean reward 1889 vs 1789 and 1649).
    """

    mode: DecisionMode
    gate: StabilityGate
    min_dwell_ticks: int = 25
    active: int = STABLE
    dwell_ticks: int = 0
    blocked_by_gate: int = 0
    relax_after_ticks: int | None = None
    force_after_ticks: int | None = None
    last_want: int = STABLE
    last_reason: str = ""
    _tick: int = 0

    @property
    def waited_ticks(self) -> int:
        """Ticks the current hand-over to pi_D has been waiting for the gate (0 when none waits)."""
        return self.blocked_by_gate * self.mode.period_ticks

    def step(self, desired_by_task: int) -> int | None:
        """Advance one tick; returns the new slot when a switch happens now, else None."""
        self._tick += 1
        self.dwell_ticks += 1
        if self._tick % self.mode.period_ticks:
            return None
        want = self.mode.propose(desired_by_task, self.active)
        self.last_want = want
        if want == self.active:
            self.blocked_by_gate = 0
            return None
        if self.dwell_ticks < self.min_dwell_ticks:
            return None
        reason = "mode"
        if want == STABLE:
            waited = self.waited_ticks
            if self.gate.open:
                reason = "gate"
            elif self.force_after_ticks is not None and waited >= self.force_after_ticks:
                reason = "gate wait: forced"
            elif (self.relax_after_ticks is not None and waited >= self.relax_after_ticks
                  and self.gate.both_feet_down):
                reason = "gate wait: feet down"
            else:
                self.blocked_by_gate += 1
                return None
        self.last_reason = reason
        self.active = want
        self.dwell_ticks = 0
        self.blocked_by_gate = 0
        return want
