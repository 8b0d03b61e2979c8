"""The tracking layer's compiled fast paths against naive references kept here.

The walking controllers' per-tick core (:mod:`zmpwalk._walking_kernels`) replaced numpy and
geometry calls by compiled ones: the normal equations' solve (and its second solve, after
the CoPs are pinned, from the first's shared factor rows), np.interp on the ZMP tables, and
the quadruped's projection of the reference ZMP into its support polygon, the footstep
adjustment's test. Each is checked here against the computation it replaced.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tolerances import assert_close
from zmpwalk._walking_kernels import (
    RIDGE,
    _cholesky_rows,
    _gram,
    _lu_solve,
    _solve_cops,
    _solve_gram,
    interp_sum,
    project_into_support,
    solve_normal,
    step_residual,
)
from zmpwalk.geometry import convex_hull, signed_margin


def _project_reference(point, support):
    """The support's (M, 2) point closest to ``point``: the hull by geometry.convex_hull, the
    inside test by signed_margin, else the nearest hull edge (the quadruped's former code)."""
    if len(support) == 1:
        return support[0].copy()
    if len(support) == 2:
        a, b = support
        ab = b - a
        s = float(np.clip((point - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
        return a + s * ab
    hull = convex_hull(support)
    if len(hull) < 3:
        return _project_reference(point, hull[[0, -1]])
    if signed_margin(point, hull) >= 0.0:
        return point.copy()
    best, dist = None, math.inf
    for a, b in zip(hull, np.roll(hull, -1, axis=0), strict=True):
        q = _project_reference(point, np.array([a, b]))
        if (d := float(np.linalg.norm(q - point))) < dist:
            best, dist = q, d
    return best


def test_support_projection_is_the_hulls():
    rng = np.random.default_rng(0)
    for trial in range(3000):
        m = int(rng.integers(1, 5))
        support = rng.uniform(-0.3, 0.3, size=(m, 2))
        if trial % 7 == 0 and m >= 3:  # collinear feet: the hull is a segment
            support[:, 1] = 0.1 + 0.5 * support[:, 0]
        point = rng.uniform(-0.5, 0.5, 2)
        if trial % 5 == 0 and m >= 2:  # on an edge between two feet
            point = support[0] + rng.uniform() * (support[1] - support[0])
        # the same points by other arithmetic: rounding of coordinates of order 0.3 m
        got, want = project_into_support(point, support), _project_reference(point, support)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_interp_sum_is_np_interp():
    rng = np.random.default_rng(1)
    xp = np.unique(np.concatenate([np.arange(0.0, 3.0005, 1e-3), rng.uniform(0.0, 3.0, 20)]))
    fp = rng.normal(size=(len(xp), 2))
    tau = np.linspace(0.0, 0.5, 51)
    for trial in range(500):
        t = float(xp[rng.integers(len(xp))]) if trial % 4 == 0 else rng.uniform(-0.2, 3.2)
        single = interp_sum(t, np.zeros(1), np.ones(1), xp, fp)
        assert_close(single, [np.interp(t, xp, fp[:, 0]), np.interp(t, xp, fp[:, 1])])
        k = int(rng.integers(len(tau)))  # one weight 1, the rest 0: exactly that point
        one = np.zeros(len(tau))
        one[k] = 1.0
        want = [np.interp(t + tau[k], xp, fp[:, c]) for c in range(2)]
        assert_close(interp_sum(t, tau, one, xp, fp), want)
        weights = rng.uniform(size=len(tau))
        sums = weights @ np.stack([np.interp(t + tau, xp, fp[:, c]) for c in range(2)], -1)
        # a different summation order of 51 terms of order 1
        np.testing.assert_allclose(interp_sum(t, tau, weights, xp, fp), sums, rtol=0, atol=1e-13)


def test_interp_sum_follows_repeated_knots_and_uneven_steps():
    # each knot search starts at the last knot plus the last step: on the ZMP track's table
    # (repeated knots at the phase boundaries, where the target jumps) and on rows of
    # uneven spacing, the knots must still be np.interp's, for every node
    rng = np.random.default_rng(2)
    for _ in range(200):
        steps = rng.choice([0.0, 1e-3, 2.5e-3, 2e-2], size=800, p=[0.05, 0.6, 0.25, 0.1])
        xp = np.cumsum(steps)
        fp = rng.normal(size=(len(xp), 2))
        tau = np.linspace(0.0, rng.uniform(0.05, 2.0), int(rng.integers(2, 250)))
        t = rng.uniform(-0.3, xp[-1] + 0.1)
        for k in range(len(tau)):  # one weight 1, the rest 0: exactly that node
            one = np.zeros(len(tau))
            one[k] = 1.0
            want = [np.interp(t + tau[k], xp, fp[:, c]) for c in range(2)]
            assert_close(interp_sum(t, tau, one, xp, fp), want)


@pytest.mark.parametrize("scale", [1.0, 1e4])
def test_solve_normal_is_numpys(scale):
    rng = np.random.default_rng(2)
    a = rng.normal(size=(40, 24))
    a[:6] *= scale  # heavy rows, as the equations of motion's
    a[rng.uniform(size=a.shape) < 0.5] = 0.0  # sparse rows, as most of the problem's
    b = rng.normal(size=40)
    g = a.T @ a + RIDGE * np.eye(24)
    y = np.linalg.solve(g, a.T @ b)
    # the two solves' rounding, each of order cond(g) · ε: cond 80 and 2.5e9 here
    tol = 10 * np.linalg.cond(g) * np.finfo(float).eps
    assert np.abs(solve_normal(a, b, RIDGE) - y).max() <= tol * np.abs(y).max()


def test_lu_solves_what_cholesky_cannot():
    g = np.array([[1.0, 2.0], [2.0, 1.0]])  # symmetric, indefinite
    r = np.array([3.0, 3.0])
    np.testing.assert_allclose(_lu_solve(g.copy(), r.copy()), np.linalg.solve(g, r), rtol=1e-15)
    # solve_normal's matrix AᵀA is positive semidefinite: with the ridge, Cholesky's case
    a = np.array([[1.0, 1.0], [1.0, 1.0]])  # rank 1
    y = solve_normal(a, np.array([1.0, 1.0]), RIDGE)
    np.testing.assert_allclose(y, [0.5, 0.5], rtol=1e-6)  # the minimum-norm solution


def _step_residual_reference(t, remaining, yaw, com, com_vel, omega, share, tau, weights, xp, fp):
    """The footstep-adjustment test as WalkingController._adjust_step computed it in Python:
    np.interp per column (its weighted sum term by term, as interp_sum's), then the capture
    point's error at touchdown less the sole's share."""
    ref = [0.0, 0.0]
    for c in range(2):
        for w, v in zip(weights, np.interp(t + tau, xp, fp[:, c]), strict=True):
            ref[c] += float(w) * float(v)
    ex = float(com[0]) + float(com_vel[0]) / omega - float(ref[0])
    ey = float(com[1]) + float(com_vel[1]) / omega - float(ref[1])
    c, s = math.cos(yaw), math.sin(yaw)
    grow = math.exp(omega * remaining)
    tx, ty = (c * ex + s * ey) * grow, (-s * ex + c * ey) * grow
    rx = math.copysign(max(abs(tx) - share[0] * (grow - 1.0), 0.0), tx)
    ry = math.copysign(max(abs(ty) - share[1] * (grow - 1.0), 0.0), ty)
    return rx, ry


def test_step_residual_is_the_python_test():
    rng = np.random.default_rng(3)
    xp = np.arange(0.0, 4.0005, 1e-3)
    fp = np.cumsum(rng.normal(scale=1e-3, size=(len(xp), 2)), axis=0)
    tau = np.linspace(0.0, 2.0, 201)
    weights = np.exp(-3.5 * tau)
    weights /= weights.sum()
    for _ in range(300):
        t, remaining, yaw = rng.uniform(0.0, 3.0), rng.uniform(0.0, 0.6), rng.uniform(-3, 3)
        com, com_vel = rng.normal(scale=0.1, size=3), rng.normal(scale=0.3, size=3)
        share = rng.uniform(0.0, 0.1, 2)
        args = (t, remaining, yaw, com, com_vel, 3.5)
        got = step_residual(*args, share[0], share[1], tau, weights, xp, fp)
        want = _step_residual_reference(*args, share, tau, weights, xp, fp)
        assert got == want  # the same floats: to the bit


def test_cop_rows_solve_shares_the_factors_first_rows():
    # control's two solves share the Cholesky factor's q̈ rows: rows nonzero only in the last
    # columns (b zero there) leave them as they are, so the result is _solve_gram's to the bit
    rng = np.random.default_rng(4)
    n, k0 = 24, 18
    for _ in range(200):
        a = rng.normal(size=(40, n))
        a[rng.uniform(size=a.shape) < 0.5] = 0.0
        a[:6] *= 1e3
        start, stop = 20, 22
        a[start:stop, :k0] = 0.0  # the CoP rows: wrench columns only
        b = rng.normal(size=40)
        b[start:stop] = 0.0
        g0, r0 = np.zeros((n, n)), np.zeros(n)
        _gram(a, b, g0, r0, 0, start)
        _gram(a, b, g0, r0, stop, 40)
        u0, z0 = g0.copy(), r0.copy()
        u0[np.arange(k0), np.arange(k0)] += RIDGE
        shared = _cholesky_rows(u0, z0, 0, k0)
        assert shared
        got = _solve_cops(u0, z0, shared, g0, r0, a, b, start, stop, k0, RIDGE)
        # exact: the reused rows are the ones a fresh factorisation computes, by the same
        # compiled operations in the same order (no BLAS in between)
        np.testing.assert_array_equal(got, _solve_gram(g0, r0, a, b, start, stop, RIDGE))
