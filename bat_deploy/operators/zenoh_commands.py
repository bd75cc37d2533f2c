"""Operator commands over zenoh, delivered into an :class:`~bat_deploy.operators.inputs.InputSource`.

One subscriber on ``bat/<robot>/cmd/*``. Its callback runs on zenoh's threads, parses the payload and writes
the source's slots (under a lock taken only by zenoh's threads, never by the loop, which just polls).
Acceptance rules:

* ``estop`` is accepted whenever ``estop_always`` is set (default) or commands are enabled;
* every other command only when ``commands_enabled``; otherwise it is refused and counted;
* on a networked link with commands enabled the session authenticates peers and only lets them put on
  the command keys (see ``bat_deploy.io.telemetry.config``); unauthenticated peers never get a session.

Each accepted or refused command is acknowledged on ``bat/<robot>/event`` as
``{"kind": "command", "name", "accepted", "reason"}``, at most ``max_acks_per_s`` per second so a flood
cannot turn into a flood of replies.
"""

from __future__ import annotations

import json
import math
import threading
import time

import zenoh

from bat_deploy.io.ring import RingSink
from bat_deploy.io.telemetry.codec import to_json
from bat_deploy.io.telemetry.keys import COMMANDS
from bat_deploy.io.telemetry.link import RobotLink
from bat_deploy.operators.inputs import InputSource


class CommandRefusedError(ValueError):
    """A command payload that does not parse (reason in the message)."""


def parse_cmd_vel(payload: bytes) -> tuple[float, float, float]:
    """``[vx, vy, yaw_rate]`` (m/s, m/s, rad/s) as JSON array or ``{"vx", "vy", "yaw_rate"}`` object."""
    try:
        doc = json.loads(payload)
        vel = (doc["vx"], doc["vy"], doc["yaw_rate"]) if isinstance(doc, dict) else tuple(doc)
        vel = tuple(float(v) for v in vel)
    except (ValueError, TypeError, KeyError) as e:
        raise CommandRefusedError(f"cmd_vel payload must be JSON [vx, vy, yaw_rate]: {e}") from None
    if len(vel) != 3 or not all(math.isfinite(v) for v in vel):
        raise CommandRefusedError(f"cmd_vel must be 3 finite numbers, got {vel!r}")
    return vel  # type: ignore[return-value]


def parse_task(payload: bytes) -> str:
    """Task name as a JSON string or plain UTF-8 text."""
    text = payload.decode("utf-8", errors="replace").strip()
    try:
        doc = json.loads(text)
        text = doc if isinstance(doc, str) else text
    except ValueError:
        pass
    if not text or len(text) > 200:
        raise CommandRefusedError("task payload must be a non-empty task name")
    return text


class ZenohCommands:
    """Receives operator commands for one robot and writes them into ``source``.

    Args:
        link: The runtime's open :class:`RobotLink` (commands enabled/e-stop policy from its config).
        source: The zenoh input source, e.g.
            ``inputs.source("zenoh", cmd_vel_timeout_s=config.cmd_vel_timeout_s)``.
        max_acks_per_s: Rate limit of acknowledgement events.

    Attributes:
        event_sinks: Sinks that also receive every acknowledgement (e.g. the ``McapRecorder``, so the
            record shows who commanded what); their ``on_event`` is called from zenoh's thread, which
            ``RingSink`` allows (its event queue is thread-safe).
    """

    def __init__(self, link: RobotLink, source: InputSource, max_acks_per_s: float = 20.0) -> None:
        cfg = link.config
        self.keys = link.keys
        self.source = source
        self.enabled = cfg.commands_enabled
        self.estop_always = cfg.estop_always
        self.accepted = 0
        self.refused = 0
        self._lock = threading.Lock()
        self.event_sinks: list[RingSink] = []
        self._ack_interval = 1.0 / max_acks_per_s
        self._next_ack = 0.0
        s = link.session
        self._ack_pub = s.declare_publisher(self.keys.event, encoding=zenoh.Encoding.APPLICATION_JSON,
                                            congestion_control=zenoh.CongestionControl.DROP)
        self._sub = s.declare_subscriber(self.keys.commands, self._on_sample)

    def _accept(self, name: str, payload: bytes) -> None:
        src = self.source
        if name == "estop":
            src.estop()
        elif name == "cmd_vel":
            src.set_cmd_vel(*parse_cmd_vel(payload))
        elif name == "task":
            src.select_task(parse_task(payload))
        else:
            src.press(name)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        payload = sample.payload.to_bytes()
        reason = ""
        with self._lock:
            if name not in COMMANDS:
                reason = f"unknown command; expected one of {', '.join(COMMANDS)}"
            elif not (self.enabled or (name == "estop" and self.estop_always)):
                reason = "operator commands are not enabled on this runtime"
            else:
                try:
                    self._accept(name, payload)
                except CommandRefusedError as e:
                    reason = str(e)
            if reason:
                self.refused += 1
            else:
                self.accepted += 1
            now = time.monotonic()
            ack = now >= self._next_ack or name == "estop"
            if ack:
                self._next_ack = now + self._ack_interval
        if ack:
            event = {"stamp_monotonic_s": now, "kind": "command", "name": name, "accepted": not reason,
                     "reason": reason}
            self._ack_pub.put(to_json(event))
            for sink in self.event_sinks:
                sink.on_event(event)

    def close(self) -> None:
        """Stop receiving (before the link closes)."""
        self._sub.undeclare()
        self._ack_pub.undeclare()
