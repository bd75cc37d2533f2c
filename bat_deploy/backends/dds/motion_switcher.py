"""Releasing Unitree's built-in controller through the ``motion_switcher`` RPC (``--release-sport-mode``).

While the G1's built-in locomotion ("sport"/"ai" mode) runs, it owns the motors and low-level commands
fight it. Unitree's MotionSwitcher service (API version 1.0.0.1) reports it with CheckMode (1001) and
releases it with ReleaseMode (1003); Unitree loops ReleaseMode until CheckMode reports an empty name.
The request/response types are ``unitree_api::msg::dds_::Request_`` / ``Response_`` on
``rt/api/motion_switcher/request`` / ``response``; ``uint8`` sequences are declared ``types.byte`` for
the same reason as in :mod:`bat_deploy.backends.dds.unitree_hg` (Cyclone 0.10 peers and TK_UINT8).

This is start-up code (never per tick), so the plain IDL path is fine here.
"""

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.idl.annotations import extensibility
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from bat_deploy.backends.dds.transport import reader_qos, writer_qos
from bat_deploy.core.errors import FaultError

SERVICE = "motion_switcher"
API_VERSION = "1.0.0.1"
API_CHECK_MODE = 1001
API_SELECT_MODE = 1002
API_RELEASE_MODE = 1003
API_SET_SILENT = 1004
API_GET_SILENT = 1005
RESEND_S = 0.25
"""A request not answered within this time is sent again (s)."""


@dataclass
@extensibility("final")
class RequestIdentity_(IdlStruct, typename="unitree_api.msg.dds_.RequestIdentity_"):
    """Request id (monotonic ns) and API id."""

    id: t.int64 = 0
    api_id: t.int64 = 0


@dataclass
@extensibility("final")
class RequestLease_(IdlStruct, typename="unitree_api.msg.dds_.RequestLease_"):
    """Lease id (0: none)."""

    id: t.int64 = 0


@dataclass
@extensibility("final")
class RequestPolicy_(IdlStruct, typename="unitree_api.msg.dds_.RequestPolicy_"):
    """Priority and whether a reply is wanted."""

    priority: t.int32 = 0
    noreply: bool = False


@dataclass
@extensibility("final")
class RequestHeader_(IdlStruct, typename="unitree_api.msg.dds_.RequestHeader_"):
    """Header of an RPC request."""

    identity: RequestIdentity_ = field(default_factory=lambda: RequestIdentity_())
    lease: RequestLease_ = field(default_factory=lambda: RequestLease_())
    policy: RequestPolicy_ = field(default_factory=lambda: RequestPolicy_())


@dataclass
@extensibility("final")
class Request_(IdlStruct, typename="unitree_api.msg.dds_.Request_"):
    """An RPC request: header, JSON parameter, binary payload."""

    header: RequestHeader_ = field(default_factory=lambda: RequestHeader_())
    parameter: str = ""
    binary: t.sequence[t.byte] = field(default_factory=list)


@dataclass
@extensibility("final")
class ResponseStatus_(IdlStruct, typename="unitree_api.msg.dds_.ResponseStatus_"):
    """Status code (0 = success)."""

    code: t.int32 = 0


@dataclass
@extensibility("final")
class ResponseHeader_(IdlStruct, typename="unitree_api.msg.dds_.ResponseHeader_"):
    """Header of an RPC response: the request's identity and a status."""

    identity: RequestIdentity_ = field(default_factory=lambda: RequestIdentity_())
    status: ResponseStatus_ = field(default_factory=lambda: ResponseStatus_())


@dataclass
@extensibility("final")
class Response_(IdlStruct, typename="unitree_api.msg.dds_.Response_"):
    """An RPC response: header, JSON data, binary payload."""

    header: ResponseHeader_ = field(default_factory=lambda: ResponseHeader_())
    data: str = ""
    binary: t.sequence[t.byte] = field(default_factory=list)


@dataclass(frozen=True)
class ModeInfo:
    """CheckMode's answer: ``name`` of the active built-in controller ("" when released), ``form``."""

    name: str
    form: str


