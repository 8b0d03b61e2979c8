"""The control loop's compiled measurement against naive references kept here or in zmpwalk.

The compiled ZmpMeter against :func:`zmpwalk.zmp.measure` (which calls ``mj_contactForce`` and
numpy per contact), its contact-force decoding against ``mj_contactForce``, its hull against
:func:`zmpwalk.geometry.convex_hull`, the compiled foot positions against ``foot_pose``, and the
split physics step the loop measures after against ``mj_forward``. Two implementations of the
same formulas agree up to rounding (their sums, dots and norms are rounded in another order,
by compiled code or by numpy's BLAS), so floats are compared with tolerances; flags, counts and
the hull's vertices (points selected, not computed) exactly.
"""

from __future__ import annotations

import copy
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from zmpwalk import geometry
from zmpwalk import zmp as zmp_mod
from zmpwalk.robot import load_robot
from zmpwalk.simulation import POLYGON_SIZE, initial_state
from zmpwalk.zmp import ZmpMeter, ground_plane, measure

# rtol 1e-12, atol 1e-10: the same arithmetic in another order differs by a few ulp of values
# of order 1 m or 1e3 N (near-zero components by a few ulp of the terms summed into them)
RTOL, ATOL = 1e-12, 1e-10


def _same(a, b) -> bool:
    """Equal up to rounding (NaNs in the same places)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.allclose(a, b, rtol=RTOL, atol=ATOL, equal_nan=True)


def _identical(a, b) -> bool:
    """Exactly equal: flags, and points copied rather than computed."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _states(robot, data, n: int, seed: int):
    """n perturbed states of the robot around its stance on the ground, each after mj_forward:
    postures, sinking (up to 5 mm: more and stronger contacts), velocities and torques."""
    model = robot.model
    rng = np.random.default_rng(seed)
    for i in range(n):
        initial_state(robot, data, seed + i, 0.05)
        data.qpos[robot.index.base_qpos + 2] -= rng.uniform(0.0, 5e-3)
        data.qvel[:] = rng.normal(0.0, 0.3, model.nv)
        data.ctrl[:] = rng.uniform(robot.index.ctrl_low, robot.index.ctrl_high)
        mujoco.mj_forward(model, data)
        yield i


def _meter_matches_measure(robot, data, meter) -> bool:
    nf = robot.index.nfeet
    zmp, force = np.empty(2), np.empty(3)
    foot_force, in_contact = np.empty((nf, 3)), np.empty(nf, dtype=bool)
    polygon = np.empty((POLYGON_SIZE, 2))
    margin, other = meter(zmp, force, foot_force, in_contact, polygon)
    m = measure(robot, data, meter._plane, meter._threshold)
    return (
        _same(zmp, m.zmp[:2]) and _same(force, m.force)
        and _same(foot_force, [f.force for f in m.feet]) and _identical(in_contact, m.in_contact)
        and _identical(polygon, m.support.padded(POLYGON_SIZE)) and _same(margin, m.margin)
        and other == m.other_contact
    )  # fmt: skip


@pytest.mark.parametrize(
    ("name", "terrain", "cone"),
    [
        ("biped", None, None),  # flat: the one compiled call
        ("quadruped", None, None),  # point feet: point and segment supports
        ("biped", SimpleNamespace(slope=4.0), None),  # tilted plane: numpy's dots in between
        # condim 6 on an elliptic cone: torques, and forces copied instead of decoded
        ("biped", None, mujoco.mjtCone.mjCONE_ELLIPTIC),
    ],
)
def test_compiled_meter_is_measure_up_to_rounding(name, terrain, cone):
    robot = load_robot(name, terrain=terrain)
    model = robot.model
    if cone is not None:
        model.opt.cone = cone
        model.geom_condim[:] = 6
    data = mujoco.MjData(model)
    initial_state(robot, data, 0, 0.0)
    meter = ZmpMeter(robot, data, ground_plane(model, data, robot.index.floor_geom))
    assert meter._flat is (terrain is None)
    assert meter._torque_free is (cone is None)
    checked = [_meter_matches_measure(robot, data, meter) for _ in _states(robot, data, 40, 1)]
    assert all(checked), f"{checked.count(False)} of {len(checked)} states differ"
    # in the air: no contact at all
    data.qpos[robot.index.base_qpos + 2] += 1.0
    mujoco.mj_forward(model, data)
    assert data.ncon == 0 and _meter_matches_measure(robot, data, meter)


@pytest.mark.parametrize("name", ["biped", "quadruped"])
def test_meter_grows_its_scratch_for_more_contacts(name):
    # the flat kernel finds its scratch too small (it does not read data.ncon): grown, then
    # measured, the same as measure()
    robot = load_robot(name)
    model = robot.model
    data = mujoco.MjData(model)
    initial_state(robot, data, 0, 0.0)
    meter = ZmpMeter(robot, data, ground_plane(model, data, robot.index.floor_geom))
    meter._grow(1)
    checked = [_meter_matches_measure(robot, data, meter) for _ in _states(robot, data, 10, 1)]
    assert all(checked) and meter._capacity > 1


