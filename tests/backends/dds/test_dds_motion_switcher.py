"""The release loop of ``--release-sport-mode`` against the simulated motion_switcher service (the one
``bat-sim`` runs) whose built-in controller lets go after two ReleaseMode calls; the operator is told."""

from __future__ import annotations

import pytest

from bat_deploy.backends.dds.config import private_port_base
from bat_deploy.backends.dds.motion_switcher import (
    API_CHECK_MODE,
    API_RELEASE_MODE,
    MotionSwitcherService,
    release_builtin_controller,
)
from bat_deploy.backends.dds.transport import close_participant, open_participant
from bat_deploy.core.errors import FaultError

PORT_BASE = private_port_base()  # parallel runs never discover each other
DOMAIN = 5


def run_release(releases_needed: int, **kw):
    service_p, client_p = open_participant("lo", DOMAIN, PORT_BASE), open_participant("lo", DOMAIN, PORT_BASE)
    service = MotionSwitcherService(service_p, "ai", releases_needed)
    service.start()
    said: list[str] = []
    try:
        return release_builtin_controller(client_p, said.append, settle_s=0.01, **kw), service.calls, said
    finally:
        service.stop()
        close_participant(service_p)
        close_participant(client_p)


def test_release_loops_until_released_and_reports() -> None:
    mode, calls, said = run_release(2)
    assert mode.name == ""
    check, release = API_CHECK_MODE, API_RELEASE_MODE
    assert calls == [check, release, check, release, check]
    assert said[0].startswith("motion_switcher: built-in controller 'ai' (form '0') is active; releasing")
    assert said[-1].startswith("motion_switcher: released")


def test_release_gives_up_with_a_clear_fault() -> None:
    with pytest.raises(FaultError, match="still active after 3 ReleaseMode calls"):
        run_release(100, attempts=3)
