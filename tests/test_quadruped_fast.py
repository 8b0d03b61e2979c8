"""The quadruped tracker's merged compiled calls against the calls they replaced.

Each reference is the per-call path the controller took before (kept here, not in the
package); the merged calls give its numbers up to rounding.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from tolerances import assert_close
from zmpwalk._jacobian_kernels import jacobians
from zmpwalk._quadruped_kernels import contact_points, pair_swing_tasks, swing_rows
from zmpwalk.gait import phase_span
from zmpwalk.leg_planner import LegGeometry, SwingLegRhc
from zmpwalk.quadruped import quadruped_controller
from zmpwalk.robot import load_robot
from zmpwalk.scenario import load_scenario
from zmpwalk.walking import control_kinematics


@pytest.fixture(scope="module")
def trot():
    """The bundled trot's controller (its swing-leg RHC planning the swinging pairs)."""
    scenario = load_scenario("quadruped_trot")
    robot = load_robot(scenario.robot)
    return quadruped_controller(scenario, robot, robot.stand_qpos())


@pytest.mark.parametrize("pair", [None, ("FL", "RR"), ("FR", "RL")])
def test_points_are_the_separate_calls(trot, pair):
    # the one call (point_frames): the contact points, the pair's hips' and feet's origins, the
    # Jacobians, mj_fullM's M, the CoM and its velocity as the separate calls gave them, bit
    # for bit
    c, model = trot, trot.robot.model
    data, nf = c._data, c._nfeet
    rng = np.random.default_rng(2)
    bodies, requests = c._frame_requests[pair]
    assert (pair is None) == (bodies.shape[0] == 0)
    for _ in range(5):
        data.qpos[:] = c.stance_qpos + 0.2 * rng.normal(size=model.nq)
        mujoco.mj_normalizeQuat(model, data.qpos)
        data.qvel[:] = rng.normal(size=model.nv)
        control_kinematics(model, data)
        c._request_points[nf:] = rng.normal(size=(6, 3))  # rows a pair's call overwrites
        want_points, want_rows = c._request_points.copy(), np.full_like(c._jacobian_rows, np.nan)
        want_mass = np.empty_like(c._mass)
        contact_points(data.geom_xpos, c._contact_geoms, c._radius, want_points[:nf])
        if pair is not None:
            data.xpos.take(bodies, axis=0, out=want_points[nf + 2 :].reshape(2, 2, 3))
        jacobians(requests, want_points, want_rows, *c._jacobian_model, *c._jacobian_data)
        mujoco.mj_fullM(model, data, want_mass)
        c._jacobian_rows[:] = np.nan  # the rows no request fills stay as they were
        c._mass[:] = np.nan
        points, com, com_vel = c._points(pair)
        assert points.base is c._request_points
        assert_close(com, data.subtree_com[trot.robot.index.base_body])
        # (the CoM's rows after the feet's J and J̇ and the trunk's)
        assert_close(com_vel, want_rows[6 * nf + 6 : 6 * nf + 9].dot(data.qvel))
        assert_close(c._request_points, want_points)
        assert_close(c._jacobian_rows, want_rows)
        assert_close(c._mass, want_mass)


def _planned_pair(seed: int, yaw: float) -> tuple[SwingLegRhc, np.random.Generator]:
    """A two-leg swing-leg RHC (the trot's front and rear) with a random state and plan."""
    legs = [LegGeometry(lengths=(0.2, 0.21), masses=(1.0, 0.4), sole=(0.0, 0.02), knee=1.0)] * 2
    rhc = SwingLegRhc(legs, [(0.25, 0.0), (-0.25, 0.0)], dt=0.002)
    rng = np.random.default_rng(seed)
    rhc.x[:] = rng.normal(0.0, 1.0, rhc.x.shape)
    rhc.u = rng.normal(0.0, 3.0, rhc.u.shape)
    rhc.heading = (math.cos(yaw), math.sin(yaw))
    return rhc, rng


@pytest.mark.parametrize("rows", [(0, 1), (1, 0), (-1, 0), (0, -1)])
def test_pair_swing_tasks_are_the_legs_swing_tasks(rows):
    # both legs in one call: the same rows and targets as SwingLegRhc.swing_task leg by leg,
    # a slot whose foot is not swinging (row −1) left alone
    rhc, rng = _planned_pair(3, 0.4)
    nv, nfeet = 18, 4
    feet = np.array([0, 3], dtype=np.int64)  # FL, RR
    jac, jac_dot = rng.normal(size=(2, 3 * nfeet, nv))
    hip_jacs, hip_jac_dots = rng.normal(size=(2, 2, 3, nv))
    qvel, points = rng.normal(size=nv), rng.normal(size=(nfeet, 3))
    swing = rng.normal(size=(2, 9))
    want_jac, want_jac_dot, want_swing = jac.copy(), jac_dot.copy(), swing.copy()
    for slot, (k, r) in enumerate(zip(feet, rows, strict=True)):
        if r >= 0:
            rows_k = slice(3 * k, 3 * k + 3)
            target = want_swing[r].reshape(3, 3)
            target[:] = rhc.swing_task(slot, want_jac[rows_k], want_jac_dot[rows_k],
                                       hip_jacs[slot], hip_jac_dots[slot], qvel, points[k],
                                       target)  # fmt: skip
    pair_swing_tasks(rhc.x, rhc.u, rhc._th, rhc._w, rhc._ut, rhc._lengths, *rhc.heading, feet,
                     np.array(rows, dtype=np.int64), jac, jac_dot, hip_jacs, hip_jac_dots, qvel,
                     points, swing)  # fmt: skip
    for got, want in ((jac, want_jac), (jac_dot, want_jac_dot), (swing, want_swing)):
        assert_close(got, want)


