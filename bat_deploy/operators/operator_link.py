"""One object that opens the runtime's whole operator link in the right order and closes it in reverse."""

from __future__ import annotations

from bat_deploy.io.telemetry.config import TelemetryConfig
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

    Attributes:
        sink: The :class:`TelemetrySink` to add to the loop's sinks.
        commands: The :class:`ZenohCommands` intake (counters ``accepted``/``refused``).
    """

    def __init__(self, config: TelemetryConfig, num_joints: int, inputs: OperatorInputs) -> None:
        self.link = RobotLink(config)
        self._closed = False
        try:
            self.sink = TelemetrySink(self.link, num_joints)
            self.commands = ZenohCommands(self.link, inputs.source("zenoh", config.cmd_vel_timeout_s))
        except BaseException:
            self.link.close()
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
