"""One object that opens the runtime's whole operator link in the right order and closes it in reverse."""

from __future__ import annotations

import contextlib
from pathlib import Path

from bat_deploy.io.telemetry.config import TelemetryConfig, create_run_secret, secret_path
from bat_deploy.io.telemetry.link import RobotLink
from bat_deploy.io.telemetry.publisher import TelemetrySink
from bat_deploy.operators.inputs import OperatorInputs
from bat_deploy.operators.zenoh_commands import ZenohCommands


class OperatorLink:
    """The zenoh session, the telemetry sink and the command intake of one runtime.

    Args:
        config: Operator-link settings.
        num_joints: Joints in the tick records.
        inputs: The runtime's operator inputs; a ``"zenoh"`` source is registered on it.
        secret_file: With commands enabled on a link that does not authenticate its peers, a fresh per-run
            secret is written here (0600) and every command but the e-stop must carry it; removed on close.
            None: :func:`~bat_deploy.io.telemetry.config.secret_path` of the first listen endpoint.

    Attributes:
        secret_file: Where this run's secret is, or None when none is required.

    Attributes:
        sink: The :class:`TelemetrySink` to add to the loop's sinks.
        commands: The :class:`ZenohCommands` intake (counters ``accepted``/``refused``).
    """

    def __init__(self, config: TelemetryConfig, num_joints: int, inputs: OperatorInputs,
                 secret_file: Path | None = None) -> None:
        self.link = RobotLink(config)
        self._closed = False
        self.secret_file: Path | None = None
        secret = None
        try:
            if config.commands_enabled and not self.link.info.authenticated:
                self.secret_file = secret_file or secret_path(self.link.info.endpoints[0], config.robot)
                secret = create_run_secret(self.secret_file)
            self.sink = TelemetrySink(self.link, num_joints)
            self.commands = ZenohCommands(self.link, inputs.source("zenoh", config.cmd_vel_timeout_s, network=True),
                                          secret=secret)
        except BaseException:
            self.link.close()
            if self.secret_file is not None:
                with contextlib.suppress(OSError):
                    self.secret_file.unlink()
            raise

    def close(self) -> None:
        """Commands first (no new requests), then the sink (final publish, token gone), then the session.
        Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.commands.close()
        self.sink.close()
        self.link.close()
        if self.secret_file is not None:
            with contextlib.suppress(OSError):
                self.secret_file.unlink()
