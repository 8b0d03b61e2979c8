"""The planners' compiled stage parameters against the numpy formulas they replaced.

Each reference below is the numpy version that ran before the kernels of
:mod:`zmpwalk._planner_kernels` (kept here, not in the package): the same numbers, from
elementwise numpy calls.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zmpwalk._planner_kernels import horizon_plan, interp_at, knot_index, leg_paths, line_params
from zmpwalk.errors import SolverError
from zmpwalk.gait import plan_biped_walk
from zmpwalk.leg_planner import (
    DELTA,
    LegGeometry,
    LocalPlan,
    SwingLegRhc,
    ankle_path,
    leg_angles,
    leg_path,
    local_plan,
    relative_swing_task,
    swing_positions,
)
from zmpwalk.models.point_mass import GRAVITY
from zmpwalk.planner import HeightProfile, RhcPlanner, ZmpTrack
from zmpwalk.solvers.base import ParameterTrack, _node_times

# rounding only: the kernels evaluate the same expressions, in a different order in places
# (a + (−δ) v for a − δ v) and with libm's transcendental functions instead of numpy's
TOL = 1e-12


def ref_swing_positions(p0, p1, start, duration, times, height):
    s = np.clip((np.asarray(times, dtype=float) - start) / duration, 0.0, 1.0)
    blend = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    pos = p0 + blend[:, None] * (p1 - p0)
    pos[:, 2] += height * np.sin(np.pi * s) ** 2
    return pos, blend


def ref_leg_paths(spec, times):
    """(K, n, 3) each leg's end point along its path (the spec's rows: p0, p1, start,
    duration, height, yaw0, yaw1, back, up, depth), in numpy."""
    out = []
    for p0, p1, (start, duration, height, yaw0, yaw1, back, up, depth) in zip(
        spec[:, 0:3], spec[:, 3:6], spec[:, 6:], strict=True
    ):
        pos, blend = ref_swing_positions(p0, p1, start, duration, times, height)
        yaw = yaw0 + blend * (yaw1 - yaw0)
        pos[:, 0] -= back * np.cos(yaw)
        pos[:, 1] -= back * np.sin(yaw)
        pos[:, 2] += up - depth * blend
        out.append(pos)
    return np.stack(out, axis=1)


def ref_leg_angles_many(forward, up, lengths, knee):
    l1, l2 = lengths
    cos2 = (forward**2 + up**2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    th2 = math.copysign(1.0, knee) * np.arccos(np.clip(cos2, -1.0, 1.0 - 1e-9))
    th1 = np.arctan2(up, forward) - np.arctan2(l2 * np.sin(th2), l1 + l2 * np.cos(th2))
    return th1, th2


def ref_swing_params(rhc: SwingLegRhc, times):
    """SwingLegRhc._params as numpy (the version before the kernel)."""
    times = np.asarray(times, dtype=float)
    p = np.empty((len(times), len(rhc._base)))
    p[:] = rhc._base
    lay = rhc._layout
    c, s = rhc.heading
    plan_t, states, inputs = rhc._plan
    lift = rhc.plane + rhc.floor
    cog_f = np.interp(times, plan_t, c * states[:, 0] + s * states[:, 1]) + rhc.shift[0]
    cog_z = np.interp(times, plan_t, states[:, 2]) - lift + rhc.shift[1]
    vel_f = np.interp(times, plan_t, c * states[:, 3] + s * states[:, 4])
    vel_z = np.interp(times, plan_t, states[:, 5])
    acc_f = np.interp(times, plan_t[:-1], c * inputs[:, 0] + s * inputs[:, 1])
    u_z = np.interp(times, plan_t[:-1], inputs[:, 2])
    height = np.interp(times, plan_t, states[:, 2]) - rhc.plane
    zmp_f = cog_f - rhc.shift[0] - height * acc_f / u_z
    K = len(times)
    ends = ref_leg_paths(rhc._paths, np.concatenate((times - DELTA, times, times + DELTA)))
    # each hip from its measured position and velocity, moved as the plan moves the CoG
    t0 = np.array([rhc._t])
    plan_f = c * states[:, 0] + s * states[:, 1]
    plan_vf = c * states[:, 3] + s * states[:, 4]
    f0, z0 = np.interp(t0, plan_t, plan_f)[0], np.interp(t0, plan_t, states[:, 2])[0]
    vf0, vz0 = np.interp(t0, plan_t, plan_vf)[0], np.interp(t0, plan_t, states[:, 5])[0]
    tau = times - rhc._t
    xf, uf = lay["xf"].start, lay["uf"].start
    p[:, xf + 0], p[:, xf + 1] = cog_f, cog_z
    p[:, xf + 2 + 2 * rhc.n], p[:, xf + 3 + 2 * rhc.n] = vel_f, vel_z
    x, n = rhc.x, rhc.n
    hips = x[0:2] + rhc.hip_offsets + rhc._hip_dev
    hip_vels = x[2 + 2 * n : 4 + 2 * n] + rhc._hip_vel_dev
    for k, leg in enumerate(rhc.legs):
        dvf, dvz = hip_vels[k, 0] - vf0, hip_vels[k, 1] - vz0
        hf = hips[k, 0] + np.interp(times, plan_t, plan_f) - f0 + dvf * tau
        hz = hips[k, 1] + np.interp(times, plan_t, states[:, 2]) - z0 + dvz * tau
        hip_f = np.concatenate((hf - DELTA * (vel_f + dvf), hf, hf + DELTA * (vel_f + dvf)))
        hip_z = np.concatenate((hz - DELTA * (vel_z + dvz), hz, hz + DELTA * (vel_z + dvz)))
        rel_f = c * ends[:, k, 0] + s * ends[:, k, 1] - hip_f
        rel_z = ends[:, k, 2] - lift - hip_z
        angles = np.array(ref_leg_angles_many(rel_f, rel_z, leg.lengths, leg.knee))
        before, now, after = angles[:, :K], angles[:, K : 2 * K], angles[:, 2 * K :]
        i, j = xf + rhc._th[k], xf + rhc._w[k]
        p[:, i : i + 2] = now.T
        p[:, j : j + 2] = ((after - before) / (2.0 * DELTA)).T
        m = uf + rhc._ut[k]
        p[:, m : m + 2] = ((after - 2.0 * now + before) / (DELTA * DELTA)).T
    p[:, xf + rhc._d] = 0.0
    p[:, xf + rhc._d + 1] = 0.0
    p[:, uf + 0], p[:, uf + 1], p[:, uf + 2] = acc_f, u_z, zmp_f
    return p


@pytest.mark.parametrize("n_div", [0, 1, 5, 40])
def test_node_times_are_numpys_linspace_bit_for_bit(n_div):
    rng = np.random.default_rng(n_div)
    for t, horizon in rng.uniform(0.0, 20.0, (200, 2)) * (1.0, 0.1):
        expected = t + np.linspace(0.0, horizon, n_div + 1)
        np.testing.assert_array_equal(_node_times(t, horizon, n_div), expected)


def test_parameter_pair_is_two_evaluations_bit_for_bit():
    # C/GMRES asks for the nodes of t and t + h in one provider call
    calls = []

    def provider(times):
        calls.append(len(times))
        return np.stack([np.sin(3.0 * times), times**2, np.exp(-times)], axis=-1)

    track = ParameterTrack(3, np.zeros(3), provider, 41)
    rng = np.random.default_rng(0)
    for t, horizon in rng.uniform(0.0, 5.0, (20, 2)):
        p0, p1 = track.at_pair(t, horizon, t + 1e-8, horizon * 0.99, 40)
        np.testing.assert_array_equal(p0, provider(_node_times(t, horizon, 40)))
        np.testing.assert_array_equal(p1, provider(_node_times(t + 1e-8, horizon * 0.99, 40)))
    assert calls[::3] == [82] * 20  # one call per pair (the others are the checks')
    constant = ParameterTrack(3, np.arange(3.0), None, 6)
    p0, p1 = constant.at_pair(0.0, 1.0, 1e-8, 1.0, 5)
    np.testing.assert_array_equal(p0, np.tile(np.arange(3.0), (6, 1)))
    assert p1 is p0
    bad = ParameterTrack(3, np.zeros(3), lambda times: np.zeros((len(times), 2)), 6)
    with pytest.raises(SolverError, match=r"returned shape \(12, 2\), expected \(12, 3\)"):
        bad.at_pair(0.0, 1.0, 1e-8, 1.0, 5)


def test_knot_search_interpolates_as_numpy_bit_for_bit():
    # the stage parameters' table lookups: runs of increasing queries, restarting below
    rng = np.random.default_rng(7)
    xp = np.unique(np.concatenate([np.arange(0.0, 3.0, 1e-3), rng.uniform(0.0, 3.0, 50)]))
    fp = rng.normal(size=xp.size)
    fp[100:120] = 0.25  # flat stretches
    runs = [np.sort(rng.uniform(-0.2, 3.2, 41)) for _ in range(30)]
    runs += [t0 + np.linspace(0.0, 1.0, 41) for t0 in (0.0, 1.5, 2.5)]
    queries = np.concatenate([*runs, xp[::97], [xp[0], xp[-1], np.nan, -1.0, 9.0]])
    expected = np.interp(queries, xp, fp)
    j = 0
    got = np.empty_like(queries)
    for k, x in enumerate(queries):
        j = knot_index(x, xp, j) if x == x else j
        got[k] = interp_at(x, xp, fp, j)
    np.testing.assert_array_equal(got, expected)


def test_swing_positions_match_numpy():
    rng = np.random.default_rng(1)
    for _ in range(20):
        p0, p1 = rng.normal(size=3), rng.normal(size=3)
        start, duration, height = rng.uniform(0, 5), rng.uniform(0.2, 1.0), rng.uniform(0, 0.1)
        times = start + rng.uniform(-0.3, duration + 0.3, 17)  # clamped at both ends too
        got, blend = swing_positions(p0, p1, start, duration, times, height)
        want, want_blend = ref_swing_positions(p0, p1, start, duration, times, height)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)
        np.testing.assert_allclose(blend, want_blend, rtol=0, atol=TOL)


def _walk():
    return plan_biped_walk(n_steps=4, step_length=0.25, step_width=0.2, turn_deg=12.0,
                           single_support=0.6, double_support=0.1)  # fmt: skip


def test_ankle_path_matches_numpy():
    gait = _walk()
    sole = (0.03, 0.04)
    for phase in [p for p in gait.phases if p.swing_to is not None]:
        times = phase.start + np.linspace(-0.05, phase.duration + 0.05, 23)
        start, yaw0 = np.array([0.1, -0.05, 0.01]), 0.3
        got = ankle_path(phase, times, 0.01, 0.05, sole, start, yaw0)
        b = phase.swing_to
        want, blend = ref_swing_positions(start, (*b.position, 0.01), phase.start,
                                          phase.duration, times, 0.05)  # fmt: skip
        yaw = yaw0 + blend * (b.yaw - yaw0)
        want[:, 0] -= sole[0] * np.cos(yaw)
        want[:, 1] -= sole[0] * np.sin(yaw)
        want[:, 2] += sole[1]
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def test_leg_angles_match_numpy():
    lengths = (0.3, 0.28)
    rng = np.random.default_rng(2)
    for knee in (-1.0, 1.0):
        for rel in rng.uniform((-0.3, -0.55), (0.3, -0.2), (50, 2)):
            th1, th2, _, _ = leg_angles(rel, (0.1, -0.2), lengths, knee)
            r1, r2 = ref_leg_angles_many(np.array([rel[0]]), np.array([rel[1]]), lengths, knee)
            assert abs(th1 - r1[0]) < TOL and abs(th2 - r2[0]) < TOL


def test_zmp_track_interpolates_as_numpy_bit_for_bit():
    # the track's lookups (a preview's 801 times, a horizon's, any shape, off the table's ends,
    # NaN) through the forward knot search (RhcPlanner.predict's offsets take it too)
    track = ZmpTrack(_walk())
    rng = np.random.default_rng(11)
    for times in (0.3, np.linspace(-0.5, track.t[-1] + 0.5, 801), rng.uniform(-1, 9, (7, 5)),
                  np.array([np.nan, 1.0, 0.2]), track.t[::50]):  # fmt: skip
        want = np.stack([np.interp(times, track.t, track._x), np.interp(times, track.t, track._y)],
                        axis=-1)  # fmt: skip
        np.testing.assert_array_equal(track(times), want)


def test_cog_params_match_numpy():
    gait = _walk()
    track = ZmpTrack(gait)
    height = HeightProfile(0.95, 0.9, 0.5)
    planner = RhcPlanner(track, height=height, dt=0.002, horizon=1.0, n_div=40)
    times = np.linspace(0.0, gait.duration + 0.3, 97)  # past the end of the table too
    got = planner._params(times)
    zmp = np.stack([np.interp(times, track.t, track._x), np.interp(times, track.t, track._y)],
                   axis=-1)  # fmt: skip
    want = np.tile(planner._base, (len(times), 1))
    a, b, c, d, z = planner._cols
    want[:, a] = want[:, c] = zmp[:, 0]
    want[:, b] = want[:, d] = zmp[:, 1]
    want[:, z] = height(times)
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


@pytest.mark.parametrize("n_legs", [1, 2])
def test_swing_params_match_numpy(n_legs):
    legs = [LegGeometry(lengths=(0.3, 0.28), masses=(1.0, 0.5), sole=(0.03, 0.04), knee=k)
            for k in (-1.0, 1.0)[:n_legs]]  # fmt: skip
    offsets = [(0.05 * k, -0.1) for k in range(n_legs)]
    rhc = SwingLegRhc(legs, offsets, dt=0.002)
    rng = np.random.default_rng(3)
    yaw = 0.4
    c, s = math.cos(yaw), math.sin(yaw)
    com = np.array([0.2, 0.1, 0.85])
    hips = np.array([com + np.array([c * o[0], s * o[0], o[1]]) for o in offsets])
    ends = hips + np.array([0.05 * c, 0.05 * s, -0.5])
    hip_vels = rng.normal(0, 0.1, (n_legs, 3))
    rhc.measure(yaw, com, hips, ends, hip_vels, rng.normal(0, 0.1, (n_legs, 3)), 0.01)
    acc = rng.normal(0, 0.5, 3)
    rhc._plan = local_plan(1.0, com, (0.3, 0.05, 0.0), acc, 0.1)
    # each leg on its way from near its measured end to 0.2 m ahead, turning, lifted
    ahead = np.array([0.2 * c, 0.2 * s, 0.0])
    rhc._paths = np.array([
        leg_path(end + rng.normal(0, 0.01, 3), end + ahead, 0.8, 0.5, 0.05,
                 yaw0=yaw, yaw1=yaw + 0.2, back=0.03, up=0.04, depth=0.003)
        for end in ends
    ])  # fmt: skip
    rhc._t = 1.0
    # the model's hips plus the measured deviations are the measured hips (forward and up
    # above the model's floor), and so are their velocities
    lift = 0.01 + rhc.floor
    x, n = rhc.x, rhc.n
    model = x[0:2] + rhc.hip_offsets + rhc._hip_dev
    np.testing.assert_allclose(model[:, 0], c * hips[:, 0] + s * hips[:, 1], atol=TOL)
    np.testing.assert_allclose(model[:, 1], hips[:, 2] - lift, atol=TOL)
    model_vel = x[2 + 2 * n : 4 + 2 * n] + rhc._hip_vel_dev
    np.testing.assert_allclose(model_vel[:, 0], c * hip_vels[:, 0] + s * hip_vels[:, 1],
                               atol=TOL)  # fmt: skip
    np.testing.assert_allclose(model_vel[:, 1], hip_vels[:, 2], atol=TOL)
    times = 1.0 + np.linspace(0.0, 0.1, 6)
    # rounding of the angles (1e-16) over DELTA² (4e-6) in the accelerations' column
    np.testing.assert_allclose(rhc._params(times), ref_swing_params(rhc, times),
                               rtol=0, atol=1e-9)  # fmt: skip


def test_line_params_match_numpy():
    rng = np.random.default_rng(4)
    G, t0 = 500, 0.2
    table = rng.normal(size=(G, 5))
    base = rng.normal(size=12)
    cols, xf, iz = np.array([3, 4, 5, 6, 7]), np.array([0, 1]), 9
    times = t0 + rng.uniform(-0.1, G * 1e-3 + 0.1, 41)  # clamped at both ends too
    got = line_params(times, base, t0, table, cols, xf, iz, 0.95, 0.9, 0.5)
    # LinePlanner._params as numpy (the version before the kernel; _line then)
    pos = np.clip((times - t0) / 1e-3, 0.0, G - 1.0)
    i = np.minimum(pos.astype(np.int64), G - 2)
    w = (pos - i)[:, None]
    line = (1.0 - w) * table[i] + w * table[i + 1]
    norm = np.hypot(line[:, 2], line[:, 3])
    line[:, 2] /= norm
    line[:, 3] /= norm
    want = np.tile(base, (len(times), 1))
    want[:, cols] = line
    want[:, xf] = line[:, :2]
    want[:, iz] = HeightProfile(0.95, 0.9, 0.5)(times)
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL)


def ref_measure(rhc: SwingLegRhc, yaw, com, hips, ends, hip_vels, end_vels, plane):
    """SwingLegRhc.measure as numpy and per-leg Python (the version before the kernel)."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, n = np.zeros(rhc.ocp.nx), rhc.n
    hip_f = c * hips[:, 0] + s * hips[:, 1]
    cog_f = float((hip_f - rhc.hip_offsets[:, 0]).mean())
    cog_z = float((hips[:, 2] - rhc.hip_offsets[:, 1]).mean())
    shift = np.array([cog_f - (c * com[0] + s * com[1]), cog_z - com[2]])
    x[0] = cog_f
    x[1] = cog_z - plane - rhc.floor
    x[2 + 2 * n] = float((c * hip_vels[:, 0] + s * hip_vels[:, 1]).mean())
    x[3 + 2 * n] = float(hip_vels[:, 2].mean())
    for k, leg in enumerate(rhc.legs):
        d = ends[k] - hips[k]
        v = end_vels[k] - hip_vels[k]
        l1, l2 = leg.lengths
        f, u, vf, vz = c * d[0] + s * d[1], d[2], c * v[0] + s * v[1], v[2]
        th1, th2 = (float(a[0]) for a in ref_leg_angles_many(np.array([f]), np.array([u]),
                                                             leg.lengths, leg.knee))  # fmt: skip
        j11 = -l1 * math.sin(th1) - l2 * math.sin(th1 + th2)
        j12 = -l2 * math.sin(th1 + th2)
        j21 = l1 * math.cos(th1) + l2 * math.cos(th1 + th2)
        j22 = l2 * math.cos(th1 + th2)
        w1, w2 = np.linalg.solve([[j11, j12], [j21, j22]], [vf, vz])
        i, j, m = rhc._th[k], rhc._w[k], rhc._d[k]
        x[i], x[i + 1], x[j], x[j + 1] = th1, th2, w1, w2
        h = x[1] + rhc.hip_offsets[k, 1] + l1 * math.sin(th1) + l2 * math.sin(th1 + th2)
        h_dot = x[3 + 2 * n] + l1 * math.cos(th1) * w1 + l2 * math.cos(th1 + th2) * (w1 + w2)
        x[m] = math.sqrt(max(h, 1e-4))
        x[m + 1] = h_dot / (2.0 * x[m])
    return x, shift


