"""The loop feeds the reference from the bundle's motion library: golden closed-loop windows of a
paper-layout pi_C (exported here) across a blended transition, future windows, and what the bundle checks
refuse (a reference-reading tracker without a library, a library that is not the baked clip)."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("onnx")

from bat_deploy.config.bundle import load_bundle  # noqa: E402
from bat_deploy.config.motions import Motion  # noqa: E402
from bat_deploy.config.tasks import parse_task  # noqa: E402
from bat_deploy.core.enums import Slot  # noqa: E402
from bat_deploy.core.errors import ConfigError  # noqa: E402
from bat_deploy.core.spec import builtin_spec, parse_controller_spec  # noqa: E402
from bat_deploy.core.state import RobotState  # noqa: E402
from bat_deploy.observations import rotations as rot  # noqa: E402
from bat_deploy.observations.builder import ObservationBuilder  # noqa: E402
from bat_deploy.observations.context import ControllerState, ObsContext  # noqa: E402
from bat_deploy.operators.scripted import ScriptedOperator  # noqa: E402
from bat_deploy.runtime.loop import RunConfig, Runtime  # noqa: E402
from bat_deploy.runtime.reference import LibraryReference  # noqa: E402
from bat_deploy.runtime.task_runner import TaskRunner  # noqa: E402
from bat_deploy.switching.modes import FixedMode  # noqa: E402
from export.cli import main as bat_export  # noqa: E402
from export.import_onnx import default_bundle  # noqa: E402
from export.motions import export_motions  # noqa: E402
from robot_configs import G1_29DOF as JT  # noqa: E402
from sim2sim.mujoco_backend import MujocoBackend  # noqa: E402
from sim2sim.physics import ElasticBand  # noqa: E402

J23 = [JT.index(j) for j in builtin_spec("paper_pi_c").action.joints]
DT = 0.02


@pytest.fixture(scope="module")
def paper_bundle(tmp_path_factory, make_motion):
    """holosoma's loco as pi_D, a paper-layout pi_C (2154 -> 23, last layer zero: it holds the default
    pose) exported with bat-export, and a library of two made-up motions."""
    root = tmp_path_factory.mktemp("paper_ref")
    out = root / "bundle"
    default_bundle(out)
    (root / "tracker.py").write_text(textwrap.dedent("""
        import torch
        def make():
            torch.manual_seed(0)
            m = torch.nn.Sequential(torch.nn.Linear(2154, 32), torch.nn.ELU(), torch.nn.Linear(32, 23))
            torch.nn.init.zeros_(m[2].weight)
            torch.nn.init.zeros_(m[2].bias)
            return m
    """))
    # the tracker reads ref_* terms: until the bundle has a library it is refused (nothing fills them)
    assert bat_export(["controller", "--spec", "paper_pi_c", "--out", str(out), "--module",
                       f"{root / 'tracker.py'}:make", "--samples", "20"]) == 2
    with pytest.raises(ConfigError) as exc:
        load_bundle(out)
    assert exc.value.field == "motions" and "controllers.pi_c reads the reference motion" in exc.value.problem
    motions = {"a": make_motion("a", 60), "b": make_motion("b", 90, phase=2.0, amp=0.25)}
    export_motions(out, list(motions.values()), default="a")
    return out, motions


def channels(m: Motion, f: int) -> np.ndarray:
    """A paper reference frame from the library: [height, roll, pitch, v_b (3), yaw rate, 23 joints]."""
    f = min(max(f, 0), m.frames - 1)
    return np.concatenate([[m.root_pos[f, 2]], m.root_rpy[f, :2], m.root_lin_vel_b[f], [m.yaw_rate[f]],
                           m.joint_pos[f, J23]])


def quintic(x0: np.ndarray, v0: np.ndarray, t1: float, t: float) -> np.ndarray:
    """Inertialization offset at t: the quintic with x(0) = x0, x'(0) = v0, x''(0) = a0 (Bollo's choice,
    a0 = (-8 v0 t1 - 20 x0) / t1^2) and x, x', x'' zero at t1 — solved here as a linear system."""
    a0 = (-8 * v0 * t1 - 20 * x0) / t1 ** 2
    rows = np.array([[t1 ** 3, t1 ** 4, t1 ** 5], [3 * t1 ** 2, 4 * t1 ** 3, 5 * t1 ** 4],
                     [6 * t1, 12 * t1 ** 2, 20 * t1 ** 3]])
    rhs = -np.stack([x0 + v0 * t1 + a0 / 2 * t1 ** 2, v0 + a0 * t1, a0])
    c3, c4, c5 = np.linalg.solve(rows, rhs)
    return x0 + v0 * t + a0 / 2 * t ** 2 + c3 * t ** 3 + c4 * t ** 4 + c5 * t ** 5


