"""Biped walking controller: the planner every tick, then floating-base computed torque.

The seed's Fig. 10: the RHC plans the CoG and the ZMP (upper block, :mod:`zmpwalk.planner`),
a nonlinear control part turns them into joint torques (lower block, this module). Each tick:

1. The measured CoM position and velocity go to the planner, which returns the CoM
   acceleration to realise now and the ZMP reference it implies (the RHC re-plans from the
   measured state; the preview baseline runs its pattern and asks for CoM feedback).
2. Contact phase from the gait schedule: the stance foot (single support) or both feet (double
   support). A foot planned to land is held once it touches the ground; until then it keeps
   descending. A swing foot follows a minimum-jerk path from where it lifted off to its planned
   footstep, with height swing_height · sin²(π s).
3. Floating-base inverse dynamics as one weighted least-squares problem in (q̈, λ), λ the
   stance feet's wrenches (force and moment at each sole centre, world frame):

   - the 6 floating-base rows of M q̈ + h = Sᵀτ + J_cᵀλ, and the stance feet still
     (J_c q̈ + J̇_c q̇ = −k v_c): heavily weighted (equalities in effect);
   - the ground force Σf = m (c̈_des + g) (the planner's CoG acceleration, plus CoM feedback
     for the preview), heavily weighted;
   - contact forces consistent with the reference ZMP: the reference (the plan's ZMP plus the
     swing leg's expected reaction, :class:`~zmpwalk.planner.ZmpTrack`) is split between the
     held feet (load shares by its position between the soles, fixed in double support), and
     each foot's CoP is drawn to its share's point (soft; a CoP that would leave its sole less
     ``cop_margin`` is pinned to the boundary and the problem solved again);
   - swing foot: position and orientation (flat, heading blended to the footstep) by PD plus
     the path's acceleration; trunk upright with the walk's heading; joint posture (light);
     small yaw moments.

   τ is then the joint rows, M q̈ + h − q_passive − J_cᵀλ, clipped to the motors' limits.

The controller reads only qpos and qvel of the plant and computes with its own model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from zmpwalk.gait import BipedGait, Side, SupportPhase
from zmpwalk.robot import Robot
from zmpwalk.tracking import PostureReference, TrackingOutput, _rot_error

__all__ = ["WalkingController", "WalkingGains"]


@dataclass(frozen=True)
class WalkingGains:
    """Gains and task weights of the walking controller.

    Attributes:
        cop_margin: Each foot's CoP is kept this far inside its sole [m].
        swing_omega: Bandwidth of the swing foot's PD [rad/s] (critically damped).
        trunk_omega: Bandwidth of the trunk orientation's PD [rad/s].
        posture_omega: Bandwidth of the joint-posture regularisation [rad/s].
        com_omega: Bandwidth of the CoM feedback [rad/s] (preview baseline only: the RHC
            re-plans from the measured state instead).
        stance_damping: k [1/s] of the stance feet's velocity correction.
        w_hard / w_force / w_zmp / w_swing / w_trunk / w_posture / w_wrench: task weights.
    """

    swing_omega: float = 40.0
    trunk_omega: float = 20.0
    posture_omega: float = 5.0
    com_omega: float = 6.0
    stance_damping: float = 20.0
    w_hard: float = 1e3
    w_force: float = 1e3
    w_cop: float = 1000.0
    w_swing: float = 30.0
    w_trunk: float = 3.0
    w_posture: float = 0.3
    w_wrench: float = 1e-3
    cop_margin: float = 0.01


def _rz(yaw: float) -> NDArray[np.float64]:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _blend(s: float) -> tuple[float, float, float]:
    """Minimum-jerk blend b(s) and its first two derivatives in s."""
    s = min(max(s, 0.0), 1.0)
    return (
        s**3 * (10 - 15 * s + 6 * s * s),
        30 * s * s * (1 - s) ** 2,
        60 * s * (1 - s) * (1 - 2 * s),
    )


def swing_path(phase, t: float, p0, yaw0: float, ground: float, height: float):
    """The swing foot's path in a single-support phase: position, velocity, acceleration (3,)
    and yaw at t, from p0 (lift-off, world) to the phase's footstep on the ground.

    Horizontal: minimum-jerk blend; height: height · sin²(π s); zero velocity at both ends.
    """
    target = phase.swing_to
    p1 = np.array([target.position[0], target.position[1], ground])
    dur = phase.duration
    s = (t - phase.start) / dur
    b, db, ddb = _blend(s)
    p0 = np.asarray(p0, dtype=float)
    pos = p0 + b * (p1 - p0)
    vel = db / dur * (p1 - p0)
    acc = ddb / dur**2 * (p1 - p0)
    sc = min(max(s, 0.0), 1.0)
    w = math.pi / dur
    pos[2] += height * math.sin(math.pi * sc) ** 2
    vel[2] += height * w * math.sin(2 * math.pi * sc)
    acc[2] += 2 * height * w * w * math.cos(2 * math.pi * sc)
    return pos, vel, acc, yaw0 + b * (target.yaw - yaw0)


def walking_height(robot: Robot, stance_qpos, step_length: float, *, extension: float = 0.95):
    """How far [m] to lower the hips (and the CoG) from the stance for a walk.

    In double support the feet are |step_length| apart, each about half of it ahead of or
    behind its hip. With the leg's straight length L (hip pitch axis to sole), the hip height
    H = √((extension · L)² − (step_length / 2)²) keeps every leg at most ``extension`` of L
    (knee bent, away from the straight-knee singularity). Never raised above the stance.
    """
    model = robot.model
    data = mujoco.MjData(model)
    hip = model.joint("left_hip_pitch").id
    data.qpos[:] = stance_qpos
    mujoco.mj_kinematics(model, data)
    standing = float(data.xanchor[hip][2] - robot.foot_pose(data, "left_foot").position[2])
    data.qpos[robot.index.actuator_qpos] = 0.0
    mujoco.mj_kinematics(model, data)
    length = float(np.linalg.norm(data.xanchor[hip] - robot.foot_pose(data, "left_foot").position))
    reach = (extension * length) ** 2 - (0.5 * step_length) ** 2
    if reach <= 0:
        return standing
    return max(0.0, standing - math.sqrt(reach))


def multibody_zmp_offset(
    robot: Robot, stance_qpos, gait: BipedGait, *, ground: float, height, sample: float = 0.01
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ZMP the point mass does not see, along a walk: times (K,) and offsets (K, 2) [m].

    A kinematic pass (the classic multibody ZMP correction): the CoM follows a preview-control
    pattern of the gait's ZMP (its height the profile ``height``), the feet their footsteps
    and swing paths, the trunk stays upright with the walk's heading; inverse kinematics
    every ``sample`` gives the whole-body motion, whose centroidal angular momentum L
    changes at L̇. The ground wrench (p − c) × F = L̇ then puts the ZMP at the point mass's plus
    (−L̇_y, L̇_x) / F_z. The planner aims its point mass at the gait's target less this
    offset, so that the robot's ZMP lands on the target.

    Raises:
        ScenarioError: A posture along the walk is out of the legs' reach.
    """
    from zmpwalk.errors import ModelError, ScenarioError
    from zmpwalk.planner import ZmpTrack
    from zmpwalk.preview import PreviewController, preview_gains
    from zmpwalk.tracking import solve_stance_ik

    model = robot.model
    data = mujoco.MjData(model)
    data.qpos[:] = stance_qpos
    mujoco.mj_forward(model, data)
    com0 = robot.com_position(data)
    dt = 0.002
    track = ZmpTrack(gait)
    gains = preview_gains(dt, height.walk)
    pattern = PreviewController(gains, com0[:2])
    offsets = np.arange(gains.n_preview + 1) * dt
    n = round(gait.duration / dt)
    every = max(1, round(sample / dt))
    times, coms = [], []
    for k in range(n + 1):
        t = k * dt
        if k % every == 0:
            times.append(t)
            coms.append(pattern.state[:, 0].copy())
        pattern.step(track(t + offsets))
    times = np.array(times)
    side = {"left": robot.foot_names.index("left_foot"),
            "right": robot.foot_names.index("right_foot")}  # fmt: skip
    q = np.asarray(stance_qpos, dtype=float).copy()
    qs = []
    for t, c in zip(times, coms, strict=True):
        phase = gait.phase_at(t)
        targets: list = [None, None]
        for name, step in (("left", phase.left), ("right", phase.right)):
            targets[side[name]] = (np.array([*step.position, ground]), _rz(step.yaw))
        if phase.swing_to is not None:
            f = phase.swing_from
            pos, _, _, yaw = swing_path(phase, t, [*f.position, ground], f.yaw, ground,
                                        gait.swing_height)  # fmt: skip
            targets[side[phase.swing_to.side.value]] = (pos, _rz(yaw))
        heading = 0.5 * (phase.left.yaw + phase.right.yaw)
        try:
            com = np.array([c[0], c[1], ground + float(height(t))])
            q = solve_stance_ik(robot, q, targets, _rz(heading), com, tol=1e-9, max_iter=30)
        except ModelError as e:
            raise ScenarioError(
                f"the walk is out of the legs' reach at t = {t:.2f} s ({e}); shorten "
                "gait.step_length, gait.step_width or gait.swing_height"
            ) from None
        qs.append(q.copy())
    nv = model.nv
    momentum = np.zeros((len(times), 3))
    for k in range(len(times)):
        a, b = max(k - 1, 0), min(k + 1, len(times) - 1)
        v = np.zeros(nv)
        mujoco.mj_differentiatePos(model, v, times[b] - times[a], qs[a], qs[b])
        data.qpos[:] = qs[k]
        data.qvel[:] = v
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        momentum[k] = robot.momentum(data)[1]
    rate = np.gradient(momentum, times, axis=0)
    fz = robot.total_mass() * float(np.linalg.norm(model.opt.gravity))
    return times, np.stack([-rate[:, 1] / fz, rate[:, 0] / fz], axis=-1)


