"""ZMP measurement from contact forces: known answers, frames, signs, both geom orders."""

import mujoco
import numpy as np
import pytest

from zmpwalk import zmp as zmp_mod
from zmpwalk.robot import load_robot
from zmpwalk.zmp import (
    GroundPlane,
    SupportPolygon,
    contact_wrench_on_robot,
    cop_flat,
    measure,
    zmp_from_dynamics,
    zmp_on_plane,
)

MASS = 10.0
HALF = (0.1, 0.05, 0.05)  # box half sizes [m]
G = 9.81


def _box_world(box_first: bool) -> str:
    """A box resting on a box floor; geom order in the contact follows the definition order.

    With both geoms boxes, MuJoCo orders the pair by geom id, so defining the box before the
    floor's body makes the box geom 0 of its contacts (and its normal point down).
    """
    floor = (
        '<body name="ground"><geom name="floor" type="box" size="2 2 0.1" pos="0 0 -0.1"/></body>'
    )
    box = (
        f'<body name="box" pos="0 0 {HALF[2]}"><freejoint/>'
        f'<geom name="box" type="box" size="{HALF[0]} {HALF[1]} {HALF[2]}" mass="{MASS}"/></body>'
    )
    bodies = box + floor if box_first else floor + box
    return f'<mujoco><option timestep="0.0005"/><worldbody>{bodies}</worldbody></mujoco>'


def _settle_with_push(box_first: bool, force: float, height: float):
    model = mujoco.MjModel.from_xml_string(_box_world(box_first))
    data = mujoco.MjData(model)
    box_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "box")
    # a horizontal force F along +x at height h above the ground: the force at the CoM (height
    # HALF[2]) plus the moment (h − HALF[2]) e_z × F e_x = (0, (h − c) F, 0)
    wrench = np.array([force, 0.0, 0.0, 0.0, (height - HALF[2]) * force, 0.0])
    for _ in range(2000):  # 1 s: the soft contact settles, the static friction holds the box
        data.xfrc_applied[box_body] = wrench
        mujoco.mj_step(model, data)
    data.xfrc_applied[box_body] = wrench
    mujoco.mj_forward(model, data)
    return model, data, box_body


@pytest.mark.parametrize("box_first", [True, False])
def test_cop_of_pushed_box_matches_statics(box_first):
    force, height = 20.0, 0.08
    model, data, box_body = _settle_with_push(box_first, force, height)
    box_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box")
    orders = {int(c.geom[0]) == box_geom for c in data.contact[: data.ncon]}
    assert orders == {box_first}  # the case under test: box is geom 0 (or geom 1) of every pair
    plane = GroundPlane(point=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]))
    total_f, total_m = np.zeros(3), np.zeros(3)
    points, normal_forces = [], []
    for i in range(data.ncon):
        f, tau = contact_wrench_on_robot(model, data, i, robot_geom_is_first=box_first)
        p = data.contact[i].pos
        total_f += f
        total_m += np.cross(p - plane.point, f) + tau
        points.append(p[:2].copy())
        normal_forces.append(f[2])
    # statics: the ground holds the weight and the push: R = (−F, 0, m g)
    np.testing.assert_allclose(total_f, [-force, 0.0, MASS * G], atol=1e-3)  # solver tolerance
    cop = zmp_on_plane(total_f, total_m, plane.point, plane.normal)
    # moments about the CoP: h F = x_p m g, so the CoP moves toward the push by h F / (m g)
    expected_x = data.xpos[box_body][0] + height * force / (MASS * G)
    assert abs(cop[0] - expected_x) < 1e-3  # 1 mm: the acceptance tolerance of issue 4
    assert abs(cop[1] - data.xpos[box_body][1]) < 1e-3  # no push sideways, no lateral shift
    # the flat-ground form Σ p_i f_zi / Σ f_zi gives the same point (contacts ≈ on z = 0)
    flat = cop_flat(np.array(points), np.array(normal_forces))
    assert np.linalg.norm(flat - cop[:2]) < 1e-4  # penetration ~1e-4 m times |F_x|/F_z


