"""Unitree ``unitree_hg`` low-level message types (G1) for cyclonedds-python 11.

Wire-exact with Unitree's ``unitree_sdk2`` IDL (``include/unitree/idl/hg/*.hpp``): all structs are
``final`` and sequential, and the DDS type names are ``unitree_hg::msg::dds_::<Name>``. Every ``uint8``
field and ``uint8`` array is declared as ``types.byte``, never ``types.uint8``: cyclonedds 11 gives
``uint8`` the XTypes kind TK_UINT8, which Cyclone 0.10.x peers (Unitree's C++ SDK, the robot) do not
know and crash on during type lookup. With ``byte`` the XTypes type identities equal Unitree's exactly;
``tests/test_dds_types.py`` pins them.

These classes are the identity the DDS entities are created with (participant, topic, type lookup).
Per-tick (de)serialization does not go through them (it costs ~350 us per message in Python); see
:mod:`bat_deploy.backends.dds.codec` for the fixed-layout fast path over the same bytes.

Units: positions rad, velocities rad/s, torques Nm, gains Nm/rad and Nm s/rad, IMU quaternion
(w, x, y, z) body-to-world, gyroscope rad/s and accelerometer m/s^2 in the IMU (pelvis) frame.
"""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t
from cyclonedds.idl.annotations import extensibility

NUM_MOTORS = 35
"""Motor slots in LowCmd_/LowState_ (29 used on a 29-DoF G1)."""
REMOTE_BYTES = 40
"""Bytes of the raw wireless-remote frame in LowState_."""


@dataclass
@extensibility("final")
class MotorCmd_(IdlStruct, typename="unitree_hg.msg.dds_.MotorCmd_"):
    """One motor's PD command: ``mode`` 1 = enable, 0 = disable."""

    mode: t.byte = 0
    q: t.float32 = 0.0
    dq: t.float32 = 0.0
    tau: t.float32 = 0.0
    kp: t.float32 = 0.0
    kd: t.float32 = 0.0
    reserve: t.uint32 = 0


@dataclass
@extensibility("final")
class LowCmd_(IdlStruct, typename="unitree_hg.msg.dds_.LowCmd_"):
    """``rt/lowcmd``: ``mode_pr`` 0 = PR, 1 = AB; ``mode_machine`` echoed from lowstate; ``crc`` over the
    C layout (see :mod:`bat_deploy.backends.dds.crc`)."""

    mode_pr: t.byte = 0
    mode_machine: t.byte = 0
    motor_cmd: t.array[MotorCmd_, NUM_MOTORS] = field(
        default_factory=lambda: [MotorCmd_() for _ in range(NUM_MOTORS)])
    reserve: t.array[t.uint32, 4] = field(default_factory=lambda: [0] * 4)
    crc: t.uint32 = 0


@dataclass
@extensibility("final")
class IMUState_(IdlStruct, typename="unitree_hg.msg.dds_.IMUState_"):
    """IMU sample: quaternion (w, x, y, z), gyroscope (rad/s), accelerometer (m/s^2), rpy (rad),
    temperature (C)."""

    quaternion: t.array[t.float32, 4] = field(default_factory=lambda: [0.0] * 4)
    gyroscope: t.array[t.float32, 3] = field(default_factory=lambda: [0.0] * 3)
    accelerometer: t.array[t.float32, 3] = field(default_factory=lambda: [0.0] * 3)
    rpy: t.array[t.float32, 3] = field(default_factory=lambda: [0.0] * 3)
    temperature: t.int16 = 0


@dataclass
@extensibility("final")
class MotorState_(IdlStruct, typename="unitree_hg.msg.dds_.MotorState_"):
    """One motor's measured state."""

    mode: t.byte = 0
    q: t.float32 = 0.0
    dq: t.float32 = 0.0
    ddq: t.float32 = 0.0
    tau_est: t.float32 = 0.0
    temperature: t.array[t.int16, 2] = field(default_factory=lambda: [0] * 2)
    vol: t.float32 = 0.0
    sensor: t.array[t.uint32, 2] = field(default_factory=lambda: [0] * 2)
    motorstate: t.uint32 = 0
    reserve: t.array[t.uint32, 4] = field(default_factory=lambda: [0] * 4)


@dataclass
@extensibility("final")
class LowState_(IdlStruct, typename="unitree_hg.msg.dds_.LowState_"):
    """``rt/lowstate``: robot tick, IMU, 35 motor states, raw wireless remote, CRC."""

    version: t.array[t.uint32, 2] = field(default_factory=lambda: [0] * 2)
    mode_pr: t.byte = 0
    mode_machine: t.byte = 0
    tick: t.uint32 = 0
    imu_state: IMUState_ = field(default_factory=lambda: IMUState_())
    motor_state: t.array[MotorState_, NUM_MOTORS] = field(
        default_factory=lambda: [MotorState_() for _ in range(NUM_MOTORS)])
    wireless_remote: t.array[t.byte, REMOTE_BYTES] = field(default_factory=lambda: [0] * REMOTE_BYTES)
    reserve: t.array[t.uint32, 4] = field(default_factory=lambda: [0] * 4)
    crc: t.uint32 = 0


TOPIC_LOWCMD = "rt/lowcmd"
TOPIC_LOWSTATE = "rt/lowstate"