def test_closed_loop_windows_are_the_library_at_the_task_motion_time_across_a_blend(paper_bundle):
    out, lib = paper_bundle
    bundle = load_bundle(out)
    assert bundle.motions is not None and list(bundle.motions.motions) == ["a", "b"]
    blend_s = 0.3
    task = parse_task({"segments": [{"kind": "stand", "duration_s": 0.3},
                                    {"kind": "dance", "motion": "a", "frames": [0, 40]},
                                    {"kind": "dance", "motion": "b", "frames": [10, 70], "blend_s": blend_s},
                                    {"kind": "stand", "duration_s": 0.3}]}, "<golden>", DT,
                      motions=bundle.motion_frames)
    be = MujocoBackend(elastic_band=ElasticBand())
    asked, windows = [], []

    def on_tick(rt):
        tr = rt.task_runner
        asked.append((tr.ref_segment, tr.frame))
        windows.append(rt.controllers[1].policy.inputs["obs"].reshape(-1)[:600].reshape(20, 30).copy())

    # pi_D keeps the robot up (the stand-in tracker is untrained); pi_C observes every tick whichever drives,
    # and on the paper's clock the phrases play whichever drives
    rt = Runtime(be, bundle, task, mode=FixedMode(Slot.STABLE, "fixed_d"),
                 operators=[ScriptedOperator(on_run=be.release_elastic_band)],
                 config=RunConfig(max_s=20, task_clock="time"), on_tick=on_tick)
    start = (rt.task_runner.ref_segment, rt.task_runner.frame)
    rt.run()
    assert rt.stop_reason == "task complete", rt.stop_reason
    # what the reference shows at tick k is the frame the task asked for at tick k-1
    shown = [start, *asked[:-1]]
    seg_motion = {1: lib["a"], 2: lib["b"]}
    jump = next(k for k, (s, _) in enumerate(shown) if s == 2)
    assert shown[jump - 1] == (1, 39.0) and shown[jump] == (2, 10.0), "the task jumps from a:39 into b:10"
    src = channels(lib["a"], 39)
    tgt = channels(lib["b"], 10)
    x0 = src - tgt
    v0 = np.zeros_like(x0)
    v0[7:] = lib["a"].joint_vel[39, J23] - lib["b"].joint_vel[10, J23]
    v0[x0 * v0 > 0] = 0.0

    rest = next(k for k in range(jump, len(shown)) if shown[k][0] == -1)  # after the last dance

    def expected(k: int) -> np.ndarray:
        s, f = shown[max(k, 0)]
        if s == -1:  # resting at the default motion's frame 0: the jump there is blended, motion time stands
            return expected(rest - 1)  # still, so the reference holds the last frame shown
        row = channels(seg_motion[s], int(f))
        t = (f - 10.0) * DT
        if s == 2 and 0 <= t < blend_s:
            row = row + quintic(x0, v0, blend_s, t)
        return row

    checked = 0
    for k in range(len(windows)):
        want = np.stack([expected(k - 19 + j) for j in range(20)])  # oldest first, as the spec says
        np.testing.assert_allclose(windows[k], want, atol=2e-5, err_msg=f"tick {k}")
        checked += 1
    assert checked > 200
    # the blend made the reference continuous: at the jump the window's newest row is still a's frame 39
    np.testing.assert_allclose(windows[jump][-1], src, atol=2e-5)
    assert np.abs(src - tgt).max() > 0.1, "the two motions differ: there was something to blend"
    # and it ended: once the blend is over the rows are b's own frames
    k_end = jump + int(blend_s / DT) + 1
    np.testing.assert_allclose(windows[k_end][-1], channels(lib["b"], int(shown[k_end][1])), atol=2e-5)


