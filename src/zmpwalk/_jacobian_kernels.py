"""MuJoCo's point Jacobians, their time derivatives and the subtree-CoM Jacobian, many in
one compiled call (numba), to the bit of ``mj_jac``, ``mj_jacDot`` and ``mj_jacSubtreeCom``.

A controller tick asks MuJoCo for some ten Jacobians (each sole's J and J̇, the trunk's
rotation rows, the swing leg's hip and ankle, the CoM's). Each binding call costs about a
microsecond, almost all of it Python-to-C overhead around a few dozen multiply-adds, so
:func:`jacobians` computes them all in one call from the arrays MuJoCo's kinematics pass has
already filled. It performs MuJoCo 4.0's operations in MuJoCo's order (the dense dof-chain
walk of ``engine_core_util.c``, no fused multiply-adds: MuJoCo's build fuses none here, and
numba contracts none without fastmath, which must stay off), so its results are the
bindings' bit for bit and a controller can switch with no change in behaviour.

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

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)

# mjtJoint's values (mujoco.mjtJoint.mjJNT_FREE, mjJNT_BALL)
_JNT_FREE = 0
_JNT_BALL = 1

# requests' columns: the body, then the first output row of each quantity (-1: not wanted)
BODY, JACP, JACR, JACP_DOT, JACR_DOT, JAC_COM = range(6)


def model_tables(model) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """The model arrays :func:`jacobians` reads, packed once at construction from ``model``'s
    fields of MuJoCo's names (an ``MjModel``, or anything with its ``body_rootid``,
    ``body_weldid``, ``body_dofnum``, ``body_dofadr``, ``body_parentid``, ``body_mass``,
    ``body_subtreemass``, ``dof_parentid``, ``dof_bodyid``, ``dof_jntid``, ``jnt_type`` and
    ``jnt_dofadr``; read as arrays, no MuJoCo call).

    Returns:
        body_table (nbody, 6): root, weld root, dof count, first dof, parent of each body, and
        one past the last body of its subtree;
        dof_table (nv, 3): parent dof, body, and 1 where ``mj_jacDot`` recomputes the dof's
        derivative from cvel (a ball joint's dofs, a free joint's last three), else 0;
        body_mass (nbody, 2): each body's mass and its subtree's mass [kg].
    """
    m = model
    parent = np.asarray(m.body_parentid)
    nbody = len(parent)
    # where mj_jacSubtreeCom's walk from each body stops: the first later body whose parent
    # comes before it
    end = [next((k for k in range(b + 1, nbody) if parent[k] < b), nbody) for b in range(nbody)]
    body_table = np.stack([m.body_rootid, m.body_weldid, m.body_dofnum, m.body_dofadr, parent,
                           end], axis=1).astype(np.int64)  # fmt: skip
    dof_jntid = np.asarray(m.dof_jntid)
    kind = np.asarray(m.jnt_type)[dof_jntid]
    first = np.asarray(m.jnt_dofadr)[dof_jntid]
    dof = np.arange(len(dof_jntid))
    is_quat = (kind == _JNT_BALL) | ((kind == _JNT_FREE) & (dof >= first + 3))
    dof_table = np.stack([m.dof_parentid, m.dof_bodyid, is_quat], axis=1).astype(np.int64)
    body_mass = np.stack([m.body_mass, m.body_subtreemass], axis=1).astype(np.float64)
    return body_table, dof_table, body_mass


@numba.njit(cache=True, inline="always")
def _zero_rows(out, row):
    # loops, not a slice assignment: a few times faster on these 3 × nv blocks
    if row >= 0:
        for r in range(row, row + 3):
            for j in range(out.shape[1]):
                out[r, j] = 0.0


@numba.njit(cache=True)
def jacobians(requests, points, out, body_table, dof_table, body_mass, cdof, cdof_dot, cvel,
              subtree_com, xipos):  # fmt: skip
    """Fill ``out`` with the requested Jacobians, each as MuJoCo's function computes it.

    The data arrays must be current: after mj_kinematics, mj_comPos and mj_comVel (as
    :func:`zmpwalk.walking.control_kinematics` leaves them). All arrays C-contiguous, int64
    requests and float64 points (one compiled version; MjData's fields are).

    Args:
        requests: (K, 6) int, one row a request: the body, then the first of the three rows of
            ``out`` that receive mj_jac's jacp, its jacr, mj_jacDot's jacp, its jacr and
            mj_jacSubtreeCom's jacp of that body (columns ``BODY``, ``JACP``, ``JACR``,
            ``JACP_DOT``, ``JACR_DOT``, ``JAC_COM``); -1 where a quantity is not wanted.
        points: (K, 3) each request's point in the world frame [m] (unused by the rotation
            rows and the subtree CoM).
        out: (R, nv) the outputs; each requested 3-row block is overwritten, the other rows
            are left alone (nothing is returned: boxing out again would cost a fifth of the
            call's dispatch).
        body_table, dof_table, body_mass: :func:`model_tables`.
        cdof, cdof_dot: (nv, 6) MjData's, after mj_kinematics, mj_comPos (cdof) and
            mj_comVel (cdof_dot).
        cvel: (nbody, 6) MjData's, after mj_comVel.
        subtree_com, xipos: (nbody, 3) MjData's, after mj_kinematics and mj_comPos.
    """
    for k in range(requests.shape[0]):
        b = requests[k, BODY]
        rp, rr = requests[k, JACP], requests[k, JACR]
        rpd, rrd = requests[k, JACP_DOT], requests[k, JACR_DOT]
        rc = requests[k, JAC_COM]
        if rp >= 0 or rr >= 0:
            _jac(b, points, k, rp, rr, out, body_table, dof_table, cdof, subtree_com)
        if rpd >= 0 or rrd >= 0:
            _jac_dot(b, points, k, rpd, rrd, out, body_table, dof_table, cdof, cdof_dot, cvel,
                     subtree_com)  # fmt: skip
        if rc >= 0:
            _jac_subtree_com(b, rc, out, body_table, dof_table, body_mass, cdof, subtree_com,
                             xipos)  # fmt: skip


@numba.njit(cache=True, inline="always")
def _chain(b, points, n, body_table, subtree_com):
    """The last dof of body b's chain (its weld root's; -1: none, the walk's end) and the
    offset of points[n] from the subtree CoM of b's root, as mj_jac and mj_jacDot take them."""
    root, weld = body_table[b, 0], body_table[b, 1]
    o0 = points[n, 0] - subtree_com[root, 0]
    o1 = points[n, 1] - subtree_com[root, 1]
    o2 = points[n, 2] - subtree_com[root, 2]
    last = body_table[weld, 3] + body_table[weld, 2] - 1 if body_table[weld, 2] > 0 else -1
    return last, o0, o1, o2


@numba.njit(cache=True, inline="always")
def _jac(b, points, n, rp, rr, out, body_table, dof_table, cdof, subtree_com):
    """mj_jac of body b at points[n] into rows rp (jacp) and rr (jacr) of out (-1: not
    wanted)."""
    i, o0, o1, o2 = _chain(b, points, n, body_table, subtree_com)
    _zero_rows(out, rp)
    _zero_rows(out, rr)
    while i >= 0:
        c0, c1, c2 = cdof[i, 0], cdof[i, 1], cdof[i, 2]
        if rr >= 0:
            out[rr, i] = c0
            out[rr + 1, i] = c1
            out[rr + 2, i] = c2
        if rp >= 0:
            out[rp, i] = cdof[i, 3] + (c1 * o2 - c2 * o1)
            out[rp + 1, i] = cdof[i, 4] + (c2 * o0 - c0 * o2)
            out[rp + 2, i] = cdof[i, 5] + (c0 * o1 - c1 * o0)
        i = dof_table[i, 0]


@numba.njit(cache=True, inline="always")
def _jac_dot(b, points, n, rp, rr, out, body_table, dof_table, cdof, cdof_dot, cvel, subtree_com):
    """mj_jacDot of body b at points[n] into rows rp (jacp) and rr (jacr) of out (-1: not
    wanted)."""
    i, o0, o1, o2 = _chain(b, points, n, body_table, subtree_com)
    # the point's linear velocity (mju_transformSpatial of cvel[b] from c to the point)
    w0, w1, w2 = cvel[b, 0], cvel[b, 1], cvel[b, 2]
    pv0 = cvel[b, 3] - (o1 * w2 - o2 * w1)
    pv1 = cvel[b, 4] - (o2 * w0 - o0 * w2)
    pv2 = cvel[b, 5] - (o0 * w1 - o1 * w0)
    _zero_rows(out, rp)
    _zero_rows(out, rr)
    while i >= 0:
        c0, c1, c2, c3, c4, c5 = (cdof[i, 0], cdof[i, 1], cdof[i, 2], cdof[i, 3], cdof[i, 4],
                                  cdof[i, 5])  # fmt: skip
        if dof_table[i, 2]:
            # a quaternion's dof: cvel of its body ×ₘ cdof (mji_crossMotion), not cdof_dot
            q = dof_table[i, 1]
            u0, u1, u2, u3, u4, u5 = (cvel[q, 0], cvel[q, 1], cvel[q, 2], cvel[q, 3],
                                      cvel[q, 4], cvel[q, 5])  # fmt: skip
            d0 = -u2 * c1 + u1 * c2
            d1 = u2 * c0 - u0 * c2
            d2 = -u1 * c0 + u0 * c1
            d3 = -u2 * c4 + u1 * c5
            d4 = u2 * c3 - u0 * c5
            d5 = -u1 * c3 + u0 * c4
            d3 += -u5 * c1 + u4 * c2
            d4 += u5 * c0 - u3 * c2
            d5 += -u4 * c0 + u3 * c1
        else:
            d0, d1, d2, d3, d4, d5 = (cdof_dot[i, 0], cdof_dot[i, 1], cdof_dot[i, 2],
                                      cdof_dot[i, 3], cdof_dot[i, 4], cdof_dot[i, 5])  # fmt: skip
        if rr >= 0:
            out[rr, i] += d0
            out[rr + 1, i] += d1
            out[rr + 2, i] += d2
        if rp >= 0:
            # the varying axis (ω̇ᵢ × offset), then the point's velocity (ωᵢ × pv)
            out[rp, i] += d3 + (d1 * o2 - d2 * o1) + (c1 * pv2 - c2 * pv1)
            out[rp + 1, i] += d4 + (d2 * o0 - d0 * o2) + (c2 * pv0 - c0 * pv2)
            out[rp + 2, i] += d5 + (d0 * o1 - d1 * o0) + (c0 * pv1 - c1 * pv0)
        i = dof_table[i, 0]


@numba.njit(cache=True, inline="always")
def _jac_subtree_com(b, rc, out, body_table, dof_table, body_mass, cdof, subtree_com, xipos):
    """mj_jacSubtreeCom of body b into rows rc of out: the mass-weighted jacp of the CoM of every
    body in b's subtree, summed in body order, then times 1 / the subtree's mass.

    Column by column, so that each sum stays in registers: the bodies dof i moves are its
    body's subtree, which, as b's, is a range of body ids (MuJoCo numbers bodies depth first);
    the other bodies' m · 0 terms, which mj_jacSubtreeCom adds, change no sum.
    """
    end = body_table[b, 5]
    scale = 1.0 / body_mass[b, 1]
    for i in range(out.shape[1]):
        c0, c1, c2, c3, c4, c5 = (cdof[i, 0], cdof[i, 1], cdof[i, 2], cdof[i, 3], cdof[i, 4],
                                  cdof[i, 5])  # fmt: skip
        moved = dof_table[i, 1]
        s0 = s1 = s2 = 0.0
        for k in range(max(b, moved), min(end, body_table[moved, 5])):
            root, m = body_table[k, 0], body_mass[k, 0]
            o0 = xipos[k, 0] - subtree_com[root, 0]
            o1 = xipos[k, 1] - subtree_com[root, 1]
            o2 = xipos[k, 2] - subtree_com[root, 2]
            s0 += (c3 + (c1 * o2 - c2 * o1)) * m
            s1 += (c4 + (c2 * o0 - c0 * o2)) * m
            s2 += (c5 + (c0 * o1 - c1 * o0)) * m
        out[rc, i] = s0 * scale
        out[rc + 1, i] = s1 * scale
        out[rc + 2, i] = s2 * scale
