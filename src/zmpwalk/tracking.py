"""Tracking layer: a computed-torque posture controller for a robot standing on its feet.

The controller holds a standing posture or sways the CoM sideways on all feet (seed Fig. 10's
nonlinear layer, before the RHC planner provides references). It has two parts:

1. **Posture reference** q_ref(s), a one-parameter family of whole-body postures, s the lateral
   CoM offset [m]. Each member solves the square inverse-kinematics problem (18 equations for
   nv = 18): every foot keeps its stance pose (6D for a sole, 3D for a point foot), the trunk
   keeps its orientation, the CoM is at c0 + (0, s, 0). The family is computed once, by
   Gauss-Newton on a grid of s, and interpolated by cubic splines, so q̇_ref = q'(s) ṡ and
   q̈_ref = q''(s) ṡ² + q'(s) s̈ are exact derivatives of a smooth reference.
2. **Computed torque with the feet held**, τ = τ_ff + Kp (q_ref − q) + Kd (q̇_ref − q̇):
   the feedforward τ_ff is the floating-base inverse dynamics of the reference motion with the
   feet that touch the ground held: joint accelerations q̈_ref, the base acceleration that keeps
   those feet still (J_c q̈ + J̇_c q̇ = 0, least squares), then M q̈ + h − q_passive = Sᵀτ + J_cᵀλ,
   whose 6 base rows fix the foot wrenches λ (weighted minimum norm: foot moments cost more
   than forces, which centres each foot's CoP) and whose joint rows give τ_ff (gravity
   compensation included), plus joint accelerations that damp the base's velocity error over
   the held feet. With no foot on the ground the free-floating inverse dynamics is used. The
   PD gains are per joint (:class:`PostureGains`). Torques are clipped to the motors'
   ctrlrange and saturations are counted.

The controller reads only qpos and qvel of the plant; its dynamics come from its own model
(the nominal one when the plant carries errors the controller must not know).

Sway: s(t) = A sin(2π (t − t0) / T) for t ≥ t0 (start_delay), 0 before, its amplitude ramped
in smoothly over the first period (see :class:`SwayProfile`); the ZMP reference is
the linear-inverted-pendulum ZMP of the CoM reference, p = c − (z_c / g) c̈ (flat ground).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from zmpwalk.errors import ModelError
from zmpwalk.robot import FootKind, Robot

__all__ = [
    "PostureController",
    "PostureGains",
    "PostureReference",
    "SwayProfile",
    "TrackingOutput",
    "solve_stance_ik",
]


@dataclass(frozen=True)
class PostureGains:
    """Joint PD gains of the posture controller, set per joint from two inertias.

    Joint j sees a large inertia I_c when its foot is held (it moves the trunk: Tᵀ M T of the
    stance with all feet fixed) and a small one I_o when its foot rocks on an edge or is in the
    air (the diagonal of the floating-base M, armature included). Gains sized on I_c alone
    make the ankle loop of a foot on its edge ~√(I_c/I_o) ≈ 50× faster than meant, which the
    500 Hz loop cannot follow (found by perturbing single joints by 1 mrad). So
    Kp = min(ω² I_c, ω_max² I_o) and Kd = min(2ζω I_c, κ I_o / control_period).

    Attributes:
        omega: ω [rad/s], the posture-tracking bandwidth. Default 30 (the ankles, bounded by
            ω_max, end up near 7 rad/s for the trunk's sway over the feet); the reference's
            accelerations are fed forward, so the feedback only corrects errors.
        damping_ratio: ζ, default 1.
        omega_max: ω_max [rad/s], bound on the bandwidth of a free (unheld) link. Default 150,
            about a quarter of the 2 ms loop's Nyquist rate (1571 rad/s) with its delay.
        damping_limit: κ, bound on the explicit damping per control period (stable below ~1).
        base_damping: d [1/s], damping of the floating base's velocity error through the
            held-feet inverse dynamics (feedforward side, so it acts with the whole body's
            inertia). The bounded ankle gains leave the trunk's sway over the feet lightly
            damped (ζ ≈ 0.05); d = 5 damps it within ~0.5 s. d = 10 excites contact chatter
            for some perturbed starts (biped, seed 1).
        moment_weight: Cost of a foot moment relative to a foot force in the feedforward's
            wrench distribution [1/m²]; default 1/0.02² keeps each foot's CoP near its centre.
    """

    omega: float = 30.0
    damping_ratio: float = 1.0
    omega_max: float = 150.0
    damping_limit: float = 0.5
    base_damping: float = 5.0
    moment_weight: float = 1.0 / 0.02**2


@dataclass(frozen=True)
class SwayProfile:
    """Lateral CoM offset s(t) = e(τ) A sin(2π τ / T), τ = t − t0 after t0, zero before.

    The envelope e ramps from 0 to 1 over the first period with the quintic smoothstep
    e = 10x³ − 15x⁴ + 6x⁵ (x = τ / T): the plain A sin(2πτ/T) would start with a velocity jump
    of 2πA/T (0.16 m/s for the defaults), which no controller on feet can follow. From the
    second period on, s is exactly A sin(2π τ / T).

    Attributes:
        amplitude: A [m] (0: stand still).
        period: T [s].
        start_delay: t0 [s].
    """

    amplitude: float = 0.0
    period: float = 2.0
    start_delay: float = 0.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        """s [m], ṡ [m/s], s̈ [m/s²] at time t [s]."""
        if self.amplitude == 0.0 or t <= self.start_delay:
            return 0.0, 0.0, 0.0
        tau = t - self.start_delay
        w = 2.0 * np.pi / self.period
        a = self.amplitude
        y, yd, ydd = a * np.sin(w * tau), a * w * np.cos(w * tau), -a * w * w * np.sin(w * tau)
        x = tau / self.period
        if x >= 1.0:
            return y, yd, ydd
        e = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
        ed = 30.0 * x * x * (1.0 - x) ** 2 / self.period
        edd = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / self.period**2
        return e * y, ed * y + e * yd, edd * y + 2.0 * ed * yd + e * ydd


# made every tick: slots, not frozen (a frozen dataclass's __init__ sets each field through
# object.__setattr__, ~0.8 us more a construction); treat it as read-only
@dataclass(slots=True)
class PostureReference:
    """References at one instant.

    Attributes:
        qpos: (nq,) posture. qvel, qacc: (nv,) its rates.
        com: (3,) [m] CoM reference. zmp: (2,) [m] ZMP reference (LIPM of the CoM reference).
    """

    qpos: NDArray[np.float64]
    qvel: NDArray[np.float64]
    qacc: NDArray[np.float64]
    com: NDArray[np.float64]
    zmp: NDArray[np.float64]


# made every tick: slots, not frozen (a frozen dataclass's __init__ sets each field through
# object.__setattr__, ~0.8 us more a construction); treat it as read-only
@dataclass(slots=True)
class TrackingOutput:
    """One control update: the commanded (saturated) ctrl and what went into it.

    Attributes:
        ctrl: (nu,) motor commands after clipping to ctrlrange.
        saturated: (nu,) which motors were clipped.
        reference: The references of this instant.
    """

    ctrl: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    reference: PostureReference


def _stance_residual_and_jacobian(
    robot: Robot,
    data: mujoco.MjData,
    foot_targets: list[tuple[NDArray, NDArray]],
    trunk_rot: NDArray,
    com_target: NDArray,
) -> tuple[NDArray, NDArray]:
    """Residual r (18,) and its Jacobian (18, nv) of the stance IK at data's qpos."""
    model = robot.model
    idx = robot.index
    nv = model.nv
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    rows_r: list[NDArray] = []
    rows_j: list[NDArray] = []
    jacp = np.zeros((3, nv))
    jacr = np.zeros((3, nv))
    for k, (pos, rot) in enumerate(foot_targets):
        g = idx.contact_geoms[k]
        point = robot.foot_pose(data, k).position
        mujoco.mj_jac(model, data, jacp, jacr, point, int(model.geom_bodyid[g]))
        rows_r.append(point - pos)
        rows_j.append(jacp.copy())
        if idx.foot_kind is FootKind.SOLE:
            # the sole's frame (the box geom's), not the foot body's: published models often
            # orient a foot body's axes unlike its sole's
            rows_r.append(_rot_error(data.geom_xmat[g].reshape(3, 3), rot))
            rows_j.append(jacr.copy())
    mujoco.mj_jacBody(model, data, None, jacr, idx.trunk_body)
    rows_r.append(_rot_error(data.xmat[idx.trunk_body].reshape(3, 3), trunk_rot))
    rows_j.append(jacr.copy())
    jc = np.zeros((3, nv))
    mujoco.mj_jacSubtreeCom(model, data, jc, idx.base_body)
    rows_r.append(robot.com_position(data) - com_target)
    rows_j.append(jc)
    return np.concatenate(rows_r), np.vstack(rows_j)


def _align(a: NDArray, b: NDArray) -> NDArray:
    """(3, 3) the smallest rotation that turns unit vector ``a`` into unit vector ``b``."""
    v = np.cross(a, b)
    c = float(a @ b)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3)  # aligned already (antiparallel never happens for an upright robot)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def _rot_error(rot: NDArray, target: NDArray) -> NDArray:
    """World-frame rotation vector from ``target`` to ``rot`` (small-angle log map)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (rot @ target.T).reshape(9))
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


def solve_stance_ik(
    robot: Robot,
    qpos_init: NDArray,
    foot_targets: list[tuple[NDArray, NDArray]],
    trunk_rot: NDArray,
    com_target: NDArray,
    *,
    tol: float = 1e-10,
    max_iter: int = 50,
) -> NDArray[np.float64]:
    """Posture with the feet at their targets, the trunk at ``trunk_rot`` and the CoM at target.

    Gauss-Newton with least-squares steps integrated on the configuration manifold
    (``mj_integratePos``, so the base quaternion stays a unit quaternion).

    Raises:
        ModelError: No posture meets the targets (e.g. out of the legs' reach).
    """
    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_init
    for _ in range(max_iter):
        r, jac = _stance_residual_and_jacobian(robot, data, foot_targets, trunk_rot, com_target)
        if np.linalg.norm(r) < tol:
            return data.qpos.copy()
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        mujoco.mj_integratePos(model, data.qpos, step, 1.0)
    raise ModelError(
        f"{robot.source}: stance inverse kinematics did not converge (residual "
        f"{np.linalg.norm(r):.2e}): the CoM target may be out of the legs' reach"
    )


class PostureController:
    """Computed-torque posture controller: stand, or sway the CoM on all feet.

    Args:
        robot: The controller's robot model: the simulated one, or the nominal model the
            controller believes in (same structure, plant-only errors left out).
        stance_qpos: (nq,) the standing posture the feet and trunk targets are taken from
            (e.g. the ``stand`` keyframe placed on the ground).
        sway: Lateral CoM sway profile (amplitude 0 holds the stance).
        gains: PD gains.
        control_period: Period of :meth:`update` calls [s] (bounds the damping gains).
    """

    def __init__(
        self,
        robot: Robot,
        stance_qpos: NDArray,
        sway: SwayProfile = SwayProfile(),
        gains: PostureGains = PostureGains(),
        control_period: float = 0.002,
    ):
        self.robot = robot
        self.sway = sway
        self.gains = gains
        model = robot.model
        self._data = mujoco.MjData(model)  # private scratch data for kinematics
        data = self._data
        data.qpos[:] = stance_qpos
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        idx = robot.index
        # The stance targets are where the feet are, put flat on the ground: soles parallel to
        # the floor, contact points on it; the trunk upright. A reference that disagrees with
        # the feet's real placement (e.g. after a perturbed start) would make the legs push
        # against each other through the ground: feet slide, soles tip.
        floor = idx.floor_geom
        up = data.geom_xmat[floor].reshape(3, 3)[:, 2].copy()
        p0 = data.geom_xpos[floor].copy()
        self._foot_targets = []
        for k in range(idx.nfeet):
            pose = robot.foot_pose(data, k)
            rot = data.geom_xmat[idx.contact_geoms[k]].reshape(3, 3)  # the sole's frame
            sole_z = rot[:, 2]
            position = pose.position - up * float(up @ (pose.position - p0))
            target_rot = _align(sole_z, up) @ rot if idx.foot_kind is FootKind.SOLE else rot
            self._foot_targets.append((position, target_rot.copy()))
        trunk = data.xmat[idx.trunk_body].reshape(3, 3)
        self._trunk_rot = _align(trunk[:, 2], np.array([0.0, 0.0, 1.0])) @ trunk
        self.com0 = robot.com_position(data)
        ground_z = np.mean([p for p, _ in self._foot_targets], axis=0)[2]
        self.com_height = float(self.com0[2] - ground_z)
        self.gravity = float(np.linalg.norm(model.opt.gravity))
        self._q_stance = solve_stance_ik(
            robot, stance_qpos, self._foot_targets, self._trunk_rot, self.com0
        )
        self._spline = None
        if sway.amplitude != 0.0:
            self._spline = self._posture_family(1.25 * abs(sway.amplitude))
        self._scratch = (np.zeros((3, model.nv)), np.zeros((3, model.nv)))
        self._inertia, self._inertia_open = self._stance_inertia()
        self._kp, self._kd = self._torque_gains(control_period)
        self._low = idx.ctrl_low
        self._high = idx.ctrl_high

    def _stance_inertia(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(nu,) held-feet joint inertia I_c and (nu,) free inertia I_o at the stance [kg·m²].

        With the feet fixed, q̇ = T q̇_j (T: joint rates to all rates through J_c q̇ = 0), and the
        joint-space inertia is Tᵀ M T. Its diagonal scales the PD gains per joint, so each joint
        gets the same closed-loop frequency ω whether it moves a foot or the whole trunk.
        """
        model = self.robot.model
        idx = self.robot.index
        data = self._data
        data.qpos[:] = self._q_stance
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        jc, _ = self._contact_jacobian(data, list(range(idx.nfeet)))
        base = np.arange(idx.base_dof, idx.base_dof + 6)
        dof = idx.actuator_dof
        t = np.zeros((model.nv, len(dof)))
        t[dof, np.arange(len(dof))] = 1.0
        t[base] = -np.linalg.lstsq(jc[:, base], jc[:, dof], rcond=None)[0]
        mass = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, mass)
        return np.diag(t.T @ mass @ t).copy(), np.diag(mass)[dof].copy()

    def _torque_gains(self, period: float) -> tuple[NDArray, NDArray]:
        """Kp [N·m/rad] and Kd [N·m·s/rad] per joint (see :class:`PostureGains`)."""
        g = self.gains
        kp = np.minimum(g.omega**2 * self._inertia, g.omega_max**2 * self._inertia_open)
        kd = np.minimum(
            2.0 * g.damping_ratio * g.omega * self._inertia,
            g.damping_limit * self._inertia_open / period,
        )
        return kp, kd

    @property
    def stance_qpos(self) -> NDArray[np.float64]:
        """(nq,) the stance posture: feet flat where they were given, trunk upright."""
        return self._q_stance.copy()

    @property
    def foot_positions(self) -> NDArray[np.float64]:
        """(nfeet, 3) [m] the stance's foot contact points (held by the controller)."""
        return np.array([p for p, _ in self._foot_targets])

    def _posture_family(self, s_max: float) -> CubicSpline:
        """Cubic spline of the posture's tangent coordinates over s ∈ [−s_max, s_max]."""
        model = self.robot.model
        grid = np.linspace(-s_max, s_max, 41)
        mid = len(grid) // 2
        coords = np.zeros((len(grid), model.nv))
        for direction in (range(mid, len(grid)), range(mid, -1, -1)):
            q = self._q_stance.copy()
            for i in direction:
                target = self.com0 + np.array([0.0, grid[i], 0.0])
                q = solve_stance_ik(self.robot, q, self._foot_targets, self._trunk_rot, target)
                dq = np.zeros(model.nv)
                mujoco.mj_differentiatePos(model, dq, 1.0, self._q_stance, q)
                coords[i] = dq
        return CubicSpline(grid, coords, axis=0)

    def reference(self, t: float) -> PostureReference:
        """Posture, CoM and ZMP references at time t [s]."""
        model = self.robot.model
        s, sd, sdd = self.sway(t)
        qpos = self._q_stance.copy()
        qvel = np.zeros(model.nv)
        qacc = np.zeros(model.nv)
        if self._spline is not None:
            dq = self._spline(s)
            d1 = self._spline(s, 1)
            d2 = self._spline(s, 2)
            mujoco.mj_integratePos(model, qpos, dq, 1.0)
            # the base coordinates of the tangent chart are not exactly the free joint's
            # velocity coordinates away from the chart origin; the joints' are, and the
            # controller only tracks joints (the base follows the feet constraint)
            qvel = d1 * sd
            qacc = d2 * sd * sd + d1 * sdd
        com = self.com0 + np.array([0.0, s, 0.0])
        com_acc = np.array([0.0, sdd])
        zmp = com[:2] - self.com_height / self.gravity * com_acc
        return PostureReference(qpos=qpos, qvel=qvel, qacc=qacc, com=com, zmp=zmp)

    def update(self, state: mujoco.MjData, t: float) -> TrackingOutput:
        """Motor commands at time t for the measured state.

        Only ``state.qpos`` and ``state.qvel`` are read (the sensed joint and base state). The
        dynamics (mass matrix, bias forces, Jacobians, which feet touch the ground) are the
        controller's own, computed on its model: when the plant has errors the controller does
        not know (``robot_variation.mass_scale``, ``com_offset``, ``friction``), its model is
        the nominal one.
        """
        model = self.robot.model
        idx = self.robot.index
        data = self._data
        data.qpos[:] = state.qpos
        data.qvel[:] = state.qvel
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        ref = self.reference(t)
        nv = model.nv
        g = self.gains
        dof = idx.actuator_dof
        qpos_err = ref.qpos[idx.actuator_qpos] - data.qpos[idx.actuator_qpos]
        qvel_err = ref.qvel[dof] - data.qvel[dof]
        feedback = self._kp * qpos_err + self._kd * qvel_err  # (nu,) [N·m]
        qacc = np.zeros(nv)
        qacc[dof] = ref.qacc[dof]  # the feedforward follows the reference's accelerations
        held = self._feet_on_ground(data)
        # passive forces along the reference velocity only: the joint damping then acts
        # (implicitly, stably) on the velocity error instead of being cancelled
        passive = -model.dof_damping * ref.qvel
        base = np.arange(idx.base_dof, idx.base_dof + 6)
        mass = np.zeros((nv, nv))
        mujoco.mj_fullM(model, data, mass)
        if not held:
            # no foot on the ground: free-floating inverse dynamics, the base rows with λ = 0
            # give the base acceleration the joint accelerations imply
            rest = mass[np.ix_(base, dof)] @ qacc[dof] + data.qfrc_bias[base]
            rest = rest - passive[base]
            qacc[base] = np.linalg.solve(mass[np.ix_(base, base)], -rest)
            gen = mass @ qacc + data.qfrc_bias - passive
            tau = gen[dof]
        else:
            jc, jdv = self._contact_jacobian(data, held)  # (nc, nv), (nc,)
            if g.base_damping > 0.0:
                # damp the base's motion over the held feet: the joint accelerations that give
                # the base −d (v_base − v_ref) with the feet still, through the inverse dynamics
                extra = -g.base_damping * (data.qvel[base] - ref.qvel[base])
                qacc[dof] += np.linalg.lstsq(jc[:, dof], -jc[:, base] @ extra, rcond=None)[0]
            rhs = -(jdv + jc[:, dof] @ qacc[dof])
            qacc[base] = np.linalg.lstsq(jc[:, base], rhs, rcond=None)[0]
            gen = mass @ qacc + data.qfrc_bias - passive  # (nv,) = Sᵀτ + J_cᵀλ
            # foot wrenches from the base rows: min λᵀWλ s.t. J_c,baseᵀ λ = gen_base
            w_inv = np.ones(jc.shape[0])
            if idx.foot_kind is FootKind.SOLE:
                per_foot = np.r_[np.ones(3), np.full(3, 1.0 / g.moment_weight)]
                w_inv = np.tile(per_foot, len(held))
            a = jc[:, base].T  # (6, nc)
            aw = a * w_inv
            lam = aw.T @ np.linalg.lstsq(aw @ a.T, gen[base], rcond=None)[0]
            tau = gen[dof] - jc[:, dof].T @ lam
        ctrl = (tau + feedback) / idx.actuator_gear
        clipped = np.clip(ctrl, self._low, self._high)
        return TrackingOutput(ctrl=clipped, saturated=clipped != ctrl, reference=ref)

    def _feet_on_ground(self, data: mujoco.MjData) -> list[int]:
        """Feet with at least one ground contact in ``data.contact`` (geometric contact)."""
        idx = self.robot.index
        model = self.robot.model
        ground = set(idx.ground_geoms)
        count = np.zeros(idx.nfeet, dtype=int)
        for i in range(data.ncon):
            g0, g1 = (int(x) for x in data.contact[i].geom)
            other = g1 if g0 in ground else g0 if g1 in ground else -1
            if other >= 0:
                k = idx.foot_of_body[model.geom_bodyid[other]]
                if k >= 0:
                    count[k] += 1
        return [int(k) for k in np.flatnonzero(count)]

    def _contact_jacobian(self, data: mujoco.MjData, feet: list[int]) -> tuple[NDArray, NDArray]:
        """Jacobian (nc, nv) of the held feet's contact frames and J̇q̇ (nc,)."""
        model = self.robot.model
        idx = self.robot.index
        nv = model.nv
        jacp, jacr = self._scratch
        jpd = np.zeros((3, nv))
        jrd = np.zeros((3, nv))
        rows = []
        bias = []
        for k in feet:
            point = self.robot.foot_pose(data, k).position
            body = idx.foot_bodies[k]
            mujoco.mj_jac(model, data, jacp, jacr, point, body)
            mujoco.mj_jacDot(model, data, jpd, jrd, point, body)
            rows.append(jacp.copy())
            bias.append(jpd @ data.qvel)
            if idx.foot_kind is FootKind.SOLE:
                rows.append(jacr.copy())
                bias.append(jrd @ data.qvel)
        return np.vstack(rows), np.concatenate(bias)
