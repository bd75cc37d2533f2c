"""Action decoding: raw policy action -> joint position targets in motor order.

``q* = offset + scale * remap(clip(a))``: the raw action is clipped, scattered into the robot's joint
space (joints the policy does not drive keep the offset, i.e. the default pose) and scaled per joint.
"""

from __future__ import annotations

import numpy as np

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.joints import JointTable
from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.spec import ActionSpec


class ActionDecoder(Stateful):
    """Turns a raw action (dim,) into PD position targets (num_joints,), in place.

    Attributes:
        index: Motor index of each action dim, shape (dim,).
        scale: Per-action-dim scale (rad per unit), shape (dim,).
        offset: Per-joint offset (rad), shape (num_joints,).
        clip: Raw-action clip or None.
    """

    STATE_FIELDS = ("full", "_scaled")

    def __init__(self, spec: ActionSpec, joints: JointTable, source: str = "<spec>") -> None:
        self.spec = spec
        if spec.joints is None:
            if spec.dim != joints.num_joints:
                raise ConfigError(source, "action.joints", f"action has {spec.dim} dims but {joints.robot} has "
                                                           f"{joints.num_joints} joints; list the driven joints")
            self.index = np.arange(joints.num_joints)
        else:
            try:
                self.index = joints.indices(list(spec.joints))
            except KeyError as exc:
                raise ConfigError(source, "action.joints", str(exc.args[0])) from None
        self.scale = np.broadcast_to(np.asarray(spec.scale, dtype=np.float64), (spec.dim,)).copy()
        if isinstance(spec.offset, str):
            self.offset = joints.default_pose.copy()
        else:
            if len(spec.offset) != joints.num_joints:
                raise ConfigError(source, "action.offset", f"has {len(spec.offset)} values; expected "
                                                           f"{joints.num_joints}")
            self.offset = np.asarray(spec.offset, dtype=np.float64)
        self.clip = spec.clip
        self._scaled = np.zeros(spec.dim)
        self._identity = bool(np.array_equal(self.index, np.arange(joints.num_joints)))
        self._offset_driven = self.offset[self.index].copy()
        self.full = np.zeros(joints.num_joints)
        """The last raw action scattered into joint space (zeros at unmapped joints), shape (num_joints,)."""

    def decode(self, raw: np.ndarray, action_out: np.ndarray, q_target_out: np.ndarray) -> None:
        """Clip ``raw`` into ``action_out`` (dim,) and write targets into ``q_target_out`` (num_joints,)."""
        if self.clip is not None:
            np.minimum(raw, self.clip, out=action_out)
            np.maximum(action_out, -self.clip, out=action_out)
        else:
            action_out[:] = raw
        np.multiply(action_out, self.scale, out=self._scaled)
        if self._identity:
            np.add(self.offset, self._scaled, out=q_target_out)
            self.full[:] = action_out
            return
        q_target_out[:] = self.offset
        self._scaled += self._offset_driven
        np.put(q_target_out, self.index, self._scaled)
        np.put(self.full, self.index, action_out)
