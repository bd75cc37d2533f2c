"""Telemetry and operator commands over zenoh, end to end on loopback (127.0.0.1 only)."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from bat_deploy.apps.synthetic import SyntheticRun, run_paced
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.tick_record import new_tick_record
from bat_deploy.io.recording.mcap_recorder import McapRecorder
from bat_deploy.io.recording.reader import read_run
from bat_deploy.io.telemetry.client import TelemetryClient
from bat_deploy.io.telemetry.config import (
    TelemetryConfig,
    client_session_config,
    free_loopback_endpoint,
    robot_session_config,
)
from bat_deploy.operators.inputs import OperatorInputs
from bat_deploy.operators.operator_link import OperatorLink


def wait_until(pred: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.005)
    return pred()


def fast_forward(sink, ticks: int) -> None:
    """Feed ``ticks`` synthetic 50 Hz ticks as fast as possible (no pacing)."""
    producer, rec = SyntheticRun(), new_tick_record(29)
    sink.on_start({"task": "fast"})
    for i in range(ticks):
        for e in producer.fill(rec, i, i * 0.02):
            sink.on_event(e)
        sink.on_tick(rec)


@pytest.fixture
def endpoint() -> str:
    return free_loopback_endpoint()


@pytest.fixture
def make_link(endpoint: str) -> Iterator[Callable[..., tuple[OperatorLink, OperatorInputs]]]:
    opened: list[OperatorLink] = []

    def make(**kw: object) -> tuple[OperatorLink, OperatorInputs]:
        inputs = OperatorInputs()
        link = OperatorLink(TelemetryConfig(endpoint=endpoint, **kw), 29, inputs)  # type: ignore[arg-type]
        opened.append(link)
        return link, inputs

    yield make
    for link in opened:
        link.close()


@pytest.fixture
def client(endpoint: str) -> Iterator[TelemetryClient]:
    c = TelemetryClient(endpoint=endpoint, retry_s=0.05).start()
    yield c
    c.close()


def test_monitor_data_layer_receives_a_50hz_run(make_link, client) -> None:
    link, inputs = make_link()
    assert client.wait_connected(5.0), client.last_error
    producer = SyntheticRun(seed=1)
    run_paced([link.sink], 120, producer=producer, inputs=inputs)  # 2.4 s at 50 Hz
    assert wait_until(lambda: client.model.snapshot().tick == 119)
    s = client.model.snapshot()
    assert s.alive and s.connected
    assert s.ticks_received == 120 and s.ticks_missing == 0
    assert s.mode == "RUN"  # the producer reached RUN after 1.8 s
    assert s.active == ("pi_d", "pi_c")[producer._active]
    assert 45 <= s.rx_rate_hz <= 55 or s.last_tick_age_s < 1.0
    assert sum(s.latency_counts) == 120
    assert [e["to"] for e in s.events if e.get("kind") == "transition"] == ["RAMP", "HOLD", "RUN"]
    assert s.decision is not None and s.decision["kind"] == "decision"
    assert np.isfinite(s.omega) and all(0.0 <= v <= 1.0 for v in s.signals)
    assert s.meta["backend"] == "synthetic"

    got = client._session.get("bat/g1/info/status", timeout=2.0)
    replies = [r.ok.payload.to_string() for r in got if r.ok]
    status = json.loads(replies[0])
    assert status["tick"] == 119 and status["mode"] == "RUN" and status["ticks_dropped"] == 0
    assert status["commands_enabled"] is False and status["networked"] is False

    link.close()  # the runtime goes away -> its liveliness token disappears at the monitor
    assert wait_until(lambda: not client.model.snapshot().alive)


def test_decimation_publishes_every_nth_tick(make_link, client) -> None:
    link, _ = make_link(tick_decimation=5)
    assert client.wait_connected(5.0)
    run_paced([link.sink], 50, dt=0.004)
    assert wait_until(lambda: client.model.snapshot().tick == 45)
    s = client.model.snapshot()
    assert s.ticks_received == 10 and s.ticks_missing == 0


def test_late_monitor_gets_event_history(make_link, endpoint) -> None:
    link, _ = make_link()
    fast_forward(link.sink, 100)
    assert wait_until(lambda: link.sink.events_published >= 3)
    late = TelemetryClient(endpoint=endpoint, retry_s=0.05).start()
    try:
        assert late.wait_connected(5.0)
        assert wait_until(lambda: len(late.model.snapshot().events) >= 3)
        assert [e["to"] for e in late.model.snapshot().events if e["kind"] == "transition"][:3] == \
            ["RAMP", "HOLD", "RUN"]
    finally:
        late.close()


def test_estop_over_zenoh_is_in_the_very_next_poll_and_latched(make_link, client) -> None:
    link, inputs = make_link()  # commands NOT enabled: e-stop is still honoured
    assert client.wait_connected(5.0)
    assert not inputs.poll().estop
    assert client.send_command("estop")
    assert wait_until(lambda: link.commands.accepted == 1)
    req = inputs.poll()
    assert req.estop and req.estop_new and req.estop_source == "zenoh"
    assert inputs.poll().estop and not inputs.poll().estop_new  # latched
    client.send_command("reset")  # refused: commands are not enabled
    assert wait_until(lambda: link.commands.refused == 1)
    assert inputs.poll().estop
    keyboard = inputs.source("keyboard", cmd_vel_timeout_s=None)
    keyboard.press("reset")
    req = inputs.poll()
    assert req.reset and not req.estop and not (req.start or req.run)  # reset never restarts motion


def test_commands_refused_when_not_enabled(make_link, client, tmp_path: Path) -> None:
    link, inputs = make_link()
    recorder = McapRecorder(tmp_path / "run.mcap", 29)
    recorder.on_start({})
    link.commands.event_sinks.append(recorder)  # acks also go into the record
    assert client.wait_connected(5.0)
    for name, value in (("start", None), ("run", None), ("cmd_vel", [0.5, 0.0, 0.0]), ("task", "dance")):
        client.send_command(name, value)
    assert wait_until(lambda: link.commands.refused == 4)
    req = inputs.poll()
    assert not (req.start or req.run or req.estop) and req.task is None and not req.cmd_vel.any()
    assert wait_until(lambda: any(e.get("kind") == "command" for e in client.model.snapshot().events))
    ack = next(e for e in client.model.snapshot().events if e.get("kind") == "command")
    assert ack["accepted"] is False and "not enabled" in ack["reason"]
    recorder.close()
    recorded = [e for e in read_run(tmp_path / "run.mcap").events if e["kind"] == "command"]
    assert recorded and all(not e["accepted"] for e in recorded)


def test_enabled_commands_reach_poll(make_link, client) -> None:
    link, inputs = make_link(commands_enabled=True, cmd_vel_timeout_s=0.3)
    assert client.wait_connected(5.0)
    client.send_command("start")
    client.send_command("cmd_vel", [0.4, -0.1, 0.2])
    client.send_command("task", "dance_a")
    assert wait_until(lambda: link.commands.accepted == 3)
    time.sleep(0.02)  # the per-key rate limit (100 Hz) would drop a second cmd_vel this soon
    client.send_command("cmd_vel", "not a velocity")
    assert wait_until(lambda: link.commands.refused == 1)
    req = inputs.poll()
    assert req.start and not req.run and req.task == "dance_a"
    np.testing.assert_allclose(req.cmd_vel, [0.4, -0.1, 0.2])
    req = inputs.poll()
    assert not req.start and req.task is None  # edges last one poll
    assert wait_until(lambda: not inputs.poll().cmd_vel.any(), timeout_s=2.0)  # stale velocity -> zero


def test_command_flood_leaves_poll_flat(make_link, client, capsys) -> None:
    link, inputs = make_link(commands_enabled=True)
    assert client.wait_connected(5.0)
    quiet = np.empty(2000)
    for i in range(len(quiet)):
        t = time.perf_counter()
        inputs.poll()
        quiet[i] = time.perf_counter() - t
    n = 10_000
    sender = TelemetryClient(endpoint=client._zcfg_args[0]).start()
    try:
        assert sender.wait_connected(5.0)
        during: list[float] = []
        start = time.perf_counter()
        for i in range(n):
            sender.send_command("cmd_vel", [i * 1e-4, 0.0, 0.0])
            if i % 5 == 0:
                t = time.perf_counter()
                inputs.poll()
                during.append(time.perf_counter() - t)
        send_s = time.perf_counter() - start
        time.sleep(0.05)
        accepted = link.commands.accepted
        # zenoh drops what exceeds 100 Hz per command key before Python sees it
        assert 0 < accepted <= 100 * send_s + 10
        req = inputs.poll()
        assert 0 <= req.cmd_vel[0] <= (n - 1) * 1e-4 and req.cmd_vel[1] == 0.0
        assert not (req.start or req.run or req.stop or req.reset or req.estop)
        sender.send_command("cmd_vel", [0.5, 0.0, 0.1])  # after the burst, a fresh command passes
        sender.send_command("estop")  # and so does an e-stop
        assert wait_until(lambda: link.commands.accepted == accepted + 2)
        req = inputs.poll()
        assert req.estop and req.cmd_vel.tolist() == pytest.approx([0.5, 0.0, 0.1])
    finally:
        sender.close()
    q, d = np.percentile(quiet * 1e6, [50, 99]), np.percentile(np.array(during) * 1e6, [50, 99])
    with capsys.disabled():
        print(f"\n[flood] {n} cmd_vel in {send_s:.2f} s, {accepted} reached Python; poll() p50/p99 quiet "
              f"{q[0]:.1f}/{q[1]:.1f} us, during flood {d[0]:.1f}/{d[1]:.1f} us")


def _dict_file(tmp_path: Path) -> Path:
    f = tmp_path / "operators.txt"
    f.write_text("operator:s3cret\n")
    return f


def _robot_config_file(tmp_path: Path, endpoint: str, **extra: object) -> Path:
    body = {"mode": "peer", "listen": {"endpoints": [endpoint]}, "connect": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}, **extra}
    f = tmp_path / "robot.json5"
    f.write_text(json.dumps(body))
    return f


def test_authenticated_link_refuses_unauthenticated_operators(tmp_path: Path, endpoint: str) -> None:
    auth = {"transport": {"auth": {"usrpwd": {"user": "robot", "password": "robotpw",
                                              "dictionary_file": str(_dict_file(tmp_path))}}}}
    cfg = TelemetryConfig(zenoh_config=_robot_config_file(tmp_path, endpoint, **auth), commands_enabled=True)
    inputs = OperatorInputs()
    link = OperatorLink(cfg, 29, inputs)
    try:
        assert link.link.info.authenticated
        anonymous = tmp_path / "anon.json5"
        anonymous.write_text(json.dumps({"mode": "client",
                                         "connect": {"endpoints": [endpoint], "timeout_ms": 500}}))
        with pytest.raises(zenoh.ZError):
            zenoh.open(client_session_config(config_file=anonymous))
        good = tmp_path / "operator.json5"
        good.write_text(json.dumps({"mode": "client", "connect": {"endpoints": [endpoint]}, "transport": {
            "auth": {"usrpwd": {"user": "operator", "password": "s3cret"}}}}))
        c = TelemetryClient(config_file=good, retry_s=0.05).start()
        try:
            assert c.wait_connected(5.0), c.last_error
            seen: list[str] = []
            sub = link.link.session.declare_subscriber("bat/g1/**", lambda s: seen.append(str(s.key_expr)))
            c._session.put("bat/g1/tick", b"spoofed")  # not a command key: the ACL drops it
            c.send_command("start")
            assert wait_until(lambda: link.commands.accepted == 1)
            assert inputs.poll().start
            time.sleep(0.1)
            assert "bat/g1/tick" not in seen
            sub.undeclare()
        finally:
            c.close()
    finally:
        link.close()


def test_network_config_validation(tmp_path: Path) -> None:
    lan = "tcp/192.168.123.164:7450"  # validated only, never opened
    f = _robot_config_file(tmp_path, lan)
    with pytest.raises(ConfigError, match=re.escape("transport.auth.usrpwd.dictionary_file")):
        robot_session_config(TelemetryConfig(zenoh_config=f, commands_enabled=True))
    with pytest.raises(ConfigError, match=r"listen.endpoints\[0\].*not a loopback address.*authentication"):
        robot_session_config(TelemetryConfig(zenoh_config=f))  # not even telemetry on an open LAN listener

    auth = {"transport": {"auth": {"usrpwd": {"dictionary_file": str(_dict_file(tmp_path))}}}}
    zcfg, info = robot_session_config(TelemetryConfig(zenoh_config=_robot_config_file(tmp_path, lan, **auth),
                                                      commands_enabled=True))
    assert info.networked and info.authenticated
    acl = json.loads(zcfg.get_json("access_control"))
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert [r["key_exprs"] for r in acl["rules"] if r["id"] == "commands_in"] == [["bat/g1/cmd/*"]]

    for wildcard in ("tcp/0.0.0.0:7450", "tcp/0:7450", "tcp/0.0.0.00:7450", "tcp/[::0]:7450", "tcp/[::]:7450"):
        with pytest.raises(ConfigError, match=r"listen.endpoints\[0\]"):  # every spelling of "all interfaces"
            robot_session_config(TelemetryConfig(zenoh_config=_robot_config_file(tmp_path, wildcard, **auth)))
        with pytest.raises(ConfigError, match="loopback endpoint"):
            TelemetryConfig(endpoint=wildcard)
    (tmp_path / "nolisten.json5").write_text('{mode: "peer"}')
    with pytest.raises(ConfigError, match=re.escape("listen.endpoints")):
        robot_session_config(TelemetryConfig(zenoh_config=tmp_path / "nolisten.json5"))
    noisy = {"scouting": {"multicast": {"enabled": True}}}
    with pytest.raises(ConfigError, match=re.escape("scouting.multicast.enabled")):
        robot_session_config(TelemetryConfig(zenoh_config=_robot_config_file(tmp_path, lan, **noisy)))
    (tmp_path / "bad.json5").write_text('{mode: "peer", bogus: 1}')
    with pytest.raises(ConfigError, match=re.escape("bad.json5")):
        robot_session_config(TelemetryConfig(zenoh_config=tmp_path / "bad.json5"))
    with pytest.raises(ConfigError, match="endpoint"):
        TelemetryConfig(endpoint=lan)
    with pytest.raises(ConfigError, match="tick_decimation"):
        TelemetryConfig(tick_decimation=0)


def test_default_session_is_loopback_only_and_quiet() -> None:
    zcfg, info = robot_session_config(TelemetryConfig())
    assert json.loads(zcfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7450"]
    assert json.loads(zcfg.get_json("connect/endpoints")) == []
    assert zcfg.get_json("scouting/multicast/enabled") == "false"
    assert zcfg.get_json("scouting/gossip/enabled") == "false"
    assert zcfg.get_json("adminspace/enabled") == "false"
    assert not info.networked
    limits = json.loads(zcfg.get_json("downsampling"))[0]
    assert limits["flows"] == ["ingress"] and {r["key_expr"] for r in limits["rules"]} >= {"bat/g1/cmd/estop",
                                                                                          "bat/g1/cmd/cmd_vel"}


def test_busy_port_is_a_clear_error(make_link, endpoint) -> None:
    make_link()
    with pytest.raises(ConfigError, match="cannot open the zenoh session") as err:
        OperatorLink(TelemetryConfig(endpoint=endpoint), 29, OperatorInputs())
    assert "another bat-deploy on this host already listens there: pass --zenoh-endpoint" in str(err.value)


def test_shipped_network_examples_validate(tmp_path: Path) -> None:
    docs = Path(__file__).resolve().parents[2] / "docs" / "zenoh"
    text = (docs / "robot_lan.json5").read_text()
    robot = tmp_path / "robot_lan.json5"
    robot.write_text(text.replace("/etc/bat-deploy/operators.txt", str(_dict_file(tmp_path))))
    zcfg, info = robot_session_config(TelemetryConfig(zenoh_config=robot, commands_enabled=True))
    assert info.networked and info.authenticated and info.endpoints == ("tcp/192.168.123.164:7450",)
    assert json.loads(zcfg.get_json("access_control"))["enabled"]
    _, tls = robot_session_config(TelemetryConfig(zenoh_config=docs / "robot_lan_tls.json5",
                                                  commands_enabled=True))
    assert tls.networked and tls.authenticated
    laptop = client_session_config(config_file=docs / "laptop.json5")
    assert json.loads(laptop.get_json("mode")) == "client"
    assert laptop.get_json("scouting/multicast/enabled") == "false"
