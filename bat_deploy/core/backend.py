"""The one narrow interface every robot and simulator implements.

Lifecycle (as ros2_control's hardware interface): ``connect()`` -> INACTIVE (state can be read, the robot
is never moved) -> ``activate()`` -> ACTIVE (commands are applied) -> ``close()``. The runtime loop is the
same code for every backend; only the clock differs: wall-clock deadlines on the robot, simulated time
in lockstep simulation.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from bat_deploy.core.state import RobotCommand, RobotState


@runtime_checkable
class Clock(Protocol):
    """Time source of a backend, in seconds on a monotonic timeline."""

    def now(self) -> float:
        """Current time (s)."""
        ...

    def wait_until(self, deadline_s: float) -> None:
        """Block until ``deadline_s``; in lockstep simulation this advances physics to it."""
        ...


@runtime_checkable
class RobotBackend(Protocol):
    """A robot or simulator behind the runtime loop.

    Attributes:
        name: Human-readable backend name for logs and records.
        clock: The backend's clock.
        realtime: True when the clock is wall time (the loop must never block on I/O).
        fault: Why the latest ``read`` returned False ("" after a fresh read).
        latched: Name of a latched link fault (a ``Fault`` label such as ``other_lowcmd_writer``) once the
            link itself can no longer be trusted (then every ``read`` returns False and the runtime damps at
            once, naming it); "" otherwise.
    """

    name: str
    clock: Clock
    realtime: bool
    fault: str
    latched: str

    def connect(self) -> None:
        """Open the link (DDS participant, MuJoCo model); afterwards ``read`` works. Never moves."""
        ...

    def activate(self) -> None:
        """Allow ``write`` to reach the motors."""
        ...

    def read(self, state: RobotState) -> bool:
        """Copy the newest state into ``state`` in place. Returns False when it is stale or invalid
        (no new sample within the freshness bound, bad CRC); ``state`` is then left as it was."""
        ...

    def write(self, command: RobotCommand) -> None:
        """Send the PD command (non-blocking). Ignored while inactive."""
        ...

    def close(self) -> None:
        """Release the link; a robot backend sends a final damping command first."""
        ...
