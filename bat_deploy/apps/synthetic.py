"""A synthetic producer of tick records and events, shaped like a real BAT run.

Used by the telemetry benchmark, the sink tests and the screenshots in ``docs/`` where no robot or
simulator runs. It walks the operator state machine (PASSIVE -> RAMP -> HOLD -> RUN, optionally a fault
-> DAMP), switches controller on a 5 Hz decision grid with a minimum dwell, and makes joint tracking error
depend on the active controller, so every view has something real to show. Deterministic for a seed.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bat_deploy.core.enums import MODES, SLOTS
from bat_deploy.core.tick_record import STAGES, RunSink, new_tick_record
from bat_deploy.operators.inputs import OperatorInputs

_MODE = {name: i for i, name in enumerate(MODES)}
_STAGE_MEAN_US = {"read": 35.0, "task": 6.0, "obs_d": 45.0, "infer_d": 60.0, "obs_c": 90.0, "infer_c": 190.0,
                  "switch": 8.0, "safety": 12.0, "write": 40.0}
DECISION_PERIOD_TICKS = 10
"""Switcher decision period (ticks): 5 Hz at a 50 Hz loop."""


class SyntheticRun:
    """Fills tick records in place as a plausible run would.

    Args:
        num_joints: Joints per record.
        seed: RNG seed (deterministic output for a seed).
        dt: Tick period (s).
        fault_at_s: Inject a fault (code ``fault_code``, mode -> DAMP) at this time; None = never.
        fault_code: Fault code to inject.
    """

    def __init__(self, num_joints: int = 29, seed: int = 0, dt: float = 0.02, fault_at_s: float | None = None,
                 fault_code: int = 4) -> None:
        self.n = num_joints
        self.dt = dt
        self.rng = np.random.default_rng(seed)
        self.fault_at_s = fault_at_s
        self.fault_code = fault_code
        self._phase = self.rng.uniform(0, 2 * np.pi, num_joints)
        self._amp = self.rng.uniform(0.1, 0.5, num_joints)
        self._omega = 0.3
        self._active = 0
        self._dwell = 0
        self._mode = _MODE["PASSIVE"]
        self._overruns = 0
        self._fault = 0
        self._err = np.zeros(num_joints)

    def mode_at(self, t: float) -> int:
        """Scripted state-machine mode index at time ``t`` (s) before any fault."""
        if t < 0.4:
            return _MODE["PASSIVE"]
        if t < 1.4:
            return _MODE["RAMP"]
        if t < 1.8:
            return _MODE["HOLD"]
        return _MODE["RUN"]

    def fill(self, rec: np.ndarray, tick: int, t: float) -> list[dict[str, Any]]:
        """Write tick ``tick`` at time ``t`` (s) into ``rec``; return this tick's events (usually none)."""
        events: list[dict[str, Any]] = []
        rng = self.rng
        mode = _MODE["DAMP"] if self._fault else self.mode_at(t)
        if self.fault_at_s is not None and not self._fault and t >= self.fault_at_s:
            self._fault = self.fault_code
            mode = _MODE["DAMP"]
            events.append({"t": t, "kind": "fault", "code": self.fault_code,
                           "fault": "excessive_tilt: pelvis tilt 1.08 rad > 1.00 rad"})
        if mode != self._mode:
            events.append({"t": t, "kind": "transition", "from": MODES[self._mode], "to": MODES[mode]})
            self._mode = mode
        running = mode == _MODE["RUN"]
        if running and tick % DECISION_PERIOD_TICKS == 0:
            self._omega = float(np.clip(self._omega + rng.normal(0, 0.08), 0.0, 1.0))
            signals = np.clip(self._omega + rng.normal(0, 0.1, 3), 0.0, 1.0)
            want = int(rng.random() < (0.7 if self._active == 1 else 0.12))
            choice = want if self._dwell >= 50 else self._active
            events.append({"t": t, "kind": "decision", "tick": tick, "omega": self._omega,
                           "signals": signals.tolist(), "source": "pi_sw" if self._omega <= 0.5 else "p_phi",
                           "delta": 0.5, "proposals": {"pi_sw": SLOTS[want], "p_phi": SLOTS[want]},
                           "choice": SLOTS[choice], "gated": choice != want})
            if choice != self._active:
                events.append({"t": t, "kind": "switch", "from": SLOTS[self._active],
                               "to": SLOTS[choice]})
                self._active = choice
                self._dwell = 0
            rec["signals"] = signals
        self._dwell += 1
        rec["t"] = t
        rec["tick"] = tick
        rec["robot_tick"] = tick * 10
        rec["mode"] = mode
        rec["active"] = self._active
        rec["segment"] = int(t // 5.0) if running else -1
        q_ref = self._amp * np.sin(0.8 * t + self._phase) if running else np.zeros(self.n)
        sigma = 0.06 if self._active == 0 else 0.025
        self._err += 0.2 * (rng.normal(0, sigma, self.n) - self._err)
        rec["q_ref"] = q_ref if running else np.nan
        rec["q"] = q_ref + self._err * 3.0
        rec["dq"] = rng.normal(0, 0.3, self.n)
        rec["q_target"] = q_ref + 0.5 * self._err
        rec["action_d"] = rng.normal(0, 0.2, self.n)
        rec["action_c"] = rng.normal(0, 0.2, self.n)
        rec["imu_quat_wxyz"] = (1.0, 0.0, 0.0, 0.0)
        rec["gyro"] = rng.normal(0, 0.05, 3)
        rec["base_pos_w"] = (0.0, 0.0, 0.78)
        rec["cmd_vel"] = (0.3, 0.0, 0.0) if running else (0.0, 0.0, 0.0)
        rec["omega"] = self._omega if running else np.nan
        if not running:
            rec["signals"] = np.nan
        stages = rec["stage_us"]
        for i, name in enumerate(STAGES[:-1]):
            mean = _STAGE_MEAN_US[name] * (1.0 if running or name in ("read", "safety", "write") else 0.1)
            stages[i] = mean * rng.lognormal(0.0, 0.25)
        if tick % 997 == 500:
            stages[STAGES.index("infer_c")] += 21_000.0  # an occasional stall: an overrun
            self._overruns += 1
        stages[-1] = stages[:-1].sum() + 15.0
        rec["overruns"] = self._overruns
        rec["fault"] = self._fault
        return events


@dataclass
class LoopTimings:
    """Per-tick timings of :func:`run_paced` (us), each shape (ticks,).

    Attributes:
        tick_us: Wake-up to end of tick (producer + work + operator poll + sinks).
        on_tick_us: Time spent in the sinks' ``on_tick``/``on_event`` calls.
        poll_us: Time spent in ``OperatorInputs.poll``.
        late_us: Wake-up lateness after the absolute deadline.
    """

    tick_us: np.ndarray
    on_tick_us: np.ndarray
    poll_us: np.ndarray
    late_us: np.ndarray


class PolicyLikeWork:
    """A stand-in for the two controllers' inference: preallocated float32 MLP matmuls (no allocation).

    Sizes follow the reference controller MLP (575 -> 512 -> 256 -> 128 -> 29) run twice.
    """

    def __init__(self, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        dims = (575, 512, 256, 128, 29)
        self.w = [rng.normal(0, 0.05, (a, b)).astype(np.float32) for a, b in itertools.pairwise(dims)]
        self.x = [np.zeros((1, d), np.float32) for d in dims]
        self.x[0][:] = rng.normal(0, 1, (1, 575))

    def __call__(self) -> None:
        for _ in range(2):
            for i, w in enumerate(self.w):
                np.dot(self.x[i], w, out=self.x[i + 1])
                np.tanh(self.x[i + 1], out=self.x[i + 1])


def run_paced(sinks: Sequence[RunSink], ticks: int, dt: float = 0.02, producer: SyntheticRun | None = None,
              inputs: OperatorInputs | None = None, work: Callable[[], None] | None = None,
              meta: dict[str, Any] | None = None, start: bool = True,
              stop_after: Callable[[], bool] | None = None) -> LoopTimings:
    """A 50 Hz loop on absolute deadlines that fills one preallocated record per tick and feeds ``sinks``.

    The runtime's loop has the same shape; this one drives the sinks without a robot or simulator (tests,
    ``bat-deploy bench``, docs). Sinks get ``on_start`` first (when ``start``) but are not closed here.

    Args:
        sinks: RunSinks to feed.
        ticks: Number of ticks.
        dt: Tick period (s).
        producer: Record filler (default ``SyntheticRun()``).
        inputs: Operator inputs polled once per tick (optional).
        work: Per-tick compute standing in for inference (optional).
        meta: ``on_start`` metadata.
        start: Call ``on_start`` on the sinks.
        stop_after: Called after each tick; True ends the loop early.
    """
    producer = producer or SyntheticRun(dt=dt)
    rec = new_tick_record(producer.n)
    out = LoopTimings(*(np.zeros(ticks) for _ in range(4)))
    if start:
        for s in sinks:
            s.on_start(meta or {"task": "synthetic", "control_dt": dt, "backend": "synthetic"})
    perf = time.perf_counter
    t0 = perf()
    deadline = t0
    for i in range(ticks):
        deadline += dt
        pause = deadline - perf()
        if pause > 0:
            time.sleep(pause)
        wake = perf()
        if work is not None:
            work()
        a = perf()
        if inputs is not None:
            inputs.poll()
        b = perf()
        events = producer.fill(rec, i, i * dt)  # runtime clock = schedule time
        c = perf()
        for s in sinks:
            s.on_tick(rec)
            for e in events:
                s.on_event(e)
        end = perf()
        out.tick_us[i] = (end - wake) * 1e6
        out.on_tick_us[i] = (end - c) * 1e6
        out.poll_us[i] = (b - a) * 1e6
        out.late_us[i] = (wake - deadline) * 1e6
        if stop_after is not None and stop_after():
            return LoopTimings(*(x[:i + 1] for x in (out.tick_us, out.on_tick_us, out.poll_us, out.late_us)))
    return out
