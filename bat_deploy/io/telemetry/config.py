"""Telemetry/command settings and the zenoh session configs built from them.

Default (no file): the runtime's session is a zenoh *peer* that listens on ``tcp/127.0.0.1:7450`` only,
connects nowhere, and has multicast scouting, gossip and the admin space off, so nothing is visible
from the LAN. ``bat-monitor`` on the same machine connects as a *client* to that endpoint.

Robot <-> laptop: pass a JSON5 zenoh config file (``docs/zenoh/robot_lan.json5`` is a commented
example) that listens on the address of one explicitly chosen interface. The file is validated here:

* ``listen.endpoints`` must be an explicit list of IP addresses (parsed with :mod:`ipaddress`), none of them
  unspecified (``0.0.0.0``, ``[::]``, and their spellings ``0``, ``[::0]``); a non-loopback address only on
  an authenticated session;
* ``scouting.multicast.enabled`` must not be true (it is forced off when unset), gossip likewise;
* with operator commands enabled on any non-loopback endpoint, the session must authenticate its peers
  (``transport.auth.usrpwd.dictionary_file``, or TLS endpoints with ``transport.link.tls.enable_mtls``);
* with commands enabled on an authenticated session, unless the file brings its own ``access_control``,
  an ACL is inserted that denies everything except telemetry reads and ``put`` on ``bat/<robot>/cmd/*``.

Every robot-side session also gets ingress downsampling on each command key (``max_command_rate_hz``), so
a command flood is dropped inside zenoh, before it can compete with the loop for the GIL.

Per-run secret: on a link that does not authenticate its peers (the loopback default), operator commands
other than the e-stop must carry the run's secret (:func:`create_run_secret`): a random token the runtime
writes, readable by its user only (0600), to :func:`secret_path` of its endpoint, where ``bat-deploy send``
and ``bat-monitor`` read it. Any other local process cannot start or walk the robot; telemetry stays
readable, and the e-stop needs no secret (it can only stop the robot).
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from bat_deploy.core.errors import ConfigError
from bat_deploy.io.telemetry.keys import COMMANDS, RobotKeys

LOOPBACK_ENDPOINT = "tcp/127.0.0.1:7450"
"""Default listen endpoint of the runtime and default connect endpoint of ``bat-monitor``."""

_QUIET = {"scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
          "adminspace": {"enabled": False}}


@dataclass(frozen=True)
class TelemetryConfig:
    """Operator-link settings of the runtime.

    Attributes:
        robot: Robot name; every key lives under ``bat/<robot>/``.
        zenoh_config: JSON5 zenoh config file for a networked link; None = loopback only.
        endpoint: Listen endpoint when ``zenoh_config`` is None; must be a loopback address.
        tick_decimation: Publish every n-th tick (1 = every tick, 50 Hz at the default rate).
        publish_period_s: Drain/publish period of the telemetry thread (s).
        commands_enabled: Accept start/run/stop/reset/cmd_vel/task over zenoh.
        estop_always: Accept the e-stop command even when ``commands_enabled`` is False (an e-stop can
            only stop the robot); on an authenticated link it still needs authentication.
        cmd_vel_timeout_s: A zenoh velocity command older than this (s) reads as zero.
        max_command_rate_hz: Per command key, zenoh drops incoming messages faster than this before they
            reach Python (a flood costs the loop nothing; the first of a burst, e.g. an e-stop, passes).
    """

    robot: str = "g1"
    zenoh_config: Path | None = None
    endpoint: str = LOOPBACK_ENDPOINT
    tick_decimation: int = 1
    publish_period_s: float = 0.02
    commands_enabled: bool = False
    estop_always: bool = True
    cmd_vel_timeout_s: float = 0.5
    max_command_rate_hz: float = 100.0

    def __post_init__(self) -> None:
        src = self.zenoh_config or "telemetry config"
        try:
            RobotKeys(self.robot)
        except ValueError as e:
            raise ConfigError(src, "robot", str(e)) from None
        if not isinstance(self.tick_decimation, int) or self.tick_decimation < 1:
            raise ConfigError(src, "tick_decimation",
                              f"expected an integer >= 1, got {self.tick_decimation!r}")
        if not self.publish_period_s > 0:
            raise ConfigError(src, "publish_period_s", f"expected > 0 s, got {self.publish_period_s!r}")
        if not self.max_command_rate_hz > 0:
            raise ConfigError(src, "max_command_rate_hz", f"expected > 0 Hz, got {self.max_command_rate_hz!r}")
        if not self.cmd_vel_timeout_s > 0:
            raise ConfigError(src, "cmd_vel_timeout_s", f"expected > 0 s, got {self.cmd_vel_timeout_s!r}")
        if self.zenoh_config is None and not is_loopback_endpoint(self.endpoint):
            raise ConfigError(src, "endpoint", f"expected a loopback endpoint such as {LOOPBACK_ENDPOINT}, "
                              f"got {self.endpoint!r}; use a zenoh config file for a network link")

    @property
    def keys(self) -> RobotKeys:
        return RobotKeys(self.robot)


@dataclass(frozen=True)
class LinkInfo:
    """What the validated robot-side session exposes.

    Attributes:
        networked: Some listen/connect endpoint is not a loopback address.
        authenticated: Peers must authenticate (usrpwd dictionary or mutual TLS).
        endpoints: Listen endpoints.
    """

    networked: bool
    authenticated: bool
    endpoints: tuple[str, ...]


def endpoint_host(endpoint: str) -> str:
    """The host part of a zenoh endpoint ``<proto>/<host>:<port>[?config][#metadata]`` (IPv6 without its
    brackets); "" for a unix socket."""
    proto, _, addr = endpoint.partition("/")
    if proto.startswith("unixsock"):
        return ""
    addr = addr.split("#", 1)[0].split("?", 1)[0]
    host = addr.rsplit(":", 1)[0] if not addr.startswith("[") else addr[1:addr.find("]")]
    return host.strip("[]")


def endpoint_address(endpoint: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    """The endpoint's IP address (``localhost`` reads as 127.0.0.1); None for a unix socket. Raises
    ValueError for a host that is not a plain IP address (a hostname, ``0``, ``0.0.0.00``)."""
    proto = endpoint.partition("/")[0]
    if proto.startswith("unixsock"):
        return None
    host = endpoint_host(endpoint)
    if host == "localhost":
        return ipaddress.ip_address("127.0.0.1")
    return ipaddress.ip_address(host)


def is_loopback_endpoint(endpoint: str) -> bool:
    """True for a unix socket or an endpoint on a loopback IP address (``127.0.0.0/8``, ``::1``,
    ``localhost``); False for anything else, including unparsable or unspecified hosts."""
    try:
        addr = endpoint_address(endpoint)
    except ValueError:
        return False
    return addr is None or addr.is_loopback


def secret_path(endpoint: str, robot: str = "g1") -> Path:
    """Where the runtime listening on ``endpoint`` keeps its per-run secret: a file in
    ``$XDG_RUNTIME_DIR/bat-deploy`` (else ``~/.cache/bat-deploy``), one per robot name and endpoint."""
    base = os.environ.get("XDG_RUNTIME_DIR") or str(Path.home() / ".cache")
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{robot}-{endpoint}")
    return Path(base) / "bat-deploy" / f"commands-{name}.secret"


def create_run_secret(path: Path) -> str:
    """A fresh random secret for this run, written to ``path`` with permissions 0600 (its folder 0700),
    replacing an older one. Returns the secret."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    secret = secrets.token_hex(16)
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secret + "\n")
    return secret


