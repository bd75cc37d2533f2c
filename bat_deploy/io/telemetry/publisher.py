"""``TelemetrySink``: publishes the loop's records, decisions and events over zenoh from a drain thread.

Timing contract: ``on_tick`` only copies the record into a ring (see ``bat_deploy.io.ring``); every
``publish_period_s`` (default 20 ms) the drain thread publishes the new records (every
``tick_decimation``-th tick) as one raw-bytes payload on ``bat/<robot>/tick``, and decisions/events as
JSON. Publishers use ``CongestionControl.DROP``: a slow or absent subscriber costs the drain thread a
dropped message, never the loop a wait.
"""

from __future__ import annotations

import collections
import threading
from typing import Any

import numpy as np
import zenoh

from bat_deploy.core.enums import MODES, SLOTS
from bat_deploy.core.tick_record import tick_dtype
from bat_deploy.io.ring import RingSink
from bat_deploy.io.telemetry.codec import TICK_SCHEMA, dtype_to_json, to_json
from bat_deploy.io.telemetry.keys import INFO_KEYS
from bat_deploy.io.telemetry.link import RobotLink

RECENT_EVENTS = 32
"""Events kept for ``info/events`` (what a monitor that connects late shows first)."""
DECISION_KINDS = ("decision",)
"""Event kinds published on ``bat/<robot>/decision`` (everything else goes to ``bat/<robot>/event``)."""


class TelemetrySink(RingSink):
    """A ``RunSink`` that publishes telemetry on the runtime's zenoh session.

    Args:
        link: The runtime's open :class:`RobotLink` (owned by the caller; close it after this sink).
        num_joints: Joints in the tick records (29 for the G1).
        capacity: Ring slots (records buffered while the drain thread is busy).
    """

    def __init__(self, link: RobotLink, num_joints: int, capacity: int = 256) -> None:
        cfg = link.config
        super().__init__(tick_dtype(num_joints), cfg.publish_period_s, capacity, name="telemetry")
        self.link = link
        self.keys = link.keys
        self.decimation = cfg.tick_decimation
        s = link.session
        drop = zenoh.CongestionControl.DROP
        schema = f"{TICK_SCHEMA}/{self.ring.dtype.itemsize}"
        tick_enc = zenoh.Encoding.APPLICATION_OCTET_STREAM.with_schema(schema)
        self._tick_pub = s.declare_publisher(self.keys.tick, encoding=tick_enc, congestion_control=drop,
                                             express=True)
        self._decision_pub = s.declare_publisher(self.keys.decision, encoding=zenoh.Encoding.APPLICATION_JSON,
                                                 congestion_control=drop)
        self._event_pub = s.declare_publisher(self.keys.event, encoding=zenoh.Encoding.APPLICATION_JSON,
                                              congestion_control=drop)
        self._dtype_json = dtype_to_json(self.ring.dtype)
        self._meta_json = "{}"
        self._last = np.zeros((), dtype=self.ring.dtype)
        self._have_last = False
        self._active_since_t = float("nan")
        self._recent_events: collections.deque[str] = collections.deque(maxlen=RECENT_EVENTS)
        self._info_lock = threading.Lock()  # between the drain thread and zenoh's query threads only
        self.ticks_published = 0
        self.events_published = 0
        self._queryable = s.declare_queryable(self.keys.info, self._on_query)
        self._token = s.liveliness().declare_token(self.keys.alive)

    # --- drain thread --------------------------------------------------------------------------------
    def handle_start(self, meta: dict[str, Any]) -> None:
        with self._info_lock:
            self._meta_json = to_json(meta)
        self.handle_event({"kind": "run_start", "meta": meta})

    def handle_ticks(self, batch: np.ndarray) -> None:
        acts = batch["active"]
        with self._info_lock:
            prev = self._last["active"] if self._have_last else acts[0]
            switched = np.flatnonzero(acts != np.concatenate(([prev], acts[:-1])))
            if not self._have_last:
                self._active_since_t = float(batch["t"][0])
            if len(switched):
                self._active_since_t = float(batch["t"][switched[-1]])
            self._last[...] = batch[-1]
            self._have_last = True
        sel = batch if self.decimation == 1 else batch[batch["tick"] % self.decimation == 0]
        if len(sel):
            self._tick_pub.put(sel.tobytes())
            self.ticks_published += len(sel)

    def handle_event(self, event: dict[str, Any]) -> None:
        body = to_json(event)
        if event.get("kind") in DECISION_KINDS:
            self._decision_pub.put(body)
        else:
            self._event_pub.put(body)
            with self._info_lock:
                self._recent_events.append(body)
        self.events_published += 1

    def handle_close(self) -> None:
        self._token.undeclare()
        self._queryable.undeclare()
        for pub in (self._tick_pub, self._decision_pub, self._event_pub):
            pub.undeclare()

    # --- zenoh query threads -------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """Current status (what ``bat/<robot>/info/status`` answers)."""
        with self._info_lock:
            rec = self._last
            have = self._have_last
            out: dict[str, Any] = {
                "robot": self.keys.robot,
                "t": float(rec["t"]) if have else None,
                "tick": int(rec["tick"]) if have else None,
                "mode": MODES[int(rec["mode"])] if have else None,
                "active": SLOTS[int(rec["active"])] if have else None,
                "active_since_t": self._active_since_t if have else None,
                "fault": int(rec["fault"]) if have else None,
                "overruns": int(rec["overruns"]) if have else None,
            }
        info = self.link.info
        out.update(ticks_published=self.ticks_published, ticks_dropped=self.ticks_dropped,
                   events_published=self.events_published, events_dropped=self.events_dropped,
                   tick_decimation=self.decimation, commands_enabled=self.link.config.commands_enabled,
                   networked=info.networked, authenticated=info.authenticated)
        return out

    def _info_body(self, what: str) -> str:
        if what == "status":
            return to_json(self.status())
        with self._info_lock:
            if what == "meta":
                return self._meta_json
            if what == "events":
                return "[" + ",".join(self._recent_events) + "]"
        return self._dtype_json

    def _on_query(self, query: zenoh.Query) -> None:
        for what in INFO_KEYS:
            key = self.keys.info_key(what)
            if query.key_expr.intersects(key):
                query.reply(key, self._info_body(what), encoding=zenoh.Encoding.APPLICATION_JSON)
