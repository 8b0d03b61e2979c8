"""MuJoCo's point Jacobians, their time derivatives and the subtree-CoM Jacobian, many in
one compiled call (numba), to the bit of ``mj_jac``, ``mj_jacDot`` and ``mj_jacSubtreeCom``.

A controller tick asks MuJoCo for some ten Jacobians (each sole's J and J̇, the trunk's
rotation rows, the swing leg's hip and ankle, the CoM's). Each binding call costs about a
microsecond, almost all of it Python-to-C overhead around a few dozen multiply-adds, so
:func:`jacobians` computes them all in one call from the arrays MuJoCo's kinematics pass has
already filled. It performs MuJoCo 4.0's operations in MuJoCo's order (the dense dof-chain
walk of ``engine_core_util.c``, no fused multiply-adds), so its results are the bindings'
bit for bit and a controller can switch with no change in behaviour.

The quantities, for a point p on body b, with the dofs i on b's chain (b's weld root's last dof
back through ``dof_parentid``), c = the subtree CoM of b's root body, cdofᵢ = (ωᵢ, vᵢ) the
dof's motion axis at c and (ω, v) = cvel[b] the body's velocity at c:

    Jr[:, i] = ωᵢ                     Jp[:, i] = vᵢ + ωᵢ × (p − c)
    J̇r[:, i] = ω̇ᵢ                     J̇p[:, i] = v̇ᵢ + ω̇ᵢ × (p − c) + ωᵢ × (v − (p − c) × ω)

where (ω̇ᵢ, v̇ᵢ) = cdof_dot[i], except on a ball joint's or a free joint's rotational dofs,
where MuJoCo uses cvel[body of i] ×ₘ cdofᵢ (the motion cross product) instead; and the
subtree-CoM Jacobian of body b, J_com = (Σ_{k in b's subtree} m_k Jp_k(xipos_k)) · (1 / M_b).

No MuJoCo in here: only arrays (:func:`model_tables` packs the model's).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

# mjtJoint's values (mujoco.mjtJoint.mjJNT_FREE, mjJNT_BALL)
_JNT_FREE = 0
_JNT_BALL = 1

# requests' columns: the body, then the first output row of each quantity (-1: not wanted)
BODY, JACP, JACR, JACP_DOT, JACR_DOT, JAC_COM = range(6)


def model_tables(
    body_rootid, body_weldid, body_dofnum, body_dofadr, body_parentid, body_mass,
    body_subtreemass, dof_parentid, dof_bodyid, dof_jntid, jnt_type, jnt_dofadr,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:  # fmt: skip
    """The model arrays :func:`jacobians` reads, packed once at construction (the model's
    fields of the same names, e.g. ``model.body_rootid``).

    Returns:
        body_table (nbody, 5): root, weld root, dof count, first dof, parent of each body;
        dof_table (nv, 3): parent dof, body, and 1 where ``mj_jacDot`` recomputes the dof's
        derivative from cvel (a ball joint's dofs, a free joint's last three), else 0;
        body_mass (nbody, 2): each body's mass and its subtree's mass [kg].
    """
    body_table = np.stack([body_rootid, body_weldid, body_dofnum, body_dofadr, body_parentid],
                          axis=1).astype(np.int64)  # fmt: skip
    jnt_type = np.asarray(jnt_type)
    dof_jntid = np.asarray(dof_jntid)
    kind = jnt_type[dof_jntid]
    first = np.asarray(jnt_dofadr)[dof_jntid]
    dof = np.arange(len(dof_jntid))
    is_quat = (kind == _JNT_BALL) | ((kind == _JNT_FREE) & (dof >= first + 3))
    dof_table = np.stack([dof_parentid, dof_bodyid, is_quat], axis=1).astype(np.int64)
    body_mass = np.stack([body_mass, body_subtreemass], axis=1).astype(np.float64)
    return body_table, dof_table, body_mass


@numba.njit(cache=True)
def _zero_rows(out, row):
    if row >= 0:
        out[row : row + 3, :] = 0.0


@numba.njit(cache=True)
def jacobians(requests, points, out, body_table, dof_table, body_mass, cdof, cdof_dot, cvel,
              subtree_com, xipos):  # fmt: skip
    """Fill ``out`` with the requested Jacobians, each as MuJoCo's function computes it.

    Args:
        requests: (K, 6) int, one row a request: the body, then the first of the three rows of
            ``out`` that receive mj_jac's jacp, its jacr, mj_jacDot's jacp, its jacr and
            mj_jacSubtreeCom's jacp of that body (columns ``BODY``, ``JACP``, ``JACR``,
            ``JACP_DOT``, ``JACR_DOT``, ``JAC_COM``); -1 where a quantity is not wanted.
        points: (K, 3) each request's point in the world frame [m] (unused by the rotation
            rows and the subtree CoM).
        out: (R, nv) the outputs; each requested 3-row block is overwritten, the other rows
            are left alone.
        body_table, dof_table, body_mass: :func:`model_tables`.
        cdof, cdof_dot: (nv, 6) MjData's, after mj_kinematics, mj_comPos (cdof) and
            mj_comVel (cdof_dot).
        cvel: (nbody, 6) MjData's, after mj_comVel.
        subtree_com, xipos: (nbody, 3) MjData's, after mj_kinematics and mj_comPos.

    Returns:
        out.
    """
    for k in range(requests.shape[0]):
        b = requests[k, BODY]
        rp, rr = requests[k, JACP], requests[k, JACR]
        rpd, rrd = requests[k, JACP_DOT], requests[k, JACR_DOT]
        rc = requests[k, JAC_COM]
        if rp >= 0 or rr >= 0:
            _jac(b, points[k], rp, rr, out, body_table, dof_table, cdof, subtree_com, False,
                 1.0)  # fmt: skip
        if rpd >= 0 or rrd >= 0:
            _jac_dot(b, points[k], rpd, rrd, out, body_table, dof_table, cdof, cdof_dot, cvel,
                     subtree_com)  # fmt: skip
        if rc >= 0:
            _jac_subtree_com(b, rc, out, body_table, dof_table, body_mass, cdof, subtree_com,
                             xipos)  # fmt: skip
    return out


@numba.njit(cache=True)
def _jac(b, point, rp, rr, out, body_table, dof_table, cdof, subtree_com, accumulate, mass):
    """mj_jac of body b at point into rows rp (jacp) and rr (jacr) of out (-1: not wanted),
    or, accumulate: jacp's entries times mass added to rows rp, no row zeroed
    (mj_jacSubtreeCom's mju_addToScl)."""
    root, weld = body_table[b, 0], body_table[b, 1]
    com = subtree_com[root]
    o0, o1, o2 = point[0] - com[0], point[1] - com[1], point[2] - com[2]
    if not accumulate:
        _zero_rows(out, rp)
        _zero_rows(out, rr)
    if body_table[weld, 2] == 0:
        return
    i = body_table[weld, 3] + body_table[weld, 2] - 1
    while i >= 0:
        c = cdof[i]
        if rr >= 0:
            out[rr, i] = c[0]
            out[rr + 1, i] = c[1]
            out[rr + 2, i] = c[2]
        if rp >= 0:
            p0 = c[3] + (c[1] * o2 - c[2] * o1)
            p1 = c[4] + (c[2] * o0 - c[0] * o2)
            p2 = c[5] + (c[0] * o1 - c[1] * o0)
            if accumulate:
                out[rp, i] += p0 * mass
                out[rp + 1, i] += p1 * mass
                out[rp + 2, i] += p2 * mass
            else:
                out[rp, i] = p0
                out[rp + 1, i] = p1
                out[rp + 2, i] = p2
        i = dof_table[i, 0]


@numba.njit(cache=True)
def _jac_dot(b, point, rp, rr, out, body_table, dof_table, cdof, cdof_dot, cvel, subtree_com):
    """mj_jacDot of body b at point into rows rp (jacp) and rr (jacr) of out (-1: not
    wanted)."""
    root, weld = body_table[b, 0], body_table[b, 1]
    com = subtree_com[root]
    o0, o1, o2 = point[0] - com[0], point[1] - com[1], point[2] - com[2]
    # the point's linear velocity (mju_transformSpatial of cvel[b] from c to the point)
    v = cvel[b]
    pv0 = v[3] - (o1 * v[2] - o2 * v[1])
    pv1 = v[4] - (o2 * v[0] - o0 * v[2])
    pv2 = v[5] - (o0 * v[1] - o1 * v[0])
    _zero_rows(out, rp)
    _zero_rows(out, rr)
    if body_table[weld, 2] == 0:
        return
    i = body_table[weld, 3] + body_table[weld, 2] - 1
    while i >= 0:
        c = cdof[i]
        d = cdof_dot[i]
        d0, d1, d2, d3, d4, d5 = d[0], d[1], d[2], d[3], d[4], d[5]
        if dof_table[i, 2]:
            # a quaternion's dof: cvel of its body ×ₘ cdof (mji_crossMotion), not cdof_dot
            w = cvel[dof_table[i, 1]]
            d0 = -w[2] * c[1] + w[1] * c[2]
            d1 = w[2] * c[0] - w[0] * c[2]
            d2 = -w[1] * c[0] + w[0] * c[1]
            d3 = -w[2] * c[4] + w[1] * c[5]
            d4 = w[2] * c[3] - w[0] * c[5]
            d5 = -w[1] * c[3] + w[0] * c[4]
            d3 += -w[5] * c[1] + w[4] * c[2]
            d4 += w[5] * c[0] - w[3] * c[2]
            d5 += -w[4] * c[0] + w[3] * c[1]
        if rr >= 0:
            out[rr, i] += d0
            out[rr + 1, i] += d1
            out[rr + 2, i] += d2
        if rp >= 0:
            # the varying axis (ω̇ᵢ × offset), then the point's velocity (ωᵢ × pv)
            out[rp, i] += d3 + (d1 * o2 - d2 * o1) + (c[1] * pv2 - c[2] * pv1)
            out[rp + 1, i] += d4 + (d2 * o0 - d0 * o2) + (c[2] * pv0 - c[0] * pv2)
            out[rp + 2, i] += d5 + (d0 * o1 - d1 * o0) + (c[0] * pv1 - c[1] * pv0)
        i = dof_table[i, 0]


@numba.njit(cache=True)
def _jac_subtree_com(b, rc, out, body_table, dof_table, body_mass, cdof, subtree_com, xipos):
    """mj_jacSubtreeCom of body b into rows rc of out: the mass-weighted jacp of every body's
    CoM in b's subtree (bodies are numbered depth first), then times 1 / the subtree's mass."""
    _zero_rows(out, rc)
    nbody = body_table.shape[0]
    for k in range(b, nbody):
        if k > b and body_table[k, 4] < b:
            break
        # the dofs off k's chain would add m · 0: nothing, so only the chain is walked
        _jac(k, xipos[k], rc, -1, out, body_table, dof_table, cdof, subtree_com, True,
             body_mass[k, 0])  # fmt: skip
    scale = 1.0 / body_mass[b, 1]
    out[rc : rc + 3, :] *= scale
