"""Compiled stage parameters of the planners' RHCs (numba).

The C/GMRES update itself is compiled (:mod:`zmpwalk.solvers.cgmres`); its stage parameters
along the horizon, twice per update (at t and t + h), were numpy: some fifty small calls
each (interpolations, stacks, tiles, arccos of a handful of values), whose per-call overhead
cost four times the solver's own update. These kernels compute the same numbers in one call:

- :func:`cog_params`: :meth:`zmpwalk.planner.RhcPlanner._params` on flat ground (the gait's
  ZMP target as the ZMP's and the CoG's reference, the CoG height profile);
- :func:`swing_params`: :meth:`zmpwalk.leg_planner.SwingLegRhc._params` (the CoG RHC's plan
  in the heading plane, the ZMP of its motion, the joint angles that put each leg's end on
  its path, their rates and accelerations by central differences, the paths evaluated
  inside from their spec);
- :func:`swing_path` and :func:`leg_paths`: :func:`zmpwalk.leg_planner.swing_positions`
  (minimum-jerk blend plus sin² lift) and the legs' end points along it
  (:func:`~zmpwalk.leg_planner.leg_path`).

The formulas are the numpy versions', term for term (the tests compare them). No MuJoCo.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)


@numba.njit(cache=True)
def _height(t, stand, walk, ramp_end):
    if ramp_end <= 0.0:
        return walk
    s = min(max(t / ramp_end, 0.0), 1.0)
    return stand + (walk - stand) * s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


@numba.njit(cache=True)
def knot_index(x, xp, j):
    """The knot np.interp interpolates x from on the increasing table xp (K,): i with
    xp[i] <= x < xp[i + 1], K − 1 at xp[K − 1], −1 below xp[0], K above xp[K − 1]; searched
    forward from a previous answer j (doubling steps, then bisection), from the start when x
    lies before xp[j]. Queries in increasing runs (a horizon's nodes, 25 ms apart on a table of
    1 ms rows) touch a few cache lines each; np.interp bisects from its previous answer only
    within 8 rows, else over the whole remaining table: some 14 rows a query, and in the
    control loop, where the table is out of the cache, that was most of the stage
    parameters' cost."""
    n = xp.shape[0]
    if x > xp[n - 1]:
        return n
    if x < xp[0]:
        return -1
    lo = j if 0 <= j < n and xp[j] <= x else 0  # xp[lo] <= x
    step = 1
    hi = lo + 1
    while hi < n and xp[hi] <= x:
        lo = hi
        step *= 2
        hi = lo + step
    hi = min(hi, n)  # xp[lo] <= x < xp[hi] (or hi = n)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit(cache=True)
def interp_at(x, xp, fp, j):
    """np.interp(x, xp, fp) given x's knot j (:func:`knot_index`), to the bit: numpy's
    formula and its special cases (the ends held, x on a knot, NaN)."""
    n = xp.shape[0]
    if math.isnan(x):
        return x
    if j == -1:
        return fp[0]
    if j == n:
        return fp[n - 1]
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    v = slope * (x - xp[j]) + fp[j]
    # numpy's fallbacks for a NaN v (from the other end; then a flat stretch's value),
    # computed always and selected without a branch: the branch on v (rarely taken) cost
    # ~10 ns an evaluation, 4x the evaluation itself (the footstep test's 201 a tick)
    w = slope * (x - xp[j + 1]) + fp[j + 1]
    w = fp[j] if math.isnan(w) and fp[j] == fp[j + 1] else w
    return w if math.isnan(v) else v


@numba.njit(cache=True)
def interp_pair(times, xp, fx, fy):
    """(K, 2) np.interp of the columns fx, fy (G,) of the table xp (G,) at times (K,), to
    the bit, the knots searched forward (:func:`knot_index`): the ZMP track's lookups of a
    horizon's or a preview's times, whose bisections on the out-of-cache table cost ~1 us a
    query in the loop."""
    K = times.shape[0]
    out = np.empty((K, 2))
    j = 0
    for k in range(K):
        j = knot_index(times[k], xp, j)
        out[k, 0] = interp_at(times[k], xp, fx, j)
        out[k, 1] = interp_at(times[k], xp, fy, j)
    return out


