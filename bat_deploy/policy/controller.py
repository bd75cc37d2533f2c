"""A controller = spec + observation builder + ONNX graph + action decoder + PD gains.

The runtime runs BOTH controllers every tick (so their histories stay warm) and writes only the active
one's targets. :meth:`Controller.observe` and :meth:`Controller.infer` are split so the loop can time
each stage; neither allocates.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bat_deploy.core.joints import JointTable
from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.spec import ControllerSpec
from bat_deploy.observations import rotations as rot
from bat_deploy.observations.builder import ObservationBuilder
from bat_deploy.observations.context import ControllerState, ObsContext
from bat_deploy.policy.action import ActionDecoder
from bat_deploy.policy.onnx_runner import OnnxPolicy


class Controller(Stateful):
    """One policy wired to the robot.

    Attributes:
        name: Slot name (``pi_d`` or ``pi_c``).
        spec: Its controller spec.
        kp, kd: PD gains used while it is active (Nm/rad, Nm s/rad), shape (n,).
        q_target: Position targets from the last :meth:`infer` (rad), shape (n,).
        state: Its ControllerState (previous action, outputs, phase, heading offsets).
    """

    STATE_FIELDS = ("q_target", "_ref", "state", "obs", "decoder", "policy")

    def __init__(self, name: str, spec: ControllerSpec, onnx_path: str | Path, joints: JointTable,
                 ctx: ObsContext, kp: np.ndarray, kd: np.ndarray, control_dt: float, label: str | None = None,
                 policy: OnnxPolicy | None = None) -> None:
        self.name = name
        self.spec = spec
        self.ctx = ctx
        self.policy = policy if policy is not None else OnnxPolicy(onnx_path, spec, label=label)
        self.kp = np.asarray(kp, dtype=np.float64)
        self.kd = np.asarray(kd, dtype=np.float64)
        phase_dt = 2.0 * math.pi * control_dt / spec.phase_period_s
        self.state = ControllerState(spec.action.dim, self.policy.outputs, phase_dt)
        self.obs = ObservationBuilder(spec, joints, ctx, self.state, out=self.policy.inputs[spec.obs_input.name])
        self.decoder = ActionDecoder(spec.action, joints, spec.source)
        self.q_target = joints.default_pose.copy()
        self._raw_action = self.policy.outputs[spec.action.output].reshape(-1)
        ts = [i.name for i in spec.inputs if i.source == "time_step"]
        self._time_input = self.policy.inputs[ts[0]] if ts else None
        self._has_ref_quat = "ref_quat_xyzw" in self.policy.outputs
        self._ref = np.zeros(4)

    @property
    def is_motion(self) -> bool:
        """True for a whole-body motion tracker (fed a motion time step)."""
        return self.spec.reference == "motion"

    def set_time_step(self, frame: float) -> None:
        """Motion time step (frames of the clip baked into the graph) for the next :meth:`infer`. While
        active, a time step that does not advance marks the reference as held (``state.holding``)."""
        st = self.state
        st.holding = st.active and float(st.time_step[0, 0]) == frame
        st.time_step[0, 0] = frame
        if self._time_input is not None:
            self._time_input[0, 0] = frame

    def _capture_headings(self) -> None:
        self.state.robot_yaw = rot.yaw_of(self.ctx.torso_quat_wxyz)
        if self._has_ref_quat:
            xyzw = self.policy.outputs["ref_quat_xyzw"].reshape(-1)
            self._ref[0], self._ref[1], self._ref[2], self._ref[3] = xyzw[3], xyzw[0], xyzw[1], xyzw[2]
            self.state.motion_yaw = rot.yaw_of(self._ref)

    def prime(self) -> None:
        """Before the first tick: run the graph once so its reference outputs are valid, then fill
        every observation history with the current frame."""
        if self._time_input is not None:
            self.policy.inputs[self.spec.obs_input.name].fill(0.0)
            self.policy.run()
        self.state.last_action.fill(0.0)
        self._capture_headings()
        self.obs.reset()

    def activate(self) -> None:
        """Become the controller that drives the robot: zero its previous action (the incoming policy
        starts from a neutral action) and latch the heading offsets."""
        self.state.active = True
        self.state.last_action.fill(0.0)
        self._capture_headings()

    def deactivate(self) -> None:
        """Stop driving the robot (it keeps observing and inferring)."""
        self.state.active = False

    def observe(self) -> None:
        """Build this tick's observation into the graph's input buffer."""
        if not self.state.active:
            self._capture_headings()
        if self.spec.reference == "velocity":
            self.state.advance_phase(self.ctx.command)
        self.obs.build()

    def infer(self) -> None:
        """Run the graph and decode its action into :attr:`q_target`."""
        self.policy.run()
        self.decoder.decode(self._raw_action, self.state.last_action, self.q_target)
