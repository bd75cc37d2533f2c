"""Leaving a process that used zenoh without the abort at interpreter shutdown.

``bat-deploy send start`` sometimes printed its reply and then died with ``FATAL: exception not rethrown``
(SIGABRT). Cause: zenoh's Rust threads still release the Python objects of a closed session (subscriber
callbacks, handlers) a moment after ``close()`` returns. If that happens while CPython finalizes, the
thread asks for the GIL, CPython ends it with ``pthread_exit``, and the forced unwind runs into Rust frames
that may not be unwound: glibc aborts the process. Reproduced by ``tests/apps/test_operator_cli.py`` (about
one ``send`` in three on the 2-vCPU VM). Once every session is closed and the output flushed, a command-line
tool therefore ends with ``os._exit``: no finalization, no late callback, and the exit status it chose.
"""

from __future__ import annotations

import contextlib
import os
import sys


def exit_now(code: int) -> int:
    """End the process with ``code`` at once when zenoh was used (after flushing stdout and stderr); else
    return ``code`` for a normal exit. Call it only from a program's entry point, never from a library."""
    if "zenoh" not in sys.modules:
        return code
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)


__all__ = ["exit_now"]