def test_phase_span_is_where_phase_index_holds(trot):
    # the controllers look the phase up only when t leaves [lo, hi): within it, and at its
    # edges, the gait's own lookup must give the same phase, and just outside another one
    gait = trot.gait
    starts = [p.start for p in gait.phases]
    times = [-1.0, *starts, *(s + 1e-4 for s in starts), gait.duration, gait.duration + 1.0]
    for t in times:
        i, lo, hi = phase_span(starts, t)
        assert i == gait.phase_index(t)
        assert lo <= t < hi
        inside = [x for x in (lo, math.nextafter(hi, -math.inf)) if math.isfinite(x)]
        assert all(gait.phase_index(x) == i for x in inside)
        outside = [x for x in (math.nextafter(lo, -math.inf), hi) if math.isfinite(x)]
        assert all(gait.phase_index(x) != i for x in outside)


def test_swing_rows_are_the_float_paths():
    # the compiled rows: the floats the controller computed per foot before; a
    # foot lifts off (its point kept) at the first call of a phase, not at the later ones
    rng = np.random.default_rng(4)
    feet, rows = np.array([3, 0], dtype=np.int64), np.array([1, 0], dtype=np.int64)
    footholds, points = rng.normal(size=(2, 2)), rng.normal(size=(4, 3))
    lift_offs, lift_times = np.zeros((4, 3)), np.full(4, np.nan)
    lift_times[0], lift_offs[0] = 1.5, rng.normal(size=3)  # foot 0: lifted off in this phase
    kept = lift_offs[0].copy()
    swing = np.full((2, 9), np.nan)
    b, v, a, lift, lift_rate, lift_acc = rng.normal(size=6)
    ground = 0.02
    swing_rows(1.5, b, v, a, lift, lift_rate, lift_acc, ground, feet, rows, footholds, swing,
               points, lift_offs, lift_times)  # fmt: skip
    for j, k in enumerate(feet):
        x0, y0, z0 = (kept if k == 0 else points[k]).tolist()
        tx, ty = footholds[j].tolist()
        dx, dy, dz = tx - x0, ty - y0, ground - z0
        want = (x0 + b * dx, y0 + b * dy, z0 + b * dz + lift, v * dx, v * dy, v * dz + lift_rate,
                a * dx, a * dy, a * dz + lift_acc)  # fmt: skip
        assert_close(swing[rows[j]], want)
    np.testing.assert_array_equal(lift_offs[[0, 3]], [kept, points[3]])
    np.testing.assert_array_equal(lift_times[[0, 3]], [1.5, 1.5])


def test_legged_swing_takes_the_legs_path_with_torque_inputs(trot):
    # with a nonlinear leg (torque inputs) the pair's tasks go leg by leg through swing_task;
    # on the linear model with the flag flipped its Θ̈ (the dynamics' joint rows) are the
    # inputs themselves, so both paths must give the same rows and targets
    c, rhc = trot, trot.swing_rhc
    i = next(k for k, p in enumerate(c.gait.phases) if len(p.swing) == 2 and k > 2)
    *_, swing, _, slots = c._feet(i, c._planned[i])
    rng = np.random.default_rng(5)
    rhc.x[:] = rng.normal(0.0, 1.0, rhc.x.shape)
    rhc.u = rng.normal(0.0, 3.0, rhc.u.shape)
    rhc.heading = (math.cos(0.3), math.sin(0.3))
    rows0, swing0 = rng.normal(size=c._jacobian_rows.shape), rng.normal(size=swing.shape)
    c._contact_points[:] = rng.normal(size=c._contact_points.shape)
    c._qvel[:] = rng.normal(size=c._qvel.shape)
    got = []
    linear = rhc.settings
    for settings in (linear, replace(linear, nonlinear=True)):
        rhc.settings = settings
        c._jacobian_rows[:], swing[:] = rows0, swing0
        c._legged_swing(slots, swing, c._contact_points)
        got.append((c._jacobian_rows.copy(), swing.copy()))
    rhc.settings = linear
    assert not np.array_equal(got[0][1], swing0)  # the rows were replaced
    for a, b in zip(*got, strict=True):
        assert_close(a, b)  # f's joint rows copy u_θ: the same task, another path
