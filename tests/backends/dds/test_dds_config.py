"""The generated CycloneDDS XML keeps traffic on the chosen NIC; loopback runs unicast without multicast."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from bat_deploy.backends.dds.config import check_interface, cyclonedds_xml
from bat_deploy.core.errors import ConfigError

NS = {"c": "https://cdds.io/config"}


def parse(xml: str) -> ET.Element:
    return ET.fromstring(xml.split("?>", 1)[1])


def test_loopback_is_unicast_only() -> None:
    root = parse(cyclonedds_xml("lo"))
    nics = root.findall(".//c:NetworkInterface", NS)
    assert [(n.get("name"), n.get("multicast")) for n in nics] == [("lo", "false")]
    assert root.find(".//c:AllowMulticast", NS).text == "false"
    assert [p.get("Address") for p in root.findall(".//c:Peer", NS)] == ["127.0.0.1"]


def test_real_nic_is_named_and_keeps_multicast_default() -> None:
    root = parse(cyclonedds_xml("eth0"))
    nics = root.findall(".//c:NetworkInterface", NS)
    assert [(n.get("name"), n.get("multicast")) for n in nics] == [("eth0", "default")]
    assert root.find(".//c:Peer", NS) is None
    assert root.find(".//c:Domain", NS).get("Id") == "any"


def test_port_base_moves_all_ports() -> None:
    assert parse(cyclonedds_xml("lo", port_base=21000)).find(".//c:Ports/c:Base", NS).text == "21000"
    assert parse(cyclonedds_xml("lo")).find(".//c:Ports", NS) is None


def test_unknown_interface_is_a_config_error() -> None:
    assert check_interface("lo") == "lo"
    with pytest.raises(ConfigError, match=r"--interface.*expected one of"):
        check_interface("nosuchnic0")
    with pytest.raises(ConfigError, match="network interface name"):
        check_interface('eth0"/><x')
