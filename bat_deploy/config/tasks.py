"""Tasks: what the robot is asked to do, as a YAML list of segments.

Segments run back to back from the moment the operator puts the runtime in RUN::

    schema: bat-deploy/task@1
    name: default-demo
    segments:
      - {kind: stand, duration_s: 3}
      - {kind: walk, duration_s: 8, vx: 0.5, vy: 0.0, yaw_rate: 0.0}    # m/s, m/s, rad/s
      - {kind: dance, frames: [0, 1000]}                                 # clip frame range (50 Hz)

``stand`` and ``walk`` feed the velocity controller's command; ``dance`` feeds the motion tracker's time
step. The scripted schedule asks for pi_C during dance segments and pi_D otherwise; whether and when the
switch actually happens is decided by the switcher's gates.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from bat_deploy.core.errors import ConfigError
from bat_deploy.core.spec import load_yaml

TASK_SCHEMA = "bat-deploy/task@1"
SEGMENT_KINDS = ("stand", "walk", "dance")
DEFAULT_TASK = Path(__file__).resolve().parents[1] / "data" / "default_task.yaml"
"""The embedded default demo task (stand, walk, stand, dance phrase, stand): the default in simulation."""
ROBOT_TASK = Path(__file__).resolve().parents[1] / "data" / "robot_task.yaml"
"""The default on the real robot: stand in place, steered by the operator (nothing moves by itself)."""
BUILTIN_TASKS = {"demo": DEFAULT_TASK, "stand": ROBOT_TASK}
"""Task names ``--task`` accepts besides files."""


@dataclass(frozen=True)
class Segment:
    """One task segment.

    Attributes:
        kind: ``stand``, ``walk`` or ``dance``.
        name: Label for reports (defaults to ``<kind><index>``).
        duration_s: Length (s); for dance, (frame_end - frame_start) * control_dt.
        vel: (vx m/s, vy m/s, yaw rate rad/s) for walk; zeros otherwise.
        frames: (start, end) clip frames for dance; None otherwise.
    """

    kind: str
    name: str
    duration_s: float
    vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frames: tuple[int, int] | None = None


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


def _number(seg: dict, key: str, default: float, src: str, where: str, lo: float, hi: float) -> float:
    v = seg.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
        raise ConfigError(src, f"{where}.{key}", f"is {v!r}; expected a number in [{lo}, {hi}]")
    return float(v)


def parse_task(doc: object, src: str | Path, control_dt: float = 0.02, clip_frames: int | None = None) -> Task:
    """Validate a task mapping into a Task. ``clip_frames`` bounds dance frame ranges when known."""
    src = str(src)
    if not isinstance(doc, dict):
        raise ConfigError(src, "", f"is {type(doc).__name__}; expected a mapping with 'segments'")
    if doc.get("schema", TASK_SCHEMA) != TASK_SCHEMA:
        raise ConfigError(src, "schema", f"is {doc.get('schema')!r}; expected {TASK_SCHEMA!r}")
    raw = doc.get("segments")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(src, "segments", f"is {raw!r}; expected a non-empty list of segments")
    segs: list[Segment] = []
    starts: list[float] = []
    t = 0.0
    for i, seg in enumerate(raw):
        where = f"segments[{i}]"
        if not isinstance(seg, dict):
            raise ConfigError(src, where, f"is {seg!r}; expected a mapping with 'kind'")
        kind = seg.get("kind")
        if kind not in SEGMENT_KINDS:
            raise ConfigError(src, f"{where}.kind", f"is {kind!r}; expected one of {', '.join(SEGMENT_KINDS)}")
        allowed = {"kind", "name", "duration_s", "vx", "vy", "yaw_rate", "frames"}
        unknown = set(seg) - allowed
        if unknown:
            raise ConfigError(src, where, f"has unknown keys {sorted(unknown)}; expected some of {sorted(allowed)}")
        name = str(seg.get("name", f"{kind}{i}"))
        if kind == "dance":
            fr = seg.get("frames")
            if (not isinstance(fr, list) or len(fr) != 2 or not all(isinstance(x, int) and not isinstance(x, bool)
                                                                     for x in fr) or not 0 <= fr[0] < fr[1]):
                raise ConfigError(src, f"{where}.frames", f"is {fr!r}; expected [start, end] clip frames with "
                                                          "0 <= start < end")
            if clip_frames is not None and fr[1] > clip_frames:
                raise ConfigError(src, f"{where}.frames", f"ends at frame {fr[1]}; the clip has {clip_frames} frames")
            dur = (fr[1] - fr[0]) * control_dt
            segs.append(Segment(kind, name, dur, frames=(fr[0], fr[1])))
        else:
            dur = _number(seg, "duration_s", -1.0, src, where, 0.02, 3600.0)
            vel = (0.0, 0.0, 0.0)
            if kind == "walk":
                vel = (_number(seg, "vx", 0.0, src, where, -1.0, 1.0), _number(seg, "vy", 0.0, src, where, -1.0, 1.0),
                       _number(seg, "yaw_rate", 0.0, src, where, -1.0, 1.0))
            segs.append(Segment(kind, name, dur, vel=vel))
        starts.append(t)
        t += segs[-1].duration_s
    return Task(name=str(doc.get("name", Path(src).stem)), segments=tuple(segs), starts_s=tuple(starts), source=src)


def load_task(path: str | Path | None = None, control_dt: float = 0.02, clip_frames: int | None = None) -> Task:
    """Load a task file (None = the embedded default demo; ``demo`` / ``stand`` name the built-in tasks when
    no such file exists)."""
    if path is None:
        path = DEFAULT_TASK
    elif str(path) in BUILTIN_TASKS and not Path(path).exists():
        path = BUILTIN_TASKS[str(path)]
    path = Path(path)
    return parse_task(load_yaml(path), path, control_dt, clip_frames)