@numba.njit(cache=True)
def horizon_plan(states, inputs, plane, t, horizon, track_t, ox, oy):
    """:meth:`zmpwalk.planner.RhcPlanner.predict`'s arrays in one call: the CoM (N+1, 3) in
    the world frame (the states' (N+1, 6) positions, z above the ZMP ``plane``) and the
    robot's expected ZMP (N, 2) (the inputs' (N, 5) ZMP columns plus the track's multibody
    offset (track_t, ox, oy) at the stage starts t + i T/N, as np.interp, to the bit). The
    recording asks every 10 ticks; its numpy steps cost ~3 us a tick in the loop."""
    N = inputs.shape[0]
    com = np.empty((N + 1, 3))
    for i in range(N + 1):
        com[i, 0] = states[i, 0]
        com[i, 1] = states[i, 1]
        com[i, 2] = states[i, 2] + plane
    step = horizon / N
    zmp = np.empty((N, 2))
    j = 0
    for i in range(N):
        ti = t + i * step
        j = knot_index(ti, track_t, j)
        zmp[i, 0] = inputs[i, 3] + interp_at(ti, track_t, ox, j)
        zmp[i, 1] = inputs[i, 4] + interp_at(ti, track_t, oy, j)
    return com, zmp


@numba.njit(cache=True)
def cog_params(times, base, track_t, track_x, track_y, cols, stand, walk, ramp_end):
    """(K, np) the CoG RHC's stage parameters at times (K,): ``base`` (np,) with the ZMP
    target (track_t, track_x, track_y: the table, less the multibody offset) in the columns
    ``cols`` = (u_zmp_x, u_zmp_y, x_f x, x_f y, x_f z) and the height profile (stand, walk,
    ramp_end: :class:`~zmpwalk.planner.HeightProfile`) in x_f z."""
    K = times.shape[0]
    p = np.empty((K, base.shape[0]))
    j = 0
    for k in range(K):
        j = knot_index(times[k], track_t, j)
        x = interp_at(times[k], track_t, track_x, j)
        y = interp_at(times[k], track_t, track_y, j)
        p[k, :] = base
        p[k, cols[0]] = x
        p[k, cols[2]] = x
        p[k, cols[1]] = y
        p[k, cols[3]] = y
        p[k, cols[4]] = _height(times[k], stand, walk, ramp_end)
    return p


@numba.njit(cache=True)
def swing_path(p0, p1, start, duration, times, height):
    """(K, 3) positions and (K,) blend of :func:`zmpwalk.leg_planner.swing_positions`."""
    K = times.shape[0]
    pos = np.empty((K, 3))
    blend = np.empty(K)
    for k in range(K):
        s = min(max((times[k] - start) / duration, 0.0), 1.0)
        b = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
        blend[k] = b
        for i in range(3):
            pos[k, i] = p0[i] + b * (p1[i] - p0[i])
        lift = math.sin(math.pi * s)
        pos[k, 2] += height * lift * lift
    return pos, blend


# the columns of a leg path's row (``leg_paths``' spec; :func:`zmpwalk.leg_planner.leg_path`)
PATH_COLUMNS = 14


