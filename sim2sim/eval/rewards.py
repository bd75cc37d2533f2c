"""The switching reward of the BAT paper (Sec. "Reward and Optimization"), per control tick.

    r_t = w_vel r_vel + w_pose r_pose + w_reg r_reg + w_alive            (while the robot stands)
    r_vel  = exp(-|v_cmd - v|^2 / sigma_v) + exp(-(w_cmd - w)^2 / sigma_w)
    r_pose = exp(-|q_lower - q_ref_lower|^2 / sigma_q)
    r_reg  = -beta_tau |tau|^2 - beta_da |a_t - a_{t-1}|^2

``r_guide`` (the paper's fourth term) is the learned switcher's alignment with D_Op and does not exist for
the controllers themselves, so the oracle and the metrics use the other three plus survival: ``w_alive``
per tick standing, ``-fall_penalty`` once at a fall, and 0 afterwards.

What "the reference" is per segment kind: ``walk`` -> the commanded velocity, no pose term (r_pose = 1);
``stand`` -> zero velocity and the stance (the joint table's default pose); ``dance`` -> the clip's root
velocity (heading frame) and the clip's joint positions at the task's current frame. ``v`` is the pelvis
velocity in its heading frame (m/s, privileged simulator truth) and ``w`` the world-frame yaw rate (rad/s).
Lower body = the 12 leg joints (motor order 0-11). ``a`` is the executed controller's raw action (29-d).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from bat_deploy.core.snapshot import Stateful
from sim2sim.eval.reference import ClipReference

LEGS = slice(0, 12)
"""Leg joints in the G1 29-DoF motor order."""
ARMS = slice(15, 29)
"""Arm joints (shoulders, elbows, wrists) in the G1 29-DoF motor order."""
KIND_CODE = {"stand": 0, "walk": 1, "dance": 2}
"""Segment kinds as small integers (traces, D_Op files)."""


@dataclass(frozen=True)
class RewardConfig:
    """Weights and scales of the switching reward (defaults documented in docs/eval.md).

    Attributes:
        w_vel, w_pose, w_reg, w_alive: Term weights.
        sigma_v: Linear-velocity scale ((m/s)^2). sigma_w: yaw-rate scale ((rad/s)^2).
        sigma_q: Lower-body pose scale (rad^2, summed over the 12 leg joints).
        beta_tau: Torque penalty (1/(Nm)^2). beta_da: Action-rate penalty.
        fall_penalty: Subtracted once at a fall.
    """

    w_vel: float = 1.0
    w_pose: float = 2.0
    w_reg: float = 1.0
    w_alive: float = 1.0
    sigma_v: float = 0.25
    sigma_w: float = 0.25
    sigma_q: float = 0.5
    beta_tau: float = 1e-5
    beta_da: float = 0.01
    fall_penalty: float = 50.0


def heading_velocity(quat_wxyz: np.ndarray, lin_vel_w: np.ndarray, gyro_b: np.ndarray,
                     out: np.ndarray) -> np.ndarray:
    """Pelvis (vx, vy) in its heading frame (m/s) and world yaw rate (rad/s) into ``out`` (3,)."""
    w, x, y, z = quat_wxyz
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    c, s = math.cos(yaw), math.sin(yaw)
    out[0] = c * lin_vel_w[0] + s * lin_vel_w[1]
    out[1] = -s * lin_vel_w[0] + c * lin_vel_w[1]
    # world z of R @ gyro: third row of the rotation matrix
    out[2] = ((2 * (x * z - w * y)) * gyro_b[0] + (2 * (y * z + w * x)) * gyro_b[1]
              + (1 - 2 * (x * x + y * y)) * gyro_b[2])
    return out


def reward_terms(cfg: RewardConfig, v_cmd: np.ndarray, v: np.ndarray, q_lower: np.ndarray,
                 q_ref_lower: np.ndarray | None, tau: np.ndarray, da: np.ndarray) -> tuple[float, float, float]:
    """(r_vel, r_pose, r_reg) of one tick. ``q_ref_lower`` None means no pose reference (r_pose = 1)."""
    dv = (v_cmd[0] - v[0]) ** 2 + (v_cmd[1] - v[1]) ** 2
    r_vel = math.exp(-dv / cfg.sigma_v) + math.exp(-((v_cmd[2] - v[2]) ** 2) / cfg.sigma_w)
    r_pose = 1.0 if q_ref_lower is None else math.exp(-float(np.sum((q_lower - q_ref_lower) ** 2)) / cfg.sigma_q)
    r_reg = -cfg.beta_tau * float(np.dot(tau, tau)) - cfg.beta_da * float(np.dot(da, da))
    return r_vel, r_pose, r_reg


def total_reward(cfg: RewardConfig, r_vel: float, r_pose: float, r_reg: float) -> float:
    """Weighted sum of the terms plus the survival bonus (a standing robot's tick)."""
    return cfg.w_vel * r_vel + cfg.w_pose * r_pose + cfg.w_reg * r_reg + cfg.w_alive


class TickReward(Stateful):
    """Evaluates the switching reward once per tick from a running :class:`bat_deploy.runtime.loop.Runtime`.

    Also holds what the tick's reference IS (for traces and metrics): ``v_cmd`` (3,), ``q_ref`` (n,) or
    NaN, ``frame`` (clip row or -1), ``kind`` (segment kind code). Stateful (previous action, fallen);
    it is part of a simulation snapshot.

    Attributes:
        fallen: True once a fall was seen (non-foot floor contact or DAMP after RUN).
        last: (r, r_vel, r_pose, r_reg) of the last tick.
    """

    STATE_FIELDS = ("v", "v_cmd", "q_ref", "prev_action", "da", "frame", "kind", "fallen", "has_prev", "last")

    def __init__(self, clip: ClipReference, default_pose: np.ndarray, cfg: RewardConfig | None = None,
                 clips: Mapping[str | None, ClipReference] | None = None) -> None:
        self.cfg = cfg or RewardConfig()
        self.clip = clip
        self.clips = clips or {None: clip}  # per library motion (a dance segment's ``motion``)
        self.default_pose = np.asarray(default_pose, dtype=float)
        n = self.default_pose.size
        self.v = np.zeros(3)
        self.v_cmd = np.zeros(3)
        self.q_ref = np.full(n, np.nan)
        self.prev_action = np.zeros(n)
        self.da = np.zeros(n)
        self.frame = -1
        self.kind = 0
        self.fallen = False
        self.has_prev = False
        self.last = (0.0, 0.0, 0.0, 0.0)

    def reference(self, rt: object) -> None:
        """Fill ``v_cmd``, ``q_ref``, ``frame``, ``kind`` for the runtime's current tick."""
        tr = rt.task_runner  # type: ignore[attr-defined]
        seg = tr.segment
        self.kind = KIND_CODE[seg.kind] if not tr.done else 0
        if seg.frames is not None and not tr.done:
            # the runtime's convention: the robot is measured against the previous tick's reference frame
            clip = self.clips.get(seg.motion, self.clip)
            self.frame = clip.index(tr.frame - 1.0)
            self.q_ref[:] = clip.joint_pos[self.frame]
            self.v_cmd[:] = clip.vel_h[self.frame]
        else:
            self.frame = -1
            self.v_cmd[:] = rt.ctx.command.vel  # type: ignore[attr-defined]
            if seg.kind == "stand" or tr.done:
                self.q_ref[:] = self.default_pose
            else:
                self.q_ref[:] = np.nan

    def step(self, rt: object) -> float:
        """Reward of this tick (call once per RUN tick, after the command was written)."""
        self.reference(rt)
        st = rt.state  # type: ignore[attr-defined]
        fell_now = not self.fallen and (bool(st.sim.non_foot_contact) or rt.sm.mode_name == "DAMP")  # type: ignore[attr-defined]
        if self.fallen:
            self.last = (0.0, 0.0, 0.0, 0.0)
            return 0.0
        if fell_now:
            self.fallen = True
            self.last = (-self.cfg.fall_penalty, 0.0, 0.0, 0.0)
            return -self.cfg.fall_penalty
        heading_velocity(st.imu_quat_wxyz, st.sim.base_lin_vel_w, st.gyro, self.v)
        active = rt.controllers[rt.switcher.active]  # type: ignore[attr-defined]
        a = active.decoder.full
        if self.has_prev:
            np.subtract(a, self.prev_action, out=self.da)
        else:
            self.da.fill(0.0)
        self.prev_action[:] = a
        self.has_prev = True
        ref = None if np.isnan(self.q_ref[0]) else self.q_ref[LEGS]
        rv, rp, rr = reward_terms(self.cfg, self.v_cmd, self.v, st.q[LEGS], ref, st.tau_est, self.da)
        r = total_reward(self.cfg, rv, rp, rr)
        self.last = (r, rv, rp, rr)
        return r


__all__ = ["ARMS", "KIND_CODE", "LEGS", "RewardConfig", "TickReward", "heading_velocity", "reward_terms",
           "total_reward"]
