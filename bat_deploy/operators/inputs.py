"""Operator requests from every input source, merged into one request the loop polls once per tick.

Sources (zenoh commands, the runtime's own keyboard, the G1 wireless remote) each own one
:class:`InputSource` and write it from their own thread: edge commands bump a counter, velocity and task
are latest-value slots, e-stop bumps its own counter. Only that source's thread writes its slots (single
writer), the loop only reads them, so :meth:`OperatorInputs.poll` takes no lock, allocates nothing, and its
cost does not depend on how many messages arrived (a flood just overwrites the slots).

Semantics of the polled :class:`OperatorRequest`:

* ``start``/``run``/``stop``/``reset`` are True for exactly one poll after the press;
* ``estop`` is *latched*: True from the first poll after any e-stop until a ``reset`` from a local source
  (keyboard; not the network) that arrives in a later poll than the e-stop (an e-stop and a reset in the
  same poll window -> the e-stop wins, reset ignored); a network reset is passed on with ``reset_network``;
  a reset only clears this latch and never implies start or run (the state machine decides what follows);
* ``cmd_vel`` is the most recently set non-zero velocity of any source that is still fresh (each source has
  its own timeout, None = held until changed), else zero;
* ``task`` is the newly selected task name for one poll, else None.
"""

from __future__ import annotations

import os
import select
import sys
import termios
import threading
import time
import tty
from collections.abc import Callable, Sequence
from typing import ClassVar, TextIO

import numpy as np

from bat_deploy.operators.request import OperatorRequest, clamped_cmd_vel

EDGE_COMMANDS: tuple[str, ...] = ("start", "run", "stop", "reset")
"""One-shot commands; ``estop`` is separate because it latches."""


class InputSource:
    """One producer's slots. Write only from that producer's thread (or under its own lock).

    Args:
        name: Source name ("zenoh", "keyboard", "remote"), reported with e-stops.
        clock: Monotonic clock (s) used to stamp velocity commands.
        cmd_vel_timeout_s: Velocity older than this reads as zero; None = held until changed.
        network: The source is reached over the network (zenoh): its reset may not clear an e-stop.
    """

    def __init__(self, name: str, clock: Callable[[], float], cmd_vel_timeout_s: float | None,
                 network: bool = False) -> None:
        self.name = name
        self.network = network
        self.clock = clock
        self.cmd_vel_timeout_s = cmd_vel_timeout_s
        self.edge_counts = [0] * len(EDGE_COMMANDS)
        self.estop_count = 0
        self.cmd_vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.cmd_vel_stamp = -np.inf
        self.task: str | None = None
        self.task_seq = 0
        self.task_stamp = -np.inf

    def press(self, command: str) -> None:
        """Register one ``start``/``run``/``stop``/``reset`` press (``estop`` is accepted too)."""
        if command == "estop":
            self.estop()
            return
        try:
            i = EDGE_COMMANDS.index(command)
        except ValueError:
            raise ValueError(f"unknown operator command {command!r}; expected one of "
                             f"{', '.join((*EDGE_COMMANDS, 'estop'))}") from None
        self.edge_counts[i] += 1

    def estop(self) -> None:
        """Request an e-stop (latched by :class:`OperatorInputs`)."""
        self.estop_count += 1

    def set_cmd_vel(self, vx: float, vy: float, yaw_rate: float) -> None:
        """Set the velocity command (m/s, m/s, rad/s); stamped now."""
        self.cmd_vel = (float(vx), float(vy), float(yaw_rate))
        self.cmd_vel_stamp = self.clock()

    def select_task(self, name: str) -> None:
        """Select a task by name (the runtime validates the name)."""
        self.task = name
        self.task_stamp = self.clock()
        self.task_seq += 1


