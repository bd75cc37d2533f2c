"""CycloneDDS configuration for one chosen network interface.

The robot's DDS traffic must go out of exactly one NIC (the one wired to the G1, 192.168.123.x) and never
leak onto other LANs, so the interface is always named explicitly. On ``lo`` (the simulator, tests)
multicast is switched off and discovery goes unicast to 127.0.0.1: cyclonedds 11 would otherwise assume
multicast works on loopback and discovery would fail against 0.10 peers (the robot's stack, Unitree's
SDK). On a real NIC multicast stays at its default, as on the robot.

``port_base`` moves every DDS port (default 7400): two test runs on the same machine and domain with
different bases never see each other. The same XML works for cyclonedds-python 11 and for Unitree's C++
SDK (Cyclone 0.10), so a test peer gets exactly our configuration.
"""

from __future__ import annotations

import os
import re
from xml.sax.saxutils import quoteattr

from bat_deploy.core.errors import ConfigError

DEFAULT_PORT_BASE = 7400
"""CycloneDDS' default port base (RTPS PB)."""
LOOPBACK = "lo"

_IFACE_NAME = re.compile(r"^[A-Za-z0-9_.:\-]{1,15}$")


def private_port_base() -> int:
    """A port base (20000-49950) private to this process, for loopback-only DDS that talks to itself or to
    peers it hands the base to (tests, benchmarks): two runs at once never see each other's samples."""
    return 20000 + 50 * (os.getpid() % 600)


def is_loopback(interface: str) -> bool:
    """True for the loopback interface (by name)."""
    return interface == LOOPBACK or interface.startswith("lo:") or interface == "127.0.0.1"


def check_interface(interface: str, field: str = "--interface") -> str:
    """Validate a NIC name: it must exist on this machine (``/sys/class/net``) or be ``lo``.

    Raises ConfigError naming the field and listing the interfaces present.
    """
    if not _IFACE_NAME.match(interface):
        raise ConfigError("command line", field, f"expected a network interface name, got {interface!r}")
    present = sorted(os.listdir("/sys/class/net")) if os.path.isdir("/sys/class/net") else []
    if present and interface not in present and not is_loopback(interface):
        raise ConfigError("command line", field,
                          f"no network interface {interface!r} here; expected one of: {', '.join(present)}")
    return interface


def cyclonedds_xml(interface: str, port_base: int = DEFAULT_PORT_BASE, max_participants: int = 16) -> str:
    """Inline CycloneDDS XML (``Domain Id="any"``) that binds DDS to ``interface`` only.

    Args:
        interface: NIC name, e.g. ``"eth0"``, ``"enp3s0"`` or ``"lo"``.
        port_base: First DDS port (RTPS port base PB); ports used are PB + 250 * domain + small offsets.
        max_participants: On loopback, how many participants per domain unicast discovery probes.
    """
    nic = quoteattr(interface)
    if is_loopback(interface):
        general = (f'<Interfaces><NetworkInterface name={nic} priority="default" multicast="false"/>'
                   "</Interfaces><AllowMulticast>false</AllowMulticast>")
        discovery = ('<ParticipantIndex>auto</ParticipantIndex>'
                     f"<MaxAutoParticipantIndex>{max_participants}</MaxAutoParticipantIndex>"
                     '<Peers><Peer Address="127.0.0.1"/></Peers>')
    else:
        general = (f'<Interfaces><NetworkInterface name={nic} priority="default" multicast="default"/>'
                   "</Interfaces>")
        discovery = ""
    if port_base != DEFAULT_PORT_BASE:
        discovery += f"<Ports><Base>{int(port_base)}</Base></Ports>"
    return ('<?xml version="1.0" encoding="UTF-8" ?>'
            '<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any">'
            f"<General>{general}</General>"
            + (f"<Discovery>{discovery}</Discovery>" if discovery else "")
            + "</Domain></CycloneDDS>")
