"""The task runner: steps a :class:`~bat_deploy.config.tasks.Task` once per tick during RUN."""

from __future__ import annotations

import numpy as np

from bat_deploy.config.tasks import Segment, Task
from bat_deploy.core.enums import Slot
from bat_deploy.core.snapshot import Stateful

TASK_CLOCKS = ("controller", "time")
"""How a dance phrase advances: only while the tracker drives, or in real time from its segment's start."""


class TaskRunner(Stateful):
    """Steps a task once per tick during RUN: which segment runs, the velocity command, the motion time
    step and the controller the schedule asks for.

    Stand and walk segments last their duration. A dance segment starts its clip when the agile
    controller takes over and ends when its last frame has been played; until the hand-back the reference
    is held at the phrase's last frame. Before a dance, the tracker's time step rests at that phrase's
    first frame so its reference (and histories) are ready when it takes over.

    Clocks: ``controller`` (deployment) advances a phrase only while the tracker drives; ``time`` (the
    BAT paper's evaluation setting) plays a phrase in real time from the moment its segment begins, whichever
    controller is active.

    Attributes:
        index: Current segment index. frame: Motion time step to feed the tracker (frames).
        ref_segment: The dance segment whose motion ``frame`` refers to (the current one, or the next dance
            while resting before it; -1 when no dance is left: ``frame`` then rests at the default motion's 0).
        done: True once the last segment has finished.
    """

    STATE_FIELDS = ("index", "seg_ticks", "frame", "ref_segment", "done", "seg_start_s", "seg_end_s")

    def __init__(self, task: Task, control_dt: float, clock: str = "controller") -> None:
        if clock not in TASK_CLOCKS:
            raise ValueError(f"unknown task clock {clock!r}; choose one of: {', '.join(TASK_CLOCKS)}")
        self.task = task
        self.clock = clock
        self.dt = control_dt
        self.index = 0
        self.seg_ticks = 0
        self.ref_segment = -1
        self.frame = self._rest_at_next_dance(0)
        self.done = False
        self.seg_start_s: list[float] = [0.0] * len(task.segments)
        self.seg_end_s: list[float] = [float("nan")] * len(task.segments)

    def _rest_at_next_dance(self, i: int) -> float:
        """The first frame of the next dance from segment ``i`` on (0 when none); sets ``ref_segment``."""
        for j in range(i, len(self.task.segments)):
            frames = self.task.segments[j].frames
            if frames is not None:
                self.ref_segment = j
                return float(frames[0])
        self.ref_segment = -1
        return 0.0

    @property
    def segment(self) -> Segment:
        """The current segment."""
        return self.task.segments[self.index]

    @property
    def progress(self) -> float:
        """Fraction of the current segment done (0-1)."""
        s = self.segment
        if s.frames is not None:
            return min(1.0, (self.frame - s.frames[0]) / (s.frames[1] - s.frames[0]))
        return min(1.0, self.seg_ticks * self.dt / s.duration_s)

    def step(self, t_s: float, agile_active: bool, vel_out: np.ndarray) -> Slot:
        """Advance one tick at run time ``t_s`` (s since RUN); writes the velocity command (vx m/s, vy m/s,
        yaw rate rad/s) into ``vel_out`` (3,) and returns the slot the schedule asks for."""
        s = self.segment
        if self.clock == "time" and not self.done and s.frames is not None:
            agile_active = True  # the paper's clock: a phrase plays whichever controller drives
        if not self.done:
            finished = False
            if s.frames is not None:
                if agile_active:
                    self.frame = min(self.frame + 1.0, float(s.frames[1]))
                    finished = self.frame >= s.frames[1]
            else:
                finished = (self.seg_ticks + 1) * self.dt >= s.duration_s - 1e-9
            self.seg_ticks += 1
            if finished:
                self.seg_end_s[self.index] = t_s
                if self.index + 1 < len(self.task.segments):
                    self.index += 1
                    self.seg_ticks = 0
                    self.seg_start_s[self.index] = t_s
                    nxt = self.segment
                    if nxt.frames is not None:
                        self.frame = float(nxt.frames[0])
                        self.ref_segment = self.index
                else:
                    self.done = True
            s = self.segment
        if s.frames is None and not agile_active:
            self.frame = self._rest_at_next_dance(self.index)
        vel_out[0], vel_out[1], vel_out[2] = s.vel if not self.done else (0.0, 0.0, 0.0)
        if s.frames is not None and not self.done:
            return Slot.AGILE
        return Slot.STABLE


__all__ = ["TASK_CLOCKS", "TaskRunner"]
