"""The data layer of operator tools: subscribes to one runtime's telemetry and aggregates it.

:class:`MonitorModel` is pure aggregation (no zenoh, unit-testable); :class:`TelemetryClient` owns a zenoh
client session, feeds the model from zenoh's callback threads, and sends operator commands. A view (e.g.
``bat-monitor``) renders :meth:`MonitorModel.snapshot` at its own rate, independent of the 50 Hz stream.
"""

from __future__ import annotations

import collections
import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from bat_deploy.core.enums import MODES, SLOTS
from bat_deploy.core.tick_record import STAGES
from bat_deploy.io.telemetry.codec import decode_ticks, dtype_from_json, fault_name, wrap_payload
from bat_deploy.io.telemetry.config import LOOPBACK_ENDPOINT, client_session_config, read_run_secret, secret_path
from bat_deploy.io.telemetry.keys import RobotKeys

LATENCY_EDGES_US: tuple[float, ...] = (0, 250, 500, 1000, 2000, 5000, 10000, 20000, float("inf"))
"""Bin edges (us) of the tick-duration histogram; the last bin (>= 20 ms) is a missed 50 Hz deadline."""

_TOTAL = STAGES.index("total")


@dataclass
class MonitorSnapshot:
    """Everything a view shows, copied out of the model at one instant.

    Attributes:
        alive: The runtime's liveliness token is present.
        connected: The zenoh session to the runtime is open.
        last_tick_age_s: Seconds since the last tick arrived (inf when none yet).
        rx_rate_hz: Ticks received over the last second.
        t, tick: Runtime time (s) and tick of the newest record.
        mode, active: State-machine mode and active controller names ("-" before data).
        dwell_s: Time the active controller has been active (s, runtime clock).
        omega, signals: Newest fusion value and its three signals (NaN when not computed).
        decision: Newest decision event (dict) or None.
        latency_counts: Counts per :data:`LATENCY_EDGES_US` bin of the stage ``total`` (us).
        latency_p50_us, latency_p99_us, latency_max_us: Over the last ``window`` ticks.
        overruns: Missed deadlines reported by the loop.
        fault: Current fault code (0 none); fault_name its name when known.
        faults: Fault events seen (newest last).
        events: Recent events (newest last).
        ticks_received, ticks_missing: Counters; missing counts gaps in tick numbers (beyond decimation).
        stage_us: Newest per-stage timings (us), by stage name.
        meta: Run metadata from the runtime's ``info/meta``.
    """

    alive: bool = False
    connected: bool = False
    last_tick_age_s: float = float("inf")
    rx_rate_hz: float = 0.0
    t: float = float("nan")
    tick: int = -1
    mode: str = "-"
    active: str = "-"
    dwell_s: float = float("nan")
    omega: float = float("nan")
    signals: tuple[float, float, float] = (float("nan"),) * 3
    decision: dict[str, Any] | None = None
    latency_counts: tuple[int, ...] = (0,) * (len(LATENCY_EDGES_US) - 1)
    latency_p50_us: float = float("nan")
    latency_p99_us: float = float("nan")
    latency_max_us: float = float("nan")
    overruns: int = 0
    fault: int = 0
    fault_name: str = ""
    faults: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    ticks_received: int = 0
    ticks_missing: int = 0
    stage_us: dict[str, float] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)


