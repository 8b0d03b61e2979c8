"""The bundled robots, the robot wrapper, MjSpec variants and model validation errors."""

import math
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from zmpwalk import resources
from zmpwalk.errors import ModelError
from zmpwalk.robot import FootKind, build_model, load_robot

BIPED_XML = resources.bundled_robot("biped").read_text()


def _placed(robot):
    """MjData at the stand keyframe with the feet pressed 0.5 mm into the floor."""
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = robot.stand_qpos()
    mujoco.mj_kinematics(model, data)
    lowest = min(robot.sole_corners(data, k)[:, 2].min() for k in range(robot.index.nfeet))
    data.qpos[2] -= lowest + 5e-4
    mujoco.mj_forward(model, data)
    return data


@pytest.mark.parametrize(
    ("name", "mass_range", "torque_max"),
    [("biped", (30.0, 60.0), 300.0), ("quadruped", (15.0, 40.0), 100.0)],
)
def test_bundled_robot_is_torque_controlled_within_limits(name, mass_range, torque_max):
    robot = load_robot(name)
    model = robot.model
    assert mass_range[0] <= robot.total_mass() <= mass_range[1]
    assert model.nu == 12 and model.nv == 18  # 12 actuated joints + the floating base
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    assert len(free) == 1
    assert not set(model.actuator_trnid[:, 0]) & set(free)  # nothing actuates the base
    assert np.all(model.actuator_ctrllimited == 1)
    limits = np.abs(model.actuator_ctrlrange * model.actuator_gear[:, :1])
    assert np.all(limits > 0.0) and np.all(limits <= torque_max)
    assert np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_NONE)  # plain motors
    assert model.opt.timestep <= 0.001
    np.testing.assert_allclose(model.opt.gravity, [0.0, 0.0, -9.81])
    assert np.all(model.dof_damping[6:] > 0.0) and np.all(model.dof_armature[6:] > 0.0)


def test_biped_dimensions_and_mass_distribution():
    robot = load_robot("biped")
    model = robot.model
    idx = robot.index
    body = {
        n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
        for n in ("torso", "left_shank", "left_foot")
    }
    assert idx.base_body == idx.trunk_body == body["torso"]  # torso is the floating base
    assert model.body_pos[body["left_shank"]][2] == pytest.approx(-0.5)  # thigh 0.5 m
    assert model.body_pos[body["left_foot"]][2] == pytest.approx(-0.5)  # shank 0.5 m
    assert model.body_mass[idx.trunk_body] / robot.total_mass() > 0.5  # most mass in the trunk
    assert idx.foot_kind is FootKind.SOLE
    np.testing.assert_allclose(robot.sole_size(), [0.22, 0.12])
    data = _placed(robot)
    hip = data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "left_thigh")]
    assert 0.95 <= hip[2] <= 1.1  # hip height about 1.0 m with the knees bent
    knee = robot.stand_qpos()[idx.actuator_qpos[3]]
    assert 0.2 <= knee <= 0.8  # bent knee: away from the stretched-leg singularity


def test_quadruped_dimensions():
    robot = load_robot("quadruped")
    model = robot.model
    idx = robot.index
    assert idx.foot_kind is FootKind.POINT
    radius = model.geom_size[list(idx.contact_geoms), 0]
    assert np.all((radius >= 0.02) & (radius <= 0.03))
    trunk = model.geom_size[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "trunk")]
    assert 0.5 <= 2 * trunk[0] <= 0.7  # trunk about 0.6 m long


@pytest.mark.parametrize("name", ["biped", "quadruped"])
def test_only_feet_touch_the_floor_and_legs_never_collide(name):
    robot = load_robot(name)
    model = robot.model
    data = _placed(robot)
    assert data.ncon > 0
    for c in data.contact[: data.ncon]:
        robot_geom = [g for g in c.geom if g not in robot.index.ground_geoms]
        assert len(robot_geom) == 1  # every contact is robot-ground
        assert robot.index.foot_of_body[model.geom_bodyid[robot_geom[0]]] >= 0  # by a foot
    robot_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    for a in robot_geoms:
        for b in robot_geoms:
            # the collision filter rules out every robot-robot pair (legs, feet, trunk)
            assert not (model.geom_contype[a] & model.geom_conaffinity[b])


def test_foot_pose_and_corners_are_consistent():
    robot = load_robot("biped")
    data = _placed(robot)
    for k in range(2):
        pose = robot.foot_pose(data, k)
        corners = robot.sole_corners(data, k)
        np.testing.assert_allclose(corners.mean(axis=0), pose.position, atol=1e-12)
        np.testing.assert_allclose(pose.rotation, np.eye(3), atol=1e-9)  # flat sole
    assert robot.foot_pose(data, "left_foot").position[1] > 0.0  # left is +y


