"""Round trip: randomly initialised torch models in the paper's dimensions -> bat-export -> bundle ->
the runtime's Controller produces the torch model's actions for the same robot states."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from bat_deploy.config.bundle import load_bundle  # noqa: E402
from bat_deploy.config.bundle_files import MANIFEST_NAME  # noqa: E402
from bat_deploy.core.errors import ConfigError  # noqa: E402
from bat_deploy.core.spec import builtin_spec  # noqa: E402
from bat_deploy.core.state import RobotState  # noqa: E402
from bat_deploy.observations.builder import ObservationBuilder  # noqa: E402
from bat_deploy.observations.context import ControllerState, ObsContext  # noqa: E402
from bat_deploy.policy.controller import Controller  # noqa: E402
from bat_deploy.policy.onnx_runner import OnnxPolicy  # noqa: E402
from export.cli import main as bat_export  # noqa: E402
from export.switcher import OptionModel, export_switcher  # noqa: E402
from robot_configs import G1_29DOF  # noqa: E402

nn = torch.nn
RSL_EPS = 1e-2


def mlp(n_in: int, n_out: int, hidden: tuple[int, ...] = (512, 256, 128)) -> nn.Sequential:
    layers: list[nn.Module] = []
    for w in hidden:
        layers += [nn.Linear(n_in, w), nn.ELU()]
        n_in = w
    return nn.Sequential(*layers, nn.Linear(n_in, n_out)).eval()


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """A bundle exported three ways: pi_D from an rsl_rl checkpoint (with its normalizer), pi_C from a
    Python factory, and the switcher through the API."""
    torch.manual_seed(0)
    root = tmp_path_factory.mktemp("paper")
    out = root / "bundle"
    # pi_D: rsl_rl-style checkpoint, actor 575 -> 29 plus critic, empirical normalizer
    pi_d = mlp(575, 29)
    sd = {f"actor.{k}": v for k, v in pi_d.state_dict().items()}
    sd.update({f"critic.{k}": v for k, v in mlp(575, 1, (64,)).state_dict().items()})
    sd["std"] = torch.ones(29)
    var = torch.rand(1, 575) * 4 + 0.1
    norm = {"_mean": torch.randn(1, 575) * 0.5, "_var": var, "_std": var.sqrt(), "count": torch.tensor(12345)}
    torch.save({"model_state_dict": sd, "obs_norm_state_dict": norm, "iter": 100}, root / "model_100.pt")
    assert bat_export(["controller", "--spec", "paper_pi_d", "--out", str(out), "--checkpoint",
                       str(root / "model_100.pt"), "--arch", "512,256,128", "--activation", "elu"]) == 0
    # pi_C: 2154 -> 23 (remapped to 29), from a factory in a user file
    pi_c = mlp(2154, 23)
    torch.save(pi_c.state_dict(), root / "pi_c_weights.pt")
    (root / "my_actor.py").write_text(textwrap.dedent(f"""
        import torch
        def make():
            layers, n = [], 2154
            for w in (512, 256, 128):
                layers += [torch.nn.Linear(n, w), torch.nn.ELU()]
                n = w
            m = torch.nn.Sequential(*layers, torch.nn.Linear(n, 23))
            m.load_state_dict(torch.load({str(root / "pi_c_weights.pt")!r}))
            return m
    """))
    # pi_C reads the reference (ref_* terms): the bundle carries it as a motion library, here converted from a
    # small LAFAN1-layout CSV (root xyz, quaternion xyzw, 29 joints per row, 30 fps)
    rows = np.tile(np.concatenate([[0.0, 0.0, 0.78, 0.0, 0.0, 0.0, 1.0], G1_29DOF.default_pose]), (31, 1))
    rows[:, 0] = np.linspace(0.0, 0.5, 31)
    np.savetxt(root / "walk.csv", rows, delimiter=",")
    assert bat_export(["motions", "--lafan-csv", str(root / "walk.csv"), "--out", str(out)]) == 0
    assert bat_export(["controller", "--spec", "paper_pi_c", "--out", str(out), "--module",
                       f"{root / 'my_actor.py'}:make", "--samples", "50"]) == 0
    # switcher: pi_sw 650 -> 2, Op-VQ-VAE encoder (16 x 36 window -> 4 tokens of 16), codebook 32, option head
    pi_sw = mlp(650, 2, (256, 128))
    enc, head = mlp(576, 4 * 16, (128,)), mlp(4 * 16, 2, (32,))
    codebook = torch.randn(32, 16)
    w_mean, w_std = torch.randn(576) * 0.1, torch.rand(576) + 0.5
    rng = np.random.default_rng(1)
    data = {"sw_obs": rng.standard_normal((150, 650)).astype(np.float32),
            "motion_windows": rng.standard_normal((150, 576)).astype(np.float32),
            "episode_ids": np.repeat(np.arange(3), 50)}
    np.savez(root / "calib.npz", **data)
    sw = export_switcher(pi_sw, OptionModel(enc, codebook, head, w_mean, w_std), out, root / "calib.npz",
                         kl_window=10, delta_quantile=0.8, n_random=50)
    return {"out": out, "pi_d": pi_d, "norm": norm, "pi_c": pi_c, "pi_sw": pi_sw, "enc": enc, "head": head,
            "codebook": codebook, "w_mean": w_mean, "w_std": w_std, "data": data, "switcher": sw}


def random_state(state: RobotState, ctx: ObsContext, rng: np.random.Generator) -> None:
    state.q[:] = G1_29DOF.default_pose + rng.normal(0, 0.2, 29)
    state.dq[:] = rng.normal(0, 1.0, 29)
    state.gyro[:] = rng.normal(0, 0.5, 3)
    quat = np.array([1.0, *rng.normal(0, 0.1, 3)])
    state.imu_quat_wxyz[:] = quat / np.linalg.norm(quat)
    state.sim.base_lin_vel_b[:] = rng.normal(0, 0.3, 3)
    ctx.command.vel[:] = rng.uniform(-0.5, 0.5, 3)
    ctx.command.stand = 0.0
    ctx.motion.joint_pos[:] = G1_29DOF.default_pose + rng.normal(0, 0.3, 29)
    ctx.motion.root_pos_w[2] = 0.75 + rng.normal(0, 0.02)
    ctx.motion.root_lin_vel_b[:] = rng.normal(0, 0.3, 3)
    ctx.motion.yaw_rate = rng.normal(0, 0.3)
    ctx.update()


def test_controllers_act_like_torch_in_the_runtime(paper):
    bundle = load_bundle(paper["out"])
    mean, std = paper["norm"]["_mean"].numpy(), paper["norm"]["_std"].numpy()

    def torch_pi_d(obs):  # rsl_rl: actor((x - mean) / (std + eps))
        x = (torch.from_numpy(obs.reshape(1, -1)) - torch.from_numpy(mean)) / (torch.from_numpy(std) + RSL_EPS)
        return paper["pi_d"](x).detach().numpy().reshape(-1)

    def torch_pi_c(obs):
        return paper["pi_c"](torch.from_numpy(obs.reshape(1, -1))).detach().numpy().reshape(-1)

    rng = np.random.default_rng(7)
    state = RobotState(29)
    ctx = ObsContext(state, G1_29DOF)
    ctls = {slot: Controller(slot, e.spec, e.onnx_path, G1_29DOF, ctx, e.kp, e.kd, bundle.control_dt)
            for slot, e in bundle.controllers.items()}
    random_state(state, ctx, rng)
    for ctl in ctls.values():
        ctl.prime()
        ctl.activate()
    driven = G1_29DOF.indices(list(bundle.controllers["pi_c"].spec.action.joints))
    undriven = np.setdiff1d(np.arange(29), driven)
    assert len(driven) == 23 and len(undriven) == 6
    for _ in range(8):
        random_state(state, ctx, rng)
        for slot, ref in (("pi_d", torch_pi_d), ("pi_c", torch_pi_c)):
            ctl = ctls[slot]
            ctl.observe()
            obs = ctl.policy.inputs["obs"].copy()
            ctl.infer()
            want = ref(obs)
            np.testing.assert_allclose(ctl.state.last_action, want, atol=1e-5)
            expected_q = G1_29DOF.default_pose.copy()
            idx = np.arange(29) if slot == "pi_d" else driven
            expected_q[idx] += 0.25 * want
            np.testing.assert_allclose(ctl.q_target, expected_q, atol=1e-5)
        # pi_C's unmapped joints (waist roll/pitch, wrist pitch/yaw) hold the default pose
        np.testing.assert_array_equal(ctls["pi_c"].q_target[undriven], G1_29DOF.default_pose[undriven])
    assert np.abs(ctls["pi_d"].state.last_action).max() > 1e-3  # not a trivially zero network


def test_switcher_graphs_match_torch_and_calibration_is_computed(paper):
    bundle = load_bundle(paper["out"])
    sw = bundle.switcher
    assert sw is not None and sw.codebook_size == 32 and sw.decision_period_ticks == 10
    # pi_sw on an observation built by the runtime's builder (650-d, newest first)
    state = RobotState(29)
    ctx = ObsContext(state, G1_29DOF)
    rng = np.random.default_rng(3)
    policy = OnnxPolicy(sw.pi_sw_path, sw.pi_sw_spec)
    builder = ObservationBuilder(sw.pi_sw_spec, G1_29DOF, ctx, ControllerState(29, {}, 0.0),
                                 out=policy.inputs["obs"])
    random_state(state, ctx, rng)
    builder.reset()
    for _ in range(3):
        random_state(state, ctx, rng)
        builder.build()
        policy.run()
        want = paper["pi_sw"](torch.from_numpy(policy.inputs["obs"].copy())).detach().numpy()
        np.testing.assert_allclose(policy.outputs["logits"], want, atol=1e-5)
    # option model: tokens are the nearest codebook entries of the encoder's latents
    opt = OnnxPolicy(sw.option_path, sw.option_spec)
    windows = paper["data"]["motion_windows"]
    tokens_ref, logits_ref = [], []
    torch.set_grad_enabled(False)
    for w in windows:
        x = (torch.from_numpy(w.reshape(1, -1)) - paper["w_mean"]) / paper["w_std"]
        z = paper["enc"](x).reshape(4, 16)
        idx = torch.cdist(z, paper["codebook"]).argmin(dim=1)
        tokens_ref.append(idx.numpy())
        logits_ref.append(paper["head"](paper["codebook"][idx].reshape(1, -1)).detach().numpy().reshape(-1))
    torch.set_grad_enabled(True)
    tokens_ref, logits_ref = np.array(tokens_ref), np.array(logits_ref)
    for i in range(0, 150, 17):
        opt.inputs["motion_window"][:] = windows[i]
        opt.run()
        np.testing.assert_array_equal(opt.outputs["tokens"].reshape(-1), tokens_ref[i])
        np.testing.assert_allclose(opt.outputs["option_logits"].reshape(-1), logits_ref[i], atol=1e-5)
    # calibration: P_train is the (smoothed) token histogram, tables are percentiles of the entropies
    cal = sw.calibration
    counts = np.bincount(tokens_ref.ravel(), minlength=32) + cal.kl_smoothing
    np.testing.assert_allclose(cal.p_train, counts / counts.sum(), atol=1e-12)
    p = torch.softmax(torch.from_numpy(logits_ref), dim=1).numpy()
    h_opt = -(p * np.log(p)).sum(axis=1)
    np.testing.assert_allclose(cal.tables["option_entropy"], np.percentile(h_opt, np.arange(101)), atol=1e-5)
    omega = paper["switcher"].signals["omega"]
    assert cal.delta == pytest.approx(np.quantile(omega, 0.8))
    assert omega.min() >= 0.0 and omega.max() <= 1.0
    assert cal.tables["token_kl"][-1] > cal.tables["token_kl"][0] > 0.0


def test_graph_carries_its_contract(paper):
    model = onnx.load(str(paper["out"] / "pi_c.onnx"))
    assert max(o.version for o in model.opset_import if o.domain in ("", "ai.onnx")) >= 17
    meta = {p.key: p.value for p in model.metadata_props}
    contract = json.loads(meta["bat_deploy.spec"])
    assert contract["schema"] == "bat-deploy/onnx-contract@1"
    assert contract["spec"]["name"] == "paper_pi_c" and contract["spec"]["action"]["dim"] == 23
    assert json.loads(meta["dof_names"]) == list(G1_29DOF.names)
    np.testing.assert_allclose(json.loads(meta["kp"]), G1_29DOF.kp)
    d_meta = json.loads({p.key: p.value for p in onnx.load(str(paper["out"] / "pi_d.onnx")).metadata_props}
                        ["bat_deploy.spec"])
    assert d_meta["normalizer"] == {"kind": "rsl_rl", "eps": 0.01, "count": 12345.0, "dim": 575}
    report = json.loads((paper["out"] / "parity_pi_d.json").read_text())
    assert report["passed"] and report["max_abs_err"] <= 1e-5 and report["cases"][0]["samples"] == 201


def test_editing_the_manifest_spec_without_reexporting_is_refused(paper, tmp_path):
    import shutil

    shutil.copytree(paper["out"], tmp_path / "b")
    m = yaml.safe_load((tmp_path / "b" / MANIFEST_NAME).read_text())
    m["controllers"]["pi_d"]["spec"]["action"]["scale"] = 0.5
    (tmp_path / "b" / MANIFEST_NAME).write_text(yaml.safe_dump(m))
    with pytest.raises(ConfigError) as e:
        load_bundle(tmp_path / "b")
    assert e.value.field == "controllers.pi_d.spec"
    assert "action.scale[0]: 0.5 != 0.25" in e.value.problem


class Branchy(nn.Module):
    """Traces one branch of a data-dependent `if`: the ONNX graph differs from torch on other inputs."""

    def __init__(self) -> None:
        super().__init__()
        self.lin = nn.Linear(575, 29)

    def forward(self, obs):
        if float(obs.sum()) > 0.0:
            return self.lin(obs)
        return -self.lin(obs)


def test_parity_failure_refuses_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "branchy.py").write_text(f"import sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\n"
                                         "from test_export_roundtrip import Branchy\n"
                                         "def make():\n    return Branchy()\n")
    out = tmp_path / "bundle"
    code = bat_export(["controller", "--spec", "paper_pi_d", "--out", str(out), "--module",
                       f"{tmp_path / 'branchy.py'}:make"])
    err = capsys.readouterr().err
    assert code == 3
    assert "parity failed, nothing written" in err and "tolerance 1e-05" in err
    assert not out.exists() or not any(out.iterdir())


def test_torchscript_export_with_recorded_observations(tmp_path, capsys):
    torch.manual_seed(2)
    scripted = torch.jit.script(mlp(100, 29, (64, 64)))
    scripted.save(str(tmp_path / "loco.pt"))
    recorded = np.random.default_rng(0).normal(0, 1, (50, 100)).astype(np.float32)
    np.save(tmp_path / "obs.npy", recorded)
    out = tmp_path / "b"
    assert bat_export(["controller", "--spec", "holosoma_loco", "--out", str(out), "--torchscript",
                       str(tmp_path / "loco.pt"), "--recorded", str(tmp_path / "obs.npy"), "--samples", "20"]) == 0
    assert "bundle is not complete yet" in capsys.readouterr().out
    report = json.loads((out / "parity_pi_d.json").read_text())
    assert [c["name"] for c in report["cases"]] == ["random", "recorded"]
    assert report["cases"][1]["samples"] == 50 and report["cases"][1]["max_abs_err"]["action"] <= 1e-5
    sess = OnnxPolicy(out / "pi_d.onnx", builtin_spec("holosoma_loco"))
    sess.inputs["actor_obs"][:] = recorded[7]
    sess.run()
    want = scripted(torch.from_numpy(recorded[7:8])).detach().numpy()
    np.testing.assert_allclose(sess.outputs["action"], want, atol=1e-5)


def test_checkpoint_arch_mismatch_names_the_widths(tmp_path, capsys):
    sd = {f"actor.{k}": v for k, v in mlp(575, 29).state_dict().items()}
    torch.save({"model_state_dict": sd}, tmp_path / "ckpt.pt")
    code = bat_export(["controller", "--spec", "paper_pi_d", "--out", str(tmp_path / "b"), "--checkpoint",
                       str(tmp_path / "ckpt.pt"), "--arch", "256,128"])
    err = capsys.readouterr().err
    assert code == 2 and "--arch" in err and "512,256,128" in err
    # wrong input width for the spec: the checkpoint's actor takes 575, holosoma_loco feeds 100
    code = bat_export(["controller", "--spec", "holosoma_loco", "--out", str(tmp_path / "b"), "--checkpoint",
                       str(tmp_path / "ckpt.pt")])
    assert code != 0 and not (tmp_path / "b" / MANIFEST_NAME).exists()


def test_humanoidverse_style_checkpoint_with_running_stats(tmp_path, capsys):
    torch.manual_seed(4)
    actor = mlp(100, 29, (64, 32))
    sd = {f"actor_module.module.{k}": v for k, v in actor.state_dict().items()}
    mean, var = torch.randn(100), torch.rand(100) + 0.2
    ckpt = {"actor_model_state_dict": sd, "critic_model_state_dict": {"critic_module.module.0.weight": torch.ones(1)},
            "obs_normalizer": {"running_mean": mean, "running_var": var, "count": torch.tensor(7.0)}}
    torch.save(ckpt, tmp_path / "hv.pt")
    out = tmp_path / "b"
    assert bat_export(["controller", "--spec", "holosoma_loco", "--out", str(out), "--checkpoint",
                       str(tmp_path / "hv.pt"), "--samples", "20"]) == 0
    assert "running_mean_std, eps 1e-05" in capsys.readouterr().out
    pol = OnnxPolicy(out / "pi_d.onnx", builtin_spec("holosoma_loco"))
    x = np.random.default_rng(5).normal(0, 2, 100).astype(np.float32)
    pol.inputs["actor_obs"][:] = x
    pol.run()
    want = actor((torch.from_numpy(x) - mean) / torch.sqrt(var + 1e-5)).detach().numpy()
    np.testing.assert_allclose(pol.outputs["action"].reshape(-1), want, atol=1e-5)
