"""Operator commands over zenoh, delivered into an :class:`~bat_deploy.operators.inputs.InputSource`.

One subscriber on ``bat/<robot>/cmd/*``. Its callback runs on zenoh's threads, parses the payload and writes
the source's slots (under a lock taken only by zenoh's threads, never by the loop, which just polls).
Acceptance rules:

* ``estop`` is accepted whenever ``estop_always`` is set (default) or commands are enabled;
* every other command only when ``commands_enabled``; otherwise it is refused and counted;
* on a networked link with commands enabled the session authenticates peers and only lets them put on
  the command keys (see ``bat_deploy.io.telemetry.config``); unauthenticated peers never get a session;
* on a link that does not authenticate (loopback), every command but ``estop`` must carry the run's secret:
  payload ``{"secret": "<hex>", "value": <the command's value or null>}``;
* ``cmd_vel`` is clamped to the operator velocity limits (``CMD_VEL_LIMITS``), and the reply says so.

Replies on ``bat/<robot>/event``, at most ``max_acks_per_s`` per second so a flood cannot turn into a flood
of replies: a command refused here (unknown, not enabled, no secret, bad payload), and the accepted
``estop`` and ``cmd_vel``, are acknowledged here as ``{"kind": "command", "name", "accepted", "reason"}``.
``start``, ``run``, ``stop``, ``reset`` and ``task`` are delivered to the loop, whose verdict is the reply:
``{"kind": "request", "name", "accepted", "reason"}`` (``{"kind": "task", ...}`` for a task selection),
published by the runtime's telemetry (``bat-deploy send`` waits for it).
"""

from __future__ import annotations

import hmac
import json
import math
import threading
import time

import zenoh

from bat_deploy.io.ring import RingSink
from bat_deploy.io.telemetry.codec import to_json, unwrap_payload
from bat_deploy.io.telemetry.keys import COMMANDS
from bat_deploy.io.telemetry.link import RobotLink
from bat_deploy.operators.inputs import InputSource
from bat_deploy.operators.request import CMD_VEL_LIMITS, clamped_cmd_vel


class CommandRefusedError(ValueError):
    """A command payload that does not parse (reason in the message)."""


VERDICT_FROM_LOOP = ("start", "run", "stop", "reset", "task")
"""Commands whose reply is the loop's verdict, not the intake's acknowledgement."""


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
            ``inputs.source("zenoh", cmd_vel_timeout_s=config.cmd_vel_timeout_s, network=True)``.
        max_acks_per_s: Rate limit of acknowledgement events.
        secret: The run's secret every command but ``estop`` must carry; None = none needed (an
            authenticated link).

    Attributes:
        event_sinks: Sinks that also receive every acknowledgement (e.g. the ``McapRecorder``, so the
            record shows who commanded what); their ``on_event`` is called from zenoh's thread, which
            ``RingSink`` allows (its event queue is thread-safe).
    """

    def __init__(self, link: RobotLink, source: InputSource, max_acks_per_s: float = 20.0,
                 secret: str | None = None) -> None:
        cfg = link.config
        self.secret = secret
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

    def _accept(self, name: str, payload: bytes) -> str:
        """Deliver one command to the source; returns a note for the reply ("" when none)."""
        src = self.source
        if name == "estop":
            src.estop()
            return ""
        given, payload = unwrap_payload(payload)
        if self.secret is not None and (given is None or not hmac.compare_digest(given, self.secret)):
            raise CommandRefusedError("missing or wrong run secret: use bat-deploy send or bat-monitor as the "
                                      "runtime's user (they read it from its 0600 secret file)")
        if name == "cmd_vel":
            asked = parse_cmd_vel(payload)
            vel = clamped_cmd_vel(*asked)
            src.set_cmd_vel(*vel)
            if vel != asked:
                return (f"clamped to [{vel[0]:g}, {vel[1]:g}, {vel[2]:g}] (limits "
                        f"{', '.join(f'{v:g}' for v in CMD_VEL_LIMITS)} m/s, m/s, rad/s)")
        elif name == "task":
            src.select_task(parse_task(payload))
        else:
            src.press(name)
        return ""

    def _on_sample(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        payload = sample.payload.to_bytes()
        reason = note = ""
        with self._lock:
            if name not in COMMANDS:
                reason = f"unknown command; expected one of {', '.join(COMMANDS)}"
            elif not (self.enabled or (name == "estop" and self.estop_always)):
                reason = "operator commands are not enabled on this runtime"
            else:
                try:
                    note = self._accept(name, payload)
                except CommandRefusedError as e:
                    reason = str(e)
            if reason:
                self.refused += 1
            else:
                self.accepted += 1
            now = time.monotonic()
            ack = (now >= self._next_ack or name == "estop") and (reason or name not in VERDICT_FROM_LOOP)
            if ack:
                self._next_ack = now + self._ack_interval
        if ack:
            event = {"stamp_monotonic_s": now, "kind": "command", "name": name, "accepted": not reason,
                     "reason": reason or note}
            self._ack_pub.put(to_json(event))
            for sink in self.event_sinks:
                sink.on_event(event)

    def close(self) -> None:
        """Stop receiving (before the link closes)."""
        self._sub.undeclare()
        self._ack_pub.undeclare()