def test_com_and_momentum_against_finite_difference():
    robot = load_robot("quadruped")
    model = robot.model
    data = _placed(robot)
    rng = np.random.default_rng(0)
    data.qvel[:] = rng.normal(size=model.nv)
    mujoco.mj_forward(model, data)
    c0 = robot.com_position(data)
    v, _ = robot.momentum(data)
    np.testing.assert_allclose(v, robot.com_velocity(data), atol=1e-12)
    h = 1e-6
    mujoco.mj_integratePos(model, data.qpos, data.qvel, h)
    mujoco.mj_forward(model, data)
    # the CoM velocity is the derivative of the CoM along qvel (central error O(h))
    np.testing.assert_allclose((robot.com_position(data) - c0) / h, v, atol=1e-5)


def test_variants_through_mjspec():
    nominal = load_robot("biped")
    variation = SimpleNamespace(
        sole_length=0.3,
        sole_width=0.15,
        mass_scale=1.2,
        com_offset=(0.02, 0.0, -0.01),
        friction=0.4,
    )
    robot = load_robot("biped", variation=variation)
    m0, m1 = nominal.model, robot.model
    np.testing.assert_allclose(robot.sole_size(), [0.3, 0.15])
    assert robot.total_mass() == pytest.approx(1.2 * nominal.total_mass())
    np.testing.assert_allclose(m1.body_inertia[1:], 1.2 * m0.body_inertia[1:], rtol=1e-9)
    trunk = robot.index.trunk_body
    np.testing.assert_allclose(m1.body_ipos[trunk] - m0.body_ipos[trunk], [0.02, 0.0, -0.01])
    for g in robot.index.contact_geoms:
        assert m1.geom_friction[g, 0] == pytest.approx(0.4)
    assert m1.geom_friction[robot.index.floor_geom, 0] == pytest.approx(0.4)  # max rule


def test_terrain_slope_and_step():
    terrain = SimpleNamespace(slope=10.0, step_height=0.0, step_x=1.0)
    model = build_model("biped", terrain=terrain)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    normal = data.geom_xmat[floor].reshape(3, 3)[:, 2]
    s = math.radians(10.0)
    np.testing.assert_allclose(normal, [-math.sin(s), 0.0, math.cos(s)], atol=1e-12)  # uphill +x

    robot = load_robot("biped", terrain=SimpleNamespace(slope=0.0, step_height=0.08, step_x=0.5))
    model = robot.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    step = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "terrain_step")
    top = data.geom_xpos[step][2] + model.geom_size[step][2]
    edge = data.geom_xpos[step][0] - model.geom_size[step][0]
    assert top == pytest.approx(0.08) and edge == pytest.approx(0.5)
    assert step in robot.index.ground_geoms


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.xml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda x: x.replace("</mujoco>", ""), "cannot parse"),
        (
            lambda x: x.replace(
                'name="left_sole" class="sole"', 'name="left_sole" class="sole" contype="0"'
            ),
            "found 1 feet",
        ),
        (lambda x: x.replace('type="plane"', 'type="box"'), "no plane geom in the worldbody"),
        (
            lambda x: x.replace(
                '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>',
                '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>'
                '<motor name="extra" joint="left_hip_roll" ctrlrange="-1 1"/>',
            ),
            "more than one actuator",
        ),
        (
            lambda x: x.replace(
                '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>',
                '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrllimited="false"/>',
            ),
            "no torque limits",
        ),
        (
            lambda x: x.replace(
                '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>',
                '<position name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-1 1" kp="100"/>',
            ),
            "not a torque motor",
        ),
        (
            lambda x: x.replace(
                '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>', ""
            ),
            "has no motor",
        ),
    ],
)
def test_malformed_models_raise_model_error(tmp_path, edit, message):
    path = _write(tmp_path, edit(BIPED_XML))
    with pytest.raises(ModelError, match=message) as info:
        load_robot(str(path))
    assert str(path) in str(info.value)  # the message names the file


def test_actuator_on_free_joint_is_rejected(tmp_path):
    text = BIPED_XML.replace(
        '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>',
        '<motor name="left_hip_yaw" joint="left_hip_yaw" ctrlrange="-100 100"/>\n'
        '    <motor name="push" joint="root" ctrlrange="-1 1"/>',
    )
    with pytest.raises(ModelError, match="free joint"):
        load_robot(str(_write(tmp_path, text)))


def test_missing_file_and_point_feet_sole_variation():
    with pytest.raises(ModelError, match="does not exist"):
        load_robot("/nonexistent/robot.xml")
    with pytest.raises(ModelError, match="point feet"):
        load_robot("quadruped", variation=SimpleNamespace(sole_length=0.3, sole_width=None))
