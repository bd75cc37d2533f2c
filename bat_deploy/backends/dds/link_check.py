"""Pre-flight check of the G1 link: ``bat-deploy check --robot g1 --interface IF``.

Joins the robot's DDS domain on the chosen NIC exactly as the runtime does (``G1DdsBackend.connect``:
first good lowstate, ``mode_machine`` latched, nobody else publishing ``rt/lowcmd``), then listens for
``seconds`` and reports what a user needs before pressing start. It never publishes a command (the
backend is never activated).

Reported: whether Unitree's built-in controller is active (motion_switcher CheckMode), lowstate rate
(Hz; the G1 sends ~500 Hz) and CRC failures, the freshest sample's age, the
robot's ``mode_machine``, whether its tick advances, joint readings against the joint table's limits, IMU
quaternion norm and pelvis tilt, the wireless remote (keys or sticks seen).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from bat_deploy.core.errors import FaultError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.state import RobotState
from bat_deploy.safety.state_machine import SafetyConfig

if TYPE_CHECKING:
    from bat_deploy.backends.dds.g1_backend import G1DdsBackend

MIN_RATE_HZ = 200.0
"""Below this lowstate rate the link is reported as a problem (the G1 publishes ~500 Hz)."""
MODE_MACHINES_29DOF = (5, 6)
"""``mode_machine`` values of 29-DoF G1 units (protocol facts); anything else is flagged."""
MAX_TILT_DEG = 30.0
"""A pelvis tilted more than this is flagged: the robot should hang upright or stand before start."""

Add = Callable[[str, str, str, str], None]


def check_link(interface: str, domain: int, table: JointTable, add: Add, seconds: float = 2.0,
               connect_timeout_s: float = 3.0, port_base: int | None = None, lowstate_crc: bool = True) -> None:
    """Run the link check, reporting rows through ``add(subject, check, status, detail)`` with status
    ``ok``, ``warn`` or ``FAIL`` (the caller's report). ``lowstate_crc`` False checks the link as
    ``--lowstate-crc off`` runs it (samples accepted whatever their CRC)."""
    from bat_deploy.backends.dds.config import DEFAULT_PORT_BASE
    from bat_deploy.backends.dds.g1_backend import G1DdsBackend

    subject = f"link {interface} domain {domain}"
    log: list[str] = []
    be = G1DdsBackend(interface, domain, table, connect_timeout_s=connect_timeout_s, log=log.append,
                      builtin_check_s=None, port_base=DEFAULT_PORT_BASE if port_base is None else port_base,
                      lowstate_crc=lowstate_crc)
    try:
        be.connect()
    except FaultError as exc:
        add(subject, "lowstate", "FAIL", str(exc))
        return
    try:
        name = be.builtin_controller(1.0)
        if name is None:
            add(subject, "built-in controller", "warn", "motion_switcher did not answer: could not check whether "
                "Unitree's built-in controller is active")
        elif name:
            add(subject, "built-in controller", "FAIL", f"Unitree's '{name}' controller is active and owns the "
                "motors: bat-deploy will refuse to start; use --release-sport-mode (robot hoisted)")
        else:
            add(subject, "built-in controller", "ok", "none active (low-level control is free)")
        _listen(be, table, subject, add, seconds)
    finally:
        be.close()  # never activated: nothing was published


def _listen(be: G1DdsBackend, table: JointTable, subject: str, add: Add, seconds: float) -> None:
    n = table.num_joints
    st = RobotState(n)
    received0, bad0 = be.samples_received, be.bad_crc_total
    t0 = time.perf_counter()
    reads = stale = 0
    ticks: list[int] = []
    q_lo, q_hi = np.full(n, np.inf), np.full(n, -np.inf)
    tilt_max, quat_err, keys_seen, stick_max, age_max = 0.0, 0.0, 0, 0.0, 0.0
    while time.perf_counter() - t0 < seconds:
        be.wait_for_state(0.05)
        if not be.read(st):
            stale += 1
            continue
        reads += 1
        ticks.append(st.tick)
        np.minimum(q_lo, st.q, out=q_lo)
        np.maximum(q_hi, st.q, out=q_hi)
        _w, x, y, _z = (float(v) for v in st.imu_quat_wxyz)
        quat_err = max(quat_err, abs(math.sqrt(float(np.dot(st.imu_quat_wxyz, st.imu_quat_wxyz))) - 1.0))
        up_z = max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))
        tilt_max = max(tilt_max, math.degrees(math.acos(up_z)))
        keys_seen |= int(st.remote.keys)
        stick_max = max(stick_max, float(np.max(np.abs(st.remote.sticks))))
        age_max = max(age_max, be.clock.now() - st.stamp_s)
    span = time.perf_counter() - t0
    received = be.samples_received - received0
    bad = be.bad_crc_total - bad0
    rate = received / span
    add(subject, "lowstate rate", "ok" if rate >= MIN_RATE_HZ else "FAIL",
        f"{rate:.0f} Hz over {span:.1f} s ({received} samples; the G1 sends ~500 Hz)")
    add(subject, "CRC", *_crc_finding(be, bad, received))
    add(subject, "freshness", "ok" if stale == 0 else "warn",
        f"newest sample at most {age_max * 1e3:.1f} ms old when read; {stale} stale read(s)")
    mm = be.mode_machine
    expected = MODE_MACHINES_29DOF if n == 29 else ()
    add(subject, "mode_machine", "ok" if not expected or mm in expected else "warn",
        f"{mm} (echoed in every lowcmd)" if not expected or mm in expected else
        f"{mm}, but 29-DoF G1 units report {' or '.join(map(str, expected))} (4: a 23-DoF scene, 0: a "
        "simulator that leaves it unset, e.g. unitree_mujoco's Python simulator, where it is harmless: the "
        "runtime echoes what it reads, nothing to pass): is this the robot the bundle was made for?")
    add(subject, "robot tick", *_tick_finding(ticks))
    if not reads:
        return
    def beyond(margin: float) -> list[str]:
        return [table.names[i] for i in range(n)
                if q_lo[i] < table.pos_lower[i] - margin or q_hi[i] > table.pos_upper[i] + margin]

    far, near = beyond(SafetyConfig().joint_limit_margin_rad), beyond(0.05)
    if far:
        add(subject, "joint readings", "FAIL", f"beyond the limits the runtime damps at (wrong joint order or a "
            f"sensor fault?): {', '.join(far)}")
    else:
        add(subject, "joint readings", "warn" if near else "ok",
            f"slightly outside their limits: {', '.join(near)}" if near else "all within the joint table's limits")
    add(subject, "IMU", "ok" if quat_err < 1e-2 and tilt_max <= MAX_TILT_DEG else "warn",
        f"quaternion norm error {quat_err:.1e}; pelvis tilt up to {tilt_max:.0f} deg")
    add(subject, "wireless remote", "ok" if keys_seen or stick_max > 0.1 else "warn",
        f"keys seen 0x{keys_seen:04x}, stick deflection up to {stick_max:.2f}" if keys_seen or stick_max > 0.1
        else "no key or stick input seen (press a button during the check to verify the remote)")


def _crc_finding(be: G1DdsBackend, bad: int, received: int) -> tuple[str, str]:
    """(status, detail) of the CRC row, saying what to pass when a simulator sends no CRC."""
    if not be.lowstate_crc:
        return "warn", (f"not checked (--lowstate-crc off): {received} samples accepted whatever their CRC; "
                        "for a simulator that computes none, never for the robot")
    if bad == 0:
        return "ok", f"0 of {received} samples failed their CRC"
    if be.bad_crc_zero >= bad:
        return "FAIL", (f"{bad} of {received} samples failed their CRC, all with crc = 0: a simulator that "
                        "computes no CRC (unitree_mujoco's Python simulator); pass --lowstate-crc off for it, "
                        "never for the robot")
    return "FAIL", f"{bad} of {received} samples failed their CRC (cable, switch or another publisher?)"


def _tick_finding(ticks: list[int]) -> tuple[str, str]:
    """(status, detail) of the robot-tick row. The runtime does not use the tick (freshness is the receive
    time), so a simulator's constant 0 is a warning; a tick frozen elsewhere is a replayed or stuck stream."""
    if not ticks:
        return "FAIL", "no good sample read"
    if len(ticks) > 1 and ticks[-1] > ticks[0]:
        return "ok", f"{ticks[0]} -> {ticks[-1]}"
    if ticks[0] == 0 and ticks[-1] == 0:
        return "warn", ("stays 0: a simulator that does not count ticks (unitree_mujoco's Python simulator); "
                        "the runtime judges freshness by receive time, so nothing to pass. On the robot the "
                        "tick counts up: there, 0 means the lowstate is not from the robot's board")
    return "FAIL", (f"frozen at {ticks[-1]}: the same lowstate is being replayed or the robot's board is stuck "
                    "(the G1's tick counts up)")