def test_meter_makes_its_contact_views_again_when_the_contacts_move():
    # the views kept for a contact count are another MjData's contacts (the same count):
    # the kernel finds the geoms elsewhere, and the meter measures with views made again
    robot = load_robot("biped")
    model = robot.model
    data = mujoco.MjData(model)
    initial_state(robot, data, 0, 0.0)
    meter = ZmpMeter(robot, data, ground_plane(model, data, robot.index.floor_geom))
    elsewhere = mujoco.MjData(model)
    for _ in _states(robot, data, 5, 2):
        mujoco.mj_copyData(elsewhere, model, data)
        mujoco.mj_forward(model, elsewhere)
        con = elsewhere.contact
        assert data.ncon == elsewhere.ncon > 0
        meter._fields = {
            data.ncon: (con.geom, con.efc_address, con.dim, con.friction, con.frame, con.pos)
        }
        elsewhere.contact.frame[:] = 0.0  # a measurement of these views would show it
        assert _meter_matches_measure(robot, data, meter)
        assert np.shares_memory(meter._fields[data.ncon][0], data.contact.geom)


@pytest.mark.parametrize("condim", [1, 3, 4, 6])
@pytest.mark.parametrize("cone", [mujoco.mjtCone.mjCONE_PYRAMIDAL, mujoco.mjtCone.mjCONE_ELLIPTIC])
def test_contact_forces_are_mj_contact_force(condim, cone):
    robot = load_robot("biped")
    model = robot.model
    model.opt.cone = cone
    model.geom_condim[:] = condim
    data = mujoco.MjData(model)
    for _ in _states(robot, data, 10, 7):
        con = data.contact
        assert data.ncon > 0
        got = np.full((data.ncon, 6), np.nan)
        pyramidal = cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        zmp_mod._contact_forces(data.efc_force, con.efc_address, con.dim, con.friction,
                                pyramidal, got)  # fmt: skip
        want = np.zeros((data.ncon, 6))
        for i in range(data.ncon):
            mujoco.mj_contactForce(model, data, i, want[i])
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)  # MuJoCo's C: same sums


def test_frame_rotation_is_frame_transpose_times_f():
    """_frame_t_dot, which measure() and the meter rotate with, is frame.T @ f: each component
    within the float64 error bound of a three-term dot product of its exact value (rationals)."""
    from fractions import Fraction

    rng = np.random.default_rng(13)
    for _ in range(300):
        frame = rng.normal(size=9) * np.exp(rng.normal(0.0, 3.0, 9))
        f = rng.normal(size=3) * np.exp(rng.normal(0.0, 3.0, 3))
        frame[rng.random(9) < 0.2] = rng.choice([0.0, -0.0, 1.0, -1.0])
        f[rng.random(3) < 0.3] = rng.choice([0.0, -0.0, 1e-300])
        got = zmp_mod._frame_t_dot(frame, *f)
        for r in range(3):
            terms = [Fraction(frame[3 * i + r]) * Fraction(f[i]) for i in range(3)]
            exact = float(sum(terms))
            # |error| ≤ γ_3 Σ|a_i b_i| (γ_3 ≈ 3u, u = 2^-53), plus subnormals' absolute spacing
            bound = 3.01 * 2.0**-53 * float(sum(abs(t) for t in terms)) + 4 * 2.0**-1074
            assert abs(got[r] - exact) <= bound, (frame, f, r)
        # a wrong row or column would be off by the size of the terms, not by rounding
        np.testing.assert_allclose(got, frame.reshape(3, 3).T @ f, rtol=1e-12,
                                   atol=1e-12 * np.abs(frame).max() * np.abs(f).max())


