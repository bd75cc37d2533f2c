"""Observation terms: small functions writing one piece of a policy's observation into ``out``.

Each registered term is a factory ``make(params, joints, spec) -> compute`` that validates its parameters
once at load time and returns ``compute(ctx, ctl, out)``, which runs every tick without allocating.
``dim(params, joints, spec)`` gives the term's width. Terms marked ``sim_only`` read privileged simulator
state and are rejected when a bundle is loaded for the real robot.

Frames and units: angular velocity in the pelvis frame (rad/s, the IMU gyro), joint positions relative to
the robot's default pose (rad), velocities in rad/s, projected gravity as a unit vector in the pelvis
frame. Scales and clips are applied by the builder, not here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.observations import rotations as rot
from bat_deploy.observations.context import ControllerState, ObsContext
from robot_configs.g1_29dof import ARM_JOINTS

Compute = Callable[[ObsContext, ControllerState, np.ndarray], None]
Factory = Callable[[dict[str, Any], JointTable, Any], Compute]
DimFn = Callable[[dict[str, Any], JointTable, Any], int]


@dataclass(frozen=True)
class TermDef:
    """A registered term: its factory, width function, whether it needs sim-only state, and a doc line."""

    make: Factory
    dim: DimFn
    sim_only: bool
    doc: str


TERMS: dict[str, TermDef] = {}
"""Registry of observation term functions by name."""


def term(name: str, dim: int | DimFn, sim_only: bool = False) -> Callable[[Factory], Factory]:
    """Register a term factory under ``name`` with a fixed width or a width function."""

    def deco(make: Factory) -> Factory:
        dim_fn: DimFn = dim if callable(dim) else (lambda p, j, s, _d=dim: _d)
        TERMS[name] = TermDef(make, dim_fn, sim_only, (make.__doc__ or "").strip().splitlines()[0])
        return make

    return deco


def get_term(name: str, source: str, where: str) -> TermDef:
    """Look up a term; unknown names fail listing the valid choices."""
    try:
        return TERMS[name]
    except KeyError:
        raise ConfigError(source, where, f"unknown term function {name!r}; expected one of: "
                                         f"{', '.join(sorted(TERMS))}") from None


def _joint_idx(params: dict[str, Any], joints: JointTable) -> np.ndarray | None:
    """Motor indices of ``params['joints']`` (None = all joints in motor order)."""
    names = params.get("joints")
    if names is None:
        return None
    return joints.indices(list(names))


def _n_joints(params: dict[str, Any], joints: JointTable, spec: Any) -> int:
    names = params.get("joints")
    return joints.num_joints if names is None else len(names)


# --- proprioception ------------------------------------------------------------------------------------


@term("base_ang_vel", 3)
def base_ang_vel(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Pelvis angular velocity from the IMU gyro, pelvis frame (rad/s), (3,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.state.gyro

    return compute


@term("projected_gravity", 3)
def projected_gravity(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Gravity direction in the pelvis frame (unit vector), (3,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.projected_gravity

    return compute


@term("roll_pitch", 2)
def roll_pitch(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Pelvis roll and pitch (rad), (2,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.roll_pitch

    return compute


@term("dof_pos", _n_joints)
def dof_pos(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Joint positions relative to the default pose (rad); ``joints`` selects a subset, (n,)."""
    idx = _joint_idx(params, joints)
    default = joints.default_pose if idx is None else joints.default_pose[idx]
    if idx is None:
        def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
            np.subtract(ctx.state.q, default, out=out)
    else:
        def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
            np.take(ctx.state.q, idx, out=out)
            out -= default
    return compute


