"""Compiled per-tick helpers of :class:`zmpwalk.quadruped.QuadrupedController` and its
:class:`~zmpwalk.quadruped.LinePlanner` (numba).

The quadruped's tick calls its big kernel (:func:`zmpwalk._walking_kernels.control_point_feet`)
once; what it gathers before that is a few small array steps, each of which as numpy costs
a call's overhead (a temporary, a dispatch) for a handful of numbers. Here they are one
compiled call each. Those that call compiled functions of another module (MuJoCo's Jacobians,
the swing-leg RHC's task) keep a copy of them in numba's cache, which follows only its own
file: clear ``__pycache__`` after changing those.

No MuJoCo in here: only arrays.
"""

from __future__ import annotations

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)
from zmpwalk._jacobian_kernels import jacobians
from zmpwalk._planner_kernels import end_acceleration, relative_swing_task
from zmpwalk._walking_kernels import dense_mass


@numba.njit(cache=True)
def contact_points(geom_xpos, contact_geoms, radius, out):
    """The point feet's contact points, the lowest points of their spheres, into ``out``
    (nfeet, 3), returned: geom_xpos (ngeom, 3) the geoms' centres (world), contact_geoms
    (nfeet,) each foot's sphere, radius (nfeet,) [m] (one call instead of numpy's gather and
    subtraction, each a temporary)."""
    for k in range(contact_geoms.shape[0]):
        g = contact_geoms[k]
        out[k, 0] = geom_xpos[g, 0]
        out[k, 1] = geom_xpos[g, 1]
        out[k, 2] = geom_xpos[g, 2] - radius[k]
    return out


@numba.njit(cache=True)
def point_frames(
    geom_xpos, contact_geoms, radius, xpos, pair_bodies, requests, request_points, rows,
    body_table, dof_table, body_mass, cdof, cdof_dot, cvel, subtree_com, xipos, qm, sparsity,
    mass_matrix, com_in, jcom, qvel, com, com_vel,
):  # fmt: skip
    """The quadruped controller's tick kinematics, in place, one compiled call instead of
    four and mj_fullM's binding call (each call's dispatch cost more than its arithmetic;
    :meth:`zmpwalk.quadruped.QuadrupedController._points`):

    - :func:`contact_points` into the first nfeet rows of request_points (K, 3);
    - a swinging pair's hips and feet ``pair_bodies`` (2, 2) (hip/foot, slot; (0, 2): no
      pair): the hips' bodies' origins (xpos (nbody, 3)) and the feet's contact geoms'
      centres (geom_xpos: a sphere on a foot body need not sit at its origin) into
      request_points' last four rows, hips first;
    - :func:`~zmpwalk._jacobian_kernels.jacobians` of ``requests`` at ``request_points`` into
      ``rows`` (the model tables and MjData arrays after them are that function's);
    - M into mass_matrix (nv, nv) (:func:`~zmpwalk._walking_kernels.dense_mass` of qm and
      sparsity: mj_fullM's numbers);
    - the CoM com_in (3,) (MjData's) into com (3,), and its velocity J_com q̇ from jcom
      (3, nv), the CoM's rows of ``rows``, and qvel (nv,) into com_vel (3,): np.dot here calls
      the BLAS numpy's np.dot calls, so they are its numbers (com and com_vel the caller's
      new arrays of the tick: numba's boxing of a returned one calls back into Python).
    """
    nf = contact_geoms.shape[0]
    contact_points(geom_xpos, contact_geoms, radius, request_points[:nf])
    top = request_points.shape[0] - 2 * pair_bodies.shape[0]
    for a in range(pair_bodies.shape[0]):
        for b in range(2):
            for i in range(3):
                if a == 0:
                    request_points[top + b, i] = xpos[pair_bodies[0, b], i]
                else:
                    request_points[top + 2 + b, i] = geom_xpos[pair_bodies[1, b], i]
    jacobians(requests, request_points, rows, body_table, dof_table, body_mass, cdof, cdof_dot,
              cvel, subtree_com, xipos)  # fmt: skip
    dense_mass(qm, sparsity, mass_matrix)
    com_vel[:] = np.dot(jcom, qvel)
    for i in range(3):
        com[i] = com_in[i]


