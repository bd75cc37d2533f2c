"""The runtime's zenoh session (one per process), shared by telemetry publishing and command intake."""

from __future__ import annotations

import zenoh

from bat_deploy.core.errors import ConfigError
from bat_deploy.io.telemetry.config import LinkInfo, TelemetryConfig, robot_session_config
from bat_deploy.io.telemetry.keys import RobotKeys


class RobotLink:
    """Opens the validated robot-side zenoh session.

    Args:
        config: Operator-link settings; the zenoh config is built and checked by
            :func:`bat_deploy.io.telemetry.config.robot_session_config`.

    Raises:
        ConfigError: Invalid config file, or the endpoint cannot be opened (e.g. port in use).
    """

    def __init__(self, config: TelemetryConfig) -> None:
        self.config = config
        self.keys = RobotKeys(config.robot)
        zcfg, self.info = robot_session_config(config)
        try:
            self.session = zenoh.open(zcfg)
        except zenoh.ZError as e:
            src = config.zenoh_config or "telemetry config"
            field = "listen.endpoints" if config.zenoh_config else "endpoint"
            where = ", ".join(self.info.endpoints)
            hint = ("; another bat-deploy on this host already listens there: pass --zenoh-endpoint "
                    "tcp/127.0.0.1:PORT with a free PORT (and the same --endpoint to bat-monitor and bat-deploy "
                    "send)" if "in use" in str(e) and not config.zenoh_config else "")
            raise ConfigError(src, field, f"cannot open the zenoh session on {where}: {e}{hint}") from None
        self._closed = False

    @property
    def link_info(self) -> LinkInfo:
        return self.info

    def close(self) -> None:
        """Close the session (after the sink and the command intake are closed). Idempotent."""
        if not self._closed:
            self._closed = True
            self.session.close()
