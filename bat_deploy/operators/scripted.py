"""Operators for simulation: the scripted operator of unattended runs, and the gantry release of runs
driven by a human (``--manual-start``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from bat_deploy.core.enums import Mode
from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.state import RobotState
from bat_deploy.operators.request import OperatorRequest


@dataclass
class ScriptedOperator(Stateful):
    """The operator for unattended simulation: the command line is the start. Presses start at once,
    then run after ``hold_s`` in HOLD; ``on_run`` is called when it presses run (the simulator lets the
    robot out of its start-up gantry then, as an operator lowers a real G1 to the floor)."""

    STATE_FIELDS = ("_hold_since",)

    hold_s: float = 1.0
    on_run: Callable[[], None] | None = None
    _hold_since: float | None = None

    def poll(self, state: RobotState, mode: int, t: float, req: OperatorRequest) -> None:
        """Press start in PASSIVE (once), run after ``hold_s`` (s) in HOLD."""
        if mode == Mode.PASSIVE and self._hold_since is None:
            req.start = True
        if mode == Mode.HOLD:
            if self._hold_since is None:
                self._hold_since = t
            if t - self._hold_since >= self.hold_s and not req.run:
                req.run = True
                if self.on_run is not None:
                    self.on_run()

    def close(self) -> None:
        """Nothing to release."""


@dataclass
class GantryRelease(Stateful):
    """For simulation driven by a human operator (``--manual-start``): presses nothing, and lets the robot out
    of its start-up gantry (``release``) the first time the loop is in RUN, as an operator lowers a real G1
    when the policy takes over."""

    STATE_FIELDS = ("_done",)

    release: Callable[[], None]
    _done: bool = False

    def poll(self, state: RobotState, mode: int, t: float, req: OperatorRequest) -> None:
        """Release the gantry on the first RUN tick."""
        if mode == Mode.RUN and not self._done:
            self._done = True
            self.release()

    def close(self) -> None:
        """Nothing to release."""


__all__ = ["GantryRelease", "ScriptedOperator"]
