"""The walking controller's compiled tick kinematics and its normal equations' sums
(:mod:`zmpwalk._walking_kernels`) against what they replace, up to rounding: ``mj_fullM``, the
separate sole-frame and Jacobian calls and np.interp of the ZMP offset, and AᵀA summed row
by row over each row's nonzeros."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from tolerances import assert_close
from zmpwalk._jacobian_kernels import jacobians, model_tables
from zmpwalk._walking_kernels import _gram, dense_mass, frames, sole_frames
from zmpwalk.robot import load_robot
from zmpwalk.walking import control_kinematics


def random_states(model, stand, rng, n):
    """n MjData at random postures about stand (nq,) and random velocities, after the
    controllers' kinematics pass."""
    data = mujoco.MjData(model)
    for _ in range(n):
        data.qpos[:] = stand + 0.3 * rng.normal(size=model.nq)
        mujoco.mj_normalizeQuat(model, data.qpos)
        data.qvel[:] = 2.0 * rng.normal(size=model.nv)
        control_kinematics(model, data)
        yield data


def sparsity(model):
    """M's layout as dense_mass takes it."""
    return np.concatenate([model.M_rowadr, model.M_rownnz, model.M_colind]).astype(np.int64)


@pytest.mark.parametrize("name", ["biped", "quadruped"])
def test_dense_mass_is_mj_fullm(name):
    robot = load_robot(name)
    model = robot.model
    for data in random_states(model, robot.stand_qpos(), np.random.default_rng(0), 20):
        want = np.empty((model.nv, model.nv))
        mujoco.mj_fullM(model, data, want)
        got = np.full((model.nv, model.nv), np.nan)  # every entry written, the zeros too
        dense_mass(data.M, sparsity(model), got)
        assert_close(got, want)


@pytest.mark.parametrize("legs", [False, True])
def test_frames_are_the_separate_calls(legs):
    robot = load_robot("biped")
    model, idx = robot.model, robot.index
    nv, nf = model.nv, idx.nfeet
    geoms = np.asarray(idx.contact_geoms)
    depth = model.geom_size[geoms, 2].copy()
    hip, ankle = model.jnt_bodyid[model.joint("left_hip_pitch").id], model.body("left_foot").id
    # each sole's J and J̇ at its centre, then the leg's hip J and J̇ and ankle J at their origins
    rows = [(idx.foot_bodies[k], nv + 12 * k, nv + 12 * k + 3, nv + 12 * k + 6,
             nv + 12 * k + 9, -1) for k in range(nf)]  # fmt: skip
    top = nv + 12 * nf
    rows += [(hip, top, -1, top + 3, -1, -1), (ankle, top + 6, -1, -1, -1, -1)]
    requests = np.array(rows, dtype=np.int64)
    leg = np.array([hip, ankle] if legs else [-1, -1], dtype=np.int64)
    rng = np.random.default_rng(1)
    # an offset table as the planner track's: 1 ms rows, a repeated knot at a phase boundary
    offset_t = np.sort(np.concatenate([np.arange(0.0, 2.0005, 1e-3), [0.5, 0.5]]))
    offset = rng.normal(size=(len(offset_t), 2)) * 0.01
    for trial, data in enumerate(random_states(model, robot.stand_qpos(), rng, 10)):
        t = [0.5, -0.1, 2.5][trial] if trial < 3 else float(rng.uniform(0.0, 2.0))
        points, rot = np.full((nf + 2, 3), np.nan), np.full((nf, 9), np.nan)
        if not legs:  # points the kernel must leave alone
            points[nf:] = data.xpos[[hip, ankle]] + 0.01
        out = np.full((top + 9, nv), np.nan)
        args = (*model_tables(model), data.cdof, data.cdof_dot, data.cvel, data.subtree_com,
                data.xipos)  # fmt: skip
        want_points, want_rot, want = points.copy(), rot.copy(), out.copy()
        sole_frames(data.geom_xpos, data.geom_xmat, geoms, depth, want_points[:nf], want_rot)
        if legs:
            want_points[nf:] = data.xpos[[hip, ankle]]
        jacobians(requests, want_points, want, *args)
        mujoco.mj_fullM(model, data, want[:nv])
        zmp_offset = np.full(2, np.nan)
        frames(data.geom_xpos, data.geom_xmat, geoms, depth, rot, data.xpos, leg, requests,
               points, out, *args, data.M, sparsity(model), t, offset_t, offset,
               zmp_offset)  # fmt: skip
        want_offset = [np.interp(t, offset_t, offset[:, c]) for c in range(2)]
        assert_close(zmp_offset, want_offset)
        assert_close(points, want_points)
        assert_close(rot, want_rot)
        assert_close(out, want)  # rows nothing requested stay NaN in both


def gram_reference(a, b, g, r, start, stop):
    """AᵀA and Aᵀb row by row over each row's nonzeros (in place)."""
    for i in range(start, stop):
        nz = np.flatnonzero(a[i])
        for p in nz:
            r[p] += a[i, p] * b[i]
            for q in nz[nz >= p]:
                g[p, q] += a[i, p] * a[i, q]


def test_gram_sums_the_rows_in_order():
    rng = np.random.default_rng(2)
    for trial in range(300):
        m, n = int(rng.integers(1, 40)), int(rng.integers(1, 30))
        # rows of a few nonzero runs, as the problem's (dense, a leg's block, one entry),
        # scaled over orders of magnitude so that any other summation order shows
        a = np.zeros((m, n))
        for i in range(m):
            for _ in range(int(rng.integers(0, 3))):
                lo = int(rng.integers(n))
                hi = min(n, lo + int(rng.integers(1, n + 1)))
                a[i, lo:hi] = rng.normal(size=hi - lo) * 10.0 ** rng.integers(-6, 7, hi - lo)
        b = rng.normal(size=m)
        start = int(rng.integers(0, m))
        stop = int(rng.integers(start, m + 1))
        g0 = np.triu(rng.normal(size=(n, n))) if trial % 2 else np.zeros((n, n))
        r0 = rng.normal(size=n)
        g, r, want_g, want_r = g0.copy(), r0.copy(), g0.copy(), r0.copy()
        _gram(a, b, g, r, start, stop)
        gram_reference(a, b, want_g, want_r, start, stop)
        assert_close(g, want_g)
        assert_close(r, want_r)
