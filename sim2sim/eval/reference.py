"""The agile tracker's reference motion as a table: from the bundle's motion library, or read once from its graph.

The default tracker (holosoma PPO dance WBT) bakes its clip into the ONNX graph: the reference outputs
(``joint_pos``, ``joint_vel``, ``ref_pos_xyz``, ``ref_quat_xyzw``) depend only on the ``time_step`` input.
Reading every frame once (~0.2 s for 6574 frames) gives the evaluation what a motion file would: the
reference at any frame, whichever controller is active, plus derived quantities for the switching reward
and the heuristic (heading-frame root velocity, yaw rate, joint-speed norm). A bundle with a motion library
gives one table per motion (:func:`reference_clips`); the library's dance converted from the graph
(``bat-export motions --from-graph``) gives the same table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bat_deploy.config.bundle import Bundle
from bat_deploy.config.motions import Motion
from bat_deploy.policy.onnx_runner import OnnxPolicy


@dataclass(frozen=True)
class ClipReference:
    """Per-frame reference of a motion clip (50 Hz frames, motor order).

    Attributes:
        joint_pos: Reference joint positions (rad), shape (F, n).
        joint_vel: Reference joint velocities (rad/s), shape (F, n).
        root_pos_w: Reference root position (m, motion frame), shape (F, 3).
        root_yaw: Reference root heading (rad), shape (F,).
        vel_h: Reference root velocity in its heading frame (vx m/s, vy m/s, yaw rate rad/s), shape (F, 3).
        joint_speed: Norm of ``joint_vel`` over all joints (rad/s), shape (F,).
        dt: Frame period (s).
    """

    joint_pos: np.ndarray
    joint_vel: np.ndarray
    root_pos_w: np.ndarray
    root_yaw: np.ndarray
    vel_h: np.ndarray
    joint_speed: np.ndarray
    dt: float

    @property
    def frames(self) -> int:
        """Number of frames F."""
        return int(self.joint_pos.shape[0])

    def index(self, frame: float) -> int:
        """Table row of a (possibly fractional) motion time step, clamped to the clip."""
        return int(min(max(round(frame), 0), self.frames - 1))


def _yaw_xyzw(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def clip_reference(bundle: Bundle, slot: str = "pi_c") -> ClipReference:
    """Read the clip baked into ``bundle``'s tracker (``clip_frames`` frames) into a :class:`ClipReference`."""
    e = bundle.controllers[slot]
    if e.clip_frames is None:
        raise ValueError(f"controller {slot} of bundle {bundle.name} has no clip_frames; not a motion tracker")
    pol = OnnxPolicy(e.onnx_path, e.spec)
    n, frames, dt = bundle.robot.num_joints, int(e.clip_frames), bundle.control_dt
    jp, jv = np.zeros((frames, n)), np.zeros((frames, n))
    pos, quat = np.zeros((frames, 3)), np.zeros((frames, 4))
    ts = next(i.name for i in e.spec.inputs if i.source == "time_step")
    pol.inputs[e.spec.obs_input.name].fill(0.0)
    for f in range(frames):
        pol.inputs[ts][0, 0] = f
        pol.run()
        jp[f] = pol.outputs["joint_pos"].reshape(-1)
        jv[f] = pol.outputs["joint_vel"].reshape(-1)
        pos[f] = pol.outputs["ref_pos_xyz"].reshape(-1)
        quat[f] = pol.outputs["ref_quat_xyzw"].reshape(-1)
    yaw = _yaw_xyzw(quat)
    v_w = np.gradient(pos, dt, axis=0)
    c, s = np.cos(yaw), np.sin(yaw)
    vel_h = np.stack([c * v_w[:, 0] + s * v_w[:, 1], -s * v_w[:, 0] + c * v_w[:, 1],
                      np.gradient(np.unwrap(yaw), dt)], axis=1)
    return ClipReference(jp, jv, pos, yaw, vel_h, np.linalg.norm(jv, axis=1), dt)


def motion_clip(motion: Motion) -> ClipReference:
    """The table of one library motion."""
    vel_h = np.stack([motion.root_lin_vel_b[:, 0], motion.root_lin_vel_b[:, 1], motion.yaw_rate], axis=1)
    return ClipReference(motion.joint_pos, motion.joint_vel, motion.root_pos, motion.root_rpy[:, 2], vel_h,
                         np.linalg.norm(motion.joint_vel, axis=1), 1.0 / motion.fps)


def reference_clips(bundle: Bundle) -> dict[str | None, ClipReference]:
    """Motion name -> table (None = the default motion): every library motion, else the graph's clip."""
    if bundle.motions is None:
        return {None: clip_reference(bundle)}
    clips: dict[str | None, ClipReference] = {k: motion_clip(m) for k, m in bundle.motions.motions.items()}
    clips[None] = clips[bundle.motions.default]
    return clips


__all__ = ["ClipReference", "clip_reference", "motion_clip", "reference_clips"]