class OperatorInputs:
    """Merges all :class:`InputSource` objects into one :class:`OperatorRequest` per tick.

    Create sources at start-up with :meth:`source`; the loop calls :meth:`poll` once per tick.

    Args:
        clock: Monotonic clock (s); the runtime passes its own so lockstep sims stay deterministic.
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._sources: list[InputSource] = []
        self._seen_edges: list[list[int]] = []
        self._seen_estop: list[int] = []
        self._seen_task: list[int] = []
        self._latched = False
        self._request = OperatorRequest()

    def source(self, name: str, cmd_vel_timeout_s: float | None = 0.5, network: bool = False) -> InputSource:
        """Register a new source (start-up only, not while the loop polls); ``network``: see
        :class:`InputSource`."""
        if any(s.name == name for s in self._sources):
            raise ValueError(f"operator input source {name!r} already registered")
        src = InputSource(name, self.clock, cmd_vel_timeout_s, network)
        self._sources.append(src)
        self._seen_edges.append(list(src.edge_counts))
        self._seen_estop.append(src.estop_count)
        self._seen_task.append(src.task_seq)
        return src

    @property
    def estop_latched(self) -> bool:
        """True while an e-stop is latched."""
        return self._latched

    @property
    def request(self) -> OperatorRequest:
        """The request filled by the latest :meth:`poll` (e.g. to read ``cmd_vel``)."""
        return self._request

    def poll(self, state: object = None, mode: int = 0, t: float = 0.0,
             out: OperatorRequest | None = None) -> OperatorRequest:
        """Merge every source into the request and return it (the same object each call, valid until
        the next call). Non-blocking, lock-free, O(number of sources).

        The optional arguments make this an ``OperatorSource`` of ``bat_deploy.runtime.loop``: when ``out``
        (an object with boolean ``start``/``run``/``stop``/``estop``/``reset``) is given, this tick's
        requests are OR-ed into it (and a fresh velocity or a task selection copied over); ``state``,
        ``mode`` and ``t`` are not needed and ignored.
        """
        req = self._request
        req.start = req.run = req.stop = req.reset = req.estop_new = False
        req.task = None
        now = self.clock()
        best_stamp = -np.inf
        best_vel = (0.0, 0.0, 0.0)
        task_stamp = -np.inf
        reset = local_reset = False
        for i, src in enumerate(self._sources):
            n = src.estop_count
            if n != self._seen_estop[i]:
                self._seen_estop[i] = n
                req.estop_new = True
                req.estop_source = src.name
            seen = self._seen_edges[i]
            counts = src.edge_counts
            if counts[0] != seen[0]:
                req.start = True
            if counts[1] != seen[1]:
                req.run = True
            if counts[2] != seen[2]:
                req.stop = True
            if counts[3] != seen[3]:
                reset = True
                local_reset |= not src.network
            seen[:] = counts
            vel, stamp, timeout = src.cmd_vel, src.cmd_vel_stamp, src.cmd_vel_timeout_s
            fresh = timeout is None or now - stamp <= timeout
            if (vel[0] or vel[1] or vel[2]) and stamp > best_stamp and fresh:
                best_stamp, best_vel = stamp, vel
            if src.task_seq != self._seen_task[i]:
                self._seen_task[i] = src.task_seq
                if src.task_stamp > task_stamp:
                    task_stamp, req.task = src.task_stamp, src.task
        if req.estop_new:
            self._latched = True
        elif reset:
            if local_reset:  # an e-stop is cleared at the robot only, never over the network
                self._latched = False
            req.reset = True
        req.reset_network = reset and not local_reset
        req.estop = self._latched
        req.cmd_vel[0], req.cmd_vel[1], req.cmd_vel[2] = best_vel
        req.cmd_vel_active = bool(best_vel[0] or best_vel[1] or best_vel[2])
        if out is not None:
            out.start |= req.start
            out.run |= req.run
            out.stop |= req.stop
            out.estop |= req.estop
            if req.estop and not out.estop_source:
                out.estop_source = req.estop_source
            if req.reset:
                out.reset_network = req.reset_network and (out.reset_network or not out.reset)
                out.reset = True
            if req.cmd_vel_active and not out.cmd_vel_active:  # a source polled earlier (the remote) wins
                out.cmd_vel[:] = req.cmd_vel
                out.cmd_vel_active = True
            if req.task is not None:
                out.task = req.task
        return req

    def close(self) -> None:
        """Nothing to release: the sources that feed it close themselves."""


# --- terminal keyboard ---------------------------------------------------------------------------------

_ESCAPES = {"\x1b[A": "up", "\x1b[B": "down", "\x1b[C": "right", "\x1b[D": "left"}


def parse_keys(text: str) -> list[str]:
    """Split raw terminal input into key names: single characters, or up/down/left/right for arrows."""
    keys: list[str] = []
    i = 0
    while i < len(text):
        seq = text[i:i + 3]
        if seq in _ESCAPES:
            keys.append(_ESCAPES[seq])
            i += 3
        else:
            keys.append(text[i])
            i += 1
    return keys


class TerminalKeys:
    """Reads single key presses from a terminal on a daemon thread and hands them to ``on_key``.

    The terminal is put into cbreak mode (no echo, no line buffering, output untouched) while running and
    restored by :meth:`close`. Does nothing when the stream is not a TTY (e.g. under a service manager):
    then :meth:`start` returns False and no keyboard input exists.

    Args:
        on_key: Called on the reader thread with each key name (see :func:`parse_keys`).
        stream: Input stream (default ``sys.stdin``).
    """

    def __init__(self, on_key: Callable[[str], None], stream: TextIO | None = None) -> None:
        self.on_key = on_key
        self.stream = stream if stream is not None else sys.stdin
        self._fd = -1
        self._saved: list | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> bool:
        """Start reading; False (and nothing started) when the stream is not a TTY."""
        try:
            fd = self.stream.fileno()
        except (AttributeError, OSError, ValueError):
            return False
        if not os.isatty(fd):
            return False
        self._fd = fd
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._run, name="terminal-keys", daemon=True)
        self._thread.start()
        return True

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.1)
            if not ready:
                continue
            try:
                data = os.read(self._fd, 64)
            except OSError:
                return
            if not data:
                return
            for key in parse_keys(data.decode(errors="replace")):
                self.on_key(key)

    def close(self) -> None:
        """Stop the reader and restore the terminal mode."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._saved is not None:
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)
            self._saved = None