def read_run_secret(path: Path) -> str | None:
    """The secret in ``path``, or None when there is none (the runtime is not running, or authenticates
    by other means)."""
    try:
        return path.read_text().strip() or None
    except OSError:
        return None


def _json(cfg: zenoh.Config, key: str) -> Any:
    return json.loads(cfg.get_json(key))


def command_acl(keys: RobotKeys) -> dict[str, Any]:
    """Access control that lets remote peers read telemetry and put only on the command keys."""
    tel = [f"{keys.prefix}/**"]
    return {
        "enabled": True, "default_permission": "deny",
        "rules": [
            {"id": "commands_in", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
             "key_exprs": [keys.commands]},
            {"id": "telemetry_reads_in", "flows": ["ingress"], "permission": "allow", "key_exprs": tel,
             "messages": ["declare_subscriber", "query", "declare_liveliness_subscriber",
                          "liveliness_query"]},
            {"id": "telemetry_out", "flows": ["egress"], "permission": "allow", "key_exprs": tel,
             "messages": ["put", "reply", "declare_subscriber", "declare_queryable", "liveliness_token"]},
        ],
        "subjects": [{"id": "any_authenticated_peer"}],
        "policies": [{"rules": ["commands_in", "telemetry_reads_in", "telemetry_out"],
                      "subjects": ["any_authenticated_peer"]}],
    }


def _limit_command_rate(cfg: zenoh.Config, tc: TelemetryConfig) -> None:
    """Append ingress downsampling rules, one per command key, at ``tc.max_command_rate_hz``."""
    existing = _json(cfg, "downsampling") or []
    rules = [{"key_expr": tc.keys.command(name), "freq": tc.max_command_rate_hz} for name in COMMANDS]
    ours = {"id": "bat_command_rate", "flows": ["ingress"], "messages": ["put"], "rules": rules}
    cfg.insert_json5("downsampling", json.dumps([*existing, ours]))


def _load(path: Path) -> zenoh.Config:
    if not path.is_file():
        raise ConfigError(path, "", "zenoh config file not found")
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as e:
        raise ConfigError(path, "", f"not a valid zenoh JSON5 config: {e}") from None


