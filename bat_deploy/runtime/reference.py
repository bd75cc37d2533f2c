"""The reference motion the loop shows the controllers: ``ctx.motion`` and the motion windows, once per tick.

Sources, chosen by :func:`make_reference` from the bundle:

* :class:`LibraryReference` — the bundle's motion library (``bat_deploy.config.motions``): the frame of the
  task's motion at the motion time step, plus every frame a motion-window observation group registered
  (``ctx.motion_window``), written in place (nothing allocated per tick).
* :class:`GraphReference` — no library, and a tracker with the clip baked into its graph: the graph's
  previous ``joint_pos`` / ``joint_vel`` outputs (what the loop always did).
* :class:`NoReference` — neither: nothing reads a reference (the bundle checks refuse a graph that would).

Timing: the frame shown at tick t is the one the task asked for at tick t-1 (the graph convention: the
tracker's outputs of the previous tick are the frame the robot should be at now), so both sources show the
same frame. While the tracker drives and the motion time stands still (a held pose), the velocities shown
are zero.

Blending (library only, and only for trackers that read the reference: a tracker with a baked clip plays
that clip as its graph does): when the shown (motion, frame) does not continue the previous one — a new
motion, or a segment entered at another frame — the jump is inertialized as the BAT paper does when it
concatenates clips: the offset between the reference shown until then and the new motion (joint positions
and velocities, root height, roll and pitch, heading-frame velocity, yaw rate) decays to zero over the
segment's ``blend_s`` with a quintic whose value, slope and curvature vanish at the end (Bollo, "Inertialization:
High-Performance Animation Transitions in Gears of War", GDC 2018). The decay runs in motion time, so a jump
made while the reference rests before a phrase is blended out as the phrase plays. Window rows before the
jump show the motion shown before it (at its own frames); root heading and planar position are the new
motion's own (trackers read heading-frame quantities).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from bat_deploy.config.motions import Motion, MotionLibrary
from bat_deploy.config.tasks import DEFAULT_BLEND_S, Task
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.snapshot import Stateful
from bat_deploy.observations import rotations as rot
from bat_deploy.observations.context import ControllerState, MotionFrame, ObsContext

if TYPE_CHECKING:
    from bat_deploy.config.manifest import Bundle
    from bat_deploy.policy.controller import Controller
    from bat_deploy.runtime.task_runner import TaskRunner


class NoReference(Stateful):
    """No source: ``ctx.motion`` stays invalid and nothing is recorded as the reference."""

    available = False

    def __init__(self, num_joints: int) -> None:
        self.q_ref = np.full(num_joints, np.nan)

    def start(self, tr: TaskRunner) -> None:
        """Nothing to show."""

    def update(self, tr: TaskRunner) -> None:
        """Nothing to show."""


class GraphReference(Stateful):
    """``ctx.motion`` from the tracker graph's previous reference outputs (the clip baked into the graph).

    Attributes:
        q_ref: The reference joint positions shown this tick (rad, motor order), (n,).
    """

    STATE_FIELDS = ("q_ref",)
    available = True

    def __init__(self, ctx: ObsContext, agile: Controller) -> None:
        self.ctx = ctx
        outs = agile.policy.outputs
        self._pos = outs["joint_pos"].reshape(-1)
        self._vel = outs["joint_vel"].reshape(-1) if "joint_vel" in outs else None
        self._agile = agile.state
        self.q_ref = np.full(self._pos.size, np.nan)

    def start(self, tr: TaskRunner) -> None:
        """The graph's outputs are valid only after it ran once (the controller's prime)."""

    def update(self, tr: TaskRunner) -> None:
        """Copy the outputs, which still hold the previous tick's reference, before this tick's inference."""
        self.q_ref[:] = self._pos
        m = self.ctx.motion
        m.joint_pos[:] = self._pos
        if self._vel is not None:
            if self._agile.holding:
                m.joint_vel.fill(0.0)
            else:
                m.joint_vel[:] = self._vel
        m.valid = True


class _Blend(Stateful):
    """A decaying offset over ``n + 7`` channels: joint positions (n), root height, roll, pitch, heading-frame
    linear velocity (3), yaw rate. ``x(t) = x0 + v0 t + d t^2 + c t^3 + b t^4 + a t^5`` for ``0 <= t < t1``."""

    STATE_FIELDS = ("coef", "active", "t1", "entry")

    def __init__(self, n: int) -> None:
        self.n = n
        self.coef = np.zeros((6, n + 7))  # x0, v0, d, c, b, a
        self.active = False
        self.t1 = 0.0
        self.entry = 0.0
        self.src = np.zeros(n + 7)
        self.tgt = np.zeros(n + 7)
        self.tmp = np.zeros(n + 7)
        self.pos = np.zeros(n + 7)
        self.vel = np.zeros(n + 7)

    def channels(self, m: MotionFrame, out: np.ndarray) -> None:
        """The blended channels of frame ``m`` into ``out``."""
        n = self.n
        out[:n] = m.joint_pos
        out[n] = m.root_pos_w[2]
        rot.roll_pitch_of(m.root_quat_wxyz, out[n + 1 : n + 3])
        out[n + 3 : n + 6] = m.root_lin_vel_b
        out[n + 6] = m.yaw_rate

    def begin(self, shown: MotionFrame, target: MotionFrame, entry: float, t1: float) -> None:
        """Start blending from the frame shown so far to ``target`` (the new motion at frame ``entry``)."""
        n, c = self.n, self.coef
        x0, v0, d, c3, b, a = c
        self.channels(shown, self.src)
        self.channels(target, self.tgt)
        np.subtract(self.src, self.tgt, out=x0)
        np.remainder(x0[n + 1 : n + 3] + np.pi, 2 * np.pi, out=x0[n + 1 : n + 3])
        x0[n + 1 : n + 3] -= np.pi
        v0.fill(0.0)
        np.subtract(shown.joint_vel, target.joint_vel, out=v0[:n])
        v0[x0 * v0 > 0.0] = 0.0  # moving away from the target would overshoot: start from rest instead
        # a0 = (-8 v0 t1 - 20 x0) / t1^2; coefficients of Bollo's quintic with x(t1) = x'(t1) = x''(t1) = 0
        a0 = self.tmp
        np.multiply(v0, -8.0 * t1, out=a0)
        a0 -= 20.0 * x0
        a0 /= t1 * t1
        np.multiply(a0, 0.5, out=d)
        np.multiply(a0, -t1 * t1, out=a)
        a -= 6.0 * t1 * v0
        a -= 12.0 * x0
        a /= 2.0 * t1 ** 5
        np.multiply(a0, 3.0 * t1 * t1, out=b)
        b += 16.0 * t1 * v0
        b += 30.0 * x0
        b /= 2.0 * t1 ** 4
        np.multiply(a0, -3.0 * t1 * t1, out=c3)
        c3 -= 12.0 * t1 * v0
        c3 -= 20.0 * x0
        c3 /= 2.0 * t1 ** 3
        self.active, self.t1, self.entry = t1 > 0.0, t1, entry

    def apply(self, out: MotionFrame, t: float) -> None:
        """Add the offset at ``t`` seconds after the jump (position and, for the joints, velocity) to ``out``."""
        if not 0.0 <= t < self.t1:
            return
        n = self.n
        x0, v0, d, c3, b, a = self.coef
        p, v = self.pos, self.vel
        np.multiply(a, t, out=p)  # Horner: ((((a t + b) t + c) t + d) t + v0) t + x0
        p += b
        p *= t
        p += c3
        p *= t
        p += d
        p *= t
        p += v0
        p *= t
        p += x0
        np.multiply(a, 5.0 * t, out=v)
        v += 4.0 * b
        v *= t
        v += 3.0 * c3
        v *= t
        v += 2.0 * d
        v *= t
        v += v0
        out.joint_pos += p[:n]
        out.joint_vel += v[:n]
        out.root_pos_w[2] += p[n]
        rot.roll_pitch_of(out.root_quat_wxyz, self.tmp[:2])
        yaw = rot.yaw_of(out.root_quat_wxyz)
        rot.quat_from_rpy(float(self.tmp[0] + p[n + 1]), float(self.tmp[1] + p[n + 2]), yaw, out.root_quat_wxyz)
        out.root_lin_vel_b += p[n + 3 : n + 6]
        out.yaw_rate += float(p[n + 6])


class LibraryReference(Stateful):
    """``ctx.motion`` and the motion windows from the bundle's motion library at the task's motion time.

    Args:
        library: The bundle's motions. ctx: The shared context (its ``motion`` and ``motion_window``).
        agile: The tracker's state (``holding``). dt: Control period (s per frame). blend: Inertialize jumps.

    Attributes:
        q_ref: The reference joint positions shown this tick (rad, motor order), (n,).
    """

    STATE_FIELDS = ("_motion", "_frame", "_end", "_next", "_src", "_src_frame", "blend")
    available = True

    def __init__(self, library: MotionLibrary, ctx: ObsContext, agile: ControllerState, dt: float,
                 blend: bool = True) -> None:
        self.library = library
        self.ctx = ctx
        self._agile = agile
        self.dt = dt
        self.blending = blend
        self.q_ref = ctx.motion.joint_pos
        self.blend = _Blend(ctx.motion.num_joints)
        self._target = MotionFrame(ctx.motion.num_joints)
        self._task: Task | None = None
        self._segments: list[tuple[Motion, float, float]] = []
        self._motion: Motion = library[None]
        self._frame = 0.0
        self._end = float(self._motion.frames - 1)
        self._next: tuple[Motion, float, float, float] = (self._motion, 0.0, self._end, 0.0)
        self._src: Motion | None = None
        self._src_frame = 0.0

    def _bind(self, task: Task) -> None:
        # per dance segment: (motion, last frame it plays, blend time); start-up and task selection only
        self._task = task
        self._segments = [(self.library[s.motion], float(s.frames[1]) if s.frames else 0.0, s.blend_s)
                          for s in task.segments]

    def _asked(self, tr: TaskRunner) -> tuple[Motion, float, float, float]:
        """(motion, frame, last frame, blend time) the task asks for now."""
        if tr.task is not self._task:
            self._bind(tr.task)
        if tr.ref_segment < 0:
            m = self.library[None]
            return m, tr.frame, float(m.frames - 1), DEFAULT_BLEND_S
        motion, end, blend_s = self._segments[tr.ref_segment]
        return motion, tr.frame, end, blend_s

    def start(self, tr: TaskRunner) -> None:
        """Show the task's first frame (before the controllers prime their histories)."""
        self._next = self._asked(tr)
        self._motion, self._frame, self._end, _ = self._next
        self._show()

    def update(self, tr: TaskRunner) -> None:
        """Show the frame the task asked for at the previous tick (blending a jump), and every window frame."""
        motion, frame, end, blend_s = self._next
        step = frame - self._frame
        jumped = motion is not self._motion or not 0.0 <= step <= 1.0
        if jumped:
            self._jump(motion, frame, blend_s)
        w = self.ctx.motion_window
        w.advance = -1 if jumped or end != self._end else (0 if step == 0.0 else 1)
        self._motion, self._frame, self._end = motion, frame, end
        self._show()
        self._next = self._asked(tr)

    def _jump(self, motion: Motion, frame: float, blend_s: float) -> None:
        self._src, self._src_frame = self._motion, self._frame
        if self.blending and self.ctx.motion.valid and blend_s > 0.0:
            self._sample(self._target, motion, frame, raw=True)
            self.blend.begin(self.ctx.motion, self._target, frame, blend_s)
        else:
            self.blend.active = False
            self.blend.entry = frame

    def _show(self) -> None:
        m = self.ctx.motion
        self._sample(m, self._motion, self._frame, raw=False)
        if self._agile.holding:  # a held pose does not move
            m.joint_vel.fill(0.0)
            m.root_lin_vel_b.fill(0.0)
            m.yaw_rate = 0.0
        m.valid = True
        w = self.ctx.motion_window
        w.stamp += 1
        if w.advance == 0:
            return
        for k in range(len(w.offsets)):
            if w.advance == 1 and not w.edge[k]:
                continue  # a builder shifts its rows: only the newest rows need a frame
            g = min(self._frame + w.offsets[k], self._end)
            if self._src is not None and g < self.blend.entry:  # before the last jump: what was shown then
                self._sample(w.frames[k], self._src, self._src_frame + (g - self.blend.entry), raw=True)
            else:
                self._sample(w.frames[k], self._motion, g, raw=False)
            w.frames[k].valid = True

    def _sample(self, out: MotionFrame, motion: Motion, frame: float, raw: bool) -> None:
        """Library frame ``frame`` of ``motion`` (rounded, clamped to the motion) into ``out``; with the
        current blend's offset unless ``raw``."""
        i = min(max(math.floor(frame + 0.5), 0), motion.frames - 1)
        row = motion.table[i]
        out.data[:] = row
        out.yaw_rate = float(row[-1])
        if not raw and self.blend.active:
            self.blend.apply(out, (frame - self.blend.entry) * self.dt)