@numba.njit(cache=True)
def leg_paths(spec, times):
    """(K, n, 3) each leg's end point along its swing path at times (K,), spec (n, 14) one
    row per leg: p0 (3), p1 (3), start, duration, height, yaw0, yaw1, back, up, depth.

    The point is :func:`swing_path`'s from p0 to p1, ``back`` behind it along the yaw blended
    from yaw0 to yaw1 (the biped's ankle behind its sole's centre), ``up`` above it, less
    ``depth`` by the path's own blend (the quadruped's feet end under the ground). The
    swing-leg RHC's stage parameters evaluate the paths inside their kernel from this spec
    (a Python callable there cost as much as the kernel)."""
    n = spec.shape[0]
    K = times.shape[0]
    out = np.empty((K, n, 3))
    for j in range(n):
        row = spec[j]
        pos, blend = swing_path(row[0:3], row[3:6], row[6], row[7], times, row[8])
        yaw0, yaw1, back, up, depth = row[9], row[10], row[11], row[12], row[13]
        for k in range(K):
            yaw = yaw0 + blend[k] * (yaw1 - yaw0)
            out[k, j, 0] = pos[k, 0] - back * math.cos(yaw)
            out[k, j, 1] = pos[k, 1] - back * math.sin(yaw)
            out[k, j, 2] = (pos[k, 2] + up) - depth * blend[k]
    return out


