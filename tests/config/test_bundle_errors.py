"""Every corrupted or mismatched bundle a user could plausibly make is refused by load_bundle with a
ConfigError naming the file, the field and what was expected; a fuzz of manifests never gets a traceback
out of it, nor a bundle that loads but would run differently from what its files say."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bat_deploy.config.bundle import load_bundle
from bat_deploy.config.bundle_files import MANIFEST_NAME, sha256_of
from bat_deploy.core.errors import ConfigError
from bat_deploy.core.state import RobotState
from bat_deploy.observations.context import ObsContext
from bat_deploy.policy.controller import Controller
from bat_deploy.policy.onnx_runner import OnnxPolicy
from export.import_onnx import default_bundle
from robot_configs import G1_29DOF


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    """The default bundle as a self-contained folder (written once per module)."""
    out = tmp_path_factory.mktemp("default") / "bundle"
    default_bundle(out)
    return out


@pytest.fixture()
def bundle(pristine, tmp_path) -> Path:
    shutil.copytree(pristine, tmp_path / "b")
    return tmp_path / "b"


def manifest(b: Path) -> dict:
    return yaml.safe_load((b / MANIFEST_NAME).read_text())


def write(b: Path, m: dict) -> None:
    (b / MANIFEST_NAME).write_text(yaml.safe_dump(m, sort_keys=False))


def rehash(b: Path, m: dict, slot: str) -> None:
    m["controllers"][slot]["onnx"]["sha256"] = sha256_of(b / m["controllers"][slot]["onnx"]["path"])


def refused(b: Path) -> ConfigError:
    with pytest.raises(ConfigError) as e:
        load_bundle(b)
    assert str(b / MANIFEST_NAME) in e.value.source or b.name in e.value.source
    return e.value


def test_pristine_copy_loads_and_is_self_contained(bundle):
    b = load_bundle(bundle)
    assert {e.onnx_path.parent for e in b.controllers.values()} == {bundle.resolve()}
    assert b.controllers["pi_c"].clip_frames == 6574
    np.testing.assert_allclose(b.controllers["pi_d"].kp[[0, 3, 4, 15, 20]], [40.179, 99.098, 28.501, 14.251, 16.778],
                               atol=1e-3)


# --- manifest edits ---------------------------------------------------------------------------------------


def _edit(fn):
    def run(b: Path) -> None:
        m = manifest(b)
        fn(m, b)
        write(b, m)
    return run


CASES = {
    "obs dim edited": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["inputs"][0].update(shape=[1, 101])),
                       "inputs.actor_obs", ["[1, 100]", "[1, 101]"]),
    "term dropped, dim kept": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["observation"]["groups"][0]
                                     ["terms"].pop(1)),
                               "controllers.pi_d.spec.inputs", ["97 values", "100"]),
    "term history edited": (_edit(lambda m, b: m["controllers"]["pi_c"]["spec"]["observation"]["groups"][0]
                                  ["terms"][1].update(history=2)),
                            "controllers.pi_c.spec.inputs", ["157 values", "154"]),
    "action dim edited": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["action"].update(dim=23)),
                          "controllers.pi_d.spec.action.dim", ["is 23", "29 values"]),
    "joint names swapped": (_edit(lambda m, b: m["controllers"]["pi_c"].update(
        joint_names=[*G1_29DOF.names[:3], G1_29DOF.names[9], *G1_29DOF.names[4:9], G1_29DOF.names[3],
                     *G1_29DOF.names[10:]])),
                            "controllers.pi_c.joint_names", ["joint 3", "'right_knee_joint'", "'left_knee_joint'"]),
    "joint missing": (_edit(lambda m, b: m["controllers"]["pi_d"].update(joint_names=list(G1_29DOF.names[:28]))),
                      "controllers.pi_d.joint_names", ["lists 28 joints", "has 29"]),
    "wrong hash": (_edit(lambda m, b: m["controllers"]["pi_d"]["onnx"].update(sha256="0" * 64)),
                   "controllers.pi_d.onnx.sha256", ["hashes to", "file changed or wrong file"]),
    "hash missing": (_edit(lambda m, b: m["controllers"]["pi_c"]["onnx"].pop("sha256")),
                     "controllers.pi_c.onnx.sha256", ["is missing"]),
    "files swapped": (_edit(lambda m, b: (m["controllers"]["pi_d"].update(onnx=m["controllers"]["pi_c"]["onnx"]))),
                      "inputs", ["['obs', 'time_step']", "['actor_obs']"]),
    "missing file": (lambda b: (b / "pi_d.onnx").unlink(), "controllers.pi_d.onnx.path", ["does not exist"]),
    "gains too short": (_edit(lambda m, b: m["controllers"]["pi_d"].update(gains={"kp": [40.0] * 28,
                                                                                  "kd": [2.0] * 29})),
                        "controllers.pi_d.gains.kp", ["28 values", "expected 29"]),
    "gains not numbers": (_edit(lambda m, b: m["controllers"]["pi_d"].update(gains={"kp": ["high"] * 29,
                                                                                    "kd": [2.0] * 29})),
                          "controllers.pi_d.gains.kp", ["expected a list of numbers"]),
    "negative gain": (_edit(lambda m, b: m["controllers"]["pi_c"].update(gains={"kp": [-1.0] * 29,
                                                                                "kd": [2.0] * 29})),
                      "controllers.pi_c.gains.kp", ["non-negative"]),
    "clip length edited": (_edit(lambda m, b: m["controllers"]["pi_c"].update(clip_frames=9000)),
                           "controllers.pi_c.clip_frames", ["is 9000", "6574 frames"]),
    "slot missing": (_edit(lambda m, b: m["controllers"].pop("pi_c")), "controllers", ["['pi_d']", "'pi_c'"]),
    "control_dt in ms": (_edit(lambda m, b: m.update(control_dt=20)), "control_dt", ["is 20", "0.02 = 50 Hz"]),
    "bundle schema v2": (_edit(lambda m, b: m.update(schema="bat-deploy/bundle@2")), "schema",
                         ["bat-deploy/bundle@2", "bat-deploy/bundle@1"]),
    "spec schema v2": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"].update(
        schema="bat-deploy/controller-spec@2")), "schema", ["controller-spec@2", "controller-spec@1"]),
    "switcher schema v2": (_edit(lambda m, b: m.update(switcher={"schema": "bat-deploy/switcher@2"})),
                           "switcher.schema", ["switcher@2", "switcher@1"]),
    "unknown term": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["observation"]["groups"][0]["terms"][1]
                           .update(fn="gyro")), "controllers.pi_d.spec.observation.groups[0].terms[1].fn",
                     ["'gyro'", "base_ang_vel"]),
    "NaN action scale": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["action"].update(scale=float("nan"))),
                         "action.scale", ["nan", "expected a finite number"]),
    "negative action clip": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["action"].update(clip=-1.0)),
                             "action.clip", ["is -1.0", "positive"]),
    "zero gait period": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"].update(phase_period_s=0)),
                         "phase_period_s", ["is 0", "positive gait period"]),
    "offset too short": (_edit(lambda m, b: m["controllers"]["pi_d"]["spec"]["action"].update(offset=[0.0] * 5)),
                         "controllers.pi_d.spec.action.offset", ["5 values", "expected 29"]),
    "bad yaml": (lambda b: (b / MANIFEST_NAME).write_text("schema: bat-deploy/bundle@1\ncontrollers: {pi_d: [\n"),
                 "", ["not valid YAML", "line"]),
    "not a mapping": (lambda b: (b / MANIFEST_NAME).write_text("- pi_d\n- pi_c\n"), "", ["expected a mapping"]),
    "garbage onnx": (lambda b: _garbage(b), "", ["not a loadable ONNX model"]),
}


def _garbage(b: Path) -> None:
    (b / "pi_d.onnx").write_bytes(b"\x08\x07" + b"not a graph" * 100)
    m = manifest(b)
    rehash(b, m, "pi_d")
    write(b, m)


@pytest.mark.parametrize("case", list(CASES))
def test_corrupted_bundle_is_refused_precisely(bundle, case):
    corrupt, field, says = CASES[case]
    corrupt(bundle)
    err = refused(bundle)
    assert err.field.endswith(field), f"field {err.field!r}, expected {field!r}: {err}"
    for text in says:
        assert text in str(err), f"{text!r} missing from: {err}"


# --- edits of the ONNX files themselves (need the onnx package to write them) ----------------------------


def _edit_graph(b: Path, slot: str, fn) -> None:
    onnx = pytest.importorskip("onnx")
    path = b / f"{slot}.onnx"
    model = onnx.load(str(path))
    fn(model, onnx)
    onnx.save(model, str(path))
    m = manifest(b)
    rehash(b, m, slot)
    write(b, m)


def _set_meta(model, key: str, value: str) -> None:
    for p in model.metadata_props:
        if p.key == key:
            p.value = value
            return
    model.metadata_props.add(key=key, value=value)


def test_non_finite_weights_are_refused(bundle):
    def poison(model, onnx):
        from onnx import numpy_helper

        init = max(model.graph.initializer, key=lambda t: int(np.prod(t.dims)))
        w = numpy_helper.to_array(init).copy()
        w.flat[17] = np.nan
        init.CopyFrom(numpy_helper.from_array(w, init.name))

    _edit_graph(bundle, "pi_d", poison)
    err = refused(bundle)
    assert err.field == "controllers.pi_d.onnx" and "not finite on a zero input" in err.problem


def test_swapped_dof_names_in_graph_metadata_are_refused(bundle):
    names = list(G1_29DOF.names)
    names[0], names[6] = names[6], names[0]
    _edit_graph(bundle, "pi_d", lambda model, onnx: _set_meta(model, "dof_names", json.dumps(names)))
    err = refused(bundle)
    assert err.field == "pi_d.onnx metadata dof_names"
    assert "joint 0 is 'right_hip_pitch_joint'" in err.problem and "'left_hip_pitch_joint'" in err.problem


def test_broken_metadata_json_is_refused(bundle):
    _edit_graph(bundle, "pi_c", lambda model, onnx: _set_meta(model, "kp", "[40.1, 99.0,"))
    err = refused(bundle)
    assert err.field == "controllers.pi_c.gains" and "metadata kp is not valid JSON" in err.problem


def test_unknown_contract_schema_is_refused(bundle):
    doc = {"schema": "bat-deploy/onnx-contract@9", "spec": {}}
    _edit_graph(bundle, "pi_d", lambda model, onnx: _set_meta(model, "bat_deploy.spec", json.dumps(doc)))
    err = refused(bundle)
    assert err.field == "metadata bat_deploy.spec.schema" and "onnx-contract@9" in err.problem


# --- the switcher section (needs torch to make its graphs) -------------------------------------------------


@pytest.fixture(scope="module")
def with_switcher(pristine, tmp_path_factory) -> Path:
    torch = pytest.importorskip("torch")
    pytest.importorskip("onnx")
    from export.switcher import OptionModel, export_switcher

    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("sw") / "bundle"
    shutil.copytree(pristine, out)
    lin = torch.nn.Linear
    rng = np.random.default_rng(0)
    np.savez(out.parent / "cal.npz", sw_obs=rng.standard_normal((60, 650)).astype(np.float32),
             motion_windows=rng.standard_normal((60, 576)).astype(np.float32))
    export_switcher(lin(650, 2), OptionModel(lin(576, 64), torch.randn(8, 16), lin(64, 2)), out,
                    out.parent / "cal.npz", n_random=10)
    return out


def test_switcher_bundle_loads(with_switcher):
    sw = load_bundle(with_switcher).switcher
    assert sw is not None and sw.codebook_size == 8 and sw.calibration.p_train.size == 8


def _cal_edit(b: Path, text: str) -> None:
    (b / "fusion_calibration.json").write_text(text)
    m = manifest(b)
    m["switcher"]["fusion"]["calibration"]["sha256"] = sha256_of(b / "fusion_calibration.json")
    write(b, m)


@pytest.mark.parametrize(("edit", "field", "says"), [
    (lambda d: "{\"schema\": \"bat-deploy/fusion-calibration@1\", \"tables\": [", "", ["not valid JSON", "line 1"]),
    (lambda d: json.dumps({**d, "schema": "bat-deploy/fusion-calibration@2"}), "schema", ["calibration@2"]),
    (lambda d: json.dumps({**d, "p_train": d["p_train"][:-1]}), "p_train", ["sums to"]),
    (lambda d: json.dumps({**d, "delta": 1.5}), "delta", ["[0, 1]"]),
    (lambda d: json.dumps({**d, "tables": {**d["tables"], "token_kl": d["tables"]["token_kl"][::-1]}}),
     "tables.token_kl", ["non-decreasing"]),
])
def test_corrupted_calibration_is_refused(with_switcher, tmp_path, edit, field, says):
    b = tmp_path / "b"
    shutil.copytree(with_switcher, b)
    _cal_edit(b, edit(json.loads((b / "fusion_calibration.json").read_text())))
    with pytest.raises(ConfigError) as e:
        load_bundle(b)
    assert e.value.field == field and "fusion_calibration.json" in e.value.source
    for text in says:
        assert text in str(e.value)


def test_switcher_graph_swapped_for_a_controller_is_refused(with_switcher, tmp_path):
    b = tmp_path / "b"
    shutil.copytree(with_switcher, b)
    m = manifest(b)
    m["switcher"]["pi_sw"]["onnx"] = m["controllers"]["pi_d"]["onnx"]
    write(b, m)
    err = refused(b)
    assert "graph inputs are ['actor_obs']" in err.problem


# --- fuzz ---------------------------------------------------------------------------------------------------

LEAVES = st.one_of(st.none(), st.booleans(), st.integers(-10, 10_000), st.floats(allow_nan=True),
                   st.text(max_size=12), st.sampled_from(["from_metadata", "default_pose", "holosoma_loco",
                                                          "pi_d.onnx", "package:os/x", "../bundle.yaml"]))
VALUES = st.recursive(LEAVES, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                      st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                      max_leaves=6)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _apply(m: dict, path: tuple, op: str, value) -> dict:
    m = copy.deepcopy(m)
    if not path:
        return value if op == "replace" else m
    parent = m
    for p in path[:-1]:
        parent = parent[p]
    key = path[-1]
    if op == "delete":
        del parent[key]
    elif op == "replace":
        parent[key] = value
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, copy.deepcopy(parent[key]))
    elif op == "swap" and isinstance(parent, list) and len(parent) > 1:
        j = (key + 1) % len(parent)
        parent[key], parent[j] = parent[j], parent[key]
    return m


def _loads_right(b: Path, bundle) -> None:
    """A bundle that loaded must be what its files say, and the runtime must be able to run it."""
    m = yaml.safe_load((b / MANIFEST_NAME).read_text())
    assert bundle.robot is G1_29DOF and 0.001 <= bundle.control_dt <= 0.1
    ctx = ObsContext(RobotState(29), G1_29DOF)
    ctx.state.q[:] = G1_29DOF.default_pose
    ctx.update()
    for slot, e in bundle.controllers.items():
        entry = m["controllers"][slot]
        assert sha256_of(e.onnx_path) == entry["onnx"]["sha256"]
        policy = OnnxPolicy(e.onnx_path, e.spec)
        gains = entry.get("gains", "from_metadata")
        if gains == "from_metadata":
            np.testing.assert_array_equal(e.kp, json.loads(policy.metadata["kp"]))
        else:
            np.testing.assert_array_equal(e.kp, gains["kp"])
        assert e.kp.shape == (29,) and np.isfinite(e.kp).all() and (e.kp >= 0).all()
        ctl = Controller(slot, e.spec, e.onnx_path, G1_29DOF, ctx, e.kp, e.kd, bundle.control_dt)
        ctl.prime()
        ctl.activate()
        for _ in range(3):
            ctl.observe()
            ctl.infer()
        assert np.isfinite(ctl.q_target).all()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_manifest_is_refused_precisely_or_loads_right(pristine, tmp_path_factory, data):
    m0 = manifest(pristine)
    paths = list(_paths(m0))
    path = data.draw(st.sampled_from(paths), label="path")
    op = data.draw(st.sampled_from(["delete", "replace", "replace", "duplicate", "swap"]), label="op")
    value = data.draw(VALUES, label="value") if op == "replace" else None
    m = _apply(m0, path, op, value)
    b = tmp_path_factory.mktemp("fuzz")
    for f in ("pi_d.onnx", "pi_c.onnx"):
        (b / f).symlink_to(pristine / f)
    (b / MANIFEST_NAME).write_text(yaml.safe_dump(m, sort_keys=False))
    try:
        bundle = load_bundle(b)
    except ConfigError as exc:
        assert exc.source and exc.problem  # names a file and says what is wrong
        return
    _loads_right(b, bundle)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200))
def test_fuzzed_manifest_text_never_tracebacks(tmp_path_factory, text):
    b = tmp_path_factory.mktemp("text")
    (b / MANIFEST_NAME).write_text(text)
    with pytest.raises(ConfigError):
        load_bundle(b)
