"""The release loop of ``--release-sport-mode`` against an in-process motion_switcher service whose
built-in controller lets go after two ReleaseMode calls; the operator is told what happened."""

from __future__ import annotations

import json
import os
import threading
import time

import pytest
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from bat_deploy.dds.motion_switcher import (
    API_CHECK_MODE,
    API_RELEASE_MODE,
    Request_,
    Response_,
    ResponseHeader_,
    release_builtin_controller,
)
from bat_deploy.dds.transport import close_participant, open_participant, reader_qos, writer_qos
from bat_deploy.errors import FaultError

PORT_BASE = 20000 + 50 * (os.getpid() % 600)
DOMAIN = 5


class FakeSwitcherService(threading.Thread):
    """Answers CheckMode with ``{"name": "ai", "form": "0"}`` until ``releases_needed`` ReleaseModes."""

    def __init__(self, releases_needed: int) -> None:
        super().__init__(daemon=True)
        self.participant = p = open_participant("lo", DOMAIN, PORT_BASE)
        self.requests = DataReader(p, Topic(p, "rt/api/motion_switcher/request", Request_), reader_qos(8))
        self.responses = DataWriter(p, Topic(p, "rt/api/motion_switcher/response", Response_), writer_qos())
        self.releases_left = releases_needed
        self.calls: list[int] = []
        self.seen: set[int] = set()
        self.halt = threading.Event()
        self.start()

    def run(self) -> None:
        while not self.halt.is_set():
            for req in self.requests.take(8):
                api, new = req.header.identity.api_id, req.header.identity.id not in self.seen
                self.seen.add(req.header.identity.id)  # a resent request is answered, not re-executed
                if new:
                    self.calls.append(api)
                if new and api == API_RELEASE_MODE:
                    self.releases_left = max(0, self.releases_left - 1)
                data = ""
                if api == API_CHECK_MODE:
                    data = json.dumps({"name": "ai" if self.releases_left else "", "form": "0"})
                header = ResponseHeader_(identity=req.header.identity)
                self.responses.write(Response_(header=header, data=data))
            time.sleep(0.005)

    def stop(self) -> None:
        self.halt.set()
        self.join()
        close_participant(self.participant)


def test_release_loops_until_released_and_reports() -> None:
    service = FakeSwitcherService(releases_needed=2)
    client_p = open_participant("lo", DOMAIN, PORT_BASE)
    said: list[str] = []
    try:
        mode = release_builtin_controller(client_p, said.append, settle_s=0.01)
    finally:
        service.stop()
        close_participant(client_p)
    assert mode.name == ""
    check, release = API_CHECK_MODE, API_RELEASE_MODE
    assert service.calls == [check, release, check, release, check]
    assert said[0].startswith("motion_switcher: built-in controller 'ai' (form '0') is active; releasing")
    assert said[-1].startswith("motion_switcher: released")


def test_release_gives_up_with_a_clear_fault() -> None:
    service = FakeSwitcherService(releases_needed=100)
    client_p = open_participant("lo", DOMAIN, PORT_BASE)
    try:
        with pytest.raises(FaultError, match="still active after 3 ReleaseMode calls"):
            release_builtin_controller(client_p, lambda msg: None, attempts=3, settle_s=0.01)
    finally:
        service.stop()
        close_participant(client_p)
