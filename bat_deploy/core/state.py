"""Robot state and command containers, shaped like the G1's lowstate/lowcmd.

Both are allocated once at start-up and written in place every tick; nothing here allocates per tick.
Frames: the IMU is the pelvis IMU; ``imu_quat_wxyz`` rotates pelvis-frame vectors into the world
(gravity-aligned) frame; ``gyro`` and ``acc`` are in the pelvis frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bat_deploy.core.snapshot import Stateful


@dataclass
class PrivilegedSimState(Stateful):
    """Ground truth that only a simulator knows. Never available on the robot: a bundle whose
    observation terms need one of these fields is rejected for ``--robot`` at load time.

    Attributes:
        base_pos_w: Pelvis position in the world frame (m), shape (3,).
        base_lin_vel_b: Pelvis linear velocity in the pelvis frame (m/s), shape (3,).
        base_lin_vel_w: Pelvis linear velocity in the world frame (m/s), shape (3,).
        torso_pos_w: Torso (``torso_link``) position in the world frame (m), shape (3,).
        foot_contact: Per-foot floor contact (left, right), shape (2,).
        non_foot_contact: True when any non-foot geom touches the floor (a fall).
        valid: True when a simulator filled these fields this tick.
    """

    STATE_FIELDS = ("base_lin_vel_b", "base_lin_vel_w", "base_pos_w", "foot_contact", "non_foot_contact",
                    "torso_pos_w", "valid")

    base_pos_w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_lin_vel_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_lin_vel_w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torso_pos_w: np.ndarray = field(default_factory=lambda: np.zeros(3))
    foot_contact: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))
    non_foot_contact: bool = False
    valid: bool = False


@dataclass
class RemoteState(Stateful):
    """Decoded G1 wireless remote (from ``LowState_.wireless_remote``, or simulated).

    Attributes:
        keys: Raw 16-bit key mask (bit0..15 = R1, L1, start, select, R2, L2, F1, F2, A, B, X, Y,
            up, right, down, left).
        sticks: (lx, ly, rx, ry) in [-1, 1].
    """

    STATE_FIELDS = ("keys", "sticks")

    keys: int = 0
    sticks: np.ndarray = field(default_factory=lambda: np.zeros(4))


@dataclass
class RobotState(Stateful):
    """The newest robot state, in motor (DDS) order, filled in place by a backend.

    Attributes:
        q: Joint positions (rad), shape (n,).
        dq: Joint velocities (rad/s), shape (n,).
        tau_est: Estimated joint torques (Nm), shape (n,).
        imu_quat_wxyz: Pelvis orientation, body-to-world, (w, x, y, z), shape (4,).
        gyro: Pelvis angular velocity in the pelvis frame (rad/s), shape (3,).
        acc: Pelvis specific force in the pelvis frame (m/s^2), shape (3,).
        tick: Robot tick counter (lowstate ``tick``; simulated steps in MuJoCo).
        mode_machine: Robot ``mode_machine`` as reported in lowstate (echoed back in lowcmd).
        remote: Wireless remote inputs.
        stamp_s: Receive time on the runtime's clock (s).
        sim: Privileged ground truth, only valid in simulation (``sim.valid``).
    """

    STATE_FIELDS = ("acc", "dq", "gyro", "imu_quat_wxyz", "mode_machine", "q", "remote", "sim", "stamp_s", "tau_est",
                    "tick")

    num_joints: int
    q: np.ndarray = field(init=False)
    dq: np.ndarray = field(init=False)
    tau_est: np.ndarray = field(init=False)
    imu_quat_wxyz: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    gyro: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tick: int = 0
    mode_machine: int = 0
    remote: RemoteState = field(default_factory=RemoteState)
    stamp_s: float = 0.0
    sim: PrivilegedSimState = field(default_factory=PrivilegedSimState)

    def __post_init__(self) -> None:
        self.q = np.zeros(self.num_joints)
        self.dq = np.zeros(self.num_joints)
        self.tau_est = np.zeros(self.num_joints)

    def is_finite(self) -> bool:
        """True when every measured field the loop reads is finite (checked every tick before use): q, dq,
        tau_est, the IMU quaternion, gyro and accelerometer. The remote's sticks are not checked here: a
        non-finite stick reads as centred (``bat_deploy.operators.remote``). Sums instead of
        ``np.isfinite(...).all()`` so no temporary array is made: a NaN or inf anywhere makes the sum
        non-finite (and so would values near 1e308, which no joint or IMU reading can be)."""
        return math.isfinite(float(self.q.sum()) + float(self.dq.sum()) + float(self.tau_est.sum())
                             + float(self.imu_quat_wxyz.sum()) + float(self.gyro.sum()) + float(self.acc.sum()))


@dataclass
class RobotCommand(Stateful):
    """Per-joint PD command, shaped like ``LowCmd_.motor_cmd``; the motor drivers (or MuJoCo)
    apply ``tau = kp (q_target - q) + kd (dq_target - dq) + tau_ff``, clipped to effort limits.

    Attributes:
        q_target: Position targets (rad), shape (n,).
        dq_target: Velocity targets (rad/s), shape (n,).
        kp: Position gains (Nm/rad), shape (n,).
        kd: Velocity gains (Nm s/rad), shape (n,).
        tau_ff: Feed-forward torques (Nm), shape (n,).
        enable: Motor enable (``motor_cmd.mode`` = 1). False -> zero torque (PASSIVE).
    """

    STATE_FIELDS = ("dq_target", "enable", "kd", "kp", "q_target", "tau_ff")

    num_joints: int
    q_target: np.ndarray = field(init=False)
    dq_target: np.ndarray = field(init=False)
    kp: np.ndarray = field(init=False)
    kd: np.ndarray = field(init=False)
    tau_ff: np.ndarray = field(init=False)
    enable: bool = False

    def __post_init__(self) -> None:
        n = self.num_joints
        self._finite = np.zeros(n, dtype=bool)
        self.q_target = np.zeros(n)
        self.dq_target = np.zeros(n)
        self.kp = np.zeros(n)
        self.kd = np.zeros(n)
        self.tau_ff = np.zeros(n)

    def set_passive(self) -> None:
        """Zero torque: motors disabled, all gains zero."""
        self.enable = False
        self.kp.fill(0.0)
        self.kd.fill(0.0)
        self.tau_ff.fill(0.0)
        self.dq_target.fill(0.0)

    def set_damping(self, kd: float, q_now: np.ndarray) -> None:
        """Damped stop: kp = 0, kd = ``kd`` (Nm s/rad), targets at the current position. A joint whose
        reading is not finite keeps its previous (finite) target: no command ever carries a NaN, even after
        a NaN reading (with kp = 0 the target exerts no torque). No allocation."""
        self.enable = True
        self.kp.fill(0.0)
        self.kd.fill(kd)
        self.tau_ff.fill(0.0)
        self.dq_target.fill(0.0)
        np.isfinite(self.q_target, out=self._finite)
        np.logical_not(self._finite, out=self._finite)
        np.copyto(self.q_target, 0.0, where=self._finite)  # only if a target was never finite
        np.isfinite(q_now, out=self._finite)
        np.copyto(self.q_target, q_now, where=self._finite)