def _measured_legs(n_legs):
    """The measurement tests' legs (knee back, then forward) and their hip offsets."""
    legs = [LegGeometry(lengths=(0.3, 0.28), masses=(1.0, 0.5), sole=(0.03, 0.04), knee=k)
            for k in (-1.0, 1.0)[:n_legs]]  # fmt: skip
    return legs, [(0.1 - 0.2 * k, -0.1) for k in range(n_legs)]


def _random_pose(rng, n_legs):
    """A random heading, CoM (3,), hips and end points (n_legs, 3) within the legs' reach."""
    yaw = rng.uniform(-math.pi, math.pi)
    com = rng.normal(size=3) + np.array([0.0, 0.0, 0.85])
    hips = com + rng.normal(0, 0.1, (n_legs, 3))
    ends = hips + rng.uniform((-0.2, -0.2, -0.55), (0.2, 0.2, -0.3), (n_legs, 3))
    return yaw, com, hips, ends


@pytest.mark.parametrize("n_legs", [1, 2])
def test_measure_matches_numpy(n_legs):
    rhc = SwingLegRhc(*_measured_legs(n_legs), dt=0.002)
    rng = np.random.default_rng(5)
    for _ in range(10):
        yaw, com, hips, ends = _random_pose(rng, n_legs)
        hv, ev = rng.normal(0, 0.3, (2, n_legs, 3))
        rhc.measure(yaw, com, hips, ends, hv, ev, 0.02)
        x, shift = ref_measure(rhc, yaw, com, hips, ends, hv, ev, 0.02)
        # the rates by a 2×2 solve in the reference, by the closed-form inverse in the kernel
        np.testing.assert_allclose(rhc.x, x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(rhc.shift, shift, rtol=0, atol=TOL)


def _planned_legs(n_legs, seed, yaw):
    """A swing-leg RHC of n legs with a random state and plan (its first input), heading yaw,
    and the generator that made them."""
    legs = [LegGeometry(lengths=(0.3, 0.28), masses=(1.0, 0.5), sole=(0.03, 0.04), knee=k)
            for k in (-1.0, 1.0)[:n_legs]]  # fmt: skip
    rhc = SwingLegRhc(legs, [(0.1 - 0.2 * k, -0.1) for k in range(n_legs)], dt=0.002)
    rng = np.random.default_rng(seed)
    rhc.x[:] = rng.normal(0.0, 1.0, rhc.x.shape)
    rhc.u[:] = rng.normal(0.0, 3.0, rhc.u.shape)
    rhc.heading = (math.cos(yaw), math.sin(yaw))
    return rhc, rng


@pytest.mark.parametrize("n_legs", [1, 2])
def test_end_acceleration_is_the_second_derivative_of_the_legs_end(n_legs):
    yaw = 0.7
    rhc, _ = _planned_legs(n_legs, 6, yaw)
    for k, leg in enumerate(rhc.legs):
        l1, l2 = leg.lengths
        i, j = rhc._th[k], rhc._w[k]
        theta, rate, acc = rhc.x[i : i + 2], rhc.x[j : j + 2], rhc.joint_accelerations()[k]
        d = 1e-4
        # the end point from the hip (forward, up) along Θ + Θ̇τ + Θ̈τ²/2 at τ = −d, 0, d
        a, b = (theta[:, None] + rate[:, None] * np.array([-d, 0.0, d])
                + 0.5 * acc[:, None] * np.array([d, 0.0, d]) ** 2)  # fmt: skip
        ends = np.array([l1 * np.cos(a) + l2 * np.cos(a + b), l1 * np.sin(a) + l2 * np.sin(a + b)])
        fwd, up = (ends[:, 2] - 2.0 * ends[:, 1] + ends[:, 0]) / (d * d)
        # central differences: O(d²) truncation and 1e-16 / d² rounding, both ~1e-8 here
        np.testing.assert_allclose(rhc.end_acceleration(k),
                                   [math.cos(yaw) * fwd, math.sin(yaw) * fwd, up],
                                   rtol=0, atol=1e-6)  # fmt: skip


@pytest.mark.parametrize("n_legs", [1, 2])
def test_swing_task_is_the_relative_task_to_the_end_acceleration(n_legs):
    # the controllers' one call: the same rows and targets as the two steps, bit for bit
    rhc, rng = _planned_legs(n_legs, 8, -0.4)
    nv = 9
    for k in range(n_legs):
        jac, jac_dot, hip_jac, hip_jac_dot = rng.normal(size=(4, 3, nv))
        qvel, point = rng.normal(size=nv), rng.normal(size=3)
        path = rng.normal(size=(3, 3))
        want_jac, want_jac_dot = jac.copy(), jac_dot.copy()
        want = relative_swing_task(rhc.heading, want_jac, want_jac_dot, hip_jac, hip_jac_dot, qvel,
                                   point, path, rhc.end_acceleration(k))  # fmt: skip
        got = rhc.swing_task(k, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point, path)
        for a, b in zip((*got, jac, jac_dot), (*want, want_jac, want_jac_dot), strict=True):
            np.testing.assert_array_equal(a, b)


def test_local_plan_and_relative_task_match_numpy():
    rng = np.random.default_rng(6)
    com, vel, acc = rng.normal(size=(3, 3))
    times, states, inputs = local_plan(2.0, com, vel, acc, 0.1)
    tau = np.linspace(0.0, 0.1, 6)
    np.testing.assert_array_equal(times, 2.0 + tau)
    want = np.hstack([com + tau[:, None] * vel + 0.5 * tau[:, None] ** 2 * acc,
                      vel + tau[:, None] * acc])  # fmt: skip
    np.testing.assert_allclose(states, want, rtol=0, atol=TOL)
    np.testing.assert_allclose(inputs[:, :3], np.tile(acc + np.array([0.0, 0.0, GRAVITY]), (5, 1)),
                               rtol=0, atol=TOL)  # fmt: skip
    assert not inputs[:, 3:].any()
    nv = 18
    jac, jac_dot, hip_jac, hip_jac_dot = rng.normal(size=(4, 3, nv))
    qvel = rng.normal(size=nv)
    point, pos, pvel, pacc, rel_acc = rng.normal(size=(5, 3))
    yaw = 0.7
    c, s = math.cos(yaw), math.sin(yaw)
    j, jd = jac.copy(), jac_dot.copy()
    got = relative_swing_task((c, s), j, jd, hip_jac, hip_jac_dot, qvel, point,
                              (pos, pvel, pacc), rel_acc)  # fmt: skip
    n = np.array([-s, c, 0.0])
    plane = np.eye(3) - np.outer(n, n)
    np.testing.assert_allclose(j, jac - plane @ hip_jac, rtol=0, atol=TOL)
    np.testing.assert_allclose(jd, jac_dot - plane @ hip_jac_dot, rtol=0, atol=TOL)
    velocity = j @ qvel
    want = (point + n * (n @ (pos - point)), velocity + n * (n @ (pvel - velocity)),
            rel_acc + n * (n @ pacc))  # fmt: skip
    for a, b in zip(got, want, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL)


def test_swing_references_put_each_end_on_its_path_from_its_measured_hip():
    """At the measurement's time the reference angles' forward kinematics from each leg's
    measured hip (not the model's rigid one on the CoG plan) is the path's point: the foot
    lands where and as the path does, whatever the trunk does to the hips."""
    legs = [LegGeometry(lengths=(0.25, 0.25), masses=(1.2, 0.3), sole=(0.0, 0.025), knee=1.0)
            for _ in range(2)]  # fmt: skip
    offsets = [(0.2, -0.05), (-0.2, -0.05)]
    rhc = SwingLegRhc(legs, offsets, dt=0.002)
    yaw = -0.3
    c, s = math.cos(yaw), math.sin(yaw)
    com = np.array([0.5, -0.2, 0.42])
    # the trunk pitched: the front hip 3 cm lower and the rear 3 cm higher than the model's
    hips = np.array([com + np.array([0.2 * c, 0.2 * s, -0.08]),
                     com + np.array([-0.2 * c, -0.2 * s, -0.02])])  # fmt: skip
    ends = hips + np.array([0.03 * c, 0.03 * s, -0.35])
    rhc.measure(yaw, com, hips, ends, np.zeros((2, 3)), np.zeros((2, 3)), 0.0)
    rhc._plan = local_plan(2.0, com, (0.0, 0.0, 0.0), np.zeros(3), 0.1)
    target = ends + np.array([0.02 * c, 0.02 * s, 0.01])
    rhc._paths = np.array([leg_path(p, p, 0.0, 1.0, 0.0) for p in target])  # held there
    rhc._t = 2.0
    p = rhc._params(np.array([2.0]))[0]
    xf = rhc._layout["xf"].start
    for k, leg in enumerate(rhc.legs):
        th1, th2 = p[xf + rhc._th[k]], p[xf + rhc._th[k] + 1]
        l1, l2 = leg.lengths
        f = l1 * math.cos(th1) + l2 * math.cos(th1 + th2)
        z = l1 * math.sin(th1) + l2 * math.sin(th1 + th2)
        rel = target[k] - hips[k]
        # exact IK from the measured hip: rounding only
        assert abs(f - (c * rel[0] + s * rel[1])) < 1e-9 and abs(z - rel[2]) < 1e-9


def test_leg_paths_match_numpy():
    # the swing-leg RHC's paths: the biped's ankle behind its sole's centre along the blended
    # yaw, the quadruped's feet ending under the ground, a leg held still (the warm-up's)
    rng = np.random.default_rng(7)
    times = 1.0 + rng.uniform(-0.1, 0.4, 13)  # clamped at both ends too
    p0s, holds = rng.normal(size=(2, 3, 3))
    spec = np.array([
        leg_path(p0s[0], holds[0], 1.0, 0.3, 0.06, yaw0=0.3, yaw1=-0.4, back=0.03, up=0.04),
        leg_path(p0s[1], holds[1], 1.0, 0.3, 0.06, up=0.025, depth=0.003),
        leg_path(p0s[2], p0s[2], 0.0, 1.0, 0.0),
    ])  # fmt: skip
    got = leg_paths(spec, times)
    np.testing.assert_allclose(got, ref_leg_paths(spec, times), rtol=0, atol=TOL)
    np.testing.assert_array_equal(got[:, 2], np.broadcast_to(p0s[2], (13, 3)))


@pytest.mark.parametrize("n_legs", [1, 2])
def test_measure_from_jacobians_is_measure_of_their_velocities_bit_for_bit(n_legs):
    a, b = (SwingLegRhc(*_measured_legs(n_legs), dt=0.002) for _ in range(2))
    rng = np.random.default_rng(8)
    for _ in range(20):
        yaw, com, hips, ends = _random_pose(rng, n_legs)
        # sparse rows, as a leg's Jacobian is (its own joints and the base only)
        jacs = rng.normal(size=(2 * n_legs, 3, 18)) * (rng.random((2 * n_legs, 3, 18)) < 0.5)
        qvel = rng.normal(size=18)
        vels = np.array([np.dot(j, qvel) for j in jacs])
        a.measure(yaw, com, hips, ends, vels[:n_legs], vels[n_legs:], 0.02)
        b.measure_jacobians(yaw, com, np.concatenate((hips, ends)), jacs, qvel, 0.02)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.shift, b.shift)
        assert np.array_equal(a._hip_dev, b._hip_dev)
        assert np.array_equal(a._hip_vel_dev, b._hip_vel_dev)
        assert a.heading == b.heading and a.plane == b.plane


