"""Compiled per-tick core of :class:`zmpwalk.walking.WalkingController` (numba), and of
:class:`zmpwalk.quadruped.QuadrupedController` (:func:`control_point_feet`).

The controller gathers the tick's kinematics from MuJoCo (mass matrix, bias, foot and trunk
Jacobians, poses: the sole frames, M from its sparse form and the Jacobians in one call,
:func:`frames`) and its references (planner, gait); :func:`assemble` builds the weighted
least-squares problem in y = (q̈, λ) that the module docstring of :mod:`zmpwalk.walking`
describes, :func:`pin_cops` pins the CoPs that left their soles, :func:`torques` turns y into
motor commands, :func:`control` runs them all. Compiled because the problem is small (39 × 24
in single support, 45 × 30 in double) and built from some hundred small blocks: as numpy
calls, their per-call overhead, not the arithmetic, would be the controller's cost.

The normal equations (AᵀA + 1e-9 I) y = Aᵀb are solved here too (:func:`solve_normal`: AᵀA
summed over each row's nonzeros, then Cholesky, or LU with partial pivoting where rounding
leaves the matrix not positive definite): numpy's A.T @ A and solve took about 16 µs a solve
on single support's 39 × 24 (per-call overhead), and a CoP is pinned, so the problem solved
twice, on most ticks; compiled, a few µs, and the pinned problem re-uses the other rows' AᵀA.
The system is ill-conditioned (condition number up to about 1e15 in double support; the ridge
is of the order of AᵀA's rounding error), so the summation order alone moves y: against
numpy's, by 4e-11 relative (median over biped_walk's ticks) and 6e-6 at most. The closed loop
is then no longer bit-identical to numpy's solve (any such change is amplified within a few
hundred ticks), but walks alike: biped_walk's forward speed 0.359 m/s, single-support ZMP
margin p1 26.8 mm and tracking RMS 20.2 mm with either; quadruped_trot's diagonal tracking
RMS 4.6 mm.

The quadruped's point-foot problem (:func:`assemble_point_feet`) is here too, so that its
one-call tick (:func:`control_point_feet`) and the solve it shares sit in one file (numba's
cache of a function follows only its own file).

No MuJoCo in here: only arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)

# MuJoCo's Jacobians (for frames) and the planners' table lookup, np.interp's, each to the bit
# (numba's cache of a caller here does not follow edits there: clear __pycache__ after
# changing them)
from zmpwalk._jacobian_kernels import jacobians
from zmpwalk._planner_kernels import interp_at, knot_index

RIDGE = 1e-9  # the normal equations' Tikhonov term (AᵀA + RIDGE I), about AᵀA's rounding

# order of the gains vector handed to assemble (the controller builds it once)
GAIN_FIELDS = (
    "w_hard", "w_force", "w_cop", "w_swing", "w_trunk", "w_posture", "w_wrench",
    "swing_omega", "trunk_omega", "posture_omega", "stance_damping",
)  # fmt: skip
# order of the params vector handed to control: the gains, then the robot's mass [kg], gravity
# [m/s²] and the half sizes of the sole's CoP box [m]
PARAM_FIELDS = (*GAIN_FIELDS, "mass", "gravity", "half_x", "half_y")
N_GAINS = len(GAIN_FIELDS)


@numba.njit(cache=True)
def contact_feet(geom, dist, is_ground, foot_of_geom, nfeet):
    """(nfeet,) bool: the feet with a contact to a ground geom closer than 2 mm.

    geom (ncon, 2) and dist (ncon,) are MuJoCo's contact list; is_ground (ngeom,) bool and
    foot_of_geom (ngeom,) the foot a geom belongs to (−1: none).
    """
    feet = np.zeros(nfeet, dtype=np.bool_)
    for i in range(geom.shape[0]):
        g0, g1 = geom[i, 0], geom[i, 1]
        other = g1 if is_ground[g0] else g0 if is_ground[g1] else -1
        if other >= 0 and dist[i] < 2e-3:
            k = foot_of_geom[other]
            if k >= 0:
                feet[k] = True
    return feet


@numba.njit(cache=True)
def sole_frames(geom_xpos, geom_xmat, contact_geoms, depth, points, rot):
    """Sole centres into points (nfeet, 3) and rotations into rot (nfeet, 9): each contact
    geom's centre less its z axis times the box's half height ``depth`` (nfeet,) (as
    Robot.foot_pose). In place: the controller hands views of them to MuJoCo."""
    for k in range(contact_geoms.shape[0]):
        g = contact_geoms[k]
        rot[k] = geom_xmat[g]
        for i in range(3):
            points[k, i] = geom_xpos[g, i] - rot[k, 3 * i + 2] * depth[k]


@numba.njit(cache=True)
def dense_mass(qm, sparsity, out):
    """The mass matrix M (nv, nv) into ``out`` from MuJoCo's sparse one, as ``mj_fullM``: qm
    (nM,) the lower triangle's nonzeros, row by row (MjData's ``M``), at the columns of
    ``sparsity`` = (M_rowadr (nv), M_rownnz (nv), M_colind (nM)) (MjModel's, concatenated);
    each entry copied to both triangles, the others zero."""
    nv = out.shape[0]
    for i in range(nv):
        for j in range(nv):
            out[i, j] = 0.0
    for i in range(nv):
        adr = sparsity[i]
        for k in range(adr, adr + sparsity[nv + i]):
            c = sparsity[2 * nv + k]
            out[i, c] = qm[k]
            out[c, i] = qm[k]


@numba.njit(cache=True)
def frames(
    geom_xpos, geom_xmat, contact_geoms, depth, rot, xpos, leg, requests, request_points, rows,
    body_table, dof_table, body_mass, cdof, cdof_dot, cvel, subtree_com, xipos, qm, sparsity,
    t, offset_t, offset, zmp_offset,
):  # fmt: skip
    """The biped controller's tick kinematics, in place, one compiled call instead of four
    (each call's dispatch and returned array, and mj_fullM's binding call, cost more than
    their arithmetic):

    - :func:`sole_frames` into the first nfeet rows of request_points (K, 3) and into rot;
    - where the swing leg is planned (``leg`` (2,): its hip's and ankle's bodies, else −1),
      those bodies' origins (xpos (nbody, 3)) into request_points' last two rows;
    - :func:`~zmpwalk._jacobian_kernels.jacobians` of ``requests`` at ``request_points`` into
      ``rows`` (the model tables and MjData arrays after them are that function's);
    - M into the first nv rows of ``rows`` (:func:`dense_mass` of qm, sparsity);
    - the multibody ZMP offset at t into zmp_offset (2,): np.interp of the planner track's
      table, times offset_t (K,), offsets offset (K, 2) (:func:`interp_sum` of one point).
    """
    nf = contact_geoms.shape[0]
    sole_frames(geom_xpos, geom_xmat, contact_geoms, depth, request_points[:nf], rot)
    if leg[0] >= 0:
        k = request_points.shape[0]
        for i in range(3):
            request_points[k - 2, i] = xpos[leg[0], i]
            request_points[k - 1, i] = xpos[leg[1], i]
    jacobians(requests, request_points, rows, body_table, dof_table, body_mass, cdof, cdof_dot,
              cvel, subtree_com, xipos)  # fmt: skip
    dense_mass(qm, sparsity, rows[: cdof.shape[0]])
    at = interp_sum(t, np.zeros(1), np.ones(1), offset_t, offset)
    zmp_offset[0], zmp_offset[1] = at[0], at[1]


@numba.njit(cache=True)
def rot_error(rot, yaw):
    """(3,) world-frame rotation vector from Rz(yaw) to rot (9,), row-major.

    MuJoCo's mju_mat2Quat of rot · Rz(yaw)ᵀ, then mju_quat2Vel with dt = 1 (as
    :func:`zmpwalk.tracking._rot_error`).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.empty(9)
    for i in range(3):  # row i of rot times the columns of Rz(yaw)ᵀ (the rows of Rz(yaw))
        r0, r1, r2 = rot[3 * i], rot[3 * i + 1], rot[3 * i + 2]
        m[3 * i] = r0 * c - r1 * s
        m[3 * i + 1] = r0 * s + r1 * c
        m[3 * i + 2] = r2
    return _rotvec(m)


@numba.njit(cache=True)
def _sole_target(pitch, yaw):
    """(9,) R_y(pitch) R_z(yaw), row-major: a sole lying on a slope with heading yaw."""
    cp, sp, c, s = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    out = np.empty(9)
    out[0], out[1], out[2] = cp * c, -cp * s, sp
    out[3], out[4], out[5] = s, c, 0.0
    out[6], out[7], out[8] = -sp * c, sp * s, cp
    return out


@numba.njit(cache=True)
def _rot_error_to(rot, target):
    """(3,) world-frame rotation vector from target (9,) to rot (9,), both row-major: the
    general form of :func:`rot_error` (whose target is R_z(yaw))."""
    m = np.empty(9)
    for i in range(3):
        for j in range(3):
            m[3 * i + j] = (rot[3 * i] * target[3 * j] + rot[3 * i + 1] * target[3 * j + 1]
                            + rot[3 * i + 2] * target[3 * j + 2])  # fmt: skip
    return _rotvec(m)


@numba.njit(cache=True)
def _rotvec(m):
    """(3,) the rotation vector of the rotation matrix m (9,), row-major (MuJoCo's
    mju_mat2Quat, then mju_quat2Vel with dt = 1)."""
    q = np.empty(4)
    if m[0] + m[4] + m[8] > 0:
        q[0] = 0.5 * math.sqrt(1 + m[0] + m[4] + m[8])
        q[1] = 0.25 * (m[7] - m[5]) / q[0]
        q[2] = 0.25 * (m[2] - m[6]) / q[0]
        q[3] = 0.25 * (m[3] - m[1]) / q[0]
    elif m[0] > m[4] and m[0] > m[8]:
        q[1] = 0.5 * math.sqrt(1 + m[0] - m[4] - m[8])
        q[0] = 0.25 * (m[7] - m[5]) / q[1]
        q[2] = 0.25 * (m[1] + m[3]) / q[1]
        q[3] = 0.25 * (m[2] + m[6]) / q[1]
    elif m[4] > m[8]:
        q[2] = 0.5 * math.sqrt(1 - m[0] + m[4] - m[8])
        q[0] = 0.25 * (m[2] - m[6]) / q[2]
        q[1] = 0.25 * (m[1] + m[3]) / q[2]
        q[3] = 0.25 * (m[5] + m[7]) / q[2]
    else:
        q[3] = 0.5 * math.sqrt(1 - m[0] - m[4] + m[8])
        q[0] = 0.25 * (m[3] - m[1]) / q[3]
        q[1] = 0.25 * (m[2] + m[6]) / q[3]
        q[2] = 0.25 * (m[5] + m[7]) / q[3]
    q /= math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sin_half = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    out = np.zeros(3)
    if sin_half < 1e-15:  # no rotation (MuJoCo's axis fallback times a zero angle)
        return out
    angle = 2 * math.atan2(sin_half, q[0])
    if angle > math.pi:  # the shorter way round
        angle -= 2 * math.pi
    for i in range(3):
        out[i] = q[i + 1] / sin_half * angle
    return out


@numba.njit(cache=True)
def _clip_cop(rot, half, centre, cop):
    """(2,) cop clipped into the sole box of half sizes half (2,) (sole rotation rot (9,))."""
    out = np.empty(2)
    dx, dy = cop[0] - centre[0], cop[1] - centre[1]
    lx = min(max(rot[0] * dx + rot[3] * dy, -half[0]), half[0])  # R[:2, :2]ᵀ d, clipped
    ly = min(max(rot[1] * dx + rot[4] * dy, -half[1]), half[1])
    out[0] = centre[0] + rot[0] * lx + rot[1] * ly
    out[1] = centre[1] + rot[3] * lx + rot[4] * ly
    return out


@numba.njit(cache=True)
def _cops(held, points, foot_rot, half, zmp):
    """Load shares (nh,) and CoPs (nh, 2) of the held feet whose weighted CoP is the ZMP.

    One foot: share 1, the CoP at the ZMP clipped into the sole shrunk by the margin (half
    sizes half). Two feet: the shares 1 − s and s by where the ZMP projects on the segment
    between the sole centres (s ∈ [0, 1]), each foot's CoP at its centre plus the ZMP's
    offset from that segment (clipped likewise).
    """
    nh = held.shape[0]
    shares = np.ones(nh)
    cops = np.empty((nh, 2))
    if nh == 1:
        k = held[0]
        cops[0] = _clip_cop(foot_rot[k], half, points[k], zmp)
        return shares, cops
    a, b = points[held[0]], points[held[1]]
    dx, dy = b[0] - a[0], b[1] - a[1]
    s = ((zmp[0] - a[0]) * dx + (zmp[1] - a[1]) * dy) / max(dx * dx + dy * dy, 1e-12)
    s = min(max(s, 0.0), 1.0)
    off = np.array([zmp[0] - (a[0] + s * dx), zmp[1] - (a[1] + s * dy)])
    for j in range(2):
        p = points[held[j]]
        cops[j] = _clip_cop(foot_rot[held[j]], half, p, p[:2] + off)
    shares[0], shares[1] = 1.0 - s, s
    return shares, cops


@numba.njit(cache=True)
def _cop_rows(a, b, row, col, ax, ay, w):
    """Rows row, row + 1: n_x − a_y f_z = 0 and n_y + a_x f_z = 0 (the CoP at the sole centre
    plus (a_x, a_y)) of the wrench whose columns start at col, weight w."""
    a[row : row + 2] = 0.0
    a[row, col + 3], a[row, col + 2] = w, -ay * w
    a[row + 1, col + 4], a[row + 1, col + 2] = w, ax * w
    b[row : row + 2] = 0.0


@numba.njit(cache=True)
def _foot_task(a, b, row, nv, jac, jac_dot, qvel, k, target, w):
    """Rows row..row + 5: J_k q̈ = target − J̇_k q̇ (foot k's 6D acceleration), weight w."""
    jb = jac_dot[6 * k : 6 * k + 6] @ qvel
    for i in range(6):
        for c in range(nv):
            a[row + i, c] = w * jac[6 * k + i, c]
        b[row + i] = w * (target[i] - jb[i])


@numba.njit(cache=True)
def _is_held(held, k):
    """Whether foot k is among the held feet (nh,)."""
    for j in range(held.shape[0]):
        if held[j] == k:
            return True
    return False


@numba.njit(cache=True)
def assemble(
    mass_matrix, bias, qvel, qpos, damping, base_dof, dof, joint_qpos, q_nom,
    jac, jac_dot, trunk_jr, trunk_jrd, points, foot_rot, trunk_rot, held, swing, half,
    zmp, acc_des, fz, swing_pos, swing_vel, swing_acc, swing_yaw, swing_pitch, heading,
    ground, pitch, mass, gravity, gains,
):  # fmt: skip
    """The tick's weighted least-squares problem min ‖A y − b‖² in y = (q̈, λ).

    Args:
        mass_matrix: M (nv, nv); bias: h (nv,) (Coriolis, centrifugal, gravity); qvel (nv,);
            qpos (nq,); damping (nv,) joint damping (q_passive = −damping · q̇).
        base_dof: First of the 6 floating-base dofs. dof (nu,), joint_qpos (nu,): the
            actuated joints' dof and qpos addresses; q_nom (nu,) their posture.
        jac, jac_dot: (6 nfeet, nv) J and J̇ of the feet (sole centres; rows 6k..6k+2
            translation, 6k+3..6k+5 rotation, world frame). trunk_jr, trunk_jrd: (3, nv) the
            trunk's rotational J and J̇.
        points: (nfeet, 3) sole centres [m]; foot_rot: (nfeet, 9) sole rotations; trunk_rot:
            (9,) (row-major).
        held: (nh,) the held feet, nh ∈ {1, 2}; swing: the swinging foot (−1: none); the
            other feet descend to land.
        half: (2,) the sole's half sizes less the CoP margin [m]. zmp: (2,) the reference
            ZMP [m]. acc_des: (3,) c̈_des [m/s²]; fz: the vertical ground force [N].
        swing_pos, swing_vel, swing_acc: (3,) the swing path at t; swing_yaw: its heading
            [rad], swing_pitch: the sole's pitch about y there [rad] (0: flat). heading: the
            trunk's [rad]. ground: (nfeet,) ground height under each foot's planned footstep
            [m]; pitch: (nfeet,) the sole's pitch there [rad] (the ground's slope).
        mass [kg], gravity [m/s²]; gains: the WalkingGains fields in GAIN_FIELDS order.

    Returns:
        A (rows, nv + 6 nh), b (rows,), J_c (6 nh, nv) of the held feet, the first row of
        each held foot's CoP rows (nh,), and the ZMP the feet's CoPs command (2,)
        (Σ share · CoP). The rows are in the order of the module docstring of
        :mod:`zmpwalk.walking` (the order the normal equations are summed in).
    """
    w_hard, w_force, w_cop, w_swing = gains[0], gains[1], gains[2], gains[3]
    w_trunk, w_posture, w_wrench = gains[4], gains[5], gains[6]
    ws, wt, wp, kd = gains[7], gains[8], gains[9], gains[10]
    nv = qvel.shape[0]
    nfeet = points.shape[0]
    nh = held.shape[0]
    nu = dof.shape[0]
    n_lam = 6 * nh
    n = nv + n_lam
    n_free = nfeet - nh  # swinging or descending
    rows = 6 + n_lam + 2 * nh + (3 if nh == 2 else 0) + 3 + nh + 6 * n_free + 3 + nu
    a = np.zeros((rows, n))
    b = np.zeros(rows)
    # stance feet: Jacobians J_c (n_lam, nv) and J̇_c q̇; wrench columns λ_j = [f_j, n_j]
    jc = np.empty((n_lam, nv))
    jcd = np.empty(n_lam)
    for j in range(nh):
        jc[6 * j : 6 * j + 6] = jac[6 * held[j] : 6 * held[j] + 6]
        jcd[6 * j : 6 * j + 6] = jac_dot[6 * held[j] : 6 * held[j] + 6] @ qvel
    r = 0
    # base rows of the equations of motion: M_b q̈ − J_c,bᵀ λ = −h_b
    for i in range(6):
        d = base_dof + i
        for c in range(nv):
            a[r + i, c] = w_hard * mass_matrix[d, c]
        for c in range(n_lam):
            a[r + i, nv + c] = -w_hard * jc[c, d]
        b[r + i] = -w_hard * (bias[d] + damping[d] * qvel[d])  # h − q_passive
    r += 6
    # stance feet still: J_c q̈ = −J̇_c q̇ − k J_c q̇
    vc = jc @ qvel
    for i in range(n_lam):
        for c in range(nv):
            a[r + i, c] = w_hard * jc[i, c]
        b[r + i] = w_hard * (-jcd[i] - kd * vc[i])
    r += n_lam
    # each foot's CoP at its share's point (soft)
    shares, cops = _cops(held, points, foot_rot, half, zmp)
    zmp_command = np.zeros(2)
    cop_row = np.empty(nh, dtype=np.int64)
    for j in range(nh):
        p = points[held[j]]
        zmp_command += shares[j] * cops[j]
        cop_row[j] = r
        _cop_rows(a, b, r, nv + 6 * j, cops[j, 0] - p[0], cops[j, 1] - p[1],
                  w_cop / (mass * gravity))  # fmt: skip
        r += 2
    if nh == 2:  # f_B (1 − s) − f_A s = 0: the force split by the shares
        w = w_hard / mass
        for i in range(3):
            a[r + i, nv + i] = -shares[1] * w
            a[r + i, nv + 6 + i] = shares[0] * w
        r += 3
    # the ground force: m c̈_des horizontally, fz vertically
    w = w_force / mass
    for i in range(3):
        for j in range(nh):
            a[r + i, nv + 6 * j + i] = w
    b[r] = w * mass * acc_des[0]
    b[r + 1] = w * mass * acc_des[1]
    b[r + 2] = w * (mass * acc_des[2] + (fz - mass * acc_des[2]))
    r += 3
    for j in range(nh):  # small yaw moments
        a[r + j, nv + 6 * j + 5] = w_wrench
    r += nh
    target = np.empty(6)
    if swing >= 0:  # swing foot: the path by PD
        v = jac[6 * swing : 6 * swing + 6] @ qvel
        p = points[swing]
        if swing_pitch == 0.0:
            ang = rot_error(foot_rot[swing], swing_yaw)
        else:
            ang = _rot_error_to(foot_rot[swing], _sole_target(swing_pitch, swing_yaw))
        for i in range(3):
            target[i] = (swing_acc[i] + ws * ws * (swing_pos[i] - p[i])
                         + 2 * ws * (swing_vel[i] - v[i]))  # fmt: skip
            target[3 + i] = -ws * ws * ang[i] - 2 * ws * v[3 + i]
        _foot_task(a, b, r, nv, jac, jac_dot, qvel, swing, target, w_swing)
        r += 6
    for k in range(nfeet):  # a planned stance foot that has not landed yet: descend
        if k == swing or _is_held(held, k):
            continue
        v = jac[6 * k : 6 * k + 6] @ qvel
        rot = foot_rot[k]
        # to 1 cm below the ground, no horizontal motion, on the ground with the heading it has
        if pitch[k] == 0.0:
            ang = rot_error(rot, math.atan2(rot[3], rot[0]))
        else:
            ang = _rot_error_to(rot, _sole_target(pitch[k], math.atan2(rot[3], rot[0])))
        target[0] = -2 * ws * v[0]
        target[1] = -2 * ws * v[1]
        target[2] = ws * ws * (ground[k] - 0.01 - points[k, 2]) - 2 * ws * v[2]
        for i in range(3):
            target[3 + i] = -ws * ws * ang[i] - 2 * ws * v[3 + i]
        _foot_task(a, b, r, nv, jac, jac_dot, qvel, k, target, w_swing)
        r += 6
    # trunk upright with the walk's heading
    omega = trunk_jr @ qvel
    jrd = trunk_jrd @ qvel
    ang = rot_error(trunk_rot, heading)
    for i in range(3):
        for c in range(nv):
            a[r + i, c] = w_trunk * trunk_jr[i, c]
        b[r + i] = w_trunk * ((-wt * wt * ang[i] - 2 * wt * omega[i]) - jrd[i])
    r += 3
    # joint posture (light)
    for i in range(nu):
        a[r + i, dof[i]] = w_posture
        b[r + i] = w_posture * (wp * wp * (q_nom[i] - qpos[joint_qpos[i]]) - 2 * wp * qvel[dof[i]])
    return a, b, jc, cop_row, zmp_command


@numba.njit(cache=True)
def pin_cops(a, b, y, nv, held, points, foot_rot, half, cop_row, weight):
    """Pin to the sole's boundary (rows made hard, weight ``weight``) each CoP of the solution
    y that left its sole less the margin; in place on A and b. True if any was pinned."""
    again = False
    for j in range(held.shape[0]):
        c0 = nv + 6 * j
        if y[c0 + 2] <= 1e-6:
            continue
        p = points[held[j]]
        cop = np.array([p[0] - y[c0 + 4] / y[c0 + 2], p[1] + y[c0 + 3] / y[c0 + 2]])
        clipped = _clip_cop(foot_rot[held[j]], half, p, cop)
        if abs(clipped[0] - cop[0]) > 1e-9 or abs(clipped[1] - cop[1]) > 1e-9:
            _cop_rows(a, b, cop_row[j], c0, clipped[0] - p[0], clipped[1] - p[1], weight)
            again = True
    return again


@numba.njit(cache=True)
def torques(mass_matrix, bias, qvel, damping, jc, y, dof, gear, low, high):
    """The motor commands from y = (q̈, λ): τ the joint rows of M q̈ + h − q_passive − J_cᵀ λ,
    over the gears (zeros if not finite), clipped to [low, high] (nu,).

    Returns:
        ctrl (nu,) clipped, saturated (nu,) (where the clip acted), q̈ (nv,).
    """
    nv, nu = qvel.shape[0], dof.shape[0]
    qacc = y[:nv].copy()
    mq = mass_matrix @ qacc
    jl = jc.T @ y[nv:]
    raw = np.empty(nu)
    for i in range(nu):  # only the joint rows of the generalised force
        d = dof[i]
        raw[i] = (mq[d] + bias[d] + damping[d] * qvel[d] - jl[d]) / gear[i]
    if not np.all(np.isfinite(raw)):
        raw[:] = 0.0  # never send non-finite torques
    ctrl = np.minimum(np.maximum(raw, low), high)
    return ctrl, ctrl != raw, qacc


@numba.njit(cache=True)
def _last_nonzero(a, i):
    """The column of row i's last nonzero (−1: none)."""
    last = a.shape[1] - 1
    while last >= 0 and a[i, last] == 0.0:
        last -= 1
    return last


@numba.njit(cache=True)
def _gram(a, b, g, r, start, stop):
    """g += A[start:stop]ᵀ A[start:stop] (upper triangle) and r += A[start:stop]ᵀ b[start:stop],
    each entry's products added in row order.

    Most rows have a few nonzeros, at the start (the q̈ columns) or in a short range: a row's
    zeros beyond its last nonzero add nothing and are skipped, the ones between are added as
    exact zeros (each entry's sum, in row order, is the same to the bit as over the nonzeros
    alone), so that the inner loop runs over contiguous columns and vectorises. The rows come
    six at a time where they can (the base's equations of motion, each foot's 6D task): each
    entry then takes its six products in one pass, in row order, instead of six loads and
    stores of it; a column zero in all six is skipped."""
    i = start  # the next row
    while i + 6 <= stop:
        last = -1
        for k in range(i, i + 6):
            last = max(last, _last_nonzero(a, k))
        a0, a1, a2, a3, a4, a5 = a[i], a[i + 1], a[i + 2], a[i + 3], a[i + 4], a[i + 5]
        b0, b1, b2, b3, b4, b5 = b[i], b[i + 1], b[i + 2], b[i + 3], b[i + 4], b[i + 5]
        for p in range(last + 1):
            v0, v1, v2, v3, v4, v5 = a0[p], a1[p], a2[p], a3[p], a4[p], a5[p]
            if v0 == 0.0 and v1 == 0.0 and v2 == 0.0 and v3 == 0.0 and v4 == 0.0 and v5 == 0.0:
                continue
            r[p] = r[p] + v0 * b0 + v1 * b1 + v2 * b2 + v3 * b3 + v4 * b4 + v5 * b5
            gp = g[p]
            for q in range(p, last + 1):
                gp[q] = (gp[q] + v0 * a0[q] + v1 * a1[q] + v2 * a2[q] + v3 * a3[q]
                         + v4 * a4[q] + v5 * a5[q])  # fmt: skip
        i += 6
    for k in range(i, stop):
        last = _last_nonzero(a, k)
        bk = b[k]
        for p in range(last + 1):
            v = a[k, p]
            if v != 0.0:
                r[p] += v * bk
                for q in range(p, last + 1):
                    g[p, q] += v * a[k, q]


@numba.njit(cache=True)
def _lu_solve(g, r):
    """Solve g y = r (n, n) in place by LU with partial pivoting (LAPACK's dgesv, unblocked);
    returns y (r). A zero pivot gives non-finite y (never raised: the torques check it)."""
    n = g.shape[0]
    for k in range(n):
        p = k
        best = abs(g[k, k])
        for i in range(k + 1, n):
            if abs(g[i, k]) > best:
                best = abs(g[i, k])
                p = i
        if p != k:
            for j in range(k, n):
                g[k, j], g[p, j] = g[p, j], g[k, j]
            r[k], r[p] = r[p], r[k]
        piv = g[k, k]
        for i in range(k + 1, n):
            f = g[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    g[i, j] -= f * g[k, j]
                r[i] -= f * r[k]
    for k in range(n - 1, -1, -1):
        s = r[k]
        for j in range(k + 1, n):
            s -= g[k, j] * r[j]
        r[k] = s / g[k, k]
    return r


@numba.njit(cache=True)
def _cholesky_rows(g, r, start, stop):
    """Rows start..stop − 1 of the Cholesky factor U (g = UᵀU, g's upper triangle read, U
    written over it) and of z (Uᵀ z = r, over r), the rows above them done already; False, g
    and r spoilt, if a pivot is not positive (g not numerically positive definite)."""
    n = g.shape[0]
    for k in range(start, stop):
        d = g[k, k]
        for m in range(k):
            d -= g[m, k] * g[m, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        g[k, k] = d
        for j in range(k + 1, n):
            v = g[k, j]
            for m in range(k):
                v -= g[m, k] * g[m, j]
            g[k, j] = v / d
    for k in range(start, stop):  # Uᵀ z = r
        v = r[k]
        for m in range(k):
            v -= g[m, k] * r[m]
        r[k] = v / g[k, k]
    return True


@numba.njit(cache=True)
def _back_substitute(g, r):
    """Solve U y = z in place (U over g's upper triangle, z in r); returns y (r)."""
    n = g.shape[0]
    for k in range(n - 1, -1, -1):
        v = r[k]
        for j in range(k + 1, n):
            v -= g[k, j] * r[j]
        r[k] = v / g[k, k]
    return r


@numba.njit(cache=True)
def _cholesky_solve(g, r):
    """Solve g y = r (n, n) in place by Cholesky, g's upper triangle read (g = UᵀU, U over
    it); returns False, g and r spoilt, if a pivot is not positive (g not numerically positive
    definite)."""
    if not _cholesky_rows(g, r, 0, g.shape[0]):
        return False
    _back_substitute(g, r)
    return True


@numba.njit(cache=True)
def _solve_gram(g0, r0, a, b, start, stop, ridge):
    """y of (G₀ + A[start:stop]ᵀ A[start:stop] + ridge I) y = r₀ + A[start:stop]ᵀ b[start:stop]
    (G₀ upper triangle only; g0 and r0 are left as they are).

    Cholesky, at half LU's cost; where rounding leaves the matrix not positive definite (its
    smallest eigenvalues are of the order of the ridge), LU with partial pivoting."""
    n = g0.shape[0]
    g = g0.copy()
    r = r0.copy()
    _gram(a, b, g, r, start, stop)
    for i in range(n):
        g[i, i] += ridge
    if _cholesky_solve(g, r):
        return r
    g = g0.copy()  # spoilt by the attempt: again, for LU (rare: no copy kept on every solve)
    r = r0.copy()
    _gram(a, b, g, r, start, stop)
    for i in range(n):
        g[i, i] += ridge
        for j in range(i):
            g[i, j] = g[j, i]
    return _lu_solve(g, r)


@numba.njit(cache=True)
def _solve_cops(u0, z0, shared, g0, r0, a, b, start, stop, k0, ridge):
    """y of :func:`_solve_gram` (g0, r0, a, b, start, stop, ridge), where rows start..stop of
    A are nonzero only in columns k0 and after, and b zero there: those rows leave the first
    k0 rows of the Cholesky factor and of z as they are, given in u0 and z0 (the rest of u0
    and z0: g0 and r0, the ridge on u0's diagonal up to k0) when ``shared`` (their
    factorisation went through). Only the factor's last rows are computed: the same floats as
    the whole factorisation."""
    n = g0.shape[0]
    if shared:
        g = u0.copy()
        r = z0.copy()
        _gram(a, b, g, r, start, stop)
        for i in range(k0, n):
            g[i, i] += ridge
        if _cholesky_rows(g, r, k0, n):
            return _back_substitute(g, r)
    return _solve_gram(g0, r0, a, b, start, stop, ridge)  # (Cholesky fails alike, then LU)


@numba.njit(cache=True)
def solve_normal(a, b, ridge):
    """y of the normal equations (AᵀA + ridge I) y = Aᵀb (A (m, n), b (m,))."""
    n = a.shape[1]
    g = np.zeros((n, n))
    r = np.zeros(n)
    return _solve_gram(g, r, a, b, 0, a.shape[0], ridge)


@numba.njit(cache=True)
def control(
    kin, bias, qvel, qpos, damping, base_dof, joint_index, joint_params, params, points,
    foot_rot, trunk_rot, held, swing, zmp, acc_des, swing_pos, swing_vel, swing_acc,
    swing_yaw, swing_pitch, heading, ground, pitch, zmp_command,
):  # fmt: skip
    """One tick of the biped's tracking: :func:`assemble`, the normal equations
    (AᵀA + 1e-9 I) y = Aᵀb, :func:`pin_cops` and, if it pinned any, the solve again, then
    :func:`torques`.

    Arguments as :func:`assemble`'s, with the arrays that are the same every tick packed (the
    dispatch of a compiled call costs per argument: 36 of them were some 4 µs a tick in the
    loop): kin (nv + 12 nfeet + 6, nv) stacks M, J, J̇ of the feet and the trunk's rotational
    J and J̇; joint_index (2, nu) the actuated joints' dof and qpos addresses; joint_params
    (4, nu) their posture q_nom, gears and ctrl range low, high (as :func:`torques`'); params
    the PARAM_FIELDS (the gains in GAIN_FIELDS order, mass, gravity, the CoP box's half sizes).
    The vertical ground force is fz = m max(c̈_des,z + g, 0.05 g) (never pulling, nor
    unloading the feet entirely); the ZMP the CoPs command (2,) goes into ``zmp_command`` (in
    place: a returned array costs its boxing, and nothing in the loop reads it).

    The rows other than the CoP rows are summed into AᵀA once, and the q̈ rows of its
    Cholesky factor computed once: the pinned CoPs change only the CoP rows.

    Returns:
        ctrl (nu,), saturated (nu,) and q̈ (nv,).
    """
    nv, nf = qvel.shape[0], points.shape[0]
    mass_matrix = kin[:nv]
    jac = kin[nv : nv + 6 * nf]
    jac_dot = kin[nv + 6 * nf : nv + 12 * nf]
    trunk_jr = kin[nv + 12 * nf : nv + 12 * nf + 3]
    trunk_jrd = kin[nv + 12 * nf + 3 : nv + 12 * nf + 6]
    dof, joint_qpos = joint_index[0], joint_index[1]
    q_nom, gear, low, high = joint_params[0], joint_params[1], joint_params[2], joint_params[3]
    ng = N_GAINS
    gains, mass, gravity, half = params[:ng], params[ng], params[ng + 1], params[ng + 2 : ng + 4]
    up, least = acc_des[2] + gravity, 0.05 * gravity
    fz = mass * (least if least > up else up)  # (Python's max(up, least), NaN kept)
    a, b, jc, cop_row, command = assemble(
        mass_matrix, bias, qvel, qpos, damping, base_dof, dof, joint_qpos, q_nom,
        jac, jac_dot, trunk_jr, trunk_jrd, points, foot_rot, trunk_rot, held, swing, half,
        zmp, acc_des, fz, swing_pos, swing_vel, swing_acc, swing_yaw, swing_pitch, heading,
        ground, pitch, mass, gravity, gains,
    )  # fmt: skip
    n = a.shape[1]
    c0, c1 = cop_row[0], cop_row[0] + 2 * held.shape[0]  # the CoP rows, one block
    g0 = np.zeros((n, n))
    r0 = np.zeros(n)
    _gram(a, b, g0, r0, 0, c0)
    _gram(a, b, g0, r0, c1, a.shape[0])
    # the CoP rows (nonzero only in wrench columns, b = 0 there) change neither the q̈ rows of
    # the Cholesky factor nor their z: those rows (most of the factorisation's work, n³/6
    # with n − nv = 6 nh rows left) are computed once for both solves
    u0 = g0.copy()
    z0 = r0.copy()
    for i in range(nv):
        u0[i, i] += RIDGE
    shared = _cholesky_rows(u0, z0, 0, nv)
    y = _solve_cops(u0, z0, shared, g0, r0, a, b, c0, c1, nv, RIDGE)
    if pin_cops(a, b, y, nv, held, points, foot_rot, half, cop_row, gains[0] / mass):
        y = _solve_cops(u0, z0, shared, g0, r0, a, b, c0, c1, nv, RIDGE)
    ctrl, saturated, qacc = torques(mass_matrix, bias, qvel, damping, jc, y, dof, gear, low, high)
    zmp_command[0], zmp_command[1] = command[0], command[1]
    return ctrl, saturated, qacc


# order of the gains vector handed to assemble_point_feet (QuadrupedGains' fields)
POINT_FOOT_GAIN_FIELDS = (
    "w_hard", "w_force", "w_force_xy", "w_cop", "w_tangent", "w_force_reg", "w_swing",
    "w_trunk", "w_posture", "swing_omega", "trunk_omega", "posture_omega", "stance_damping",
)  # fmt: skip


@numba.njit(cache=True)
def assemble_point_feet(
    mass_matrix, bias, damping, qvel, qpos, base_dof, dof, joint_qpos, q_nom, jac, jac_dot,
    trunk_jr, trunk_jrd, points, held, free, descend, swing_pos, swing_vel, swing_acc, zmp,
    acc_des, fz, ang, ground, mass, gravity, gains,
):  # fmt: skip
    """The quadruped's (:class:`zmpwalk.quadruped.QuadrupedController`, point feet) weighted
    least-squares problem min ‖A y − b‖² in y = (q̈, f), the rows in the order of the module
    docstring of :mod:`zmpwalk.quadruped` (compiled: some hundred small blocks, whose numpy
    per-call overhead was the controller's cost).

    jac, jac_dot: (3 nfeet, nv) at the contact points; held (nh,), free (nfree,) feet, descend
    (nfree,) whether a free foot is a planned stance foot still descending (else it swings to
    swing_pos/vel/acc (nfree, 3)); zmp (2,) the reference projected onto the support; ang (3,)
    the trunk's rotation error. Returns A, b and J_c (3 nh, nv) of the held feet.
    """
    w_hard, w_force, w_force_xy, w_cop, w_tangent = gains[0], gains[1], gains[2], gains[3], gains[4]
    w_reg, w_swing, w_trunk, w_posture = gains[5], gains[6], gains[7], gains[8]
    ws, wt, wp, kd = gains[9], gains[10], gains[11], gains[12]
    nv, nh, nf, nu = qvel.shape[0], held.shape[0], free.shape[0], dof.shape[0]
    n = nv + 3 * nh
    rows = 6 + 3 * nh + 2 + 3 + 2 * nh + 3 * nh + 3 * nf + 3 + nu
    a = np.zeros((rows, n))
    b = np.zeros(rows)
    jc = np.empty((3 * nh, nv))
    for j in range(nh):
        jc[3 * j : 3 * j + 3] = jac[3 * held[j] : 3 * held[j] + 3]
    r = 0
    # floating base: M_b q̈ − J_c,bᵀ f = −(h_b − passive_b)
    for i in range(6):
        d = base_dof + i
        a[r + i, :nv] = w_hard * mass_matrix[d]
        for c in range(3 * nh):
            a[r + i, nv + c] = -w_hard * jc[c, d]
        b[r + i] = -w_hard * (bias[d] + damping[d] * qvel[d])
    r += 6
    # stance contact points still: J_c q̈ = −J̇_c q̇ − k J_c q̇
    for j in range(nh):
        k = held[j]
        for i in range(3):
            row = jac[3 * k + i]
            a[r, :nv] = w_hard * row
            b[r] = w_hard * (-(jac_dot[3 * k + i] @ qvel) - kd * (row @ qvel))
            r += 1
    # Σ f_z,j (p_j − zmp) = 0
    w = w_cop / (mass * gravity)
    for j in range(nh):
        a[r, nv + 3 * j + 2] = w * (points[held[j], 0] - zmp[0])
        a[r + 1, nv + 3 * j + 2] = w * (points[held[j], 1] - zmp[1])
    r += 2
    # the ground force: m c̈_des horizontally (soft), fz vertically
    for i in range(3):
        w = (w_force_xy if i < 2 else w_force) / mass
        for j in range(nh):
            a[r + i, nv + 3 * j + i] = w
        b[r + i] = w * (mass * acc_des[i] if i < 2 else fz)
    r += 3
    # each foot's horizontal force its share: f_xy,j − (F_xy / F_z) f_z,j = 0
    w = w_tangent / mass
    for j in range(nh):
        c0 = nv + 3 * j
        for i in range(2):
            a[r, c0 + i] = w
            a[r, c0 + 2] = -w * (mass * acc_des[i] / fz)
            r += 1
    # small forces
    for c in range(3 * nh):
        a[r + c, nv + c] = w_reg
    r += 3 * nh
    # swing feet on their paths; planned stance feet not landed yet: descend
    for f in range(nf):
        k = free[f]
        for i in range(3):
            row = jac[3 * k + i]
            v = row @ qvel
            if descend[f]:
                target = -2 * ws * v
                if i == 2:
                    target += ws * ws * (ground - 0.01 - points[k, 2])
            else:
                target = (swing_acc[f, i] + ws * ws * (swing_pos[f, i] - points[k, i])
                          + 2 * ws * (swing_vel[f, i] - v))  # fmt: skip
            a[r, :nv] = w_swing * row
            b[r] = w_swing * (target - jac_dot[3 * k + i] @ qvel)
            r += 1
    # trunk level with the gait's heading
    for i in range(3):
        a[r, :nv] = w_trunk * trunk_jr[i]
        omega = trunk_jr[i] @ qvel
        b[r] = w_trunk * (-wt * wt * ang[i] - 2 * wt * omega - trunk_jrd[i] @ qvel)
        r += 1
    # joint posture (light)
    for i in range(nu):
        a[r + i, dof[i]] = w_posture
        b[r + i] = w_posture * (wp * wp * (q_nom[i] - qpos[joint_qpos[i]]) - 2 * wp * qvel[dof[i]])
    return a, b, jc


@numba.njit(cache=True)
def _onto_segment(px, py, ax, ay, bx, by):
    """The point of the segment from a to b closest to p, as (x, y)."""
    dx, dy = bx - ax, by - ay
    s = min(max(((px - ax) * dx + (py - ay) * dy) / max(dx * dx + dy * dy, 1e-12), 0.0), 1.0)
    return ax + s * dx, ay + s * dy


@numba.njit(cache=True)
def project_into_support(point, support):
    """(2,) the point of the support's convex hull closest to ``point`` (2,) (the point itself
    when inside or on it); support (M, 2): the stance feet's points, M ≥ 1.

    Inside: in one of the triangles the feet span (Carathéodory: the hull of M points is the
    union of their triangles), area above 1e-18 m² (collinear feet span none); else the
    closest point of the segments between any two feet (the hull's edges are among them, and
    every segment lies in the hull).
    """
    m = support.shape[0]
    px, py = point[0], point[1]
    out = np.empty(2)
    if m == 1:
        out[0], out[1] = support[0, 0], support[0, 1]
        return out
    for i in range(m):
        for j in range(i + 1, m):
            for k in range(j + 1, m):
                ax, ay = support[i, 0], support[i, 1]
                bx, by = support[j, 0], support[j, 1]
                cx, cy = support[k, 0], support[k, 1]
                area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
                if abs(area) <= 1e-18:
                    continue
                d1 = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
                d2 = (cx - bx) * (py - by) - (cy - by) * (px - bx)
                d3 = (ax - cx) * (py - cy) - (ay - cy) * (px - cx)
                if (d1 >= 0.0 and d2 >= 0.0 and d3 >= 0.0) or (
                    d1 <= 0.0 and d2 <= 0.0 and d3 <= 0.0
                ):
                    out[0], out[1] = px, py
                    return out
    best = math.inf
    for i in range(m):
        for j in range(i + 1, m):
            qx, qy = _onto_segment(px, py, support[i, 0], support[i, 1], support[j, 0],
                                   support[j, 1])  # fmt: skip
            d = (qx - px) * (qx - px) + (qy - py) * (qy - py)
            if d < best:
                best = d
                out[0], out[1] = qx, qy
    return out


@numba.njit(cache=True)
def control_point_feet(
    mass_matrix, bias, damping, qvel, qpos, base_dof, dof, joint_qpos, q_nom, jac, jac_dot,
    trunk_jr, trunk_jrd, points, held, free, descend, swing, zmp_ref, acc_des, fz, trunk_rot,
    heading, ground, mass, gravity, gains, gear, low, high, ctrl, saturated, qacc,
):  # fmt: skip
    """One tick of the quadruped's tracking: the reference ZMP zmp_ref (2,) projected into
    the held feet's support (:func:`project_into_support`), the trunk's rotation error from
    R_z(heading) (trunk_rot (9,), row-major), :func:`assemble_point_feet` (swing (nfree, 9):
    each path's position, velocity and acceleration), the normal equations
    (AᵀA + RIDGE I) y = Aᵀb (:func:`solve_normal`) and the torques; one compiled call, where
    numpy's solve, the support's hull and MuJoCo's rotation helpers cost more than the
    problem. The torques into ctrl, saturated (nu,) and q̈ into qacc (nv,), arrays the
    caller made for the tick (numba's boxing of three returned arrays cost more than making
    them: each calls back into Python).

    Here, not in :mod:`zmpwalk.quadruped`, because numba's cache of a function follows only
    its own file: a kernel there calling these would keep a stale copy of them.
    """
    support = np.empty((held.shape[0], 2))
    for j in range(held.shape[0]):
        support[j, 0], support[j, 1] = points[held[j], 0], points[held[j], 1]
    zmp = project_into_support(zmp_ref, support)
    ang = rot_error(trunk_rot, heading)
    a, b, jc = assemble_point_feet(
        mass_matrix, bias, damping, qvel, qpos, base_dof, dof, joint_qpos, q_nom, jac, jac_dot,
        trunk_jr, trunk_jrd, points, held, free, descend, swing[:, :3], swing[:, 3:6],
        swing[:, 6:], zmp,
        acc_des, fz, ang, ground, mass, gravity, gains,
    )  # fmt: skip
    y = solve_normal(a, b, RIDGE)
    out_ctrl, out_saturated, out_qacc = torques(mass_matrix, bias, qvel, damping, jc, y, dof,
                                                gear, low, high)  # fmt: skip
    ctrl[:] = out_ctrl
    saturated[:] = out_saturated
    qacc[:] = out_qacc


@numba.njit(cache=True)
def interp_sum(t, tau, weights, xp, fp):
    """(2,) Σ_k weights[k] p(t + tau[k]) of the piecewise-linear table p: times xp (K,),
    increasing, values fp (K, 2); tau (n,) increasing. Each p(·) is np.interp's, to the bit
    (:func:`~zmpwalk._planner_kernels.interp_at`), its knot searched forward from the last
    one (:func:`~zmpwalk._planner_kernels.knot_index`: the tables span the whole walk); one
    call instead of one np.interp per column, whose per-call cost would be most of the tick's
    footstep-adjustment test. Each search starts at the last knot plus the last step when
    that does not pass x (the footstep test's nodes are evenly spaced on a nearly even
    table): half the probes. The columns' views are made once and the sums kept in locals
    (the same additions in the same order): half the time of a view and an array element
    updated per term."""
    fx, fy = fp[:, 0], fp[:, 1]
    n = xp.shape[0]
    j = step = 0
    sx = sy = 0.0
    for k in range(tau.shape[0]):
        x = t + tau[k]
        g = j + step
        i = knot_index(x, xp, g if 0 <= g < n and xp[g] <= x else j)
        step, j = i - j, i
        w = weights[k]
        sx += w * interp_at(x, xp, fx, j)
        sy += w * interp_at(x, xp, fy, j)
    out = np.empty(2)
    out[0], out[1] = sx, sy
    return out


@numba.njit(cache=True)
def step_residual(t, remaining, yaw, com, com_vel, omega, share_x, share_y, tau, weights, xp, fp):
    """(rx, ry) [m]: what of the capture point's error at touchdown the stance sole's ZMP
    cannot take back, in the stance foot's frame (heading yaw) (:class:`~zmpwalk.walking.
    StepAdjustment`).

    The error e = c + ċ/ω − ξ_ref (com, com_vel (3,), ξ_ref = Σ_k weights[k] p(t + tau[k]) of
    the ZMP plan's table xp (K,), fp (K, 2), as :func:`interp_sum`) grows by g = e^{ω T} over
    the ``remaining`` T [s]; the ZMP offset held at share_x, share_y [m] takes off
    share (g − 1) of each axis. Compiled with the integral: most single-support ticks end at
    this test, whose float arithmetic in Python cost as much as the integral.
    """
    ref = interp_sum(t, tau, weights, xp, fp)
    ex = com[0] + com_vel[0] / omega - ref[0]  # the error, world
    ey = com[1] + com_vel[1] / omega - ref[1]
    c, s = math.cos(yaw), math.sin(yaw)
    grow = math.exp(omega * remaining)
    tx, ty = (c * ex + s * ey) * grow, (-s * ex + c * ey) * grow
    rx = math.copysign(max(abs(tx) - share_x * (grow - 1.0), 0.0), tx)
    ry = math.copysign(max(abs(ty) - share_y * (grow - 1.0), 0.0), ty)
    return rx, ry
