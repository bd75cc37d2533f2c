"""The Foxglove sink of a run: a live WebSocket view and/or a Foxglove MCAP file, fed off the loop's thread.

The loop only copies each tick record into a ring (:class:`~bat_deploy.io.ring.RingSink`); the drain thread
runs the forward kinematics and encodes the messages, every ``decimation``-th tick (25 Hz by default), and
republishes the scene every few seconds so a viewer that connects late still sees the robot.

Address rules, as for the zenoh link: the server listens on a loopback address only (127.0.0.1 by
default); to watch from a laptop, forward the port (``ssh -L 8765:127.0.0.1:8765 robot-pc``) instead of
opening it on the robot's network.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Any

import foxglove
import numpy as np

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.tick_record import tick_dtype
from bat_deploy.io.foxglove.publisher import FoxglovePublisher
from bat_deploy.io.ring import RingSink

DEFAULT_PORT = 8765
"""Foxglove's default WebSocket port."""
SCENE_PERIOD_S = 2.0
"""How often the scene is republished (s of the runtime clock)."""


def check_listen_host(host: str) -> str:
    """``host`` when it is a loopback address (``localhost`` included); ConfigError otherwise."""
    try:
        ok = host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ConfigError("--foxglove-host", "", f"is {host!r}; expected a loopback address such as 127.0.0.1 "
                                                 "(forward the port over ssh to watch from another machine)")
    return host


class FoxgloveSink(RingSink):
    """A ``RunSink`` that publishes the run to Foxglove.

    Args:
        joints: The robot's joint table. mjcf_path: Model for the scene and the kinematics.
        port: Serve live on this loopback port (0 = any free port; None = no live server).
        host: Loopback address to listen on.
        mcap_path: Also write the messages to this Foxglove MCAP file (None = no file).
        decimation: Publish every this many ticks (2 = 25 Hz at 50 Hz control).

    Attributes:
        port: The port the server listens on (after construction), or None.
        published: Tick records published so far.
    """

    def __init__(self, joints: JointTable, mjcf_path: str | Path, *, port: int | None = DEFAULT_PORT,
                 host: str = "127.0.0.1", mcap_path: str | Path | None = None, decimation: int = 2) -> None:
        super().__init__(tick_dtype(joints.num_joints), period_s=0.02, name="foxglove")
        self.context = foxglove.Context()
        self.pub = FoxglovePublisher(joints, mjcf_path, self.context)
        self.decimation = max(1, int(decimation))
        self._server: Any = None
        self._mcap: Any = None
        self.port: int | None = None
        if port is not None:
            self._server = foxglove.start_server(name="bat-deploy", host=check_listen_host(host), port=port,
                                                 context=self.context)
            self.port = int(self._server.port)
        if mcap_path is not None:
            self._mcap = foxglove.open_mcap(str(mcap_path), allow_overwrite=True, context=self.context)
        self._next_scene_t = -np.inf
        self.published = 0

    def handle_start(self, meta: dict[str, Any]) -> None:
        self.pub.publish_event({"t": 0.0, "kind": "run_start", "bundle": meta.get("bundle"),
                                "task": meta.get("task"), "backend": meta.get("backend")})

    def handle_ticks(self, batch: np.ndarray) -> None:
        sel = batch[batch["tick"] % self.decimation == 0]
        for rec in sel:
            t = float(rec["t"])
            if t >= self._next_scene_t:
                self.pub.publish_scene(t)
                self._next_scene_t = t + SCENE_PERIOD_S
            self.pub.publish_tick(rec)
            self.published += 1

    def handle_event(self, event: dict[str, Any]) -> None:
        self.pub.publish_event(event)

    def handle_close(self) -> None:
        if self._mcap is not None:
            self._mcap.close()
            self._mcap = None
        if self._server is not None:
            self._server.stop()
            self._server = None


__all__ = ["DEFAULT_PORT", "FoxgloveSink", "check_listen_host"]
