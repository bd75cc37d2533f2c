"""Zenoh key expressions of one robot's operator link, all under ``bat/<robot>/``.

=========================  =========  ==========================================================
key                        direction  payload
=========================  =========  ==========================================================
``bat/<r>/tick``           robot ->   raw tick records, little-endian, ``k * itemsize`` bytes
                                      (k >= 1 records of the dtype published at ``info/dtype``)
``bat/<r>/decision``       robot ->   JSON: one switch decision (``kind: "decision"``) with signals
``bat/<r>/event``          robot ->   JSON: run_start (with meta), transitions, faults, switches,
                                      command acks
``bat/<r>/alive``          robot ->   liveliness token (PUT while the runtime lives, DELETE on exit)
``bat/<r>/info/status``    query      JSON: mode, active controller, tick, fault, link counters
``bat/<r>/info/meta``      query      JSON: run metadata from ``on_start`` (bundle, task, config)
``bat/<r>/info/dtype``     query      JSON: numpy dtype description of the tick records
``bat/<r>/info/events``    query      JSON: list of the latest events (newest last)
``bat/<r>/cmd/<name>``     -> robot   operator commands, see ``COMMANDS``
=========================  =========  ==========================================================

A decision event (``RunSink.on_event`` from the loop, every switcher decision, 5 Hz) is expected as
``{"t": s, "kind": "decision", "tick": n, "omega": float|None, "signals": [pi_sw_entropy, token_kl,
option_entropy], "source": "pi_sw"|"p_phi"|<mode name>, "choice": "pi_d"|"pi_c", "active": ..., "gated": bool,
"waited_s": s, "gate": {...}}``; ``omega``/``signals`` are null for modes without learned signals (schedule,
fixed). Learned modes (``option``, ``pi_sw``, ``bat``) add ``delta``, ``raw_signals`` (nats, by name) and
``proposals`` (``{"pi_sw": slot, "p_phi": slot}``); their ``signals`` are normalised to [0, 1].
The monitor shows ``choice``, ``source`` and ``gated``, the recorder writes it to ``/bat/decisions``.
"""

from __future__ import annotations

from dataclasses import dataclass

COMMANDS: tuple[str, ...] = ("start", "run", "stop", "estop", "reset", "cmd_vel", "task")
"""Command key suffixes. ``cmd_vel`` carries JSON ``[vx, vy, yaw_rate]`` (m/s, m/s, rad/s);
``task`` carries the task name as JSON string; the others carry no payload (or ignored JSON)."""

INFO_KEYS: tuple[str, ...] = ("status", "meta", "dtype", "events")
"""Suffixes answered by the ``bat/<robot>/info/*`` queryable."""

_FORBIDDEN = set("*$?#/ ")


@dataclass(frozen=True)
class RobotKeys:
    """All key expressions of one robot.

    Args:
        robot: Robot name, one key chunk (no ``/``, ``*``, ``$``, ``?``, ``#`` or spaces).
    """

    robot: str = "g1"

    def __post_init__(self) -> None:
        if not self.robot or _FORBIDDEN & set(self.robot):
            raise ValueError(f"robot name {self.robot!r} must be one non-empty zenoh key chunk "
                             "(no '/', '*', '$', '?', '#' or spaces)")

    @property
    def prefix(self) -> str:
        """``bat/<robot>``."""
        return f"bat/{self.robot}"

    @property
    def tick(self) -> str:
        return f"{self.prefix}/tick"

    @property
    def decision(self) -> str:
        return f"{self.prefix}/decision"

    @property
    def event(self) -> str:
        return f"{self.prefix}/event"

    @property
    def alive(self) -> str:
        return f"{self.prefix}/alive"

    @property
    def info(self) -> str:
        """Wildcard of the queryable (``bat/<robot>/info/*``)."""
        return f"{self.prefix}/info/*"

    def info_key(self, what: str) -> str:
        """``bat/<robot>/info/<what>`` for ``what`` in :data:`INFO_KEYS`."""
        return f"{self.prefix}/info/{what}"

    def command(self, name: str) -> str:
        """``bat/<robot>/cmd/<name>``; ``name`` must be one of :data:`COMMANDS`."""
        if name not in COMMANDS:
            raise ValueError(f"unknown operator command {name!r}; expected one of {', '.join(COMMANDS)}")
        return f"{self.prefix}/cmd/{name}"

    @property
    def commands(self) -> str:
        """Wildcard over every command key (``bat/<robot>/cmd/*``)."""
        return f"{self.prefix}/cmd/*"
