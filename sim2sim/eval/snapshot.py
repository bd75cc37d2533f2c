"""Save and restore the whole state of a running simulation: physics, runtime and controllers.

The sliding-horizon oracle branches the closed loop: it saves the state at tick t, runs each controller
for H ticks, and puts everything back exactly. Every stateful part says what it saves
(:class:`bat_deploy.core.snapshot.Stateful`): the runtime saves its state machine, switcher, gate, task
runner, both controllers (observation histories, previous actions, bound graph buffers) and the backend,
which saves MuJoCo's MjData bit-exactly plus the motor drivers' held command and the push in progress.
A test proves that a restored branch replays bit-identically and leaves the main trajectory unchanged.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from bat_deploy.core.snapshot import Stateful


class Snapshot:
    """The state of ``roots`` now; :meth:`restore` puts it back (any number of times).

    Args:
        roots: The runtime, plus stateful helpers it does not reference (push schedulers, rewards).
    """

    def __init__(self, roots: Iterable[Stateful]) -> None:
        self._saved: list[tuple[Stateful, Any]] = [(r, r.save_state()) for r in roots]

    def restore(self) -> None:
        """Put every root's saved state back, in place."""
        for root, saved in self._saved:
            root.load_state(saved)


__all__ = ["Snapshot"]