@numba.njit(cache=True)
def swing_params(
    times, base, plan_t, states, inputs, c, s, shift, plane, lift, paths, hip_offsets,
    lengths, knees, xf, uf, th, w, d, ut, delta, t0, x, hip_dev, hip_vel_dev,
):  # fmt: skip
    """(K, np) the swing-leg RHC's stage parameters at times (K,) (see
    :meth:`zmpwalk.leg_planner.SwingLegRhc._params` for the meaning of each).

    plan_t (M,), states (M, 6), inputs (M − 1, 5): the CoG RHC's plan; (c, s) the heading;
    shift (2,) the model CoG's offset from the plan; ``plane`` the ground height and ``lift``
    the floor the model's heights are above; paths (n, 14) each leg's path (:func:`leg_paths`),
    taken at times − δ, times, times + δ; hip_offsets (n, 2), lengths (n, 2), knees (n,) the
    legs; xf, uf the first columns of x_f and u_f; th, w, d, ut (n,) each leg's θ1, θ̇1, d and
    u_θ1 columns; t0 the time of the measurement; x the model's state, hip_dev and hip_vel_dev
    (n, 2) each hip's measured position (forward, up above ``lift``) and velocity less the
    model's rigid hip in it (:func:`swing_state`): the joint references are taken from each hip,
    the rigid one plus that deviation, moved from there as the plan moves the CoG (with the
    measured velocity's difference from the plan's held), so each end follows its path in the
    world whatever the trunk does to its hip (from the CoG plan's hips the feet landed at
    0.1 m/s, the trot's at 0.75 m/s, and a calf struck the ground).
    """
    K = times.shape[0]
    M = plan_t.shape[0]
    n = hip_offsets.shape[0]
    around = np.empty(3 * K)  # before, now, after
    for k in range(K):
        around[k] = times[k] - delta
        around[K + k] = times[k]
        around[2 * K + k] = times[k] + delta
    ends = leg_paths(paths, around)  # (3K, n, 3)
    hips = np.empty((n, 2))
    hip_vels = np.empty((n, 2))
    for j in range(n):
        for i in range(2):
            hips[j, i] = (x[i] + hip_offsets[j, i]) + hip_dev[j, i]
            hip_vels[j, i] = x[2 + 2 * n + i] + hip_vel_dev[j, i]
    fwd = np.empty(M)
    vfw = np.empty(M)
    afw = np.empty(M - 1)
    for m in range(M):
        fwd[m] = c * states[m, 0] + s * states[m, 1]
        vfw[m] = c * states[m, 3] + s * states[m, 4]
    for m in range(M - 1):
        afw[m] = c * inputs[m, 0] + s * inputs[m, 1]
    zc = np.ascontiguousarray(states[:, 2])
    vzc = np.ascontiguousarray(states[:, 5])
    cog_f = np.interp(times, plan_t, fwd) + shift[0]
    z = np.interp(times, plan_t, zc)
    vel_f = np.interp(times, plan_t, vfw)
    vel_z = np.interp(times, plan_t, vzc)
    acc_f = np.interp(times, plan_t[:-1], afw)
    u_z = np.interp(times, plan_t[:-1], np.ascontiguousarray(inputs[:, 2]))
    p = np.empty((K, base.shape[0]))
    angles = np.empty((3, 2))
    # the plan's CoG at the measurement
    now = np.array([t0])
    f0 = np.interp(now, plan_t, fwd)[0]
    z0 = np.interp(now, plan_t, zc)[0]
    vf0 = np.interp(now, plan_t, vfw)[0]
    vz0 = np.interp(now, plan_t, vzc)[0]
    for k in range(K):
        p[k, :] = base
        cz = z[k] - lift + shift[1]
        height = z[k] - plane
        p[k, xf + 0] = cog_f[k]
        p[k, xf + 1] = cz
        p[k, xf + 2 + 2 * n] = vel_f[k]
        p[k, xf + 3 + 2 * n] = vel_z[k]
        for j in range(n):
            l1, l2 = lengths[j, 0], lengths[j, 1]
            sign = math.copysign(1.0, knees[j])
            dvf, dvz = hip_vels[j, 0] - vf0, hip_vels[j, 1] - vz0
            tau = times[k] - t0
            base_f = hips[j, 0] + (cog_f[k] - shift[0] - f0) + dvf * tau
            base_z = hips[j, 1] + (z[k] - z0) + dvz * tau
            for r in range(3):  # before, now, after
                e = ends[r * K + k, j]
                dt = (r - 1) * delta
                rel_f = c * e[0] + s * e[1] - (base_f + dt * (vel_f[k] + dvf))
                rel_z = e[2] - lift - (base_z + dt * (vel_z[k] + dvz))
                cos2 = (rel_f**2 + rel_z**2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
                th2 = sign * math.acos(min(max(cos2, -1.0), 1.0 - 1e-9))
                angles[r, 0] = math.atan2(rel_z, rel_f) - math.atan2(
                    l2 * math.sin(th2), l1 + l2 * math.cos(th2)
                )
                angles[r, 1] = th2
            for q in range(2):
                p[k, xf + th[j] + q] = angles[1, q]
                p[k, xf + w[j] + q] = (angles[2, q] - angles[0, q]) / (2.0 * delta)
                p[k, uf + ut[j] + q] = (angles[2, q] - 2.0 * angles[1, q] + angles[0, q]) / (
                    delta * delta
                )
            p[k, xf + d[j]] = 0.0  # the slack's references (no Q on d)
            p[k, xf + d[j] + 1] = 0.0
        p[k, uf + 0] = acc_f[k]
        p[k, uf + 1] = u_z[k]
        # the ZMP of the planned CoG motion (x − z ẍ / (z̈ + g)), whatever the CoG RHC's model
        p[k, uf + 2] = cog_f[k] - shift[0] - height * acc_f[k] / u_z[k]
    return p


@numba.njit(cache=True)
def line_params(times, base, t0, table, line_cols, xf_cols, iz, stand, walk, ramp_end):
    """(K, np) the trot's line RHC's stage parameters at times (K,)
    (:meth:`zmpwalk.quadruped.LinePlanner._params`): ``base`` (np,) with the line (point a,
    unit direction d, freedom m: ``table`` (G, 5) on the uniform 1 ms grid from t0,
    interpolated linearly, d renormalised) in ``line_cols`` (5,), its point in the CoG
    target ``xf_cols`` (2,) and the height profile in column ``iz``."""
    K = times.shape[0]
    G = table.shape[0]
    p = np.empty((K, base.shape[0]))
    row = np.empty(5)
    for k in range(K):
        pos = min(max((times[k] - t0) / 1e-3, 0.0), G - 1.0)
        i = min(int(pos), G - 2)
        w = pos - i
        for j in range(5):
            row[j] = (1.0 - w) * table[i, j] + w * table[i + 1, j]
        norm = math.hypot(row[2], row[3])
        row[2] /= norm
        row[3] /= norm
        p[k, :] = base
        for j in range(5):
            p[k, line_cols[j]] = row[j]
        p[k, xf_cols[0]] = row[0]
        p[k, xf_cols[1]] = row[1]
        p[k, iz] = _height(times[k], stand, walk, ramp_end)
    return p


@numba.njit(cache=True)
def leg_angles(f, u, vf, vz, l1, l2, knee):
    """(θ1, θ2, θ̇1, θ̇2) of :func:`zmpwalk.leg_planner.leg_angles` for the end at (f, u)
    moving at (vf, vz) from the hip, links l1, l2, knee sign ``knee``."""
    cos2 = (f * f + u * u - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    th2 = math.copysign(1.0, knee) * math.acos(min(max(cos2, -1.0), 1.0 - 1e-9))
    th1 = math.atan2(u, f) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))
    s1, c1 = math.sin(th1), math.cos(th1)
    s12, c12 = math.sin(th1 + th2), math.cos(th1 + th2)
    # rel_dot = J Θ̇, J = [[−l1 s1 − l2 s12, −l2 s12], [l1 c1 + l2 c12, l2 c12]]
    j11, j12 = -l1 * s1 - l2 * s12, -l2 * s12
    j21, j22 = l1 * c1 + l2 * c12, l2 * c12
    det = j11 * j22 - j12 * j21  # = l1 l2 sin θ2: the bent knee keeps it away from 0
    return th1, th2, (j22 * vf - j12 * vz) / det, (-j21 * vf + j11 * vz) / det


