"""Operator state machine, fault monitor and the stability gate for switching.

State machine (nothing starts without an operator action)::

    PASSIVE --start--> RAMP --(ramp done)--> HOLD --run--> RUN
       ^                                                    |
       +------------------reset------------------ DAMP <----+ stop / e-stop / any fault (from any mode)

PASSIVE: motors disabled, zero torque. RAMP: linear interpolation from the measured pose to the default
pose (``ramp_s``) with default gains; it starts only from a finite reading with every joint inside its
range (plus ``joint_limit_margin_rad``), otherwise *start* is refused with the reason. HOLD: default pose.
RUN: the active policy's targets. DAMP: kp = 0, kd = ``damp_kd`` — latched: only ``reset`` leaves it, to
PASSIVE, and never restarts motion by itself; a reset after an e-stop must come from the robot's side (the
remote or the runtime's terminal), never over the network. *stop* in DAMP or PASSIVE asks the runtime to
exit (:attr:`StateMachine.exit_requested`).

Whatever the mode and whatever the bundle says, every command leaves :meth:`StateMachine.command` inside the
robot's joint table: position targets clamped to the joint ranges, kp <= ``kp_max``, kd <= ``kd_max``, and
every field finite. Each operator request gets a verdict (:attr:`StateMachine.verdicts`): what the runtime
really did with it, which the network replies carry.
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
        kp_max: Largest position gain any command may carry (Nm/rad); the bundle's gains are capped to it
            (the same bound ``bat-deploy check`` applies, ``bat_deploy.config.check.KP_RANGE``).
        kd_max: Largest velocity gain any command may carry (Nm s/rad), as ``KD_RANGE``.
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
    kp_max: float = 500.0
    kd_max: float = 50.0


@dataclass
class StateMachine(Stateful):
    """The operator state machine plus the fault latch.

    Attributes:
        mode: Current mode (index into ``MODES``).
        fault: Latched fault code (0 = none).
        reason: Human-readable reason of the last DAMP.
        exit_requested: An operator asked the runtime to exit (*stop* while in DAMP or PASSIVE).
        verdicts: What the latest :meth:`handle` did with each request it got: ``(request, accepted,
            reason)``, e.g. ``("start", False, "left_knee_joint reads nan rad")``; empty on most ticks.
    """

    STATE_FIELDS = ("mode", "fault", "reason", "transitions", "exit_requested", "_ramp_from", "_scratch",
                    "_ramp_k", "_stale", "_overrun_streak", "_overrun_rate", "_below", "_above", "_abs_dq", "_fast",
                    "_fast_streak")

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
        self._bad = np.zeros(self.joints.num_joints, dtype=bool)
        self.exit_requested = False
        self.verdicts: list[tuple[str, bool, str]] = []
        self._kd_cap = np.full(self.joints.num_joints, self.cfg.kd_max)
        self._kp_cap = np.full(self.joints.num_joints, self.cfg.kp_max)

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
        """Apply operator requests (e-stop first; it overrides everything) and note a verdict for each
        request in :attr:`verdicts` (cleared first; allocates only when there is a request)."""
        v = self.verdicts
        if v:
            v.clear()
        if req.estop:
            if req.estop_new or self.mode != DAMP:
                v.append(("estop", True, "e-stop latched: DAMP"))
            self.trip("operator_estop", t, f"from {req.estop_source}" if req.estop_source else "")
            if req.stop:  # the operator may always leave a damped robot
                self.exit_requested = True
                v.append(("stop", True, "exit requested in DAMP"))
            for name in ("start", "run", "reset"):
                if getattr(req, name):
                    v.append((name, False, "an e-stop is latched: it is cleared only at the robot (the remote "
                                           "or the runtime's terminal)"))
            return
        if req.stop:
            if self.mode in (DAMP, PASSIVE):
                self.exit_requested = True
                v.append(("stop", True, f"exit requested in {MODES[self.mode]}"))
            else:
                self.trip("operator_stop", t)
                v.append(("stop", True, "DAMP"))
            return
        if req.start:
            if self.mode != PASSIVE:
                v.append(("start", False, f"start acts only in PASSIVE (now {MODES[self.mode]})"))
            else:
                why = self._unsafe_to_ramp(state)
                if why:
                    v.append(("start", False, why))
                else:
                    self._ramp_from[:] = state.q
                    self._ramp_k = 0
                    self._go(RAMP, t, "start")
                    v.append(("start", True, "RAMP to the default pose"))
        if req.run:
            if self.mode == HOLD:
                self._go(RUN, t, "run")
                v.append(("run", True, "RUN"))
            else:
                v.append(("run", False, f"run acts only in HOLD (now {MODES[self.mode]})"))
        if req.reset:
            if self.mode != DAMP:
                v.append(("reset", False, f"reset acts only in DAMP (now {MODES[self.mode]})"))
            elif self.fault == FAULT_CODE["operator_estop"] and req.reset_network:
                v.append(("reset", False, "an e-stop is cleared only at the robot (the remote or the runtime's "
                                          "terminal), never over the network"))
            else:
                self.fault = 0
                self.reason = ""
                self._go(PASSIVE, t, "reset")
                v.append(("reset", True, "PASSIVE (zero torque)"))

    def _unsafe_to_ramp(self, state: RobotState) -> str:
        """Why RAMP must not start from ``state`` ("" when it may): a non-finite reading, or a joint outside
        its range (plus the fault margin). Start-up path only (allocates on refusal)."""
        if not state.is_finite():
            return "refused: the robot's reading is not finite (" + ", ".join(
                name for name, a in (("q", state.q), ("dq", state.dq), ("tau_est", state.tau_est),
                                     ("imu_quat_wxyz", state.imu_quat_wxyz), ("gyro", state.gyro),
                                     ("acc", state.acc)) if not np.isfinite(a).all()) + ")"
        out = (state.q < self._lo) | (state.q > self._hi)
        if out.any():
            k = int(np.argmax(out))
            return (f"refused: {self.joints.names[k]} reads {state.q[k]:.2f} rad, outside its range "
                    f"[{self.joints.pos_lower[k]:.2f}, {self.joints.pos_upper[k]:.2f}] rad")
        return ""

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
        """Write this tick's command for the current mode into ``cmd`` (in place), then bound it to the
        joint table (:meth:`bound`)."""
        self._command(state, policy_target, kp, kd, cmd, t)
        self.bound(cmd)

    def bound(self, cmd: RobotCommand) -> None:
        """Clamp ``cmd`` to the robot's joint table whatever produced it: q targets inside the joint ranges
        (a non-finite target becomes the default pose), 0 <= kp <= ``kp_max``, 0 <= kd <= ``kd_max``
        (a non-finite gain becomes 0), dq target and feed-forward torque finite. In place, no allocation."""
        j = self.joints
        q = cmd.q_target
        np.nan_to_num(q, copy=False, nan=np.inf, posinf=np.inf, neginf=np.inf)
        np.isinf(q, out=self._bad)
        np.copyto(q, j.default_pose, where=self._bad)
        np.minimum(q, j.pos_upper, out=q)
        np.maximum(q, j.pos_lower, out=q)
        for g, cap in ((cmd.kp, self._kp_cap), (cmd.kd, self._kd_cap)):
            np.nan_to_num(g, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
            np.minimum(g, cap, out=g)
            np.maximum(g, 0.0, out=g)
        np.nan_to_num(cmd.dq_target, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.nan_to_num(cmd.tau_ff, copy=False, nan=0.0, posinf=0.0, neginf=0.0)

    def _command(self, state: RobotState, policy_target: np.ndarray, kp: np.ndarray, kd: np.ndarray,
                 cmd: RobotCommand, t: float) -> None:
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
            np.copyto(cmd.q_target, policy_target)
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