def _quiet_scouting(cfg: zenoh.Config, src: Path) -> None:
    """Force multicast scouting and gossip off when unset; refuse a file that turns them on."""
    for key in ("scouting/multicast/enabled", "scouting/gossip/enabled"):
        value = _json(cfg, key)
        if value is True:
            raise ConfigError(src, key.replace("/", "."), "expected false (the robot must not scout the LAN)")
        if value is None:
            cfg.insert_json5(key, "false")


def _check_listen(ep: str, authenticated: bool, src: Path, field: str) -> None:
    """A listen endpoint must name one IP address: never an unspecified one (it listens on every
    interface), and a non-loopback one only on an authenticated session."""
    try:
        addr = endpoint_address(ep)
    except ValueError:
        raise ConfigError(src, field, f"expected an IP address of one chosen interface (e.g. "
                          f"tcp/192.168.123.164:7450), got {ep!r}") from None
    if addr is None:
        return
    if addr.is_unspecified:
        raise ConfigError(src, field, f"expected the address of one chosen interface, got {ep!r}, which "
                          "listens on every interface")
    if not addr.is_loopback and not authenticated:
        raise ConfigError(src, field, f"{ep!r} is not a loopback address: a network listener needs "
                          "authentication (transport.auth.usrpwd.dictionary_file, or tls/ endpoints with "
                          "transport.link.tls.enable_mtls)")


def robot_session_config(tc: TelemetryConfig) -> tuple[zenoh.Config, LinkInfo]:
    """Build and validate the runtime's zenoh config (see module docstring for the rules)."""
    if tc.zenoh_config is None:
        body = dict(_QUIET, mode="peer", listen={"endpoints": [tc.endpoint]}, connect={"endpoints": []})
        cfg = zenoh.Config.from_json5(json.dumps(body))
        _limit_command_rate(cfg, tc)
        return cfg, LinkInfo(False, False, (tc.endpoint,))
    src = Path(tc.zenoh_config)
    cfg = _load(src)
    listen = _json(cfg, "listen/endpoints")
    if not isinstance(listen, list):
        raise ConfigError(src, "listen.endpoints", "expected an explicit list of endpoints on one chosen "
                          "interface, e.g. [\"tcp/192.168.123.164:7450\"] (zenoh's default listens on all)")
    connect = _json(cfg, "connect/endpoints")
    connect = connect if isinstance(connect, list) else []
    _quiet_scouting(cfg, src)
    networked = not all(is_loopback_endpoint(str(ep)) for ep in [*listen, *connect])
    usrpwd = _json(cfg, "transport/auth/usrpwd") or {}
    tls = _json(cfg, "transport/link/tls") or {}
    mtls = bool(tls.get("enable_mtls")) and all(str(ep).startswith(("tls/", "quic/")) for ep in listen)
    if usrpwd.get("dictionary_file") and not Path(usrpwd["dictionary_file"]).is_file():
        raise ConfigError(src, "transport.auth.usrpwd.dictionary_file",
                          f"file {usrpwd['dictionary_file']!r} not found (expected 'user:password' lines)")
    authenticated = bool(usrpwd.get("dictionary_file")) or mtls
    for i, ep in enumerate(listen):
        _check_listen(str(ep), authenticated, src, f"listen.endpoints[{i}]")
    if networked and tc.commands_enabled and not authenticated:
        raise ConfigError(src, "transport.auth.usrpwd.dictionary_file",
                          "operator commands on a network endpoint need authentication: expected a "
                          "usrpwd dictionary file, or tls/ endpoints with transport.link.tls.enable_mtls")
    if tc.commands_enabled and authenticated and not (_json(cfg, "access_control") or {}).get("enabled"):
        cfg.insert_json5("access_control", json.dumps(command_acl(tc.keys)))
    _limit_command_rate(cfg, tc)
    return cfg, LinkInfo(networked, authenticated, tuple(listen))


def client_session_config(endpoint: str = LOOPBACK_ENDPOINT, config_file: Path | None = None) -> zenoh.Config:
    """Zenoh config of an operator tool (``bat-monitor``): a client of the runtime, scouting off.

    Args:
        endpoint: Runtime endpoint to connect to, used when ``config_file`` is None.
        config_file: JSON5 client config (e.g. with ``transport.auth.usrpwd.user``/``password``).
    """
    if config_file is None:
        body = dict(_QUIET, mode="client", connect={"endpoints": [endpoint], "timeout_ms": 2000})
        return zenoh.Config.from_json5(json.dumps(body))
    src = Path(config_file)
    cfg = _load(src)
    _quiet_scouting(cfg, src)
    return cfg


def free_loopback_endpoint() -> str:
    """A ``tcp/127.0.0.1:<port>`` endpoint on a currently free port (benchmarks, tests, parallel demos)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"
