"""Wall clock of the robot backends: ``perf_counter`` (CLOCK_MONOTONIC on Linux, comparable across threads
and processes on one machine), absolute deadlines, sleep-then-spin waiting."""

from __future__ import annotations

import time

SPIN_S = 1e-3
"""Sleep until this long before a deadline, then spin: microseconds of lateness instead of a plain sleep's
hundreds, for about this much CPU per tick (``bat-deploy bench`` measures the lateness)."""


class WallClock:
    """Monotonic wall time in seconds (``time.perf_counter``)."""

    def now(self) -> float:
        """Current time (s)."""
        return time.perf_counter()

    def wait_until(self, deadline_s: float) -> None:
        """Block until ``deadline_s`` (returns at once when it has passed)."""
        remaining = deadline_s - time.perf_counter()
        if remaining > SPIN_S:
            time.sleep(remaining - SPIN_S)
        while time.perf_counter() < deadline_s:
            pass