class MotionSwitcherClient:
    """Minimal client of the motion_switcher service.

    Args:
        participant: A participant on the robot's domain and NIC.
        timeout_s: How long each call waits for its response (s), after the service is found.
    """

    def __init__(self, participant: DomainParticipant, timeout_s: float = 2.0) -> None:
        self.timeout_s = timeout_s
        self._writer = DataWriter(participant, Topic(participant, f"rt/api/{SERVICE}/request", Request_),
                                  writer_qos())
        self._reader = DataReader(participant, Topic(participant, f"rt/api/{SERVICE}/response", Response_),
                                  reader_qos(8))

    def _wait_for_service(self) -> None:
        t_end = time.monotonic() + self.timeout_s
        while time.monotonic() < t_end:
            if (self._writer.get_publication_matched_status().current_count
                    and self._reader.get_subscription_matched_status().current_count):
                return
            time.sleep(0.02)
        raise FaultError(f"no {SERVICE} service answered within {self.timeout_s:.1f} s (is the robot's "
                         "service running on this interface and domain?)")

    def call(self, api_id: int, parameter: str = "{}") -> tuple[int, str]:
        """Call ``api_id``; returns (status code, response data). FaultError on timeout."""
        self._wait_for_service()
        request_id = time.monotonic_ns()
        req = Request_(header=RequestHeader_(identity=RequestIdentity_(id=request_id, api_id=api_id)),
                       parameter=parameter)
        t_end = time.monotonic() + self.timeout_s
        while time.monotonic() < t_end:
            # Resend until answered: right after discovery the service's response writer may not know
            # our reader yet (volatile data is then lost). Both APIs used here are idempotent.
            self._writer.write(req)
            t_resend = min(t_end, time.monotonic() + RESEND_S)
            while time.monotonic() < t_resend:
                for resp in self._reader.take(8):
                    if not isinstance(resp, Response_):  # dispose/unregister notice
                        continue
                    ident = resp.header.identity
                    if ident.id == request_id and ident.api_id == api_id:
                        return int(resp.header.status.code), resp.data
                time.sleep(0.005)
        raise FaultError(f"{SERVICE} API {api_id} did not answer within {self.timeout_s:.1f} s")

    def check_mode(self) -> ModeInfo:
        """The active built-in controller (CheckMode)."""
        code, data = self.call(API_CHECK_MODE)
        if code != 0:
            raise FaultError(f"{SERVICE} CheckMode failed with status {code}")
        try:
            info = json.loads(data) if data else {}
        except json.JSONDecodeError as exc:
            raise FaultError(f"{SERVICE} CheckMode answered non-JSON data {data!r}") from exc
        return ModeInfo(str(info.get("name", "")), str(info.get("form", "")))

    def release_mode(self) -> int:
        """Ask the built-in controller to let go (ReleaseMode); returns the status code."""
        return self.call(API_RELEASE_MODE)[0]


def release_builtin_controller(participant: DomainParticipant, log: Callable[[str], None],
                               attempts: int = 5, settle_s: float = 1.0) -> ModeInfo:
    """CheckMode, then ReleaseMode until CheckMode reports no active controller; tell the operator.

    Returns the final mode; raises FaultError if the controller is still active after ``attempts``.
    """
    client = MotionSwitcherClient(participant)
    mode = client.check_mode()
    if not mode.name:
        log(f"{SERVICE}: no built-in controller active; nothing to release")
        return mode
    log(f"{SERVICE}: built-in controller '{mode.name}' (form '{mode.form}') is active; releasing it "
        "(the robot goes limp: it must be hoisted or lying down)")
    for _ in range(attempts):
        code = client.release_mode()
        time.sleep(settle_s)
        mode = client.check_mode()
        if not mode.name:
            log(f"{SERVICE}: released (ReleaseMode status {code}); low-level control is free")
            return mode
    raise FaultError(f"{SERVICE}: built-in controller '{mode.name}' still active after {attempts} "
                     "ReleaseMode calls; release it with the remote (L2+R2) or Unitree's app")


class MotionSwitcherService(threading.Thread):
    """A simulated robot's motion_switcher service (``bat-sim``, tests): CheckMode reports ``active_name``
    until ReleaseMode has been called ``releases_needed`` times, then an empty name.

    A resent request (same id) is answered again but not re-executed. Runs on a daemon thread until
    :meth:`stop`.
    """

    def __init__(self, participant: DomainParticipant, active_name: str = "ai", releases_needed: int = 1,
                 poll_s: float = 0.005) -> None:
        super().__init__(name="motion-switcher-service", daemon=True)
        p = participant
        self._requests = DataReader(p, Topic(p, f"rt/api/{SERVICE}/request", Request_), reader_qos(8))
        self._responses = DataWriter(p, Topic(p, f"rt/api/{SERVICE}/response", Response_), writer_qos())
        self.active_name = active_name
        self.releases_left = releases_needed if active_name else 0
        self.calls: list[int] = []
        self._seen: set[int] = set()
        self._poll_s = poll_s
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            for req in self._requests.take(8):
                if not isinstance(req, Request_):  # dispose/unregister notice of a departed client
                    continue
                ident = req.header.identity
                if ident.id not in self._seen:
                    self._seen.add(ident.id)
                    self.calls.append(ident.api_id)
                    if ident.api_id == API_RELEASE_MODE:
                        self.releases_left = max(0, self.releases_left - 1)
                data = ""
                if ident.api_id == API_CHECK_MODE:
                    name = self.active_name if self.releases_left else ""
                    data = json.dumps({"name": name, "form": "0"})
                self._responses.write(Response_(header=ResponseHeader_(identity=ident), data=data))
            time.sleep(self._poll_s)

    def stop(self) -> None:
        """Stop answering."""
        self._halt.set()
        self.join(timeout=1.0)