@term("dof_vel", _n_joints)
def dof_vel(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Joint velocities (rad/s); ``joints`` selects a subset, (n,)."""
    idx = _joint_idx(params, joints)

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        if idx is None:
            out[:] = ctx.state.dq
        else:
            np.take(ctx.state.dq, idx, out=out)

    return compute


@term("last_action", lambda p, j, s: s.action.dim if s.action else j.num_joints)
def last_action(params: dict, joints: JointTable, spec: Any) -> Compute:
    """This controller's previous raw action (after clip, before scaling), (action dim,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctl.last_action

    return compute


@term("base_lin_vel", 3, sim_only=True)
def base_lin_vel(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Pelvis linear velocity in the pelvis frame (m/s) — simulator ground truth only, (3,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.state.sim.base_lin_vel_b

    return compute


# --- velocity command ----------------------------------------------------------------------------------


@term("command_lin_vel", 2)
def command_lin_vel(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Commanded planar velocity (vx, vy) (m/s), (2,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.command.vel[:2]

    return compute


@term("command_ang_vel", 1)
def command_ang_vel(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Commanded yaw rate (rad/s), (1,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[0] = ctx.command.vel[2]

    return compute


@term("command_stand", 1)
def command_stand(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Stand/walk indicator (1 = stand still), (1,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[0] = ctx.command.stand

    return compute


@term("command_base_height", 1)
def command_base_height(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference pelvis height (m), (1,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[0] = ctx.command.base_height_m

    return compute


@term("command_waist", 3)
def command_waist(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Waist reference joints (yaw, roll, pitch) (rad), (3,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.command.waist_ref

    return compute


@term("command_upper_body", len(ARM_JOINTS))
def command_upper_body(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Arm reference joints, motor order 15-28 (rad), (14,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.command.upper_ref

    return compute


@term("sin_phase", 2)
def sin_phase(params: dict, joints: JointTable, spec: Any) -> Compute:
    """sin of the left/right gait phase, (2,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        np.sin(ctl.phase, out=out)

    return compute


@term("cos_phase", 2)
def cos_phase(params: dict, joints: JointTable, spec: Any) -> Compute:
    """cos of the left/right gait phase, (2,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        np.cos(ctl.phase, out=out)

    return compute


# --- whole-body motion reference -------------------------------------------------------------------------


def _output_dim(name: str) -> DimFn:
    def dim(params: dict, joints: JointTable, spec: Any) -> int:
        outs = [params.get("pos_output", "joint_pos"), params.get("vel_output", "joint_vel")]
        try:
            return sum(math.prod(spec.outputs[o]) for o in outs)
        except KeyError as exc:
            raise ConfigError(spec.source, "outputs", f"term {name!r} needs graph output {exc.args[0]!r}; "
                                                      f"outputs are {sorted(spec.outputs)}") from None
    return dim


@term("motion_command", _output_dim("motion_command"))
def motion_command(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference joint positions and velocities from the graph's previous outputs (absolute rad, rad/s).

    The graph carries the clip; feeding the previous tick's outputs gives the one-frame lag the policy
    was trained with. While the reference is held (``ctl.holding``), the velocities are zero: the clip's
    velocity at a frozen frame would ask for motion that the held pose never makes.
    """
    pos_name = params.get("pos_output", "joint_pos")
    vel_name = params.get("vel_output", "joint_vel")
    n_pos = math.prod(spec.outputs[pos_name])

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:n_pos] = ctl.outputs[pos_name].reshape(-1)
        if ctl.holding:
            out[n_pos:] = 0.0
        else:
            out[n_pos:] = ctl.outputs[vel_name].reshape(-1)

    return compute


@term("motion_ref_ori_b", 6)
def motion_ref_ori_b(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference torso orientation relative to the robot's torso, first two rotation-matrix columns
    row-major (r00 r01 r10 r11 r20 r21), (6,).

    Both orientations have their heading offset removed: the robot's torso yaw captured when this
    controller became active, and the motion's yaw at that time step. The reference quaternion is the
    graph's previous ``ref_quat_xyzw`` output; the torso comes from IMU + waist forward kinematics.
    """
    name = params.get("quat_output", "ref_quat_xyzw")
    if name not in spec.outputs:
        raise ConfigError(spec.source, "outputs", f"term 'motion_ref_ori_b' needs graph output {name!r}")
    ref = np.zeros(4)
    ref_noyaw = np.zeros(4)
    robot_noyaw = np.zeros(4)
    rel = np.zeros(4)

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        xyzw = ctl.outputs[name].reshape(-1)
        ref[0], ref[1], ref[2], ref[3] = xyzw[3], xyzw[0], xyzw[1], xyzw[2]
        rot.remove_yaw(ref, ctl.motion_yaw, ref_noyaw)
        rot.remove_yaw(ctx.torso_quat_wxyz, ctl.robot_yaw, robot_noyaw)
        rot.quat_conj_mul(robot_noyaw, ref_noyaw, rel)
        rot.first_two_columns(rel, out)

    return compute


@term("ref_joint_pos", _n_joints)
def ref_joint_pos(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference joint positions of the current motion frame (absolute rad); ``joints`` subset, (n,)."""
    idx = _joint_idx(params, joints)

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        if idx is None:
            out[:] = ctx.motion.joint_pos
        else:
            np.take(ctx.motion.joint_pos, idx, out=out)

    return compute


@term("ref_base_height", 1)
def ref_base_height(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference root height of the current motion frame (m), (1,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[0] = ctx.motion.root_pos_w[2]

    return compute


@term("ref_roll_pitch", 2)
def ref_roll_pitch(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference root roll and pitch of the current motion frame (rad), (2,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        rot.roll_pitch_of(ctx.motion.root_quat_wxyz, out)

    return compute


@term("ref_lin_vel_b", 3)
def ref_lin_vel_b(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference root linear velocity in its heading frame (m/s), (3,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.motion.root_lin_vel_b

    return compute


@term("ref_yaw_rate", 1)
def ref_yaw_rate(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Reference root yaw rate (rad/s), (1,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[0] = ctx.motion.yaw_rate

    return compute


# --- switcher ------------------------------------------------------------------------------------------


@term("prev_selection", 2)
def prev_selection(params: dict, joints: JointTable, spec: Any) -> Compute:
    """One-hot of the controller selected at the previous tick (pi_d, pi_c), (2,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.selection

    return compute


@term("executed_action", lambda p, j, s: j.num_joints)
def executed_action(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Previous raw action of the controller that drove the robot, 29-DoF space, (n,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.executed_action

    return compute


@term("policy_state", 3)
def policy_state(params: dict, joints: JointTable, spec: Any) -> Compute:
    """Switching state: dwell of the active controller / 5 s (clipped to 1), stability gate open (0/1),
    motion progress in the current segment (0-1), (3,)."""

    def compute(ctx: ObsContext, ctl: ControllerState, out: np.ndarray) -> None:
        out[:] = ctx.policy_state

    return compute