KEYBOARD_HELP = ("s start  a run  d damp/stop  space|e E-STOP  r reset  "
                 "arrows: vx +-0.1 m/s, yaw +-0.2 rad/s  x zero velocity  1-9 task")


class KeyboardControl:
    """Maps runtime-terminal keys onto an :class:`InputSource` (see :data:`KEYBOARD_HELP`).

    Args:
        source: The keyboard's source (``inputs.source("keyboard", cmd_vel_timeout_s=None)``: a keyboard
            velocity is held until changed).
        tasks: Task names selectable with the digit keys 1..9, in order.
        vx_step: Forward velocity step per arrow press (m/s).
        yaw_step: Yaw-rate step per arrow press (rad/s).
    """

    _EDGES: ClassVar[dict[str, str]] = {"s": "start", "a": "run", "d": "stop", "r": "reset",
                                         " ": "estop", "e": "estop"}

    def __init__(self, source: InputSource, tasks: Sequence[str] = (), vx_step: float = 0.1,
                 yaw_step: float = 0.2) -> None:
        self.source = source
        self.tasks = tuple(tasks)
        self.vx_step = vx_step
        self.yaw_step = yaw_step
        self._terminal = TerminalKeys(self.handle_key)

    def handle_key(self, key: str) -> None:
        """Apply one key (called on the terminal thread; also usable directly)."""
        src = self.source
        if key in self._EDGES:
            src.press(self._EDGES[key])
            return
        vx, vy, wz = src.cmd_vel
        if key in ("up", "down"):  # steps stop at the operator velocity limits
            src.set_cmd_vel(*clamped_cmd_vel(round(vx + (self.vx_step if key == "up" else -self.vx_step), 6), vy, wz))
        elif key in ("left", "right"):
            wz = round(wz + (self.yaw_step if key == "left" else -self.yaw_step), 6)
            src.set_cmd_vel(*clamped_cmd_vel(vx, vy, wz))
        elif key == "x":
            src.set_cmd_vel(0.0, 0.0, 0.0)
        elif key.isdigit() and 1 <= int(key) <= len(self.tasks):
            src.select_task(self.tasks[int(key) - 1])

    def start(self) -> bool:
        """Start reading the runtime's terminal; False when stdin is not a TTY (no keyboard control)."""
        return self._terminal.start()

    def close(self) -> None:
        """Stop reading and restore the terminal."""
        self._terminal.close()
