"""Run one controller's inference on its own thread, beside the loop's thread.

Why: the two graphs of the default pair hold 0.9 MB and 2.8 MB of float32 weights. Run one after the
other on one core, each evicts the other (and MuJoCo's data) from that core's 2 MB L2: measured here, each
graph takes ~23 us alone in a tight loop but ~90-115 us inside the loop. On its own thread (the OS keeps
it on another core while one is free) the tracker's weights stay in that core's cache and both graphs run
at the same time; ONNX Runtime releases the GIL while a graph runs.

Hand-off without allocation: two raw locks used as binary semaphores (``threading.Event`` allocates a
lock per wait). The results are bit-identical to running inline: the same graph, the same inputs, the
same single intra-op thread.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class InferenceWorker:
    """A daemon thread that runs ``fn`` once per :meth:`submit`.

    Args:
        fn: The work (e.g. ``controller.infer``); it must only touch buffers the caller leaves alone
            between :meth:`submit` and :meth:`wait`.
        name: Thread name.

    Attributes:
        busy_us: Duration of the last run of ``fn`` on the worker (us).
        error: The exception ``fn`` raised, if any (the worker stops then).
    """

    def __init__(self, fn: Callable[[], None], name: str = "inference") -> None:
        self._fn = fn
        self._go = threading.Lock()
        self._done = threading.Lock()
        self._go.acquire()
        self._done.acquire()
        self._stop = False
        self._pending = False
        self.busy_us = 0.0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        perf = time.perf_counter_ns
        while True:
            self._go.acquire()
            if self._stop:
                return
            t0 = perf()
            try:
                self._fn()
            except BaseException as exc:  # reported to the loop by wait(); the worker ends
                self.error = exc
                self._done.release()
                return
            self.busy_us = (perf() - t0) * 1e-3
            self._done.release()

    def submit(self) -> None:
        """Start one run of ``fn`` on the worker (returns at once)."""
        self._pending = True
        self._go.release()

    def wait(self, timeout_s: float) -> bool:
        """Wait for the submitted run; True when it finished without error within ``timeout_s``."""
        if not self._pending:
            return self.error is None
        if not self._done.acquire(timeout=timeout_s):
            return False
        self._pending = False
        return self.error is None

    @property
    def pending(self) -> bool:
        """A submitted run has not been collected by :meth:`wait` yet."""
        return self._pending

    def close(self) -> None:
        """Stop the thread after any run in progress. Idempotent."""
        if self._stop:
            return
        self._stop = True
        if self._pending:
            self.wait(1.0)
        if self.error is None and not self._pending:
            self._go.release()
        self._thread.join(timeout=1.0)