@numba.njit(cache=True)
def swing_state(
    x, shift, hip_dev, hip_vel_dev, c, s, com, hips, ends, hip_vels, end_vels, plane, floor,
    hip_offsets, lengths, knees, th, w, d,
):  # fmt: skip
    """The swing-leg model's state into x (:meth:`zmpwalk.leg_planner.SwingLegRhc.measure`)
    and the model CoG's offset from the measured CoM into shift (2,): the heading (c, s);
    com (3,); hips, ends, hip_vels, end_vels (n, 3) world; the ground ``plane`` and the
    ``floor`` under the model's heights; the legs (hip_offsets, lengths (n, 2), knees (n,))
    and their θ1, θ̇1 and d columns th, w, d (n,).

    hip_dev, hip_vel_dev (n, 2): each hip's measured position (forward, up above plane +
    floor) and velocity less the model's rigid hip (its CoG plus the leg's offset; the CoG's
    velocity): zero for one leg; for a pair, what the trunk's pitch and roll move."""
    n = hips.shape[0]
    cog_f = cog_z = vel_f = vel_z = 0.0
    for k in range(n):
        cog_f += c * hips[k, 0] + s * hips[k, 1] - hip_offsets[k, 0]
        cog_z += hips[k, 2] - hip_offsets[k, 1]
        vel_f += c * hip_vels[k, 0] + s * hip_vels[k, 1]
        vel_z += hip_vels[k, 2]
    cog_f /= n
    cog_z /= n
    shift[0] = cog_f - (c * com[0] + s * com[1])
    shift[1] = cog_z - com[2]
    x[0] = cog_f
    x[1] = cog_z - plane - floor
    x[2 + 2 * n] = vel_f / n
    x[3 + 2 * n] = vel_z / n
    for k in range(n):
        d0, d1, d2 = ends[k, 0] - hips[k, 0], ends[k, 1] - hips[k, 1], ends[k, 2] - hips[k, 2]
        v0 = end_vels[k, 0] - hip_vels[k, 0]
        v1 = end_vels[k, 1] - hip_vels[k, 1]
        v2 = end_vels[k, 2] - hip_vels[k, 2]
        l1, l2 = lengths[k, 0], lengths[k, 1]
        th1, th2, w1, w2 = leg_angles(c * d0 + s * d1, d2, c * v0 + s * v1, v2, l1, l2, knees[k])
        i, j, m = th[k], w[k], d[k]
        x[i], x[i + 1], x[j], x[j + 1] = th1, th2, w1, w2
        h = x[1] + hip_offsets[k, 1] + l1 * math.sin(th1) + l2 * math.sin(th1 + th2)
        h_dot = x[3 + 2 * n] + l1 * math.cos(th1) * w1 + l2 * math.cos(th1 + th2) * (w1 + w2)
        x[m] = math.sqrt(max(h, 1e-4))  # S = h − d² = 0 and Ṡ = 0 at τ = 0
        x[m + 1] = h_dot / (2.0 * x[m])
    lift = plane + floor
    for k in range(n):
        hip_dev[k, 0] = c * hips[k, 0] + s * hips[k, 1] - (x[0] + hip_offsets[k, 0])
        hip_dev[k, 1] = hips[k, 2] - lift - (x[1] + hip_offsets[k, 1])
        hip_vel_dev[k, 0] = c * hip_vels[k, 0] + s * hip_vels[k, 1] - x[2 + 2 * n]
        hip_vel_dev[k, 1] = hip_vels[k, 2] - x[3 + 2 * n]


