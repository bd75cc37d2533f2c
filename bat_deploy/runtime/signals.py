"""Termination signals as an orderly way out of a run.

``systemctl stop`` sends SIGTERM, a dropped SSH session SIGHUP, Ctrl-C SIGINT. Inside
:func:`stop_on_signals` each of them raises :class:`StopSignal` in the main thread (where the loop runs),
exactly like Ctrl-C's ``KeyboardInterrupt``: the loop's way out sends damping first, records it, and the
session writes the summary and closes the record. Only the first signal raises; later ones, while that
shutdown runs, are noted and ignored, so a second ``kill`` cannot cut the damping or the summary short.
:func:`signals_deferred` holds signals back around cleanup code (they are delivered when it ends).

Exit status of a run ended by a signal: 128 + the signal number (SIGHUP 129, SIGINT 130, SIGTERM 143),
after the robot was damped.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
"""Signals that end a run in order."""


class StopSignal(BaseException):
    """A termination signal arrived (a ``BaseException`` like ``KeyboardInterrupt``: no ``except
    Exception`` swallows it).

    Attributes:
        signum: The signal number. exit_code: 128 + ``signum``.
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + self.signum
        super().__init__(f"{self.name} received")


class _Handler:
    """Raises :class:`StopSignal` for the first signal unless deferred (then when the deferral ends)."""

    def __init__(self) -> None:
        self.fired: list[int] = []
        self.raised = False
        self.deferred = 0

    def __call__(self, signum: int, _frame: object) -> None:
        self.fired.append(signum)
        self.maybe_raise()

    def maybe_raise(self) -> None:
        if self.fired and not self.raised and not self.deferred:
            self.raised = True
            raise StopSignal(self.fired[0])


_active: list[_Handler] = []


@contextlib.contextmanager
def stop_on_signals(signals: tuple[signal.Signals, ...] = STOP_SIGNALS) -> Iterator[list[int]]:
    """Within the block, the first of ``signals`` raises :class:`StopSignal`; later ones are ignored (and
    listed in the yielded list). Previous handlers are restored on exit. Outside the main thread (where
    Python cannot install handlers) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield []
        return
    handler = _Handler()
    previous = {s: signal.signal(s, handler) for s in signals}
    _active.append(handler)
    try:
        yield handler.fired
    finally:
        _active.remove(handler)
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold a :func:`stop_on_signals` signal back while the block runs (cleanup that must not be cut short:
    damping, the summary, closing the record); one that arrived meanwhile raises when the block ends
    normally. Without an active :func:`stop_on_signals` it does nothing."""
    handler = _active[-1] if _active else None
    if handler is None:
        yield
        return
    handler.deferred += 1
    try:
        yield
    finally:
        handler.deferred -= 1
    handler.maybe_raise()


__all__ = ["STOP_SIGNALS", "StopSignal", "signals_deferred", "stop_on_signals"]
