"""Operator state machine, fault monitor and the stability gate for switching.

State machine (nothing starts without an operator action)::

    PASSIVE --start--> RAMP --(ramp done)--> HOLD --run--> RUN
       ^                                                    |
       +------------------reset------------------ DAMP <----+ stop / e-stop / any fault (from any mode)

PASSIVE: motors disabled, zero torque. RAMP: linear interpolation from the measured pose to the default
pose (``ramp_s``) with default gains. HOLD: default pose. RUN: the active policy's targets. DAMP: kp = 0,
kd = ``damp_kd`` — latched: only ``reset`` leaves it, to PASSIVE, and never restarts motion by itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bat_deploy.core.enums import FAULT_CODE, MODES, Mode
from bat_deploy.core.joints import JointTable
from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.state import RobotCommand, RobotState
from bat_deploy.operators.request import OperatorRequest

PASSIVE, RAMP, HOLD, RUN, DAMP = Mode.PASSIVE, Mode.RAMP, Mode.HOLD, Mode.RUN, Mode.DAMP


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the fault monitor.

    Attributes:
        ramp_s: Duration of the ramp to the default pose (s).
        max_tilt_rad: Largest pelvis tilt from upright before DAMP (rad).
        joint_limit_margin_rad: How far outside its position limits a joint may be before DAMP (rad).
        max_stale_ticks: Consecutive ticks without fresh state before DAMP.
        max_overrun_streak: Consecutive missed deadlines before DAMP.
        max_overrun_fraction: ... or this fraction of deadlines missed (a moving average over about
            ``overrun_window_ticks``): a loop late every other tick never builds a streak.
        damp_kd: Damping gain in DAMP (Nm s/rad).
        joint_speed_factor: A joint faster than this multiple of its velocity limit ...
        joint_speed_ticks: ... for this many ticks in a row trips DAMP (violent shaking, a sensor fault).
            Generous on purpose: the default dance peaks at ~0.55 of the limits in simulation, and an
            eager speed trip is itself a known cause of surprise stops (GR00T-WBC#134).
    """

    ramp_s: float = 2.0
    max_tilt_rad: float = 1.0
    joint_limit_margin_rad: float = 0.3
    max_stale_ticks: int = 5
    max_overrun_streak: int = 10
    max_overrun_fraction: float = 0.3
    overrun_window_ticks: int = 50
    damp_kd: float = 8.0
    joint_speed_factor: float = 1.5
    joint_speed_ticks: int = 3