def test_local_plan_in_place_is_local_plan_bit_for_bit():
    plan = LocalPlan(0.1)
    rng = np.random.default_rng(9)
    for k in range(5):
        com, vel, acc = rng.normal(size=(3, 3))
        got = plan(0.3 * k, com, vel, acc)
        assert all(a is b for a, b in zip(got, plan.arrays, strict=True))  # its own, refilled
        for a, b in zip(got, local_plan(0.3 * k, com, vel, acc, 0.1), strict=True):
            assert np.array_equal(a, b)


def test_horizon_plan_is_the_numpy_prediction_bit_for_bit():
    # RhcPlanner.predict's arrays as it formed them in numpy: the CoM above the plane, the
    # inputs' ZMP plus the track's offset at the stage starts (np.interp)
    rng = np.random.default_rng(10)
    track_t = np.linspace(0.0, 5.0, 5001)
    ox, oy = rng.normal(0.0, 0.01, (2, len(track_t)))
    for t in (0.0, 1.2345, 4.5):
        states, inputs = rng.normal(size=(41, 6)), rng.normal(size=(40, 5))
        com, zmp = horizon_plan(states, inputs, 0.03, t, 1.0, track_t, ox, oy)
        want_com = states[:, :3].copy()
        want_com[:, 2] += 0.03
        times = t + np.arange(40) * (1.0 / 40)
        offset = np.stack([np.interp(times, track_t, ox), np.interp(times, track_t, oy)], axis=-1)
        assert np.array_equal(com, want_com)
        assert np.array_equal(zmp, inputs[:, 3:5] + offset)


def test_plan_states_are_the_solvers_prediction_bit_for_bit():
    # RhcPlanner.plan_states as it was formed in numpy: the solver's predicted states with the
    # plane added to z, its inputs, and the node times; re-filled in the planner's own arrays
    gait = plan_biped_walk(n_steps=4, step_length=0.25, step_width=0.2, single_support=0.6,
                           double_support=0.1)  # fmt: skip
    planner = RhcPlanner(ZmpTrack(gait), height=0.8, dt=0.002, horizon=1.0, n_div=20)
    rng = np.random.default_rng(11)
    com, vel = np.array([0.0, 0.0, 0.8]), np.zeros(3)
    for k in range(30):
        t = 0.5 + 0.002 * k
        com = com + 0.002 * vel
        vel = vel + rng.normal(0.0, 0.01, 3)
        planner.update(t, com, vel)
        got = planner.plan_states(t)
        states, inputs = planner.solver.predicted(t, planner._state)
        states[:, 2] += planner._plane
        want = (_node_times(t, planner.solver.horizon(t), 20), states, inputs)
        assert got is planner.plan_states(t)  # the same arrays, re-filled
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a, b)
