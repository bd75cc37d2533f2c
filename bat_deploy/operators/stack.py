"""The operator side of a run started from the command line: the runtime terminal's keyboard and the zenoh
operator link (telemetry out, commands in), merged into one ``OperatorSource`` for the loop.

Same for ``--sim mujoco`` and ``--robot g1``; the G1 wireless remote is added by the robot session
(``bat_deploy.backends.dds.remote.RemoteOperator``), the scripted start by the simulation. Defaults move nothing and
open nothing to the LAN: no zenoh session unless ``--telemetry``/``--commands``; then it listens on
127.0.0.1 only unless a zenoh config file names an interface (validated, see
``bat_deploy.io.telemetry.config``). The e-stop over zenoh is honoured whenever the link is open; every other
network command needs ``--commands``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from bat_deploy.core.state import RobotState
from bat_deploy.core.tick_record import RunSink
from bat_deploy.operators.inputs import KEYBOARD_HELP, KeyboardControl, OperatorInputs
from bat_deploy.operators.request import OperatorRequest


@dataclass(frozen=True)
class OperatorOptions:
    """How operators reach the runtime.

    Attributes:
        telemetry: Open the zenoh link: telemetry, status queryable, e-stop command.
        commands: Also accept start/run/stop/reset/cmd_vel/task over zenoh (implies ``telemetry``).
        zenoh_config: JSON5 zenoh config for a networked link (None = loopback ``endpoint`` only).
        endpoint: Loopback listen endpoint when ``zenoh_config`` is None.
        tick_decimation: Publish every n-th tick.
        keyboard: Read the runtime terminal's keys when stdin is a TTY.
    """

    telemetry: bool = False
    commands: bool = False
    zenoh_config: Path | None = None
    endpoint: str | None = None
    tick_decimation: int = 1
    keyboard: bool = True


class OperatorStack:
    """Keyboard + zenoh inputs for one run, polled by the loop like any ``OperatorSource``.

    Args:
        opts: Which inputs to open.
        num_joints: Joints in the tick records (telemetry).
        task_names: Tasks selectable by the digit keys, in order.
        clock: The backend's clock (s): velocity-command timeouts count in its time.

    Attributes:
        inputs: The merged :class:`OperatorInputs`.
        link: The :class:`~bat_deploy.operators.operator_link.OperatorLink`, or None.
        keyboard: The running :class:`KeyboardControl`, or None (stdin not a TTY).
    """

    def __init__(self, opts: OperatorOptions, num_joints: int, task_names: Sequence[str] = (),
                 clock: Callable[[], float] | None = None) -> None:
        self.inputs = OperatorInputs(clock) if clock is not None else OperatorInputs()
        self.link = None
        self.keyboard: KeyboardControl | None = None
        if opts.telemetry or opts.commands:
            from bat_deploy.io.telemetry.config import LOOPBACK_ENDPOINT, TelemetryConfig
            from bat_deploy.operators.operator_link import OperatorLink

            cfg = TelemetryConfig(zenoh_config=opts.zenoh_config, endpoint=opts.endpoint or LOOPBACK_ENDPOINT,
                                  tick_decimation=opts.tick_decimation, commands_enabled=opts.commands)
            self.link = OperatorLink(cfg, num_joints, self.inputs)
        if opts.keyboard and sys.stdin.isatty():
            kb = KeyboardControl(self.inputs.source("keyboard", cmd_vel_timeout_s=None), tasks=task_names)
            if kb.start():
                self.keyboard = kb

    @property
    def sinks(self) -> list[RunSink]:
        """Sinks the loop must feed (the telemetry publisher when the link is open)."""
        return [self.link.sink] if self.link is not None else []

    def describe(self) -> str:
        """One line for the operator: what can reach this run."""
        parts = []
        if self.keyboard is not None:
            parts.append(f"keyboard: {KEYBOARD_HELP}")
        if self.link is not None:
            info = self.link.link.link_info
            what = "commands + e-stop" if self.link.link.config.commands_enabled else "e-stop only"
            secret = self.link.secret_file
            parts.append(f"zenoh on {', '.join(info.endpoints)} (telemetry, {what}"
                         f"{', authenticated' if info.authenticated else ''}"
                         f"{f'; commands carry the run secret in {secret} (0600)' if secret else ''})")
        return "; ".join(parts) or "no keyboard (stdin is not a terminal), no network link"

    def record_to(self, sink: RunSink) -> None:
        """Also hand every network command acknowledgement (accepted or refused) to ``sink`` (the run's
        recorder), so the record shows who commanded what."""
        if self.link is not None:
            self.link.commands.event_sinks.append(sink)

    def poll(self, state: RobotState, mode: int, t: float, req: OperatorRequest) -> None:
        """OR this tick's keyboard/network requests into ``req`` (non-blocking, no allocation)."""
        self.inputs.poll(state, mode, t, req)

    def close(self) -> None:
        """Restore the terminal and close the zenoh link (after the loop's sinks). Idempotent."""
        if self.keyboard is not None:
            self.keyboard.close()
            self.keyboard = None
        if self.link is not None:
            self.link.close()