@numba.njit(cache=True)
def line_zmp(params, cols, s, e):
    """(K, 2) the ZMP a + s d + m e n (n = d rotated +90°) of the line RHC's inputs s, e (K,)
    on the lines of the first K rows of its stage parameters params (≥ K, np), whose columns
    cols (5,) are a_x, a_y, d_x, d_y, m (:meth:`zmpwalk.quadruped.LinePlanner.predict`: one
    call instead of a dozen numpy operations on strided columns, each a temporary)."""
    out = np.empty((s.shape[0], 2))
    for k in range(s.shape[0]):
        ax, ay = params[k, cols[0]], params[k, cols[1]]
        dx, dy, m = params[k, cols[2]], params[k, cols[3]], params[k, cols[4]]
        out[k, 0] = ax + s[k] * dx - m * e[k] * dy
        out[k, 1] = ay + s[k] * dy + m * e[k] * dx
    return out


@numba.njit(cache=True)
def swing_rows(start, b, v, a, lift, lift_rate, lift_acc, ground, feet, rows, footholds, swing,
               points, lift_offs, lift_times):  # fmt: skip
    """The swinging feet's paths into their rows of the tick's swing array, in place
    (:meth:`zmpwalk.quadruped.QuadrupedController._swing_targets`: one call instead of a
    sequence's conversion and a lift-off lookup per foot).

    Foot feet[j] moves from its lift-off point lift_offs[k] (nfeet, 3) to footholds[j] (2,)
    on the ground at ``ground`` [m] by the phase's blend b and its rates v, a (per second),
    plus the apex's height ``lift``, rate and acceleration; position, velocity and
    acceleration into swing[rows[j]] (9,). A foot whose lift-off point is not of the phase
    from ``start`` [s] (lift_times (nfeet,), NaN: none yet) lifts off now, at points[k]
    (nfeet, 3)."""
    for j in range(feet.shape[0]):
        k = feet[j]
        if lift_times[k] != start:
            lift_times[k] = start
            for i in range(3):
                lift_offs[k, i] = points[k, i]
        x0, y0, z0 = lift_offs[k, 0], lift_offs[k, 1], lift_offs[k, 2]
        dx, dy, dz = footholds[j, 0] - x0, footholds[j, 1] - y0, ground - z0
        row = swing[rows[j]]
        row[0], row[1], row[2] = x0 + b * dx, y0 + b * dy, z0 + b * dz + lift
        row[3], row[4], row[5] = v * dx, v * dy, v * dz + lift_rate
        row[6], row[7], row[8] = a * dx, a * dy, a * dz + lift_acc


@numba.njit(cache=True)
def pair_swing_tasks(x, u, th, w, ut, lengths, c, s, feet, rows, jac, jac_dot, hip_jacs,
                     hip_jac_dots, qvel, points, swing):  # fmt: skip
    """The swinging pair's feet's tasks relative to their hips with the swing-leg RHC's plan,
    in place: :meth:`zmpwalk.leg_planner.SwingLegRhc.swing_task` (the linear leg's) of each
    slot k whose foot swings (rows[k] ≥ 0), both legs in one call (the two calls' Python, their
    returned arrays and the targets' copy cost four times the arithmetic).

    The plan: the swing-leg model's state x and first input u, leg k's θ1, θ̇1 and u_θ1
    columns th[k], w[k], ut[k], its links lengths[k] (2,), the heading (c, s). Slot k's foot
    feet[k]: its position rows jac[3 f : 3 f + 3] and jac_dot (3 nfeet, nv) become the foot's
    less hip k's (hip_jacs, hip_jac_dots (2, 3, nv)); its path row swing[rows[k]] (9,:
    position, velocity, acceleration) becomes the rows' targets; points (nfeet, 3) the feet's
    measured points, qvel (nv,)."""
    for k in range(feet.shape[0]):
        r = rows[k]
        if r < 0:
            continue
        f = feet[k]
        m = ut[k]
        rel_acc = end_acceleration(x, th[k], w[k], u[m], u[m + 1], lengths[k, 0], lengths[k, 1],
                                   c, s)  # fmt: skip
        row = swing[r]
        pos, vel, acc = relative_swing_task(
            c, s, jac[3 * f : 3 * f + 3], jac_dot[3 * f : 3 * f + 3], hip_jacs[k],
            hip_jac_dots[k], qvel, points[f], row[0:3], row[3:6], row[6:9], rel_acc,
        )  # fmt: skip
        for i in range(3):
            row[i], row[3 + i], row[6 + i] = pos[i], vel[i], acc[i]