def test_wrong_geom_order_flips_the_force():
    model, data, _ = _settle_with_push(True, 0.0, 0.05)
    f_right, _ = contact_wrench_on_robot(model, data, 0, robot_geom_is_first=True)
    f_wrong, _ = contact_wrench_on_robot(model, data, 0, robot_geom_is_first=False)
    assert f_right[2] > 0.0 > f_wrong[2]  # only the right order pushes the box up


def test_zmp_on_plane_general_form_on_a_slope():
    rng = np.random.default_rng(3)
    slope = np.radians(10.0)
    n = np.array([-np.sin(slope), 0.0, np.cos(slope)])
    p0 = np.array([0.3, -0.2, 0.1])
    # a point of the plane and a force through it: the ZMP is that point
    t1 = np.array([np.cos(slope), 0.0, np.sin(slope)])
    t2 = np.cross(n, t1)
    for _ in range(10):
        q = p0 + rng.normal() * t1 + rng.normal() * t2
        f = np.array([rng.normal(), rng.normal(), 50.0 + rng.random()])
        m_about_p0 = np.cross(q - p0, f)
        np.testing.assert_allclose(zmp_on_plane(f, m_about_p0, p0, n), q, atol=1e-12)


def test_zmp_on_plane_without_normal_force_is_nan():
    assert np.all(np.isnan(zmp_on_plane([1.0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1.0])))


def test_dynamics_zmp_is_the_inverted_pendulum_formula():
    # docs/method.md §7: x_zmp = x − z ẍ / (z̈ + g) with g = +9.81 and z̈ the vertical acceleration
    plane = GroundPlane(point=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]))
    com = np.array([0.1, -0.05, 0.9])
    acc = np.array([0.7, -0.4, 0.5])
    p = zmp_from_dynamics(30.0, com, acc, np.zeros(3), [0, 0, -G], plane)
    expected = com[:2] - com[2] * acc[:2] / (acc[2] + G)
    np.testing.assert_allclose(p[:2], expected, atol=1e-12)
    # a known external push is not a ground force: removing it gives back the static CoP
    push = np.array([30.0 * acc[0], 0.0, 0.0])
    p = zmp_from_dynamics(30.0, com, [acc[0], 0, 0], np.zeros(3), [0, 0, -G], plane, push)
    np.testing.assert_allclose(p[:2], com[:2], atol=1e-12)


def _standing_biped(penetration: float = 5e-4):
    robot = load_robot("biped")
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = robot.stand_qpos()
    mujoco.mj_kinematics(model, data)
    lowest = min(robot.sole_corners(data, k)[:, 2].min() for k in range(2))
    data.qpos[2] -= lowest + penetration
    mujoco.mj_forward(model, data)
    return robot, data


def test_support_polygon_of_flat_stance_is_the_sole_corners():
    robot, data = _standing_biped()
    meas = measure(robot, data)
    assert all(f.in_contact for f in meas.feet)
    assert all(len(f.points) == 4 for f in meas.feet)  # box on plane: its four corners
    corners = np.vstack([robot.sole_corners(data, k)[:, :2] for k in range(2)])
    hull = meas.support.vertices
    assert len(hull) == 4  # two side-by-side soles: the hull is one rectangle
    depth = max(-c.dist for c in data.contact[: data.ncon])
    for v in hull:
        # each hull vertex is a sole corner, to within the contact model's penetration
        assert np.min(np.linalg.norm(corners - v, axis=1)) <= depth
    lengths = robot.sole_size()
    np.testing.assert_allclose(lengths, [0.22, 0.12])