def check_task_motions(bundle: Bundle, task: Task) -> None:
    """Refuse a task whose dance segments name a motion the bundle cannot play (``Bundle.motion_frames``)."""
    frames = bundle.motion_frames
    for i, s in enumerate(task.segments):
        if s.frames is not None and s.motion not in frames:
            named = ", ".join(str(k) for k in frames if k is not None) or "none (the bundle has no motion library)"
            raise ConfigError(task.source, f"segments[{i}].motion", f"is {s.motion!r}; expected a motion bundle "
                                                                    f"{bundle.name!r} plays: {named}")


def make_reference(bundle: Bundle, ctx: ObsContext, agile: Controller,
                   tasks: Iterable[Task] = ()) -> NoReference | GraphReference | LibraryReference:
    """The reference source for a runtime of ``bundle`` (see the module docstring); every task it may run
    is checked first (:func:`check_task_motions`)."""
    for task in tasks:
        check_task_motions(bundle, task)
    baked = bundle.controllers["pi_c"].clip_frames is not None and "joint_pos" in agile.policy.outputs
    if bundle.motions is not None:
        return LibraryReference(bundle.motions, ctx, agile.state, bundle.control_dt, blend=not baked)
    if baked:
        return GraphReference(ctx, agile)
    return NoReference(bundle.robot.num_joints)


__all__ = ["GraphReference", "LibraryReference", "NoReference", "check_task_motions", "make_reference"]
