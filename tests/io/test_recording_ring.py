"""The single-producer ring and the drain thread every sink shares."""

from __future__ import annotations

import threading
import time

import numpy as np

from bat_deploy.core.tick_record import new_tick_record, tick_dtype
from bat_deploy.io.ring import RingReader, RingSink, TickRing


def _record(i: int) -> np.ndarray:
    rec = new_tick_record(29)
    rec["tick"] = i
    rec["t"] = i * 0.02
    rec["q"] = i
    return rec


def test_reader_returns_records_in_order_across_wraps() -> None:
    ring = TickRing(tick_dtype(29), capacity=8)
    reader = RingReader(ring)
    got: list[int] = []
    for i in range(30):
        ring.push(_record(i))
        if i % 3 == 2:
            got.extend(reader.read()["tick"].tolist())
    got.extend(reader.read()["tick"].tolist())
    assert got == list(range(30)) and reader.dropped == 0
    assert len(reader.read()) == 0


def test_reader_counts_what_it_fell_behind_on() -> None:
    ring = TickRing(tick_dtype(29), capacity=8)
    reader = RingReader(ring)
    for i in range(20):
        ring.push(_record(i))
    batch = reader.read()
    # the slot of the oldest surviving record may be the next one written: only cap - 1 are safe
    assert batch["tick"].tolist() == list(range(13, 20))
    assert reader.dropped == 13


def test_concurrent_reader_never_sees_a_torn_record() -> None:
    ring = TickRing(tick_dtype(29), capacity=16)
    reader = RingReader(ring)
    n = 20_000
    seen: list[np.ndarray] = []
    done = threading.Event()

    def consume() -> None:
        while not done.is_set():
            b = reader.read()
            if len(b):
                seen.append(b.copy())
        seen.append(reader.read().copy())

    th = threading.Thread(target=consume)
    th.start()
    rec = new_tick_record(29)
    for i in range(n):
        rec["tick"] = i
        rec["q"] = i
        rec["overruns"] = i
        ring.push(rec)
    done.set()
    th.join()
    got = np.concatenate(seen)
    assert (got["q"] == got["tick"][:, None]).all() and (got["overruns"] == got["tick"]).all()
    assert (np.diff(got["tick"]) > 0).all()
    assert len(got) + reader.dropped == n


class _Collect(RingSink):
    def __init__(self, lossless: bool = False) -> None:
        super().__init__(tick_dtype(29), period_s=0.005, capacity=64, name="collect", lossless=lossless)
        self.ticks: list[int] = []
        self.events: list[str] = []
        self.started: dict | None = None
        self.closed = False

    def handle_start(self, meta):
        self.started = meta

    def handle_ticks(self, batch):
        self.ticks.extend(batch["tick"].tolist())

    def handle_event(self, event):
        self.events.append(event["kind"])

    def handle_close(self):
        self.closed = True


def test_sink_drains_everything_on_close() -> None:
    sink = _Collect()
    sink.on_start({"task": "x"})
    for i in range(50):
        sink.on_tick(_record(i))
        if i == 10:
            sink.on_event({"t": 0.2, "kind": "transition"})
    sink.close()
    sink.close()  # idempotent
    assert sink.started == {"task": "x"} and sink.closed
    assert sink.ticks == list(range(50)) and sink.events == ["transition"]
    assert sink.ticks_dropped == 0 and sink.events_dropped == 0


class _Broken(_Collect):
    def handle_ticks(self, batch):
        raise OSError("disk full")


def test_a_failing_sink_stops_itself_but_never_the_loop() -> None:
    sink = _Broken()
    sink.on_start({})
    for i in range(500):
        sink.on_tick(_record(i))  # keeps returning without raising after the drain thread died
        time.sleep(0.0005)
    assert isinstance(sink.error, OSError) and "disk full" in str(sink.error)
    sink.close()
    assert sink.closed


class _Slow(_Collect):
    def handle_ticks(self, batch):
        time.sleep(0.002)
        super().handle_ticks(batch)


def test_lossless_sink_waits_instead_of_dropping() -> None:
    lossy, lossless = _Slow(), _Slow(lossless=True)
    for sink in (lossy, lossless):
        sink.on_start({})
        for i in range(2000):  # far faster than the drain thread keeps up with a 64-slot ring
            sink.on_tick(_record(i))
        sink.close()
    assert lossless.ticks == list(range(2000)) and lossless.ticks_dropped == 0
    assert lossy.ticks_dropped > 0 and len(lossy.ticks) + lossy.ticks_dropped == 2000