def test_future_window_reads_frames_ahead_clamped_to_the_segment(make_motion):
    raw = {"name": "future", "reference": "switcher", "inputs": [{"name": "w", "shape": [1, 5 * 4]}],
           "outputs": {"z": [1, 2]},
           "observation": {"groups": [{"name": "ahead", "history": 5, "window": "motion_future",
                                       "terms": [{"name": "h", "fn": "ref_base_height"},
                                                 {"name": "q", "fn": "ref_joint_pos",
                                                  "params": {"joints": ["left_knee_joint", "right_knee_joint",
                                                                        "waist_yaw_joint"]}}]}]}}
    spec = parse_controller_spec(raw, "<future>")
    from bat_deploy.config.motions import MotionLibrary

    m = make_motion("w", 50)
    lib = MotionLibrary(None, JT.names, {"w": m}, "w")  # type: ignore[arg-type]
    state = RobotState(29)
    ctx = ObsContext(state, JT)
    ctl = ControllerState(29, {}, 0.1)
    b = ObservationBuilder(spec, JT, ctx, ctl)
    task = parse_task({"segments": [{"kind": "dance", "frames": [20, 30]}]}, "<t>", DT)
    tr = TaskRunner(task, DT, "time")
    ref = LibraryReference(lib, ctx, ctl, DT)
    ref.start(tr)
    vel = np.zeros(3)
    knees = [JT.index("left_knee_joint"), JT.index("right_knee_joint"), JT.index("waist_yaw_joint")]
    for tick in range(12):
        shown = tr.frame
        tr.step(tick * DT, True, vel)
        ref.update(tr)
        obs = b.build().reshape(5, 4)
        for j in range(5):
            f = int(min(shown + j, 30))  # beyond the segment's end the reference holds its last frame
            np.testing.assert_allclose(obs[j], [m.root_pos[f, 2], *m.joint_pos[f, knees]], atol=1e-6)


def test_library_that_is_not_the_baked_clip_is_refused(tmp_path, make_motion):
    default_bundle(tmp_path / "b")
    export_motions(tmp_path / "b", [make_motion("dance", 6574)])
    with pytest.raises(ConfigError) as exc:
        load_bundle(tmp_path / "b")
    assert exc.value.field == "motions.default" and "differs from the clip baked into pi_c.onnx" in exc.value.problem


def test_a_baked_tracker_plays_only_its_clip():
    bundle = load_bundle()
    with pytest.raises(ConfigError, match="none \\(the bundle has no motion library"):
        parse_task({"segments": [{"kind": "dance", "motion": "wave", "frames": [0, 10]}]}, "t.yaml",
                   motions=bundle.motion_frames)


def test_reading_the_library_allocates_nothing_per_tick(make_motion):
    """500 ticks of a task with a blended jump between motions, a past and a future window: the reader and
    the builders keep no memory."""
    import tracemalloc

    from bat_deploy.config.motions import MotionLibrary

    lib = MotionLibrary(None, JT.names, {"a": make_motion("a", 400), "b": make_motion("b", 400, 1.0)},  # type: ignore[arg-type]
                        "a")
    ctx = ObsContext(RobotState(29), JT)
    ctl = ControllerState(29, {}, 0.1)
    builders = []
    for window in ("motion_past", "motion_future"):
        raw = {"name": window, "reference": "switcher", "inputs": [{"name": "w", "shape": [1, 8 * 32]}],
               "outputs": {"z": [1, 2]},
               "observation": {"groups": [{"name": "w", "history": 8, "window": window, "terms": [
                   {"name": "h", "fn": "ref_base_height"}, {"name": "rp", "fn": "ref_roll_pitch"},
                   {"name": "q", "fn": "ref_joint_pos"}]}]}}
        builders.append(ObservationBuilder(parse_controller_spec(raw, window), JT, ctx, ctl))
    task = parse_task({"segments": [{"kind": "dance", "motion": "a", "frames": [0, 300]},
                                    {"kind": "dance", "motion": "b", "frames": [50, 390]}]}, "<t>", DT,
                      motions={None: 400, "a": 400, "b": 400})
    tr = TaskRunner(task, DT, "time")
    ref = LibraryReference(lib, ctx, ctl, DT)
    ref.start(tr)
    vel = np.zeros(3)

    def tick(k: int) -> None:
        tr.step(k * DT, True, vel)
        ref.update(tr)
        for b in builders:
            b.build()

    for k in range(50):
        tick(k)
    tracemalloc.start()
    s0 = tracemalloc.take_snapshot()
    for k in range(50, 550):  # crosses the jump into b at tick 300
        tick(k)
    s1 = tracemalloc.take_snapshot()
    tracemalloc.stop()
    assert ref.blend.entry == 50.0, "the window covered the blended jump into b"
    grown = sum(st.size_diff for st in s1.compare_to(s0, "filename") if st.size_diff > 0)
    assert grown < 4096, f"reader and builders grew memory by {grown} B over 500 ticks"