class WalkingController:
    """Planner + floating-base computed torque for a biped (see the module docstring).

    Args:
        robot: The controller's robot model (nominal).
        stance_qpos: (nq,) the starting posture (feet flat, trunk upright); its joints are the
            posture the regularisation pulls towards.
        gait: The footstep plan, in the world frame of the start.
        planner: A :class:`~zmpwalk.planner.RhcPlanner` or
            :class:`~zmpwalk.planner.PreviewPlanner`.
        control_period: Period of :meth:`update` calls [s].
        ground: Ground height [m] (flat).
    """

    def __init__(
        self,
        robot: Robot,
        stance_qpos: NDArray,
        gait: BipedGait,
        planner,
        *,
        control_period: float,
        ground: float = 0.0,
        gains: WalkingGains = WalkingGains(),
    ):
        self.robot = robot
        self.gait = gait
        self.planner = planner
        self.gains = gains
        self.period = float(control_period)
        self.ground = float(ground)
        model = robot.model
        idx = robot.index
        self._data = mujoco.MjData(model)
        self._q_nom = np.asarray(stance_qpos, dtype=float)[idx.actuator_qpos].copy()
        self.mass = robot.total_mass()
        self.gravity = float(np.linalg.norm(model.opt.gravity))
        self._side = {Side.LEFT: robot.foot_names.index("left_foot"),
                      Side.RIGHT: robot.foot_names.index("right_foot")}  # fmt: skip
        nv = model.nv
        self._base = np.arange(idx.base_dof, idx.base_dof + 6)
        self._dof = idx.actuator_dof
        self._mass = np.zeros((nv, nv))
        self._jp = np.zeros((3, nv))
        self._jr = np.zeros((3, nv))
        self._jpd = np.zeros((3, nv))
        self._jrd = np.zeros((3, nv))
        self._held: set[int] = set(range(idx.nfeet))
        self._swing_start: dict[int, tuple[NDArray, float, float]] = {}  # foot → (p0, yaw0, t0)
        self._phase = gait.phases[0]
        self._stance_qpos = np.asarray(stance_qpos, dtype=float).copy()
        self._low, self._high = idx.ctrl_low, idx.ctrl_high
        self.last_plan = None
        self.last_zmp_command = np.zeros(2)
        self._sole = robot.sole_size(0)

    @property
    def stance_qpos(self) -> NDArray[np.float64]:
        """(nq,) the starting posture."""
        return self._stance_qpos.copy()

    # ------------------------------------------------------------------ kinematics helpers

    def _frame(self, foot: int):
        """Sole-centre point, rotation, 6D Jacobian (6, nv) and J̇q̇ (6,) of a foot."""
        model, data = self.robot.model, self._data
        body = self.robot.index.foot_bodies[foot]
        pose = self.robot.foot_pose(data, foot)
        mujoco.mj_jac(model, data, self._jp, self._jr, pose.position, body)
        mujoco.mj_jacDot(model, data, self._jpd, self._jrd, pose.position, body)
        jac = np.vstack([self._jp, self._jr])
        bias = np.concatenate([self._jpd @ data.qvel, self._jrd @ data.qvel])
        return pose.position, pose.rotation, jac, bias

    def _in_contact(self) -> set[int]:
        idx = self.robot.index
        model = self.robot.model
        data = self._data
        ground = set(idx.ground_geoms)
        feet = set()
        for i in range(data.ncon):
            g0, g1 = (int(x) for x in data.contact[i].geom)
            other = g1 if g0 in ground else g0 if g1 in ground else -1
            if other >= 0 and data.contact[i].dist < 2e-3:
                k = int(idx.foot_of_body[model.geom_bodyid[other]])
                if k >= 0:
                    feet.add(k)
        return feet

    # ------------------------------------------------------------------ schedule

    def _support(self, t: float, contact: set[int]) -> tuple[list[int], int | None]:
        """Held feet and the swinging foot (None in double support) at t."""
        phase = self.gait.phase_at(t)
        self._phase = phase
        if phase.kind is SupportPhase.DOUBLE:
            planned = [self._side[Side.LEFT], self._side[Side.RIGHT]]
            swing = None
        else:
            stance_side = Side.LEFT if phase.kind is SupportPhase.LEFT else Side.RIGHT
            planned = [self._side[stance_side]]
            swing = self._side[stance_side.other]
        held = [k for k in planned if k in self._held or k in contact]
        if not held:  # never let go of everything the plan stands on
            held = planned
        self._held = set(held)
        return held, swing

    def _swing_target(self, foot: int, t: float, position, rotation):
        """Position, velocity, acceleration (3,) and yaw of the swing foot's path at t."""
        phase = self._phase
        if foot not in self._swing_start or self._swing_start[foot][2] != phase.start:
            yaw0 = math.atan2(rotation[1, 0], rotation[0, 0])
            self._swing_start[foot] = (np.array(position), yaw0, phase.start)
        p0, yaw0, _ = self._swing_start[foot]
        return swing_path(phase, t, p0, yaw0, self.ground, self.gait.swing_height)

    def _heading(self, t: float) -> float:
        phase = self._phase
        return 0.5 * (phase.left.yaw + phase.right.yaw)

    def _cops(self, held: list[int], points: list[NDArray], zmp: NDArray):
        """Load shares and CoPs (2,) of the held feet whose weighted CoP is the ZMP.

        One foot: share 1, the CoP at the ZMP clipped into the sole shrunk by ``cop_margin``.
        Two feet: the shares 1 − s and s by where the ZMP projects on the segment between the
        sole centres (s ∈ [0, 1]), each foot's CoP at its centre plus the ZMP's offset from
        that segment (clipped likewise).
        """
        if len(held) == 1:
            return [1.0], [self._clip_cop(held[0], points[0], zmp)]
        a, b = points[0][:2], points[1][:2]
        d = b - a
        s = float(np.clip((zmp - a) @ d / max(d @ d, 1e-12), 0.0, 1.0))
        off = zmp - (a + s * d)
        cops = [self._clip_cop(k, p, p[:2] + off) for k, p in zip(held, points, strict=True)]
        return [1.0 - s, s], cops

    def _clip_cop(self, foot: int, centre: NDArray, cop: NDArray) -> NDArray:
        """cop clipped into the foot's sole (sole frame box) shrunk by ``cop_margin``."""
        rot = self._data.geom_xmat[self.robot.index.contact_geoms[foot]].reshape(3, 3)
        half = 0.5 * self._sole - self.gains.cop_margin
        local = rot[:2, :2].T @ (cop - centre[:2])
        local = np.clip(local, -half, half)
        return centre[:2] + rot[:2, :2] @ local

    # ------------------------------------------------------------------ update

    def update(self, state: mujoco.MjData, t: float) -> TrackingOutput:
        """Motor commands at time t from the measured qpos and qvel."""
        model = self.robot.model
        idx = self.robot.index
        g = self.gains
        data = self._data
        data.qpos[:] = state.qpos
        data.qvel[:] = state.qvel
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        nv = model.nv
        jcom = np.zeros((3, nv))
        mujoco.mj_jacSubtreeCom(model, data, jcom, idx.base_body)
        com = data.subtree_com[idx.base_body].copy()
        com_vel = jcom @ data.qvel

        plan = self.planner.update(t, com, com_vel)
        self.last_plan = plan
        acc_des = plan.com_acc.copy()
        if plan.feedback:
            wc = g.com_omega
            acc_des += wc * wc * (plan.com - com) + 2 * wc * (plan.com_vel - com_vel)

        contact = self._in_contact()
        held, swing = self._support(t, contact)
        mujoco.mj_fullM(model, data, self._mass)
        bias = data.qfrc_bias
        passive = -model.dof_damping * data.qvel

        n_lam = 6 * len(held)
        n = nv + n_lam
        blocks_a: list[NDArray] = []
        blocks_b: list[NDArray] = []

        def add(a, b, w):
            blocks_a.append(w * a)
            blocks_b.append(w * b)

        # stance feet: positions p_i, Jacobians; wrench columns λ_i = [f_i, n_i]
        jc = np.zeros((n_lam, nv))
        jcd = np.zeros(n_lam)
        points = []
        for j, k in enumerate(held):
            p, _, jac, jb = self._frame(k)
            jc[6 * j : 6 * j + 6] = jac
            jcd[6 * j : 6 * j + 6] = jb
            points.append(p)
        # base rows of the equations of motion: M_b q̈ − J_c,bᵀ λ = −h_b
        a = np.zeros((6, n))
        a[:, :nv] = self._mass[self._base]
        a[:, nv:] = -jc[:, self._base].T
        add(a, -(bias[self._base] - passive[self._base]), g.w_hard)
        # stance feet still
        a = np.zeros((n_lam, n))
        a[:, :nv] = jc
        add(a, -jcd - g.stance_damping * (jc @ data.qvel), g.w_hard)
        # the ground wrench: vertical force m (c̈_z + g) and the ZMP at the plan's (clipped
        # into the support), split between the held feet with each foot's CoP inside its sole
        # (see _cops); the horizontal force follows the plan's m c̈_xy only as far as the
        # trunk's orientation allows (soft), which is how the multibody effects the point
        # mass ignores (swing-leg momentum) are absorbed: by the CoM, which the RHC re-plans
        # from next tick, not by the ZMP
        fz = self.mass * max(acc_des[2] + self.gravity, 0.05 * self.gravity)
        zmp = plan.zmp + self.planner.track.offset_at(t)
        if plan.feedback:  # the preview: the ZMP of the commanded CoM acceleration
            h = com[2] - self.ground
            zmp = com[:2] - h * acc_des[:2] / (acc_des[2] + self.gravity)
        shares, cops = self._cops(held, points, np.asarray(zmp, dtype=float))
        self.last_zmp_command = sum(sh * c for sh, c in zip(shares, cops, strict=True))
        cop_rows = []  # (first row, foot j, cop) of each foot's CoP rows, soft for now
        for j, (cop, p) in enumerate(zip(cops, points, strict=True)):
            a = np.zeros((2, n))
            c0 = nv + 6 * j
            ax, ay = cop[0] - p[0], cop[1] - p[1]
            a[0, c0 + 3], a[0, c0 + 2] = 1.0, -ay  # n_x − a_y f_z = 0: the CoP at cop
            a[1, c0 + 4], a[1, c0 + 2] = 1.0, ax  # n_y + a_x f_z = 0
            cop_rows.append((sum(len(b) for b in blocks_b), j))
            add(a, np.zeros(2), g.w_cop / (self.mass * self.gravity))
        if len(held) == 2:  # f_B (1 − s) − f_A s = 0: the force split by the shares
            a = np.zeros((3, n))
            a[:, nv : nv + 3] = -shares[1] * np.eye(3)
            a[:, nv + 6 : nv + 9] = shares[0] * np.eye(3)
            add(a, np.zeros(3), g.w_hard / self.mass)
        a = np.zeros((3, n))
        for j in range(len(held)):
            a[:, nv + 6 * j : nv + 6 * j + 3] = np.eye(3)
        add(a, self.mass * acc_des + np.array([0.0, 0.0, fz - self.mass * acc_des[2]]),
            g.w_force / self.mass)  # fmt: skip
        yaw_rows = np.arange(5, n_lam, 6)
        a = np.zeros((len(yaw_rows), n))
        a[np.arange(len(yaw_rows)), nv + yaw_rows] = 1.0
        add(a, np.zeros(len(yaw_rows)), g.w_wrench)
        # swing foot
        heading = self._heading(t)
        if swing is not None:
            p, rot, jac, jb = self._frame(swing)
            pos, vel, acc, yaw = self._swing_target(swing, t, p, rot)
            v = jac @ data.qvel
            ws = g.swing_omega
            lin = acc + ws * ws * (pos - p) + 2 * ws * (vel - v[:3])
            ang = -ws * ws * _rot_error(rot, _rz(yaw)) - 2 * ws * v[3:]
            a = np.zeros((6, n))
            a[:, :nv] = jac
            add(a, np.concatenate([lin, ang]) - jb, g.w_swing)
        for k in range(idx.nfeet):  # a planned stance foot that has not landed yet: descend
            if k in held or k == swing:
                continue
            p, rot, jac, jb = self._frame(k)
            v = jac @ data.qvel
            ws = g.swing_omega
            lin = ws * ws * np.array([0.0, 0.0, self.ground - 0.01 - p[2]]) - 2 * ws * v[:3]
            lin[:2] = -2 * ws * v[:2]
            ang = -ws * ws * _rot_error(rot, _rz(math.atan2(rot[1, 0], rot[0, 0]))) - 2 * ws * v[3:]
            a = np.zeros((6, n))
            a[:, :nv] = jac
            add(a, np.concatenate([lin, ang]) - jb, g.w_swing)
        # trunk upright with the walk's heading
        trunk_point = data.xpos[idx.trunk_body]
        mujoco.mj_jac(model, data, None, self._jr, trunk_point, idx.trunk_body)
        mujoco.mj_jacDot(model, data, None, self._jrd, trunk_point, idx.trunk_body)
        trunk_rot = data.xmat[idx.trunk_body].reshape(3, 3)
        wt = g.trunk_omega
        omega = self._jr @ data.qvel
        ang = -wt * wt * _rot_error(trunk_rot, _rz(heading)) - 2 * wt * omega
        a = np.zeros((3, n))
        a[:, :nv] = self._jr
        add(a, ang - self._jrd @ data.qvel, g.w_trunk)
        # joint posture (light)
        wp = g.posture_omega
        qj = data.qpos[idx.actuator_qpos]
        vj = data.qvel[self._dof]
        a = np.zeros((len(self._dof), n))
        a[np.arange(len(self._dof)), self._dof] = 1.0
        add(a, wp * wp * (self._q_nom - qj) - 2 * wp * vj, g.w_posture)
        big_a = np.vstack(blocks_a)
        big_b = np.concatenate(blocks_b)
        y = np.linalg.solve(big_a.T @ big_a + 1e-9 * np.eye(n), big_a.T @ big_b)
        # a CoP that the soft rows let out of its sole (less the margin): pin it to the
        # boundary (hard) and solve again, once
        again = False
        for row, j in cop_rows:
            lam_j = y[nv + 6 * j : nv + 6 * j + 6]
            p = points[j]
            if lam_j[2] <= 1e-6:
                continue
            cop = p[:2] + np.array([-lam_j[4], lam_j[3]]) / lam_j[2]
            clipped = self._clip_cop(held[j], p, cop)
            if np.any(np.abs(clipped - cop) > 1e-9):
                ax, ay = clipped[0] - p[0], clipped[1] - p[1]
                c0 = nv + 6 * j
                big_a[row : row + 2] = 0.0
                big_a[row, c0 + 3], big_a[row, c0 + 2] = 1.0, -ay
                big_a[row + 1, c0 + 4], big_a[row + 1, c0 + 2] = 1.0, ax
                big_a[row : row + 2] *= g.w_hard / self.mass
                big_b[row : row + 2] = 0.0
                again = True
        if again:
            y = np.linalg.solve(big_a.T @ big_a + 1e-9 * np.eye(n), big_a.T @ big_b)
        qacc, lam = y[:nv], y[nv:]
        gen = self._mass @ qacc + bias - passive - jc.T @ lam
        tau = gen[self._dof]
        ctrl = tau / idx.actuator_gear
        if not np.all(np.isfinite(ctrl)):
            ctrl = np.zeros_like(ctrl)  # never send non-finite torques
        clipped = np.clip(ctrl, self._low, self._high)
        ref = PostureReference(
            qpos=data.qpos.copy(), qvel=data.qvel.copy(), qacc=qacc, com=plan.com.copy(),
            zmp=plan.zmp + self.planner.track.offset_at(t),
        )  # fmt: skip
        return TrackingOutput(ctrl=clipped, saturated=clipped != ctrl, reference=ref)
