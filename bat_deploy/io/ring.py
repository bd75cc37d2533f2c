"""The hand-off between the 50 Hz loop and its sinks: a single-producer ring and a drain thread.

Timing contract: the loop thread calls :meth:`RingSink.on_tick` once per tick; that copies the record into
a preallocated slot of a :class:`TickRing` and bumps a counter (~1-2 us, no allocation, no lock, no I/O).
Each sink owns one drain thread that wakes every ``period_s``, copies the new records out of the ring and
does the slow work (encoding, zenoh, file I/O) there. If the drain thread falls behind by more than the
ring's capacity, the oldest records are dropped and counted; the loop never waits.

Torn reads: the producer writes slot ``i % N`` *then* publishes ``written = i + 1``. The reader copies the
slots it wants and re-reads ``written`` afterwards; any record whose slot the producer may have started
overwriting meanwhile (index ``<= written_after - N``) is discarded and counted as dropped. This is a
seqlock with the counter as the sequence, which is sound under CPython's GIL (plain attribute stores and
loads are atomic) and needs no lock the loop could wait on.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from typing import Any

import numpy as np

_log = logging.getLogger(__name__)


def yield_gil() -> None:
    """Let a thread waiting for the GIL (the loop, waking for its deadline) run now.

    A drain thread doing pure-Python work otherwise keeps the GIL until CPython's switch interval (5 ms)
    forces a hand-over, which shows up as wake-up lateness in the loop; drain hooks call this between
    chunks of work (the loop's lateness under a busy encoder drops several-fold; ``bat-deploy bench``).
    """
    time.sleep(0)


class TickRing:
    """Preallocated ring of ``capacity`` tick records with a monotonic write counter.

    Args:
        dtype: Structured dtype of one record (``bat_deploy.core.tick_record.tick_dtype``).
        capacity: Number of slots; at 50 Hz, 256 slots hold ~5 s of records.
    """

    def __init__(self, dtype: np.dtype, capacity: int = 256) -> None:
        if capacity < 2:
            raise ValueError(f"TickRing capacity must be >= 2, got {capacity}")
        self.dtype = np.dtype(dtype)
        self.capacity = capacity
        self._slots = np.zeros(capacity, dtype=self.dtype)
        self.rows = self._slots.view(np.uint8).reshape(capacity, self.dtype.itemsize)
        """The slots as raw bytes, shape (capacity, itemsize): a row copy is ~1 us, a structured one ~10."""
        self.written = 0
        """Number of records pushed so far (the next record's index); only the producer writes it."""
        self._src: np.ndarray | None = None
        self._src_row = self.rows[0]

    def push(self, record: np.ndarray) -> None:
        """Copy one record (0-d structured array, the loop's own, reused every tick) into the next slot.
        Producer thread only. The record's byte view is built once per record object."""
        if record is not self._src:
            if record.dtype != self.dtype:
                raise ValueError(f"tick record dtype does not match the sink's ring ({record.dtype} vs "
                                 f"{self.dtype}); construct the sink with the loop's num_joints")
            self._src_row = np.ascontiguousarray(record).reshape(1).view(np.uint8)
            if not np.shares_memory(self._src_row, record):
                raise ValueError("the tick record must be a contiguous array the loop fills in place")
            self._src = record
        i = self.written
        self.rows[i % self.capacity] = self._src_row
        self.written = i + 1


class RingReader:
    """Consumer-side cursor over a :class:`TickRing` (one per consumer thread).

    Attributes:
        dropped: Records lost because the consumer fell more than ``capacity`` behind or the
            producer overwrote a slot while it was being copied.
    """

    def __init__(self, ring: TickRing) -> None:
        self.ring = ring
        self.next_index = 0
        self.dropped = 0
        self._out = np.zeros(ring.capacity, dtype=ring.dtype)
        self._out_rows = self._out.view(np.uint8).reshape(ring.capacity, ring.dtype.itemsize)

    def read(self) -> np.ndarray:
        """Copy out every record written since the last call, oldest first.

        Returns:
            A view into this reader's own buffer, shape (k,), valid until the next ``read``.
        """
        ring = self.ring
        cap = ring.capacity
        end = ring.written
        start = max(self.next_index, end - cap)
        self.dropped += start - self.next_index
        k = end - start
        if k <= 0:
            self.next_index = end
            return self._out[:0]
        s0 = start % cap
        first = min(k, cap - s0)
        self._out_rows[:first] = ring.rows[s0:s0 + first]
        if first < k:
            self._out_rows[first:k] = ring.rows[:k - first]
        # Seqlock check: slots of records <= written_now - cap may have been (partly) overwritten.
        valid_from = ring.written - cap + 1
        skip = max(0, valid_from - start)
        self.dropped += min(skip, k)
        self.next_index = end
        return self._out[min(skip, k):k]


class RingSink:
    """Base of the non-blocking sinks (telemetry, recorder): implements the loop side of ``RunSink``.

    ``on_start``/``on_tick``/``on_event`` only copy and return; a daemon drain thread calls the
    subclass hooks ``handle_start``, ``handle_ticks``, ``handle_event`` and ``handle_idle`` (each wake)
    and, at ``close``, drains what is left and calls ``handle_close``. Hooks run on the drain thread only.

    Args:
        dtype: Tick record dtype.
        period_s: Drain period (s); latency from ``on_tick`` to the hooks is at most about this.
        capacity: Ring slots (records buffered while the drain thread is busy).
        name: Thread name (shows in ``py-spy``/``top -H``).
        max_events: Pending events kept; beyond that the oldest are dropped (counted in ``events_dropped``).
        lossless: When the ring is full, ``on_tick`` waits for the drain thread instead of dropping. Only
            for lockstep simulation running faster than real time, where a wait costs nothing but wall time;
            never on the robot.
    """

    def __init__(self, dtype: np.dtype, period_s: float, capacity: int = 256, name: str = "sink",
                 max_events: int = 1024, lossless: bool = False) -> None:
        self.ring = TickRing(dtype, capacity)
        self._reader = RingReader(self.ring)
        self._events: collections.deque[dict[str, Any]] = collections.deque(maxlen=max_events)
        self._events_pushed = 0
        self._events_taken = 0
        self._meta: dict[str, Any] | None = None
        self._handled_upto = 0
        self._period_s = period_s
        self._lossless = lossless
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread_started = False
        self.error: Exception | None = None
        """The exception that stopped the drain thread (disk full, ...); None while healthy."""

    # --- loop side (RunSink) -------------------------------------------------------------------------
    def on_start(self, meta: dict[str, Any]) -> None:
        """Store the run metadata and start the drain thread (before the first tick)."""
        self._meta = dict(meta)
        if not self._thread_started:
            self._thread_started = True
            self._thread.start()

    def on_tick(self, record: np.ndarray) -> None:
        """Copy ``record`` into the ring; never blocks (unless ``lossless`` and the ring is full)."""
        if self._lossless:
            while (self.ring.written - self._reader.next_index >= self.ring.capacity - 1
                   and self._thread.is_alive()):
                self._wake.set()
                time.sleep(0.0005)
        self.ring.push(record)

    def on_event(self, event: dict[str, Any]) -> None:
        """Queue a rare event for the drain thread; never blocks (oldest dropped when full)."""
        self._events.append(event)
        self._events_pushed += 1

    def close(self) -> None:
        """Stop the drain thread, drain everything left, then release resources. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._wake.set()
        if self._thread_started:
            self._thread.join()
        elif self.error is None:
            self._drain()
        self.handle_close()

    # --- drain side ----------------------------------------------------------------------------------
    @property
    def ticks_pending(self) -> int:
        """Records pushed but not yet handled (written/published) by the drain thread."""
        return self.ring.written - self._handled_upto

    @property
    def ticks_dropped(self) -> int:
        """Records the drain thread never saw (ring overrun)."""
        return self._reader.dropped

    @property
    def events_dropped(self) -> int:
        """Events lost because more than ``max_events`` were pending."""
        return self._events_pushed - self._events_taken - len(self._events)

    def _drain(self) -> None:
        meta = self._meta
        if meta is not None:
            self._meta = None
            self.handle_start(meta)
        batch = self._reader.read()
        if len(batch):
            self.handle_ticks(batch)
            yield_gil()
        self._handled_upto = self._reader.next_index
        while self._events:
            event = self._events.popleft()
            self._events_taken += 1
            self.handle_event(event)
        self.handle_idle()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._wake.wait(self._period_s)
                self._wake.clear()
                self._drain()
            self._drain()
        except Exception as e:  # recorded and logged; the loop keeps running without this sink
            self.error = e
            _log.exception("%s sink stopped: %s", self._thread.name, e)

    # --- hooks for subclasses (drain thread) ---------------------------------------------------------
    def handle_start(self, meta: dict[str, Any]) -> None:
        """Run metadata arrived (once, before the first batch)."""

    def handle_ticks(self, batch: np.ndarray) -> None:
        """New records, shape (k,), oldest first; a view valid only during the call."""

    def handle_event(self, event: dict[str, Any]) -> None:
        """One event, in arrival order."""

    def handle_idle(self) -> None:
        """Called at the end of every wake (timers: periodic flushes)."""

    def handle_close(self) -> None:
        """Called once after the final drain."""