def test_a_motion_window_holds_reference_terms_only():
    raw = {"name": "x", "reference": "switcher", "inputs": [{"name": "w", "shape": [1, 58]}], "outputs": {"z": [1, 2]},
           "observation": {"groups": [{"name": "w", "history": 2, "window": "motion_past",
                                       "terms": [{"name": "q", "fn": "dof_pos"}]}]}}
    with pytest.raises(ConfigError) as exc:
        parse_controller_spec(raw, "my_spec.yaml")
    assert exc.value.field == "observation.groups[0].terms[0]" and "ref_*" in exc.value.problem
    raw["observation"]["groups"][0]["window"] = "motion_later"
    with pytest.raises(ConfigError, match="ticks, motion_past, motion_future"):
        parse_controller_spec(raw, "my_spec.yaml")


def test_windows_moved_on_incrementally_equal_windows_read_afresh(make_motion):
    """Rows shifted tick by tick (only the newest computed) equal the library sampled at every row's motion
    frame, through a blended jump, a segment end and a held reference."""
    from bat_deploy.config.motions import MotionLibrary

    lib = MotionLibrary(None, JT.names, {"a": make_motion("a", 80), "b": make_motion("b", 90, 2.0, 0.25)},  # type: ignore[arg-type]
                        "a")
    ctx = ObsContext(RobotState(29), JT)
    ctl = ControllerState(29, {}, 0.1)
    specs = {}
    for window, order in (("motion_past", "oldest_first"), ("motion_future", "newest_first")):
        raw = {"name": window, "reference": "switcher", "inputs": [{"name": "w", "shape": [1, 6 * 5]}],
               "outputs": {"z": [1, 2]},
               "observation": {"groups": [{"name": "w", "history": 6, "window": window, "order": order, "terms": [
                   {"name": "h", "fn": "ref_base_height"}, {"name": "rp", "fn": "ref_roll_pitch"},
                   {"name": "q", "fn": "ref_joint_pos",
                    "params": {"joints": ["left_knee_joint", "waist_yaw_joint"]}}]}]}}
        specs[window] = parse_controller_spec(raw, window)
    builders = {w: ObservationBuilder(s, JT, ctx, ctl) for w, s in specs.items()}
    task = parse_task({"segments": [{"kind": "dance", "motion": "a", "frames": [0, 30]},
                                    {"kind": "dance", "motion": "b", "frames": [20, 40], "blend_s": 0.2},
                                    {"kind": "stand", "duration_s": 0.3}]}, "<t>", DT,
                      motions={None: 80, "a": 80, "b": 90})
    tr = TaskRunner(task, DT, "controller")
    ref = LibraryReference(lib, ctx, ctl, DT)
    ref.start(tr)
    for b in builders.values():
        b.reset()
    vel = np.zeros(3)
    probe = type(ctx.motion)(29)
    idx = [JT.index("left_knee_joint"), JT.index("waist_yaw_joint")]

    def row(g: float) -> np.ndarray:
        if ref._src is not None and g < ref.blend.entry:
            ref._sample(probe, ref._src, ref._src_frame + (g - ref.blend.entry), raw=True)
        else:
            ref._sample(probe, ref._motion, min(g, ref._end), raw=False)
        rp = np.zeros(2)
        rot.roll_pitch_of(probe.root_quat_wxyz, rp)
        return np.concatenate([[probe.root_pos_w[2]], rp, probe.joint_pos[idx]])

    moved = set()
    for k in range(90):
        tr.step(k * DT, True, vel)
        ref.update(tr)
        moved.add(ctx.motion_window.advance)
        f = ref._frame
        want = {"motion_past": [row(f + o) for o in range(-5, 1)],
                "motion_future": [row(f + o) for o in range(5, -1, -1)]}
        for w, b in builders.items():
            np.testing.assert_allclose(b.build().reshape(6, 5), np.stack(want[w]), atol=1e-6, err_msg=f"{w} {k}")
    assert moved == {-1, 0, 1}, "the run shifted, held and refreshed the windows"
