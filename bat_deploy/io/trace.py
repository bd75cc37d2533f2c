"""In-memory trace of a run: the most recent tick records in a bounded ring, the older ones folded away.

Used for the end-of-run summary and plots. ``on_tick`` is a single row copy into preallocated memory. The
ring holds ``max_ticks`` records; before it overwrites records nobody has seen, it hands the oldest
``block`` of them to ``on_block`` (the summary's running per-segment sums,
``bat_deploy.analysis.segment_tally``), so memory stays bounded however long the run (the robot may run
with no time limit) while the summary still covers every tick. That hand-over costs one vectorised pass
over ``block`` records every ``block`` ticks (~2.5 ms per 250 records on the dev VM, i.e. every 5 s);
a run shorter than the ring never pays it in the loop. :meth:`flush` hands over the rest at the end.
"""

from __future__ import annotations

import collections
from collections.abc import Callable
from typing import Any

import numpy as np

from bat_deploy.core.tick_record import tick_dtype

MAX_EVENTS = 4096
"""Rare events kept (transitions, faults, switches, ...); older ones are dropped and counted."""


class TraceSink:
    """A RunSink keeping the latest tick records (see bat_deploy.core.tick_record) for the summary.

    Args:
        num_joints: Robot joints.
        max_ticks: Ring capacity (ticks), e.g. 10 minutes / control_dt; rounded up to whole blocks.
        on_block: Receives every record exactly once, in order, as consecutive blocks (oldest first).
        block: Records per hand-over (ticks).

    Attributes:
        n: Records held now (the ring's fill). total: Records seen. truncated: The ring wrapped, so
            :attr:`data` holds only the last ``max_ticks`` records.
    """

    def __init__(self, num_joints: int, max_ticks: int, on_block: Callable[[np.ndarray], None] | None = None,
                 block: int = 250) -> None:
        self.block = max(1, min(block, max_ticks))
        cap = -(-max(max_ticks, 2) // self.block) * self.block
        self.rows = np.zeros(cap, dtype=tick_dtype(num_joints))
        self.on_block = on_block
        self.total = 0
        self._handed = 0
        self.events: collections.deque[dict[str, Any]] = collections.deque(maxlen=MAX_EVENTS)
        self.events_dropped = 0
        self.meta: dict[str, Any] = {}

    @property
    def n(self) -> int:
        """Records held now."""
        return min(self.total, self.rows.size)

    @property
    def truncated(self) -> bool:
        """The ring wrapped: :attr:`data` is the last ``max_ticks`` records only."""
        return self.total > self.rows.size

    def on_start(self, meta: dict[str, Any]) -> None:
        self.meta = dict(meta)

    def on_tick(self, record: np.ndarray) -> None:
        cap = self.rows.size
        if self.on_block is not None and self.total - self._handed >= cap:
            k = self._handed % cap  # block-aligned: the oldest records not handed over yet
            self.on_block(self.rows[k:k + self.block])
            self._handed += self.block
        self.rows[self.total % cap] = record
        self.total += 1

    def flush(self) -> None:
        """Hand every record not handed over yet to ``on_block`` (end of run; idempotent)."""
        if self.on_block is None:
            return
        cap = self.rows.size
        while self._handed < self.total:
            k = self._handed % cap
            m = min(cap - k, self.total - self._handed)
            self.on_block(self.rows[k:k + m])
            self._handed += m

    def on_event(self, event: dict[str, Any]) -> None:
        if event.get("kind") != "decision":  # 5 Hz decisions are the recorder's; keep the rare events only
            if len(self.events) == self.events.maxlen:
                self.events_dropped += 1
            self.events.append(event)

    def close(self) -> None:
        pass

    @property
    def data(self) -> np.ndarray:
        """The records held, oldest first, shape (n,) (a copy once the ring has wrapped)."""
        cap = self.rows.size
        if self.total <= cap:
            return self.rows[: self.total]
        k = self.total % cap
        return np.concatenate([self.rows[k:], self.rows[:k]])