@numba.njit(cache=True)
def swing_state_jacobians(
    x, shift, hip_dev, hip_vel_dev, vels, c, s, com, points, jacs, qvel, plane, floor,
    hip_offsets, lengths, knees, th, w, d,
):  # fmt: skip
    """:func:`swing_state` of the legs' hips and end points ``points`` (2n, 3) (the hips
    first), their velocities J q̇ from the position Jacobians ``jacs`` (2n, 3, nv) and
    ``qvel`` (nv,) into ``vels`` (2n, 3) first: np.dot here calls the BLAS numpy's np.dot
    calls, so they are its numbers (:meth:`zmpwalk.leg_planner.SwingLegRhc.measure_jacobians`;
    the two products and the measurement's argument handling in Python cost twice the
    measurement's arithmetic)."""
    n = hip_offsets.shape[0]
    for r in range(2 * n):
        vels[r] = np.dot(jacs[r], qvel)
    swing_state(x, shift, hip_dev, hip_vel_dev, c, s, com, points[:n], points[n:], vels[:n],
                vels[n:], plane, floor, hip_offsets, lengths, knees, th, w, d)  # fmt: skip


@numba.njit(cache=True)
def end_acceleration(x, i, j, a1, a2, l1, l2, c, s):
    """(3,) :meth:`zmpwalk.leg_planner.SwingLegRhc.end_acceleration` of the leg whose θ1, θ̇1
    are x's columns i, j, at joint accelerations (a1, a2), links l1, l2, heading (c, s)."""
    th1, th2, w1, w2 = x[i], x[i + 1], x[j], x[j + 1]
    s1, c1 = math.sin(th1), math.cos(th1)
    s12, c12 = math.sin(th1 + th2), math.cos(th1 + th2)
    w12 = w1 + w2
    acc_f = (-(l1 * s1 + l2 * s12) * a1 - l2 * s12 * a2
             - l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12)  # fmt: skip
    acc_z = ((l1 * c1 + l2 * c12) * a1 + l2 * c12 * a2
             - l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12)  # fmt: skip
    out = np.empty(3)
    out[0] = c * acc_f
    out[1] = s * acc_f
    out[2] = acc_z
    return out


@numba.njit(cache=True)
def plan_nodes(X, U, substeps, plane, states, inputs):
    """:meth:`zmpwalk.planner.RhcPlanner.plan_states`' states and inputs from the solver's
    rollout X (N * substeps + 1, 6) and its U (N (nu + nc),): the states at the stage
    boundaries (N + 1, 6) with ``plane`` added to z, the inputs (N, 5); into the given
    arrays."""
    N = inputs.shape[0]
    nu = inputs.shape[1]
    nb = U.shape[0] // N
    for i in range(N + 1):
        for j in range(6):
            states[i, j] = X[i * substeps, j]
        states[i, 2] += plane
    for i in range(N):
        for j in range(nu):
            inputs[i, j] = U[i * nb + j]