class MonitorModel:
    """Aggregates telemetry for a view; thread-safe (zenoh threads write, the view thread reads).

    Args:
        window: Ticks kept for latency percentiles (500 = 10 s at 50 Hz).
        max_events: Recent events kept.
        clock: Monotonic clock (s) for link-freshness and receive-rate.
    """

    def __init__(self, window: int = 500, max_events: int = 12, clock: Any = time.monotonic) -> None:
        self.clock = clock
        self._lock = threading.Lock()
        self._totals = np.full(window, np.nan)
        self._n_totals = 0
        self._counts = np.zeros(len(LATENCY_EDGES_US) - 1, dtype=np.int64)
        self._events: collections.deque[dict[str, Any]] = collections.deque(maxlen=max_events)
        self._faults: collections.deque[dict[str, Any]] = collections.deque(maxlen=max_events)
        self._rx_times: collections.deque[float] = collections.deque()
        self._snap = MonitorSnapshot()
        self._last_rx = -np.inf
        self._active_since = float("nan")
        self._last_active = -1
        self._step = 1 << 62

    def _new_run(self) -> None:
        """Forget the previous run's statistics (lock held): the runtime restarted (ticks went back)."""
        old = self._snap
        self._snap = MonitorSnapshot(alive=old.alive, connected=old.connected, meta=old.meta)
        self._totals.fill(np.nan)
        self._n_totals = 0
        self._counts[:] = 0
        self._events.clear()
        self._faults.clear()
        self._last_active = -1
        self._step = 1 << 62

    def set_link(self, *, connected: bool | None = None, alive: bool | None = None) -> None:
        with self._lock:
            if connected is not None:
                self._snap.connected = connected
            if alive is not None:
                self._snap.alive = alive

    def set_meta(self, meta: dict[str, Any]) -> None:
        with self._lock:
            self._snap.meta = meta

    def add_ticks(self, batch: np.ndarray) -> None:
        """Fold a batch of decoded tick records (oldest first) into the model."""
        now = self.clock()
        totals = batch["stage_us"][:, _TOTAL].astype(np.float64)
        with self._lock:
            if self._snap.tick >= 0 and int(batch["tick"][0]) < self._snap.tick:
                self._new_run()
            s = self._snap
            ticks = batch["tick"].astype(np.int64)
            steps = np.diff(np.concatenate(([s.tick], ticks)) if s.tick >= 0 else ticks)
            steps = steps[steps > 0]
            if len(steps):
                self._step = min(self._step, int(steps.min()))
                s.ticks_missing += int((steps // self._step - 1).sum())
            for rec in batch:
                if int(rec["active"]) != self._last_active:
                    self._last_active = int(rec["active"])
                    self._active_since = float(rec["t"])
            last = batch[-1]
            w = len(self._totals)
            idx = (self._n_totals + np.arange(len(totals))) % w
            self._totals[idx] = totals
            self._n_totals += len(totals)
            self._counts += np.histogram(totals, bins=LATENCY_EDGES_US)[0]
            self._rx_times.extend([now] * len(batch))
            while self._rx_times and self._rx_times[0] < now - 1.0:
                self._rx_times.popleft()
            self._last_rx = now
            s.ticks_received += len(batch)
            s.t = float(last["t"])
            s.tick = int(last["tick"])
            s.mode = MODES[int(last["mode"])]
            s.active = SLOTS[int(last["active"])]
            s.dwell_s = s.t - self._active_since
            s.omega = float(last["omega"])
            s.signals = tuple(float(v) for v in last["signals"])  # type: ignore[assignment]
            s.overruns = int(last["overruns"])
            s.fault = int(last["fault"])
            s.fault_name = fault_name(s.fault, s.meta)
            s.stage_us = {name: float(v) for name, v in zip(STAGES, last["stage_us"], strict=True)}

    def set_history(self, events: list[dict[str, Any]]) -> None:
        """Events the runtime had before this client connected (older than any received live)."""
        with self._lock:
            live = list(self._events)
            self._events.clear()
            self._faults.clear()
        for e in [*(e for e in events if e not in live), *live]:
            self.add_event(e)

    def add_event(self, event: dict[str, Any]) -> None:
        """Fold one event in (``run_start`` carries the run metadata)."""
        with self._lock:
            if event.get("kind") == "decision":
                self._snap.decision = event
                return
            if event.get("kind") == "run_start" and isinstance(event.get("meta"), dict):
                self._snap.meta = event["meta"]
            self._events.append(event)
            if event.get("kind") == "fault":
                self._faults.append(event)

    def snapshot(self) -> MonitorSnapshot:
        """A consistent copy for rendering."""
        now = self.clock()
        with self._lock:
            s = self._snap
            valid = self._totals[~np.isnan(self._totals)]
            out = MonitorSnapshot(**{**s.__dict__})
            out.last_tick_age_s = now - self._last_rx
            out.rx_rate_hz = float(sum(1 for r in self._rx_times if r >= now - 1.0))
            out.latency_counts = tuple(int(c) for c in self._counts)
            if len(valid):
                out.latency_p50_us, out.latency_p99_us = (float(v) for v in np.percentile(valid, [50, 99]))
                out.latency_max_us = float(valid.max())
            out.events = list(self._events)
            out.faults = list(self._faults)
            out.stage_us = dict(s.stage_us)
        return out


class TelemetryClient:
    """Connects to one runtime as a zenoh client and feeds a :class:`MonitorModel`.

    A background thread (re)opens the session until the runtime is reachable and fetches the tick dtype
    and run metadata whenever the runtime's liveliness token appears, so the client may start first.

    Args:
        robot: Robot name (keys under ``bat/<robot>/``).
        endpoint: Runtime endpoint (default loopback ``tcp/127.0.0.1:7450``).
        config_file: JSON5 client config for a networked, authenticated link (overrides ``endpoint``).
        model: Model to feed (a new one by default).
        retry_s: Reconnect / re-query period (s).
        secret_file: The runtime's per-run secret file; None = the one for ``endpoint``
            (:func:`~bat_deploy.io.telemetry.config.secret_path`) when connecting without a config file.
            Read again for every command (the runtime writes a new one per run).
        ticks: Subscribe to the tick stream (False for one-shot tools such as ``bat-deploy send``, which
            need only events).
    """

    def __init__(self, robot: str = "g1", endpoint: str = LOOPBACK_ENDPOINT, config_file: Path | None = None,
                 model: MonitorModel | None = None, retry_s: float = 0.5, secret_file: Path | None = None,
                 ticks: bool = True) -> None:
        self.keys = RobotKeys(robot)
        self.secret_file = secret_file or (secret_path(endpoint, robot) if config_file is None else None)
        self._ticks = ticks
        self.model = model or MonitorModel()
        self._zcfg_args = (endpoint, config_file)
        client_session_config(*self._zcfg_args)  # validate now (ConfigError); rebuilt per open attempt
        self._retry_s = retry_s
        self._session: zenoh.Session | None = None
        self._dtype: np.dtype | None = None
        self._need_info = threading.Event()
        self._stop = threading.Event()
        self._handles: list[Any] = []
        self.last_error = ""
        self.connected = threading.Event()
        self._thread = threading.Thread(target=self._run, name="telemetry-client", daemon=True)

    def start(self) -> TelemetryClient:
        self._thread.start()
        return self

    def wait_connected(self, timeout_s: float) -> bool:
        """Block until the session is open and the tick dtype is known (tests, scripts)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self._session is not None and self._dtype is not None:
                return True
            time.sleep(0.01)
        return False

    # --- background thread ---------------------------------------------------------------------------
    def _open(self) -> None:
        try:
            session = zenoh.open(client_session_config(*self._zcfg_args))
        except zenoh.ZError as e:
            self.last_error = str(e).split(" at ")[0]
            return
        k = self.keys
        self._handles = [
            *([session.declare_subscriber(k.tick, self._on_tick)] if self._ticks else []),
            session.declare_subscriber(k.decision, self._on_event),
            session.declare_subscriber(k.event, self._on_event),
            session.liveliness().declare_subscriber(k.alive, self._on_alive, history=True),
        ]
        self._session = session
        self.model.set_link(connected=True)
        self._need_info.set()

    def _fetch_info(self) -> None:
        assert self._session is not None
        got: dict[str, Any] = {}
        for reply in self._session.get(self.keys.info, timeout=1.0):
            if reply.ok is not None:
                got[str(reply.ok.key_expr).rsplit("/", 1)[-1]] = reply.ok.payload.to_string()
        if "dtype" in got:
            self._dtype = dtype_from_json(got["dtype"])
            self._need_info.clear()
            self.connected.set()
        if "meta" in got:
            self.model.set_meta(json.loads(got["meta"]))
        if "events" in got:
            self.model.set_history(json.loads(got["events"]))

    def _run(self) -> None:
        while not self._stop.is_set():
            if self._session is None:
                self._open()
            elif self._need_info.is_set():
                self._fetch_info()
            self._stop.wait(self._retry_s if self._session is None else 0.05)

    # --- zenoh callback threads ----------------------------------------------------------------------
    def _on_tick(self, sample: zenoh.Sample) -> None:
        dtype = self._dtype
        if dtype is None:
            return
        try:
            batch = decode_ticks(sample.payload.to_bytes(), dtype)
        except ValueError:
            self._need_info.set()  # the runtime restarted with another layout
            return
        if len(batch):
            self.model.add_ticks(batch)

    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            event = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(event, dict):
            self.model.add_event(event)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        alive = sample.kind == zenoh.SampleKind.PUT
        self.model.set_link(alive=alive)
        if alive:
            self._need_info.set()

    # --- commands ------------------------------------------------------------------------------------
    def send_command(self, name: str, value: Any = None) -> bool:
        """Put an operator command (see ``keys.COMMANDS``); False when not connected.

        ``value``: ``[vx, vy, yaw_rate]`` for ``cmd_vel``, a task name for ``task``, else ignored. Every
        command but ``estop`` carries the run's secret when its file is readable.
        """
        key = self.keys.command(name)
        session = self._session
        if session is None:
            return False
        secret = read_run_secret(self.secret_file) if self.secret_file is not None and name != "estop" else None
        session.put(key, wrap_payload(value, secret),
                    congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.REAL_TIME)
        return True

    def close(self) -> None:
        """Stop the background thread (it may be inside a zenoh query for up to 1 s), then undeclare and close
        the session: nothing of this client calls into zenoh afterwards."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        if self._session is not None:
            for h in self._handles:
                h.undeclare()
            self._session.close()
            self._session = None
        self.model.set_link(connected=False, alive=False)