def test_contact_phase_threshold_is_two_percent_of_weight():
    robot, data = _standing_biped()
    assert zmp_mod.CONTACT_THRESHOLD == 0.02
    meas = measure(robot, data, threshold=0.02)
    fn = [f.normal_force for f in meas.feet]
    between = 0.5 * (fn[0] + fn[1]) / robot.weight()  # each foot's share of the weight
    meas_high = measure(robot, data, threshold=float(between) * 3.0)
    assert all(meas.in_contact) and not any(meas_high.in_contact)


def test_measure_flips_forces_when_robot_geom_is_geom_0():
    # quadruped on a box step: a sphere foot on a box puts the foot as geom 0 of the pair
    from types import SimpleNamespace

    robot = load_robot("quadruped", terrain=SimpleNamespace(slope=0.0, step_height=0.1, step_x=-2))
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = robot.stand_qpos()
    data.qpos[2] += 0.1 - 5e-4  # on top of the 0.1 m step, slightly pressed in
    mujoco.mj_forward(model, data)
    step = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "terrain_step")
    contacts = data.contact[: data.ncon]
    assert len(contacts) == 4 and all(int(c.geom[1]) == step for c in contacts)
    plane = GroundPlane(point=np.array([0.0, 0.0, 0.1]), normal=np.array([0.0, 0.0, 1.0]))
    meas = measure(robot, data, plane)
    assert meas.force[2] > 0.0  # the step pushes the robot up
    assert all(f.normal_force > 0.0 for f in meas.feet)
    assert len(meas.support.vertices) == 4


def test_support_polygon_of_two_point_feet_is_a_segment_with_nonpositive_margin():
    poly = SupportPolygon(np.array([[0.25, 0.15], [-0.25, -0.15]]))
    assert poly.margin([0.0, 0.0]) == pytest.approx(0.0)  # on the diagonal
    assert poly.margin([0.0, 0.05]) < 0.0
    padded = poly.padded(16)
    assert padded.shape == (16, 2) and np.isnan(padded[2:]).all()


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        # the swing-leg RHC plans over flat ground: the walk on the slope swings on its path
        ("biped_walk", ["duration=1.6", "terrain.slope=3.0", "planner.swing_leg=false"]),
        ("quadruped_stand", ["duration=0.6", "terrain.slope=5.0"]),
        ("biped_stand", ["duration=1.0",
                         'disturbances=[{body="torso", force=[300, 100, 0], start=0.3, '
                         "duration=0.3}]"]),
    ],
)  # fmt: skip
def test_loop_meter_matches_measure(monkeypatch, name, overrides):
    """The control loop's fast ZmpMeter logs what measure() computes, every tick, up to
    rounding: the same formulas, their sums and norms rounded in another order (compiled code
    or numpy's BLAS) by a few ulp; flags and the polygon's vertices (contact points selected,
    not computed) exactly."""
    from zmpwalk import zmp as zmp_module
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    def same(a, b):  # rtol 1e-12, atol 1e-10: a few ulp of values of order 1 m or 1e3 N
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-10, equal_nan=True)

    def identical(a, b):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)

    ticks = []
    original = zmp_module.ZmpMeter.log

    def checked(self, k, zmp, force, foot_force, in_contact, polygon, margin):
        other = original(self, k, zmp, force, foot_force, in_contact, polygon, margin)
        m = zmp_module.measure(self._robot, self._data, self._plane, self._threshold)
        ticks.append(
            same(zmp[k], m.zmp[:2]) and same(force[k], m.force)
            and same(foot_force[k], [f.force for f in m.feet])
            and identical(in_contact[k], m.in_contact)
            and identical(polygon[k], m.support.padded(polygon.shape[1]))
            and same(margin[k], m.margin) and other == m.other_contact
        )  # fmt: skip
        return other

    monkeypatch.setattr(zmp_module.ZmpMeter, "log", checked)
    run_scenario(load_scenario(name, overrides=overrides))
    assert len(ticks) > 100 and all(ticks), f"{ticks.count(False)} of {len(ticks)} ticks differ"