@numba.njit(cache=True)
def local_plan(t, com, com_vel, com_acc, horizon, nodes, gravity):
    """:func:`zmpwalk.leg_planner.local_plan`: node times (nodes,), states (nodes, 6) and
    inputs (nodes − 1, 5) of the CoM moving from (com, com_vel) at com_acc (3,) held."""
    times = np.empty(nodes)
    states = np.empty((nodes, 6))
    inputs = np.zeros((nodes - 1, 5))
    local_plan_into(t, com, com_vel, com_acc, horizon, gravity, times, states, inputs)
    return times, states, inputs


@numba.njit(cache=True)
def local_plan_into(t, com, com_vel, com_acc, horizon, gravity, times, states, inputs):
    """:func:`local_plan` into times (nodes,), states (nodes, 6) and inputs (nodes − 1, 5)
    (its ZMP columns left as they are): a swing tick's plan with no arrays to box."""
    nodes = times.shape[0]
    step = horizon / (nodes - 1)
    for k in range(nodes):
        tau = horizon if k == nodes - 1 else k * step
        times[k] = t + tau
        for i in range(3):
            states[k, i] = com[i] + tau * com_vel[i] + 0.5 * tau * tau * com_acc[i]
            states[k, 3 + i] = com_vel[i] + tau * com_acc[i]
    for k in range(nodes - 1):
        inputs[k, 0] = com_acc[0]
        inputs[k, 1] = com_acc[1]
        inputs[k, 2] = com_acc[2] + gravity


@numba.njit(cache=True)
def relative_swing_task(c, s, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point, pos, vel, acc,
                        rel_acc):  # fmt: skip
    """:func:`zmpwalk.leg_planner.relative_swing_task` (jac, jac_dot changed in place):
    returns the rows' target position, velocity and acceleration (3,) each."""
    nv = jac.shape[1]
    nrm = np.array([-s, c, 0.0])
    plane = np.array([[c * c, c * s, 0.0], [c * s, s * s, 0.0], [0.0, 0.0, 1.0]])  # I − n nᵀ
    for i in range(3):
        for j in range(nv):
            a = b = 0.0
            for m in range(3):
                a += plane[i, m] * hip_jac[m, j]
                b += plane[i, m] * hip_jac_dot[m, j]
            jac[i, j] -= a
            jac_dot[i, j] -= b
    velocity = np.zeros(3)
    for i in range(3):
        for j in range(nv):
            velocity[i] += jac[i, j] * qvel[j]
    dp = dv = da = 0.0
    for i in range(3):
        dp += nrm[i] * (pos[i] - point[i])
        dv += nrm[i] * (vel[i] - velocity[i])
        da += nrm[i] * acc[i]
    out_p, out_v, out_a = np.empty(3), np.empty(3), np.empty(3)
    for i in range(3):
        out_p[i] = point[i] + nrm[i] * dp
        out_v[i] = velocity[i] + nrm[i] * dv
        out_a[i] = rel_acc[i] + nrm[i] * da
    return out_p, out_v, out_a


@numba.njit(cache=True)
def swing_task(x, i, j, a1, a2, l1, l2, c, s, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point,
               pos, vel, acc):  # fmt: skip
    """:func:`relative_swing_task` with the plan's :func:`end_acceleration` of the leg (x's
    columns i, j, joint accelerations a1, a2, links l1, l2, heading (c, s)) as its relative
    acceleration: :meth:`zmpwalk.leg_planner.SwingLegRhc.swing_task` in one call."""
    rel_acc = end_acceleration(x, i, j, a1, a2, l1, l2, c, s)
    return relative_swing_task(c, s, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point, pos, vel,
                               acc, rel_acc)  # fmt: skip