@dataclass
class StateMachine(Stateful):
    """The operator state machine plus the fault latch.

    Attributes:
        mode: Current mode (index into ``MODES``).
        fault: Latched fault code (0 = none).
        reason: Human-readable reason of the last DAMP.
    """

    STATE_FIELDS = ("mode", "fault", "reason", "transitions", "_ramp_from", "_scratch", "_ramp_k", "_stale",
                    "_overrun_streak", "_overrun_rate", "_below", "_above", "_abs_dq", "_fast", "_fast_streak")

    joints: JointTable
    cfg: SafetyConfig = field(default_factory=SafetyConfig)
    control_dt: float = 0.02
    mode: int = PASSIVE
    fault: int = 0
    reason: str = ""
    transitions: list[tuple[float, str, str, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._ramp_from = np.zeros(self.joints.num_joints)
        self._scratch = np.zeros(self.joints.num_joints)
        self._ramp_k = 0
        self._ramp_n = max(1, round(self.cfg.ramp_s / self.control_dt))
        self._stale = 0
        self._overrun_streak = 0
        self._overrun_rate = 0.0
        self._cos_tilt = float(np.cos(self.cfg.max_tilt_rad))
        self._lo = self.joints.pos_lower - self.cfg.joint_limit_margin_rad
        self._hi = self.joints.pos_upper + self.cfg.joint_limit_margin_rad
        self._below = np.zeros(self.joints.num_joints, dtype=bool)
        self._above = np.zeros(self.joints.num_joints, dtype=bool)
        self._speed_max = self.joints.vel_limit * self.cfg.joint_speed_factor
        self._abs_dq = np.zeros(self.joints.num_joints)
        self._fast = np.zeros(self.joints.num_joints, dtype=bool)
        self._fast_streak = 0

    @property
    def mode_name(self) -> str:
        """Name of the current mode."""
        return MODES[self.mode]

    def _go(self, mode: int, t: float, why: str) -> None:
        self.transitions.append((t, MODES[self.mode], MODES[mode], why))
        self.mode = mode

    def trip(self, fault: str, t: float, detail: str = "") -> None:
        """Enter DAMP and latch ``fault`` (a FAULTS name). A later fault does not overwrite the first."""
        if self.mode == DAMP:
            return
        self.fault = FAULT_CODE[fault]
        self.reason = fault + (f": {detail}" if detail else "")
        self._go(DAMP, t, self.reason)

    def handle(self, req: OperatorRequest, state: RobotState, t: float) -> None:
        """Apply operator requests (e-stop first; it overrides everything)."""
        if req.estop:
            self.trip("operator_estop", t, f"from {req.estop_source}" if req.estop_source else "")
            return
        if req.stop and self.mode != PASSIVE:
            self.trip("operator_stop", t)
            return
        if self.mode == PASSIVE and req.start:
            self._ramp_from[:] = state.q
            self._ramp_k = 0
            self._go(RAMP, t, "start")
        elif self.mode == HOLD and req.run:
            self._go(RUN, t, "run")
        elif self.mode == DAMP and req.reset:
            self.fault = 0
            self.reason = ""
            self._go(PASSIVE, t, "reset")

    def check_state(self, fresh: bool, state: RobotState, t: float, why_stale: str = "") -> None:
        """Fault checks on the state of this tick (stale, non-finite, tilt, joint limits). ``why_stale`` is
        the backend's reason when ``fresh`` is False (e.g. a bad-CRC streak, mode_machine changed)."""
        if self.mode == DAMP:
            return
        if not fresh:
            self._stale += 1
            if self._stale >= self.cfg.max_stale_ticks and self.mode != PASSIVE:
                detail = f"no usable lowstate for {self._stale} ticks" + (f" ({why_stale})" if why_stale else "")
                self.trip("stale_state", t, detail)
            return
        self._stale = 0
        if not state.is_finite():
            if self.mode != PASSIVE:
                self.trip("non_finite_state", t)
            return
        if self.mode == PASSIVE:
            return
        _w, x, y, _z = state.imu_quat_wxyz
        up_z = 1.0 - 2.0 * (x * x + y * y)  # z component of the body z axis in the world frame
        if up_z < self._cos_tilt:
            self.trip("excessive_tilt", t, f"pelvis tilt {np.degrees(np.arccos(max(-1.0, min(1.0, up_z)))):.0f} deg")
            return
        q = state.q
        below, above = self._below, self._above
        np.less(q, self._lo, out=below)
        np.greater(q, self._hi, out=above)
        if below.any() or above.any():
            bad = int(np.argmax(below | above))
            self.trip("joint_out_of_limits", t, f"{self.joints.names[bad]} at {q[bad]:.2f} rad")
            return
        np.abs(state.dq, out=self._abs_dq)
        np.greater(self._abs_dq, self._speed_max, out=self._fast)
        self._fast_streak = self._fast_streak + 1 if self._fast.any() else 0
        if self._fast_streak >= self.cfg.joint_speed_ticks:
            bad = int(np.argmax(self._fast))
            self.trip("joint_speed_excessive", t, f"{self.joints.names[bad]} at {state.dq[bad]:.1f} rad/s for "
                      f"{self._fast_streak} ticks (limit {self.joints.vel_limit[bad]:.0f} rad/s)")

    def note_overrun(self, overrun: bool, t: float) -> None:
        """Count missed deadlines; a streak, or a missed fraction over the recent window, trips DAMP."""
        self._overrun_streak = self._overrun_streak + 1 if overrun else 0
        self._overrun_rate += ((1.0 if overrun else 0.0) - self._overrun_rate) / self.cfg.overrun_window_ticks
        if self.mode not in (RAMP, HOLD, RUN):
            return
        if self._overrun_streak >= self.cfg.max_overrun_streak:
            self.trip("persistent_overruns", t, f"{self._overrun_streak} deadlines missed in a row")
        elif self._overrun_rate >= self.cfg.max_overrun_fraction:
            self.trip("persistent_overruns", t, f"{100 * self._overrun_rate:.0f}% of the last "
                      f"~{self.cfg.overrun_window_ticks} deadlines missed")

    def command(self, state: RobotState, policy_target: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                cmd: RobotCommand, t: float) -> None:
        """Write this tick's command for the current mode into ``cmd`` (in place)."""
        m = self.mode
        if m == PASSIVE:
            cmd.set_passive()
            return
        if m == DAMP:
            cmd.set_damping(self.cfg.damp_kd, state.q)
            return
        cmd.enable = True
        cmd.dq_target.fill(0.0)
        cmd.tau_ff.fill(0.0)
        if m == RUN:
            if not math.isfinite(float(policy_target.sum())):  # no temporary array
                self.trip("non_finite_action", t)
                cmd.set_damping(self.cfg.damp_kd, state.q)
                return
            np.minimum(policy_target, self.joints.pos_upper, out=cmd.q_target)
            np.maximum(cmd.q_target, self.joints.pos_lower, out=cmd.q_target)
            cmd.kp[:] = kp
            cmd.kd[:] = kd
            return
        cmd.kp[:] = self.joints.kp
        cmd.kd[:] = self.joints.kd
        if m == RAMP:
            self._ramp_k += 1
            a = min(1.0, self._ramp_k / self._ramp_n)
            np.multiply(self._ramp_from, 1.0 - a, out=cmd.q_target)
            np.multiply(self.joints.default_pose, a, out=self._scratch)
            cmd.q_target += self._scratch
            if self._ramp_k >= self._ramp_n:
                self._go(HOLD, t, "ramp done")
        else:
            cmd.q_target[:] = self.joints.default_pose