def _point_sets(rng):
    """Random and degenerate planar point sets, as contacts produce them."""
    yield np.zeros((0, 2))
    yield rng.normal(size=(1, 2))
    for n in (2, 3, 4, 8, 12):
        p = rng.normal(0.0, 0.1, (n, 2))
        yield p
        yield np.vstack([p, p[: n // 2]])  # exact duplicates
        yield np.vstack([p, p[:1] + 1e-12])  # a near-duplicate, closer than geometry's eps
        yield np.column_stack([p[:, 0], 0.5 * p[:, 0]])  # collinear
        yield np.round(p, 2)  # ties in x
    corners = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])
    yield np.vstack([corners, corners + np.array([0.0, 0.2])])  # two soles side by side
    yield np.vstack([corners, corners * np.array([1.0, 1e-10])])  # a sole and a sliver


def test_compiled_hull_is_convex_hull():
    rng = np.random.default_rng(3)
    decided = total = 0
    for points in _point_sets(rng):
        total += 1
        n = len(points)
        q, hull = np.zeros((n + 1, 2)), np.full((n + 1, 2), np.nan)
        m, is_polygon = zmp_mod._hull(points, q, hull, np.zeros((n, 2)))
        if m < 0:  # borderline area: left to convex_hull by the meter
            continue
        decided += 1
        want = geometry.convex_hull(points)
        np.testing.assert_array_equal(hull[:m], want)  # input points, selected in the same order
        assert is_polygon == (len(want) >= 3)
        if is_polygon:  # the inside margin of a point inside, as signed_margin gives it
            centre = want.mean(axis=0)
            np.testing.assert_allclose(
                zmp_mod._inside_margin(centre[0], centre[1], hull[:m]),
                geometry.signed_margin(centre, want), rtol=RTOL, atol=ATOL,
            )
    assert decided >= total - 2  # at most the sliver and a collinear set are borderline


@pytest.mark.parametrize("name", ["biped", "quadruped"])
def test_compiled_foot_positions_are_foot_pose(name):
    robot = load_robot(name)
    data = mujoco.MjData(robot.model)
    for _ in _states(robot, data, 5, 11):
        want = [robot.foot_pose(data, k).position for k in range(robot.index.nfeet)]
        np.testing.assert_allclose(robot.foot_positions(data), want, rtol=RTOL, atol=ATOL)


def test_split_step_measures_what_mj_forward_gives():
    """The loop measures after mj_step1 + mj_step2: the contact forces, kinematics and
    momentum it reads are those mj_forward gives for the state and ctrl before the step."""
    robot = load_robot("biped")
    model = robot.model
    data = mujoco.MjData(model)
    idx = robot.index
    for _ in _states(robot, data, 5, 5):
        ref = copy.copy(data)  # mj_forward'ed at the state
        meter_ref = ZmpMeter(robot, ref, ground_plane(model, ref, idx.floor_geom))
        qpos = data.qpos.copy()
        mujoco.mj_step1(model, data)
        mujoco.mj_step2(model, data)
        assert not np.array_equal(data.qpos, qpos)  # integrated
        meter = ZmpMeter(robot, data, ground_plane(model, data, idx.floor_geom))
        outs = []
        for m in (meter_ref, meter):
            nf = idx.nfeet
            out = (np.empty(2), np.empty(3), np.empty((nf, 3)), np.empty(nf, dtype=bool),
                   np.empty((POLYGON_SIZE, 2)))  # fmt: skip
            outs.append((m(*out), out))
        (margin_ref, other_ref), (margin, other) = outs[0][0], outs[1][0]
        # the same meter's code on the same contacts: exactly the same numbers
        assert _identical(margin, margin_ref) and other == other_ref
        for a, b in zip(outs[0][1], outs[1][1], strict=True):
            assert _identical(a, b)
        for d in (ref, data):
            mujoco.mj_subtreeVel(model, d)
        np.testing.assert_array_equal(data.subtree_com, ref.subtree_com)
        np.testing.assert_array_equal(data.subtree_linvel, ref.subtree_linvel)
        np.testing.assert_array_equal(data.subtree_angmom, ref.subtree_angmom)
        np.testing.assert_array_equal(robot.foot_positions(data), robot.foot_positions(ref))


def test_loop_checks_catch_every_non_finite_value():
    from zmpwalk.simulation import _physics_ok
    from zmpwalk.solvers.base import all_finite

    x = np.zeros(7)
    assert all_finite(x) and all_finite(np.zeros((2, 3)))
    for bad in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[3] = bad
        assert not all_finite(y) and not all_finite(y.reshape(1, 7))
        assert not _physics_ok(np.zeros(8, dtype=np.int32), 0, y)
    counts = np.zeros(8, dtype=np.int32)
    assert _physics_ok(counts, 0, x)
    counts[2] = 1
    assert not _physics_ok(counts, 0, x) and _physics_ok(counts, 1, x)


def test_point_and_segment_margins_are_signed_margin():
    rng = np.random.default_rng(9)
    for m in (0, 1, 2):
        for _ in range(200):
            v = rng.normal(0.0, 0.2, (m, 2))
            if m == 2 and rng.random() < 0.1:
                v[1] = v[0]  # a segment of zero length
            p = rng.normal(0.0, 0.2, 2)
            if m and rng.random() < 0.1:
                p = v[-1].copy()  # on the support
            got, want = zmp_mod._point_or_segment_margin(p, v), geometry.signed_margin(p, v)
            # sqrt(x·x) rounded by compiled code, not by np.linalg.norm: a few ulp of 0.2 m
            np.testing.assert_allclose(got, want, rtol=RTOL, atol=1e-15)
            assert got <= 0.0  # minus a distance
