"""``bat-deploy bench --only reference``: what showing the reference costs per tick, against the baked
graph's copy that the loop always did (baseline, measured in the same run)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np


def _per_tick_us(fn: Any, ticks: int) -> float:
    t = np.empty(ticks)
    for k in range(ticks):
        t0 = time.perf_counter_ns()
        fn(k)
        t[k] = time.perf_counter_ns() - t0
    return round(float(np.median(t)) / 1e3, 2)


def bench_reference(ticks: int = 3000) -> dict[str, Any]:
    """Median per-tick cost (us) of: the baked graph's copy (``graph``); the library's frame (``library``);
    the same with a 20-frame past and a 20-frame future window of paper reference frames (``windows``,
    reader + both window builders); and that during a blend (``windows_blending``)."""
    from bat_deploy.config.bundle import load_bundle
    from bat_deploy.config.motions import MotionLibrary
    from bat_deploy.config.tasks import parse_task
    from bat_deploy.core.spec import parse_controller_spec
    from bat_deploy.core.state import RobotState
    from bat_deploy.observations.builder import ObservationBuilder
    from bat_deploy.observations.context import ControllerState, ObsContext
    from bat_deploy.policy.controller import Controller
    from bat_deploy.runtime.reference import GraphReference, LibraryReference
    from bat_deploy.runtime.task_runner import TaskRunner
    from sim2sim.eval.reference import clip_reference

    bundle = load_bundle()
    joints, dt = bundle.robot, bundle.control_dt
    e = bundle.controllers["pi_c"]
    ctx = ObsContext(RobotState(joints.num_joints), joints)
    agile = Controller("pi_c", e.spec, e.onnx_path, joints, ctx, e.kp, e.kd, dt, policy=e.take_policy())
    clip = clip_reference(bundle)
    from bat_deploy.config.motions import Motion, heading_velocity

    quat = np.tile([1.0, 0.0, 0.0, 0.0], (clip.frames, 1))
    lin, yaw_rate = heading_velocity(clip.root_pos_w, quat, dt)
    dance = Motion("dance", 1.0 / dt, clip.joint_pos, clip.joint_vel, clip.root_pos_w, quat, lin, yaw_rate)
    other = Motion("other", 1.0 / dt, clip.joint_pos[::-1].copy(), clip.joint_vel[::-1].copy(), clip.root_pos_w,
                   quat, lin, yaw_rate)
    lib = MotionLibrary(bundle.manifest_path, joints.names, {"dance": dance, "other": other}, "dance")
    task = parse_task({"segments": [{"kind": "dance", "frames": [0, 6000]},
                                    {"kind": "dance", "motion": "other", "frames": [100, 6000],
                                     "blend_s": 5.0}]}, "<bench>", dt)
    vel = np.zeros(3)
    out: dict[str, Any] = {}
    graph = GraphReference(ctx, agile)
    tr = TaskRunner(task, dt, "time")
    out["graph"] = _per_tick_us(lambda k: graph.update(tr), ticks)
    ctl = ControllerState(joints.num_joints, {}, 0.1)
    terms = [{"name": "h", "fn": "ref_base_height"}, {"name": "rp", "fn": "ref_roll_pitch"},
             {"name": "v", "fn": "ref_lin_vel_b"}, {"name": "w", "fn": "ref_yaw_rate"},
             {"name": "q", "fn": "ref_joint_pos"}]
    for name, windows in (("library", ()), ("windows", ("motion_past", "motion_future"))):
        wctx = ObsContext(RobotState(joints.num_joints), joints)
        builders = [ObservationBuilder(parse_controller_spec(
            {"name": w, "reference": "switcher", "inputs": [{"name": "x", "shape": [1, 20 * 36]}],
             "outputs": {"z": [1, 2]},
             "observation": {"groups": [{"name": "g", "history": 20, "window": w, "terms": terms}]}}, w),
            joints, wctx, ctl) for w in windows]
        tr = TaskRunner(task, dt, "time")
        reader = LibraryReference(lib, wctx, ctl, dt)
        reader.start(tr)

        def tick(k: int, tr: TaskRunner = tr, reader: LibraryReference = reader, builders: list = builders) -> None:
            tr.step(k * dt, True, vel)
            reader.update(tr)
            for b in builders:
                b.build()

        out[name] = _per_tick_us(tick, ticks)
        if windows:
            for k in range(ticks, 6001):  # into the blended jump to the other motion (5 s blend)
                tick(k)
            assert reader.blend.active
            out["windows_blending"] = _per_tick_us(tick, ticks)
    return out


__all__ = ["bench_reference"]
