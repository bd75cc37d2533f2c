"""Unitree G1 29-DoF (rev 1.0) joint table.

Motor order is the DDS order of ``LowCmd_.motor_cmd`` / ``LowState_.motor_state`` (slots 0-28; slots
29-34 are unused on 29-DoF units). Every per-joint array below is indexed in this order.

Sources: the G1's published URDF/MJCF parameters (limits, effort, armature) and the gains shipped in
the public holosoma policies. The default PD gains are not free parameters: they follow from the
reflected rotor inertia (armature) as ``kp = I_a * w_n**2`` and ``kd = 2 * zeta * I_a * w_n`` with a
10 Hz natural frequency and ``zeta = 2``; ``tests/test_robot_config.py`` checks that relation and
the table against the compiled MJCF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bat_deploy.core.joints import JointTable

NUM_MOTOR_SLOTS = 35
"""Motor slots in the unitree_hg LowCmd_/LowState_ messages."""


def _joint_group(side: str, names: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{side}_{n}_joint" for n in names)


_LEG = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
_ARM = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw")

JOINT_NAMES: tuple[str, ...] = (
    *_joint_group("left", _LEG),
    *_joint_group("right", _LEG),
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    *_joint_group("left", _ARM),
    *_joint_group("right", _ARM),
)

# Per actuator class: (effort limit Nm, velocity limit rad/s, armature kg m^2).
_ACTUATOR_CLASS: dict[str, tuple[float, float, float]] = {
    "7520_14": (88.0, 32.0, 0.01017752004),  # hip pitch/yaw, waist yaw
    "7520_22": (139.0, 20.0, 0.025101925),  # hip roll, knee
    "5020": (25.0, 37.0, 0.003609725),  # shoulders, elbow, wrist roll
    "4010": (5.0, 22.0, 0.00425),  # wrist pitch/yaw
    "dual_5020": (50.0, 37.0, 0.00721945),  # ankles, waist roll/pitch (two motors through linkage)
}

_CLASS_OF: dict[str, str] = {
    "hip_pitch": "7520_14",
    "hip_yaw": "7520_14",
    "waist_yaw": "7520_14",
    "hip_roll": "7520_22",
    "knee": "7520_22",
    "ankle_pitch": "dual_5020",
    "ankle_roll": "dual_5020",
    "waist_roll": "dual_5020",
    "waist_pitch": "dual_5020",
    "shoulder_pitch": "5020",
    "shoulder_roll": "5020",
    "shoulder_yaw": "5020",
    "elbow": "5020",
    "wrist_roll": "5020",
    "wrist_pitch": "4010",
    "wrist_yaw": "4010",
}

# Position limits (rad), lower/upper, per joint name.
_RANGES: dict[str, tuple[float, float]] = {
    "left_hip_pitch_joint": (-2.5307, 2.8798),
    "left_hip_roll_joint": (-0.5236, 2.9671),
    "left_hip_yaw_joint": (-2.7576, 2.7576),
    "left_knee_joint": (-0.087267, 2.8798),
    "left_ankle_pitch_joint": (-0.87267, 0.5236),
    "left_ankle_roll_joint": (-0.2618, 0.2618),
    "right_hip_pitch_joint": (-2.5307, 2.8798),
    "right_hip_roll_joint": (-2.9671, 0.5236),
    "right_hip_yaw_joint": (-2.7576, 2.7576),
    "right_knee_joint": (-0.087267, 2.8798),
    "right_ankle_pitch_joint": (-0.87267, 0.5236),
    "right_ankle_roll_joint": (-0.2618, 0.2618),
    "waist_yaw_joint": (-2.618, 2.618),
    "waist_roll_joint": (-0.52, 0.52),
    "waist_pitch_joint": (-0.52, 0.52),
    "left_shoulder_pitch_joint": (-3.0892, 2.6704),
    "left_shoulder_roll_joint": (-1.5882, 2.2515),
    "left_shoulder_yaw_joint": (-2.618, 2.618),
    "left_elbow_joint": (-1.0472, 2.0944),
    "left_wrist_roll_joint": (-1.97222, 1.97222),
    "left_wrist_pitch_joint": (-1.61443, 1.61443),
    "left_wrist_yaw_joint": (-1.61443, 1.61443),
    "right_shoulder_pitch_joint": (-3.0892, 2.6704),
    "right_shoulder_roll_joint": (-2.2515, 1.5882),
    "right_shoulder_yaw_joint": (-2.618, 2.618),
    "right_elbow_joint": (-1.0472, 2.0944),
    "right_wrist_roll_joint": (-1.97222, 1.97222),
    "right_wrist_pitch_joint": (-1.61443, 1.61443),
    "right_wrist_yaw_joint": (-1.61443, 1.61443),
}

_DEFAULT_LEG = (-0.312, 0.0, 0.0, 0.669, -0.363, 0.0)
_DEFAULT_POSE: tuple[float, ...] = (
    *_DEFAULT_LEG,
    *_DEFAULT_LEG,
    0.0,
    0.0,
    0.0,
    0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
    0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
)  # fmt: skip

NATURAL_FREQUENCY_HZ = 10.0
"""Natural frequency of the default joint PD loop (Hz)."""
DAMPING_RATIO = 2.0
"""Damping ratio of the default joint PD loop (overdamped)."""


def _kind(name: str) -> str:
    base = name.removesuffix("_joint")
    for side in ("left_", "right_"):
        base = base.removeprefix(side)
    return base


def _build_g1() -> JointTable:
    n = len(JOINT_NAMES)
    cls = [_ACTUATOR_CLASS[_CLASS_OF[_kind(j)]] for j in JOINT_NAMES]
    effort = np.array([c[0] for c in cls])
    vel = np.array([c[1] for c in cls])
    armature = np.array([c[2] for c in cls])
    wn = 2.0 * np.pi * NATURAL_FREQUENCY_HZ
    kp = np.round(armature * wn**2, 2)
    kd = np.round(2.0 * DAMPING_RATIO * armature * wn, 3)
    lower = np.array([_RANGES[j][0] for j in JOINT_NAMES])
    upper = np.array([_RANGES[j][1] for j in JOINT_NAMES])
    return JointTable(
        robot="g1_29dof",
        names=JOINT_NAMES,
        motor_index=np.arange(n, dtype=np.intp),
        pos_lower=lower,
        pos_upper=upper,
        vel_limit=vel,
        effort_limit=effort,
        armature=armature,
        default_pose=np.array(_DEFAULT_POSE, dtype=np.float64),
        kp=kp,
        kd=kd,
    )


G1_29DOF: JointTable = _build_g1()
"""The G1 29-DoF joint table."""

MJCF_PATH: Path = Path(__file__).with_name("g1_29dof.xml")
"""The project's own MJCF of the G1 29-DoF with primitive geometry and a floor named ``floor``."""

LEG_JOINTS = tuple(range(12))
"""Motor indices of the legs (hips, knees, ankles)."""
WAIST_JOINTS = (12, 13, 14)
"""Motor indices of the waist (yaw, roll, pitch)."""
ARM_JOINTS = tuple(range(15, 29))
"""Motor indices of both arms."""
