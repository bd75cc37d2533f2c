"""In-memory trace of a run: every tick record copied into one array preallocated for the whole run.

Used for the end-of-run summary and plots. ``on_tick`` is a single row copy into preallocated memory;
when the run outlives the allocation the trace stops growing (and says so) rather than allocating in the
loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bat_deploy.core.tick_record import tick_dtype


class TraceSink:
    """A RunSink keeping every tick record (see bat_deploy.core.tick_record) for the summary.

    Args:
        num_joints: Robot joints.
        max_ticks: Capacity (ticks); e.g. run limit / control_dt.
    """

    def __init__(self, num_joints: int, max_ticks: int) -> None:
        self.rows = np.zeros(max_ticks, dtype=tick_dtype(num_joints))
        self.n = 0
        self.truncated = False
        self.events: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}

    def on_start(self, meta: dict[str, Any]) -> None:
        self.meta = dict(meta)

    def on_tick(self, record: np.ndarray) -> None:
        if self.n < self.rows.size:
            self.rows[self.n] = record
            self.n += 1
        else:
            self.truncated = True

    def on_event(self, event: dict[str, Any]) -> None:
        if event.get("kind") != "decision":  # 5 Hz decisions are the recorder's; keep the rare events only
            self.events.append(event)

    def close(self) -> None:
        pass

    @property
    def data(self) -> np.ndarray:
        """The recorded ticks, shape (n,)."""
        return self.rows[: self.n]
