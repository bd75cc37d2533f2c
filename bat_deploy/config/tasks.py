"""Tasks: what the robot is asked to do, as a YAML list of segments.

Segments run back to back from the moment the operator puts the runtime in RUN::

    schema: bat-deploy/task@1
    name: default-demo
    segments:
      - {kind: stand, duration_s: 3}
      - {kind: walk, duration_s: 8, vx: 0.5, vy: 0.0, yaw_rate: 0.0}    # m/s, m/s, rad/s
      - {kind: dance, frames: [0, 1000]}                                 # clip frame range (50 Hz)
      - {kind: dance, motion: wave, frames: [120, 400], blend_s: 0.4}   # a motion of the bundle's library

``stand`` and ``walk`` feed the velocity controller's command; ``dance`` feeds the motion tracker's time
step. A dance segment without ``motion`` plays the bundle's default motion (the clip baked into the tracker,
or the library's default); entering a segment at a frame that does not continue the reference shown so far
is blended over ``blend_s`` (``bat_deploy.runtime.reference``).
The scripted schedule asks for pi_C during dance segments and pi_D otherwise; whether and when the
switch actually happens is decided by the switcher's gates.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.schema import Field, Schema
from bat_deploy.core.spec import load_yaml

TASK_SCHEMA = "bat-deploy/task@1"
SEGMENT_KINDS = ("stand", "walk", "dance")
DEFAULT_TASK = Path(__file__).resolve().parents[1] / "data" / "default_task.yaml"
"""The embedded default demo task (stand, walk, stand, dance phrase, stand): the default in simulation."""
ROBOT_TASK = Path(__file__).resolve().parents[1] / "data" / "robot_task.yaml"
"""The default on the real robot: stand in place, steered by the operator (nothing moves by itself)."""
BUILTIN_TASKS = {"demo": DEFAULT_TASK, "stand": ROBOT_TASK}
"""Task names ``--task`` accepts besides files."""
MAX_TASK_S = 24 * 3600.0
"""Longest task (s): a day of standing is plenty; longer is a typo."""
MAX_SEGMENTS = 1000
"""Most segments in one task."""
DEFAULT_BLEND_S = 0.4
"""Time over which a jump in the reference motion is blended out (s): the inertialization of
:mod:`bat_deploy.runtime.reference`."""

_KIND = "stand, walk or dance"
_NAME = Field("string", "Label shown in the summary and the report (default: kind + index).")
_DURATION = Field("number", "Length of the segment (s).", required=True, minimum=0.02, maximum=3600.0)


def _vel(doc: str) -> Field:
    return Field("number", doc, default=0.0, minimum=-1.0, maximum=1.0)


SEGMENT = Schema("task segment", variant_key="kind", variants={
    "stand": Schema("stand segment", {"kind": Field("string", f"Segment kind: {_KIND}.", required=True,
                                                    enum=("stand",)),
                                      "name": _NAME, "duration_s": _DURATION}),
    "walk": Schema("walk segment", {"kind": Field("string", f"Segment kind: {_KIND}.", required=True, enum=("walk",)),
                                    "name": _NAME, "duration_s": _DURATION,
                                    "vx": _vel("Forward velocity, pelvis heading frame (m/s)."),
                                    "vy": _vel("Lateral velocity, pelvis heading frame (m/s, left positive)."),
                                    "yaw_rate": _vel("Yaw rate (rad/s, counter-clockwise positive).")}),
    "dance": Schema("dance segment", {"kind": Field("string", f"Segment kind: {_KIND}.", required=True,
                                                    enum=("dance",)),
                                      "name": _NAME,
                                      "motion": Field("string", "Motion of the bundle's library to play (default: "
                                                                "the bundle's default motion)."),
                                      "frames": Field("array", "Clip frame range [start, end) at the control rate.",
                                                      required=True, min_items=2, max_items=2,
                                                      items=Field("integer", "Clip frame.", minimum=0)),
                                      "blend_s": Field("number", "Inertialization time when the reference jumps "
                                                                 "into this segment (s).", default=DEFAULT_BLEND_S,
                                                       minimum=0.0, maximum=5.0)}),
})
"""One segment of a task (tagged by ``kind``)."""

TASK = Schema("task", {
    "schema": Field("string", "File format tag.", enum=(TASK_SCHEMA,), default=TASK_SCHEMA),
    "name": Field("string", "Task name (default: the file name)."),
    "segments": Field("array", "Segments, run back to back from RUN.", required=True, min_items=1,
                      max_items=MAX_SEGMENTS, items=SEGMENT),
})
"""A task file (``bat-deploy/task@1``); ``docs/schemas/task.schema.json`` is generated from it."""


@dataclass(frozen=True)
class Segment:
    """One task segment.

    Attributes:
        kind: ``stand``, ``walk`` or ``dance``.
        name: Label for reports (defaults to ``<kind><index>``).
        duration_s: Length (s); for dance, (frame_end - frame_start) * control_dt.
        vel: (vx m/s, vy m/s, yaw rate rad/s) for walk; zeros otherwise.
        frames: (start, end) clip frames for dance; None otherwise.
        motion: Motion of the bundle's library a dance plays (None = the bundle's default motion).
        blend_s: Inertialization time when the reference jumps into this dance (s).
    """

    kind: str
    name: str
    duration_s: float
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frames: tuple[int, int] | None = None
    motion: str | None = None
    blend_s: float = DEFAULT_BLEND_S


@dataclass(frozen=True)
class Task:
    """A validated task: segments with their start times (s since RUN)."""

    name: str
    segments: tuple[Segment, ...]
    starts_s: tuple[float, ...]
    source: str

    @property
    def duration_s(self) -> float:
        """Total length (s)."""
        return self.starts_s[-1] + self.segments[-1].duration_s if self.segments else 0.0


def parse_task(doc: object, src: str | Path, control_dt: float = 0.02, clip_frames: int | None = None,
               motions: Mapping[str | None, int | None] | None = None) -> Task:
    """Validate a task mapping into a Task (schema :data:`TASK`). ``clip_frames`` bounds the default motion's
    frame ranges when known; ``motions`` (``Bundle.motion_frames``: name -> frames, None = the default) are
    the motions a segment may name, and bound their frame ranges (None: names are not checked here)."""
    src = str(src)
    if motions is not None and motions.get(None) is not None:
        clip_frames = motions[None]
    TASK.validate(doc, src)
    assert isinstance(doc, dict)
    segs: list[Segment] = []
    starts: list[float] = []
    t = 0.0
    for i, seg in enumerate(doc["segments"]):
        where = f"segments[{i}]"
        kind = seg["kind"]
        name = str(seg.get("name", f"{kind}{i}"))
        if kind == "dance":
            fr = seg["frames"]
            motion = seg.get("motion")
            if not fr[0] < fr[1]:
                raise ConfigError(src, f"{where}.frames", f"is {fr!r}; expected [start, end] clip frames with "
                                                          "0 <= start < end")
            frames = clip_frames
            if motion is not None and motions is not None:
                if motion not in motions:
                    named = ", ".join(str(k) for k in motions if k is not None)
                    raise ConfigError(src, f"{where}.motion", f"is {motion!r}; expected a motion the bundle plays: "
                                      + (named or "none (the bundle has no motion library; add one with "
                                                  "bat-export motions)"))
                frames = motions[motion]
            if frames is not None and fr[1] > frames:
                what = f"motion {motion!r}" if motion is not None else "the clip"
                raise ConfigError(src, f"{where}.frames", f"ends at frame {fr[1]}; {what} has {frames} frames")
            segs.append(Segment(kind, name, (fr[1] - fr[0]) * control_dt, frames=(fr[0], fr[1]), motion=motion,
                                blend_s=float(seg.get("blend_s", DEFAULT_BLEND_S))))
        else:
            vel = (float(seg.get("vx", 0.0)), float(seg.get("vy", 0.0)), float(seg.get("yaw_rate", 0.0)))
            segs.append(Segment(kind, name, float(seg["duration_s"]), vel=vel))
        starts.append(t)
        t += segs[-1].duration_s
        if t > MAX_TASK_S:
            raise ConfigError(src, where, f"ends {t:.0f} s into the task; expected a task of at most "
                                          f"{MAX_TASK_S:.0f} s")
    return Task(name=str(doc.get("name", Path(src).stem)), segments=tuple(segs), starts_s=tuple(starts), source=src)


def load_task(path: str | Path | None = None, control_dt: float = 0.02, clip_frames: int | None = None,
              motions: Mapping[str | None, int | None] | None = None) -> Task:
    """Load a task file (None = the embedded default demo; ``demo`` / ``stand`` name the built-in tasks when
    no such file exists); ``clip_frames`` and ``motions`` as in :func:`parse_task`."""
    if path is None:
        path = DEFAULT_TASK
    elif str(path) in BUILTIN_TASKS and not Path(path).exists():
        path = BUILTIN_TASKS[str(path)]
    path = Path(path)
    return parse_task(load_yaml(path), path, control_dt, clip_frames, motions)
