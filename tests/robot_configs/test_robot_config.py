"""The G1 joint table and the project's own MJCF agree with the robot's published physical parameters.

``robot_configs/g1_29dof_physics.json`` is a committed table of the published parameters (per-body mass,
principal inertia, centre of mass and frame; joint axes, ranges, effort limits, armature, friction loss;
collision primitives; foot-floor contact pairs; ankle linkage limits). The compiled MJCF must match it,
and so must the Python joint table the runtime uses.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from robot_configs import MJCF_PATH
from robot_configs.g1_29dof import DAMPING_RATIO, G1_29DOF, JOINT_NAMES, NATURAL_FREQUENCY_HZ

TABLE_PATH = Path(MJCF_PATH).with_name("g1_29dof_physics.json")
TABLE = json.loads(TABLE_PATH.read_text())

# PD gains shipped with the public holosoma G1 policies (kp Nm/rad, kd Nm s/rad) per actuator family,
# from the reference facts. They derive from armature with a 10 Hz natural frequency and damping ratio 2.
PUBLISHED_GAINS = {
    "left_hip_pitch_joint": (40.18, 2.56),
    "left_hip_roll_joint": (99.10, 6.31),
    "left_knee_joint": (99.10, 6.31),
    "left_ankle_pitch_joint": (28.50, 1.81),
    "waist_roll_joint": (28.50, 1.81),
    "waist_yaw_joint": (40.18, 2.56),
    "left_shoulder_pitch_joint": (14.25, 0.907),
    "left_elbow_joint": (14.25, 0.907),
    "left_wrist_roll_joint": (14.25, 0.907),
    "left_wrist_pitch_joint": (16.78, 1.07),
    "right_wrist_yaw_joint": (16.78, 1.07),
}


def _diff(what: str, got: dict[str, object], want: dict[str, object], atol: dict[str, float]) -> list[str]:
    """Mismatches between compiled values ``got`` and table values ``want`` (names compared exactly)."""
    bad = []
    for key, value in got.items():
        if isinstance(value, str):
            ok = value == want[key]
        else:
            a, b = np.asarray(value, dtype=float), np.asarray(want[key], dtype=float)
            ok = a.shape == b.shape and bool(np.allclose(a, b, rtol=1e-9, atol=atol.get(key, 1e-9)))
        if not ok:
            bad.append(f"{what} {key} {value} != {want[key]}")
    return bad


def _body_values(model: mujoco.MjModel, i: int) -> dict[str, object]:
    return {
        "parent": model.body(int(model.body_parentid[i])).name,
        "mass_kg": model.body_mass[i],
        "inertia_diag_kgm2": model.body_inertia[i],
        "com_pos_m": model.body_ipos[i],
        "pos_m": model.body_pos[i],
        "quat_wxyz": model.body_quat[i],
    }


def _joint_values(model: mujoco.MjModel, i: int) -> dict[str, object]:
    dof = int(model.jnt_dofadr[i])
    return {
        "body": model.body(int(model.jnt_bodyid[i])).name,
        "axis": model.jnt_axis[i],
        "range_rad": model.jnt_range[i],
        "effort_limit_nm": model.jnt_actfrcrange[i][1],
        "armature_kgm2": model.dof_armature[dof],
        "frictionloss_nm": model.dof_frictionloss[dof],
        "damping_nms": model.dof_damping[dof],
    }


def _geom_values(model: mujoco.MjModel, i: int) -> dict[str, object]:
    return {
        "body": model.body(int(model.geom_bodyid[i])).name,
        "type": mujoco.mjtGeom(int(model.geom_type[i])).name.removeprefix("mjGEOM_").lower(),
        "size_m": model.geom_size[i],
        "pos_m": model.geom_pos[i],
        "quat_wxyz": model.geom_quat[i],
    }


def physics_mismatches(model: mujoco.MjModel) -> list[str]:
    """Every way ``model`` differs from the committed physics table (empty list: equivalent)."""
    bad: list[str] = []
    sections = (
        ("body", mujoco.mjtObj.mjOBJ_BODY, TABLE["bodies"], _body_values, {"inertia_diag_kgm2": 1e-12}),
        ("joint", mujoco.mjtObj.mjOBJ_JOINT, TABLE["joints"], _joint_values, {}),
        ("collision geom", mujoco.mjtObj.mjOBJ_GEOM, TABLE["collision_geoms"], _geom_values,
         {"size_m": 1e-7, "pos_m": 1e-7, "quat_wxyz": 1e-7}),
    )
    for what, obj, rows, values, atol in sections:
        for row in rows:
            i = mujoco.mj_name2id(model, obj, row["name"])
            if i < 0:
                bad.append(f"{what} {row['name']} missing")
                continue
            got = values(model, i)
            if what == "body" and row["parent"] == "world":
                got.pop("pos_m")  # the floating base's start height is a scene choice, not a link parameter
            bad += _diff(f"{what} {row['name']}", got, row, atol)
    for row in TABLE["collision_geoms"]:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, row["name"])
        if i >= 0 and not (model.geom_contype[i] and model.geom_conaffinity[i]):
            bad.append(f"collision geom {row['name']} does not collide")
    n_collide = int(np.count_nonzero(model.geom_contype | model.geom_conaffinity))
    if n_collide != len(TABLE["collision_geoms"]) + 1:  # + the floor
        bad.append(f"{n_collide} colliding geoms, expected {len(TABLE['collision_geoms'])} + floor")
    total = float(model.body_mass.sum())
    if not math.isclose(total, TABLE["total_mass_kg"], abs_tol=1e-9):
        bad.append(f"total mass {total} != {TABLE['total_mass_kg']}")
    return bad


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MJCF_PATH))


def test_compiled_mjcf_matches_published_physics(model: mujoco.MjModel) -> None:
    assert physics_mismatches(model) == []


def test_total_mass_is_the_g1s(model: mujoco.MjModel) -> None:
    # Unitree quotes ~35 kg with battery; the published link masses add up to 33.3 kg.
    assert 32.0 < model.body_mass.sum() < 36.0


@pytest.mark.parametrize(
    ("old", "new", "expect"),
    [
        ('mass="7.818"', 'mass="7.9"', "body torso_link mass_kg"),
        ('range="-0.087267 2.8798"', 'range="-0.087267 2.9"', "joint left_knee_joint range_rad"),
        ('armature="0.00425"', 'armature="0.005"', "joint left_wrist_pitch_joint armature_kgm2"),
        ('size="0.073"', 'size="0.08"', "collision geom torso_collision1 size_m"),
    ],
)
def test_a_changed_parameter_is_caught(old: str, new: str, expect: str) -> None:
    xml = MJCF_PATH.read_text()
    assert old in xml
    mutated = mujoco.MjModel.from_xml_string(xml.replace(old, new, 1))
    assert any(m.startswith(expect) for m in physics_mismatches(mutated))


def test_joint_and_actuator_order_is_motor_order(model: mujoco.MjModel) -> None:
    hinge = [model.joint(i).name for i in range(model.njnt)
             if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert tuple(hinge) == JOINT_NAMES
    assert tuple(model.actuator(i).name for i in range(model.nu)) == JOINT_NAMES
    driven = [model.joint(int(model.actuator_trnid[i, 0])).name for i in range(model.nu)]
    assert tuple(driven) == JOINT_NAMES
    assert tuple(j["name"] for j in TABLE["joints"]) == JOINT_NAMES
    assert G1_29DOF.names == JOINT_NAMES


def test_joint_table_matches_mjcf_and_published_table(model: mujoco.MjModel) -> None:
    t = G1_29DOF
    jid = [model.joint(n).id for n in t.names]
    dof = model.jnt_dofadr[jid]
    published = {j["name"]: j for j in TABLE["joints"]}
    np.testing.assert_allclose(t.pos_lower, model.jnt_range[jid, 0], atol=1e-9)
    np.testing.assert_allclose(t.pos_upper, model.jnt_range[jid, 1], atol=1e-9)
    np.testing.assert_allclose(t.pos_lower, [published[n]["range_rad"][0] for n in t.names], atol=1e-9)
    np.testing.assert_allclose(t.pos_upper, [published[n]["range_rad"][1] for n in t.names], atol=1e-9)
    np.testing.assert_allclose(t.effort_limit, [published[n]["effort_limit_nm"] for n in t.names])
    np.testing.assert_allclose(t.armature, model.dof_armature[dof], rtol=1e-9)
    np.testing.assert_allclose(t.armature, [published[n]["armature_kgm2"] for n in t.names], rtol=1e-9)
    assert np.all(t.pos_lower <= t.default_pose) and np.all(t.default_pose <= t.pos_upper)


def test_effort_limits_are_actuator_limits(model: mujoco.MjModel) -> None:
    eff = G1_29DOF.effort_limit
    jid = [model.joint(n).id for n in JOINT_NAMES]
    np.testing.assert_array_equal(model.actuator_ctrlrange[:, 1], eff)
    np.testing.assert_array_equal(model.actuator_ctrlrange[:, 0], -eff)
    np.testing.assert_array_equal(model.jnt_actfrcrange[jid, 1], eff)
    np.testing.assert_array_equal(model.jnt_actfrcrange[jid, 0], -eff)
    assert model.actuator_ctrllimited.all()
    # hip roll uses the 7520-22 motor: 139 Nm (not the 88 Nm some published models put in ctrlrange)
    assert model.actuator_ctrlrange[model.actuator("left_hip_roll_joint").id, 1] == 139.0


def test_default_gains_follow_from_armature(model: mujoco.MjModel) -> None:
    wn = 2.0 * math.pi * NATURAL_FREQUENCY_HZ
    arm = model.dof_armature[model.jnt_dofadr[[model.joint(n).id for n in JOINT_NAMES]]]
    np.testing.assert_allclose(arm * wn**2, G1_29DOF.kp, rtol=0.01)
    np.testing.assert_allclose(2.0 * DAMPING_RATIO * arm * wn, G1_29DOF.kd, rtol=0.01)
    for name, (kp, kd) in PUBLISHED_GAINS.items():
        i = G1_29DOF.index(name)
        assert arm[i] * wn**2 == pytest.approx(kp, rel=0.01), name
        assert 2.0 * DAMPING_RATIO * arm[i] * wn == pytest.approx(kd, rel=0.01), name
        assert G1_29DOF.kp[i] == pytest.approx(kp, rel=0.01), name


def test_floor_and_foot_contact_pairs(model: mujoco.MjModel) -> None:
    floor = model.geom("floor").id
    assert model.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE
    pairs = {frozenset((int(model.pair_geom1[i]), int(model.pair_geom2[i]))): i for i in range(model.npair)}
    for side in ("left", "right"):
        foot = model.body(f"{side}_ankle_roll_link").id
        soles = [g for g in range(model.ngeom)
                 if model.geom_bodyid[g] == foot and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
                 and model.geom_contype[g]]
        assert len(soles) == 7
        for g in soles:
            assert frozenset((g, floor)) in pairs, f"{model.geom(g).name} has no contact pair with the floor"
    assert len(pairs) == len(TABLE["floor_pairs"])
    for p in TABLE["floor_pairs"]:
        i = pairs[frozenset((model.geom(p["geom"]).id, model.geom(p["with"]).id))]
        np.testing.assert_allclose(model.pair_solref[i], p["solref"])
        np.testing.assert_allclose(model.pair_friction[i], p["friction"])


def test_ankle_linkage_limits(model: mujoco.MjModel) -> None:
    assert model.ntendon == len(TABLE["ankle_tendons"])
    for t, ref in enumerate(TABLE["ankle_tendons"]):
        adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
        joints = [model.joint(int(model.wrap_objid[adr + k])).name for k in range(num)]
        assert joints == ref["joints"]
        np.testing.assert_allclose(model.wrap_prm[adr:adr + num], ref["coef"])
        np.testing.assert_allclose(model.tendon_range[t], ref["range"])
        assert model.tendon_limited[t]


def test_scene_rate_sensors_and_start_height(model: mujoco.MjModel) -> None:
    assert model.opt.timestep == pytest.approx(0.005)
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert model.opt.iterations == 50
    assert model.site("imu_in_pelvis").bodyid[0] == model.body("pelvis").id
    assert model.site("imu_in_torso").bodyid[0] == model.body("torso_link").id
    for name, kind in (("imu_pelvis_quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT),
                       ("imu_pelvis_gyro", mujoco.mjtSensor.mjSENS_GYRO),
                       ("imu_pelvis_acc", mujoco.mjtSensor.mjSENS_ACCELEROMETER)):
        s = model.sensor(name)
        assert s.type[0] == kind
        assert s.objid[0] == model.site("imu_in_pelvis").id
    assert model.qpos0[2] == pytest.approx(0.793)
    assert model.nmesh == 0  # primitives only
