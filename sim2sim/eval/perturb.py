"""Perturbations of an evaluation run: torso pushes, sensor noise and latency, rough terrain.

* :class:`PushScheduler` fires each :class:`~sim2sim.eval.suite.Push` of a sequence through
  :meth:`sim2sim.physics.G1Physics.apply_push` at its time (seconds after its segment began), from the
  runtime's per-tick callback: the force acts from the next physics step on. It is stateful (which pushes
  fired) and part of a simulation snapshot, so oracle rollouts see the same future pushes.
* :class:`SensorBackend` wraps a backend: the lowstate it delivers is ``latency_ticks`` control ticks
  old and carries white noise on joint positions, velocities and the gyro (seeded; privileged ``state.sim``
  truth is left untouched). Allocation-free per tick.
* :func:`terrain_mjcf` writes a copy of the robot MJCF with flat boxes scattered on the floor.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bat_deploy.core.snapshot import Stateful
from bat_deploy.core.state import RobotCommand, RobotState
from robot_configs import MJCF_PATH
from sim2sim.eval.suite import Push, SensorModel, Terrain


@dataclass
class FiredPush:
    """A push that happened: when (s since RUN), what, and which controller drove the robot then."""

    t_s: float
    push: Push
    active: int
    segment_kind: str


class PushScheduler(Stateful):
    """Applies a sequence's pushes at their times (call :meth:`on_tick` once per runtime tick)."""

    STATE_FIELDS = ("fired", "_done")

    def __init__(self, pushes: tuple[Push, ...]) -> None:
        self.pushes = pushes
        self.fired: list[FiredPush] = []
        self._done = [False] * len(pushes)

    def on_tick(self, rt: Any) -> None:
        """Fire every due push (RUN only); the runtime then advances physics with the force on."""
        if rt.run_t0 is None or rt.sm.mode_name != "RUN":
            return
        tr = rt.task_runner
        t_run = float(rt.rec["t"]) - rt.run_t0
        for i, p in enumerate(self.pushes):
            if self._done[i] or tr.index != p.segment:
                continue
            if t_run - tr.seg_start_s[p.segment] >= p.after_s - 1e-9:
                rt.backend.physics.apply_push(np.asarray(p.force_n, dtype=float), p.duration_s, p.body)
                self._done[i] = True
                self.fired.append(FiredPush(t_run, p, int(rt.switcher.active), tr.segment.kind))


class SensorBackend(Stateful):
    """A backend whose lowstate is delayed by ``model.latency_ticks`` ticks and noisy (see module doc).

    Everything else (clock, physics, elastic band, presses) is the wrapped backend's.
    """

    STATE_FIELDS = ("inner", "_q", "_dq", "_gyro", "_quat", "_i", "_filled", "_noise_n", "_noise_3")

    def save_state(self) -> dict:
        """The latency ring, the wrapped backend and the noise generator's state."""
        return {"rng": self.rng.bit_generator.state, **super().save_state()}

    def load_state(self, saved: dict) -> None:
        """Put back what :meth:`save_state` returned."""
        self.rng.bit_generator.state = saved["rng"]
        super().load_state({k: v for k, v in saved.items() if k != "rng"})

    def __init__(self, inner: Any, model: SensorModel, seed: int = 0, num_joints: int = 29) -> None:
        self.inner = inner
        self.model = model
        self.rng = np.random.default_rng(seed)
        self.name = f"{inner.name} + sensor model"
        n, depth = num_joints, model.latency_ticks + 1
        self._q = np.zeros((depth, n))
        self._dq = np.zeros((depth, n))
        self._gyro = np.zeros((depth, 3))
        self._quat = np.zeros((depth, 4))
        self._i = 0
        self._filled = False
        self._noise_n = np.zeros(n)
        self._noise_3 = np.zeros(3)

    @property
    def clock(self) -> Any:
        """The wrapped backend's clock."""
        return self.inner.clock

    @property
    def realtime(self) -> bool:
        """The wrapped backend's pacing."""
        return bool(self.inner.realtime)

    def __getattr__(self, name: str) -> Any:  # physics, release_elastic_band, press, ...
        return getattr(self.inner, name)

    def connect(self) -> None:
        """Connect the wrapped backend; the latency line starts full of the first state."""
        self.inner.connect()
        self._filled = False

    def activate(self) -> None:
        """Activate the wrapped backend."""
        self.inner.activate()

    def close(self) -> None:
        """Close the wrapped backend."""
        self.inner.close()

    def write(self, command: RobotCommand) -> None:
        """Pass the command on unchanged."""
        self.inner.write(command)

    def read(self, state: RobotState) -> bool:
        """Read the true state, push it into the delay line, deliver the delayed, noisy sample."""
        if not self.inner.read(state):
            return False
        m, i = self.model, self._i
        rows = (self._q, self._dq, self._gyro, self._quat)
        srcs = (state.q, state.dq, state.gyro, state.imu_quat_wxyz)
        if not self._filled:
            for buf, src in zip(rows, srcs, strict=True):
                buf[:] = src
            self._filled = True
        for buf, src in zip(rows, srcs, strict=True):
            buf[i] = src
        out = (i + 1) % self._q.shape[0]  # the oldest sample in the line
        for buf, dst in zip(rows, srcs, strict=True):
            np.copyto(dst, buf[out])
        self._i = out
        for dst, std, noise in ((state.q, m.q_noise_rad, self._noise_n), (state.dq, m.dq_noise_rps, self._noise_n),
                                (state.gyro, m.gyro_noise_rps, self._noise_3)):
            if std > 0.0:
                self.rng.standard_normal(out=noise)
                noise *= std
                dst += noise
        return True


def terrain_mjcf(terrain: Terrain, base_mjcf: str | Path = MJCF_PATH, out_dir: str | Path | None = None) -> Path:
    """A copy of ``base_mjcf`` with ``terrain.boxes`` flat boxes (0.2-0.5 m wide, up to ``height_m`` tall,
    random yaw) within 4 m of the start; returns its path (in ``out_dir`` or a temporary folder).

    The boxes collide through MuJoCo's default filter with every collision primitive of the robot,
    the soles included. The robot's start area (0.4 m around the origin) stays flat.
    """
    rng = np.random.default_rng(terrain.seed)
    xml = Path(base_mjcf).read_text()
    geoms = []
    while len(geoms) < terrain.boxes:
        x, y = rng.uniform(-4.0, 4.0, 2)
        if np.hypot(x, y) < 0.4:
            continue
        sx, sy = rng.uniform(0.1, 0.25, 2)
        h = rng.uniform(0.25, 1.0) * terrain.height_m
        yaw = rng.uniform(0, np.pi)
        geoms.append(f'    <geom name="terrain_box{len(geoms)}" type="box" pos="{x:.3f} {y:.3f} {h / 2:.4f}" '
                     f'size="{sx:.3f} {sy:.3f} {h / 2:.4f}" euler="0 0 {yaw:.3f}" rgba="0.5 0.45 0.4 1"/>')
    anchor = "<worldbody>"
    if anchor not in xml:
        raise ValueError(f"{base_mjcf}: no <worldbody> to add terrain to")
    xml = xml.replace(anchor, anchor + "\n" + "\n".join(geoms), 1)
    folder = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="bat-eval-terrain-"))
    path = folder / f"g1_terrain_{terrain.seed}_{terrain.boxes}.xml"
    path.write_text(xml)
    return path


__all__ = ["FiredPush", "PushScheduler", "SensorBackend", "terrain_mjcf"]
