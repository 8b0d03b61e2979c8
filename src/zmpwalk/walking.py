"""Biped walking controller: the planner every tick, then floating-base computed torque.

The seed's Fig. 10: the RHC plans the CoG and the ZMP (upper block, :mod:`zmpwalk.planner`),
a nonlinear control part turns them into joint torques (lower block, this module). Each tick:

1. The measured CoM position and velocity go to the planner, which returns the CoM
   acceleration to realise now and the ZMP reference it implies (the RHC re-plans from the
   measured state; the preview baseline runs its pattern and asks for CoM feedback).
2. Contact phase from the gait schedule: the stance foot (single support) or both feet (double
   support). A foot planned to land is held once it touches the ground; until then it keeps
   descending. A swing foot follows a minimum-jerk path from where it lifted off to its planned
   footstep, with height swing_height · sin²(π s). In single support the footstep may move
   first: where the capture point's error at touchdown exceeds what the ZMP in the stance
   sole can take back, the footstep and the later ones move by the rest
   (:class:`StepAdjustment`).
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
   - swing foot: position and orientation (flat, or on a slope pitched with it; heading
     blended to the footstep) by PD plus the path's acceleration; trunk upright with the
     walk's heading; joint posture (light); small yaw moments.

   τ is then the joint rows, M q̈ + h − q_passive − J_cᵀλ, clipped to the motors' limits.

On terrain (:class:`~zmpwalk.terrain.Terrain`) every footstep stands on the ground under it:
the swing path ends at that height (rising before it moves over a step's edge), a descending
foot aims 1 cm below it, and the soles lie on the slope.

The controller reads only qpos and qvel of the plant and computes with its own model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from zmpwalk._jacobian_kernels import model_tables
from zmpwalk._walking_kernels import (
    GAIN_FIELDS,
    PARAM_FIELDS,
    contact_feet,
    control,
    frames,
    step_residual,
)
from zmpwalk.gait import BipedGait, Footstep, Side, SupportPhase, phase_span
from zmpwalk.leg_planner import LegGeometry, LocalPlan, SwingLegRhc, ankle_path_spec
from zmpwalk.planner import AppendedPlanner
from zmpwalk.robot import Robot
from zmpwalk.robot_description import Leg
from zmpwalk.terrain import Terrain
from zmpwalk.tracking import PostureReference, TrackingOutput

__all__ = [
    "FootstepAdjustment",
    "StepAdjustment",
    "WalkingController",
    "WalkingGains",
    "leg_geometry",
    "lumped_leg",
    "shift_footsteps",
]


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
        w_hard / w_force / w_cop / w_swing / w_trunk / w_posture / w_wrench: task weights.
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


FRICTION_VELOCITY = 0.05
"""[rad/s] joint speed over which the friction-loss feedforward reaches tanh(1) of its size
(smooth through zero, where the friction holds the joint)."""

STEP_LIFT = 0.25
"""Fraction of a swing over a step's edge the foot rises before it moves (see swing_path)."""


@dataclass(frozen=True)
class StepAdjustment:
    """Footstep adjustment where a push exceeds what the ZMP inside the sole absorbs.

    The point mass's divergent component of motion (the capture point) ξ = c + ċ/ω,
    ω = √(g / z), obeys ξ̇ = ω (ξ − p) (linear inverted pendulum, p the ZMP): its error e
    against the plan's ξ_ref(t) = ω ∫₀^∞ e^{−ωτ} p_ref(t + τ) dτ grows as e^{ωT} until the swing
    foot lands T later, less what a ZMP offset δ held in the stance sole takes off,
    δ (e^{ωT} − 1). Each single-support tick the controller asks how much of e^{ωT} e is left
    once the ZMP uses ``zmp_share`` of the sole's CoP range (less ``cop_margin``), and moves the
    swing foot's footstep, and every later one with it, by that residual (in the stance foot's
    frame, within the bounds below). The plan's ξ_ref then includes the move, so the next
    tick's residual is what is still missing: the adjustment converges instead of adding up.

    Attributes:
        enabled: Adjust footsteps at all (default True; an undisturbed walk stays below
            the threshold and is unchanged).
        zmp_share: Share of the sole's CoP range the ZMP may use before a footstep moves
            (default 1.0, in (0, 1]: less moves footsteps sooner, and also in undisturbed
            walking, whose measured ξ lags the LIPM ξ_ref by about 2.5 cm late in a swing).
        freeze: No change in the last ``freeze`` [s] of a swing (default 0.15: a later target
            would ask the swing foot for an acceleration it cannot make).
        min_width / max_width: Lateral distance between the feet [m] the footstep keeps in
            the stance foot's frame (default 0.14, the soles clear of each other, and 0.4).
        max_shift: Largest sagittal change of one footstep [m] (default 0.15, within the
            legs' reach at the walking height).
        tolerance: Changes smaller than this are not applied [m] (default 2 mm).
        horizon: Window [s] of the ξ_ref integral (default 2.0; its tail e^{−ωH} < 0.2 %).
    """

    enabled: bool = True
    zmp_share: float = 1.0
    freeze: float = 0.15
    min_width: float = 0.14
    max_width: float = 0.4
    max_shift: float = 0.15
    tolerance: float = 0.002
    horizon: float = 2.0


@dataclass(frozen=True)
class FootstepAdjustment:
    """One footstep change the controller made: at time ``t`` [s], the footstep ``step``
    (index into the gait's touchdowns) of foot ``side`` moved by ``delta`` (2,) [m] to
    ``position`` (2,) [m], with every later footstep moved alike."""

    t: float
    step: int
    side: str
    delta: tuple[float, float]
    position: tuple[float, float]


def shift_footsteps(gait: BipedGait, phase_index: int, delta) -> BipedGait:
    """The gait with the touchdown of single-support phase ``phase_index`` and every later
    touchdown moved by ``delta`` (2,) [m] (the footsteps already on the ground stay)."""
    dx, dy = float(delta[0]), float(delta[1])
    moved: dict[int, Footstep] = {}

    def move(f: Footstep | None) -> Footstep | None:
        return None if f is None else moved.get(id(f), f)

    phases = list(gait.phases[:phase_index])
    for p in gait.phases[phase_index:]:
        if p.swing_to is not None and id(p.swing_to) not in moved:
            x, y = p.swing_to.position
            moved[id(p.swing_to)] = replace(p.swing_to, position=(x + dx, y + dy))
        phases.append(
            replace(p, left=move(p.left), right=move(p.right), swing_from=move(p.swing_from),
                    swing_to=move(p.swing_to))
        )  # fmt: skip
    return replace(gait, phases=tuple(phases))


def _rz(yaw: float) -> NDArray[np.float64]:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _clamp01(s: float) -> float:
    """s clipped into [0, 1] (min(max(s, 0), 1), NaN kept, in a third of the builtins' time:
    a swing's path clips twice a tick)."""
    return 0.0 if s < 0.0 else 1.0 if s > 1.0 else s


def _blend(s: float) -> tuple[float, float, float]:
    """Minimum-jerk blend b(s) and its first two derivatives in s."""
    s = _clamp01(s)
    return (
        s**3 * (10 - 15 * s + 6 * s * s),
        30 * s * s * (1 - s) ** 2,
        60 * s * (1 - s) * (1 - 2 * s),
    )


def swing_path(phase, t: float, p0, yaw0: float, ground: float, height: float, lift: float = 0.0):
    """The swing foot's path in a single-support phase: position, velocity, acceleration (3,)
    and yaw at t, from p0 (lift-off, world) to the phase's footstep on the ground, at height
    ``ground`` [m] there (the terrain's under the footstep).

    Horizontal: minimum-jerk blend; height: the same blend from p0's height to ``ground``,
    plus height · sin²(π s); zero velocity at both ends. Over a step's edge (``lift`` > 0, a
    fraction of the swing) the foot rises before it moves: the horizontal blend starts at
    s = lift and the height's blend ends at s = 1 − lift, so a toe near the edge clears it.
    """
    target = phase.swing_to
    dur = phase.duration
    s = (t - phase.start) / dur
    # in floats, per axis: called every tick, and numpy's per-call cost would dominate
    x0, y0, z0 = float(p0[0]), float(p0[1]), float(p0[2])
    dx, dy, dz = target.position[0] - x0, target.position[1] - y0, ground - z0
    if lift == 0.0:
        span = dur
        b, db, ddb = bz, dbz, ddbz = _blend(s)
    else:
        span = (1.0 - lift) * dur  # each blend's duration [s]
        b, db, ddb = _blend((s - lift) / (1.0 - lift))
        bz, dbz, ddbz = _blend(s / (1.0 - lift))
    sc = _clamp01(s)
    w = math.pi / dur
    up = height * math.sin(math.pi * sc) ** 2  # the apex term and its rates
    up_vel = height * w * math.sin(2 * math.pi * sc)
    up_acc = 2 * height * w * w * math.cos(2 * math.pi * sc)
    # the blends' rates in time [1/s] and [1/s²], each divided once for its axes
    rate, rate_z = db / span, dbz / span
    span2 = span**2
    curv, curv_z = ddb / span2, ddbz / span2
    pos = np.array([x0 + b * dx, y0 + b * dy, z0 + bz * dz + up])
    vel = np.array([rate * dx, rate * dy, rate_z * dz + up_vel])
    acc = np.array([curv * dx, curv * dy, curv_z * dz + up_acc])
    return pos, vel, acc, yaw0 + b * (target.yaw - yaw0)


MODEL_LEG = "left"  # the biped leg whose geometry the RHC's 2-link leg takes (both are alike)


def lumped_leg(robot: Robot, leg: Leg, end_geom: int | None = None):
    """A leg as the seed's 2-link leg (Fig. 13, l_c = l) at the zero pose: (l1, l2), hip pitch
    axis → knee axis → end (the foot body's origin, or the centre of the geom ``end_geom``:
    a point foot's sphere), and (m1, m2), the first link's mass at
    the knee and the second's at the end, each lumped so that its gravity moment about the
    joint above is the robot's [m, kg]; and the model's data at that pose. The first link is
    the leg's bodies from the hip pitch joint's down to the knee's (exclusive), the second the
    bodies from the knee's to the foot.

    Args:
        leg: The leg, from the robot's description.
        end_geom: The geom whose centre is the leg's end (None: the foot body's origin).
    """
    model = robot.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    hip, knee = (data.xanchor[model.joint(j).id] for j in (leg.hip_pitch, leg.knee))
    bodies = [model.body(b).id for b in leg.bodies]
    split = bodies.index(model.jnt_bodyid[model.joint(leg.knee).id])
    start = bodies.index(model.jnt_bodyid[model.joint(leg.hip_pitch).id])
    foot = model.body(leg.foot).id
    end = data.xpos[foot] if end_geom is None else data.geom_xpos[end_geom]
    l1, l2 = float(np.linalg.norm(knee - hip)), float(np.linalg.norm(end - knee))

    def moment(body, joint):  # the body's mass × its CoM's distance from the joint
        return model.body_mass[body] * float(np.linalg.norm(data.xipos[body] - joint))

    m1 = sum(moment(b, hip) for b in bodies[start:split]) / l1
    m2 = sum(moment(b, knee) for b in bodies[split:]) / l2
    return (l1, l2), (float(m1), float(m2)), data


def leg_geometry(robot: Robot) -> LegGeometry:
    """The biped's leg as the seed's 2-link leg (:func:`lumped_leg`: hip pitch axis → knee
    axis → ankle, the foot body's origin) with the sole's centre under the ankle [m, kg]."""
    leg = robot.description.leg(MODEL_LEG)
    lengths, masses, data = lumped_leg(robot, leg)
    ankle = data.xpos[robot.model.body(leg.foot).id]
    sole = robot.foot_pose(data, leg.name).position - ankle
    return LegGeometry(lengths=lengths, masses=masses, sole=(float(sole[0]), float(-sole[2])))


def walking_height(robot: Robot, stance_qpos, step_length: float, *, extension: float = 0.95):
    """How far [m] to lower the hips (and the CoG) from the stance for a walk.

    In double support the feet are |step_length| apart, each about half of it ahead of or
    behind its hip. With the leg's straight length L (hip pitch axis to sole), the hip height
    H = √((extension · L)² − (step_length / 2)²) keeps every leg at most ``extension`` of L
    (knee bent, away from the straight-knee singularity). Never raised above the stance.
    """
    model = robot.model
    data = mujoco.MjData(model)
    leg = robot.description.leg(MODEL_LEG)
    hip = model.joint(leg.hip_pitch).id
    data.qpos[:] = stance_qpos
    mujoco.mj_kinematics(model, data)
    standing = float(data.xanchor[hip][2] - robot.foot_pose(data, leg.name).position[2])
    data.qpos[robot.index.actuator_qpos] = 0.0
    mujoco.mj_kinematics(model, data)
    length = float(np.linalg.norm(data.xanchor[hip] - robot.foot_pose(data, leg.name).position))
    reach = (extension * length) ** 2 - (0.5 * step_length) ** 2
    if reach <= 0:
        return standing
    return max(0.0, standing - math.sqrt(reach))


def multibody_zmp_offset(
    robot: Robot,
    stance_qpos,
    gait: BipedGait,
    *,
    ground: float,
    height,
    sample: float = 0.01,
    terrain: Terrain | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ZMP the point mass does not see, along a walk: times (K,) and offsets (K, 2) [m].

    A kinematic pass (the classic multibody ZMP correction): the CoM follows a preview-control
    pattern of the gait's ZMP (its height the profile ``height``), the feet their footsteps
    and swing paths, the trunk stays upright with the walk's heading; inverse kinematics
    every ``sample`` gives the whole-body motion, whose centroidal angular momentum L
    changes at L̇. The ground wrench (p − c) × F = L̇ then puts the ZMP at the point mass's plus
    (−L̇_y, L̇_x) / F_z. The planner aims its point mass at the gait's target less this
    offset, so that the robot's ZMP lands on the target. On ``terrain`` the feet stand on
    the ground under their footsteps, soles on the slope, and the CoM's height is above the
    ZMP plane (:class:`~zmpwalk.planner.ZmpTrack` ``ground``); else on flat ``ground``.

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
    track = ZmpTrack(gait, terrain=terrain)
    if terrain is None:
        terrain = Terrain(base=ground)

    def foot(step, z=None):
        return np.array([*step.position, terrain.height(*step.position) if z is None else z])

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
    side = {s.value: robot.description.leg_index(s.value) for s in Side}
    q = np.asarray(stance_qpos, dtype=float).copy()
    qs = []
    for t, c in zip(times, coms, strict=True):
        phase = gait.phase_at(t)
        targets: list = [None, None]
        for name, step in (("left", phase.left), ("right", phase.right)):
            targets[side[name]] = (foot(step), terrain.sole_rotation(step.yaw))
        if phase.swing_to is not None:
            f = phase.swing_from
            z = float(foot(phase.swing_to)[2])
            lift = STEP_LIFT if terrain.crosses_step(f.position[0], phase.swing_to) else 0.0
            pos, _, _, yaw = swing_path(phase, t, foot(f), f.yaw, z, gait.swing_height, lift)
            targets[side[phase.swing_to.side.value]] = (pos, terrain.sole_rotation(yaw))
        heading = 0.5 * (phase.left.yaw + phase.right.yaw)
        plane = ground if track.ground is None else float(track.ground_at(t))
        try:
            com = np.array([c[0], c[1], plane + float(height(t))])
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


def control_kinematics(model: mujoco.MjModel, data: mujoco.MjData, bias=None) -> None:
    """What a walking controller's problem reads from MuJoCo, and no more: poses, CoMs, M,
    velocities and the bias h = C q̇ + g into ``qfrc_bias`` (RNE without acceleration);
    ``bias``: that view of data's, made once by a caller every tick (each attribute access
    makes a new one, and the binding converts it: ~0.15 µs a call).

    The same quantities as mj_fwdPosition + mj_fwdVelocity, without their constraint assembly,
    actuation and passive forces (the controllers use their own q_passive), and without the
    collision detection, which only the held-feet test needs (:func:`feet_in_contact`).
    """
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_makeM(model, data)
    mujoco.mj_comVel(model, data)
    mujoco.mj_rne(model, data, 0, data.qfrc_bias if bias is None else bias)


def feet_in_contact(model: mujoco.MjModel, data: mujoco.MjData, is_ground, foot_of_geom,
                    nfeet: int) -> NDArray[np.bool_]:  # fmt: skip
    """(nfeet,) the feet touching a ground geom (closer than 2 mm), collisions detected here
    from data's kinematics: is_ground (ngeom,) bool, foot_of_geom (ngeom,) each geom's foot
    (−1: none)."""
    mujoco.mj_collision(model, data)
    contact = data.contact
    # contiguous copies: MuJoCo's views are strided but for one contact or none, and each
    # layout is a kernel of its own to compile (or load) on its first call
    geom, dist = np.ascontiguousarray(contact.geom), np.ascontiguousarray(contact.dist)
    return contact_feet(geom, dist, is_ground, foot_of_geom, nfeet)


def held_feet(planned: tuple[int, ...], held: tuple[int, ...], in_contact) -> tuple[int, ...]:
    """The feet to hold this tick: the planned stance feet that were held already or touch the
    ground now (all of them if none does, never letting go of everything the plan stands
    on). ``in_contact()`` → (nfeet,) bool is called only while a planned foot is not held
    yet, a few ticks of each landing: once all are, the rule gives them whatever the
    contacts, and the collision detection was a tenth of a controller's own cost a tick."""
    if held is planned or all(k in held for k in planned):  # (the first: most ticks)
        return planned
    contact = in_contact()
    return tuple(k for k in planned if k in held or contact[k]) or planned


class WalkingController:
    """Planner + floating-base computed torque for a biped (see the module docstring).

    Args:
        robot: The controller's robot model (nominal).
        stance_qpos: (nq,) the starting posture (feet flat, trunk upright); its joints are the
            posture the regularisation pulls towards.
        gait: The footstep plan, in the world frame of the start.
        planner: A :class:`~zmpwalk.planner.RhcPlanner`,
            :class:`~zmpwalk.planner.PreviewPlanner` or
            :class:`~zmpwalk.planner.AppendedPlanner` (which also plans the swing leg: it is
            handed the measured leg before it plans, and gives the swing foot's task).
        control_period: Period of :meth:`update` calls [s].
        ground: Ground height [m] (flat).
        terrain: The ground's shape (height and slope under each footstep); None: flat at
            ``ground``. The planner's track should carry the same terrain (its ``ground``).
        adjustment: Footstep adjustment settings (:class:`StepAdjustment`).
        swing_rhc: The seed's swing-leg RHC for the swing foot's sagittal motion (with an
            :class:`~zmpwalk.planner.RhcPlanner`); None: the swing foot follows its path.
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
        adjustment: StepAdjustment = StepAdjustment(),
        terrain: Terrain | None = None,
        swing_rhc: SwingLegRhc | None = None,
    ):
        self.robot = robot
        self.gait = gait
        self.planner = planner
        self.gains = gains
        self.period = float(control_period)
        self.ground = float(ground)
        self.terrain = None if terrain is None or terrain.flat else terrain
        model = robot.model
        idx = robot.index
        self._data = mujoco.MjData(model)
        q_nom = np.asarray(stance_qpos, dtype=float)[idx.actuator_qpos].copy()
        self.mass = robot.total_mass()
        self.gravity = float(np.linalg.norm(model.opt.gravity))
        self._side = {s: robot.description.leg_index(s.value) for s in Side}
        nv, nf = model.nv, idx.nfeet
        self._half = 0.5 * robot.sole_size(0) - gains.cop_margin  # (2,) the CoP's box
        # the tracker's constants as the kernel takes them (see control): the actuated joints'
        # dof and qpos addresses (2, nu); their posture, gears and ctrl range (4, nu); the
        # gains, mass, gravity and the CoP's box (PARAM_FIELDS); each argument of a compiled
        # call costs its dispatch, every tick
        self._joint_index = np.array([idx.actuator_dof, idx.actuator_qpos], dtype=np.int64)
        self._joint_params = np.array([q_nom, idx.actuator_gear, idx.ctrl_low,
                                       idx.ctrl_high], dtype=float)  # fmt: skip
        values = {name: getattr(gains, name) for name in GAIN_FIELDS}
        values.update(mass=self.mass, gravity=self.gravity, half_x=self._half[0],
                      half_y=self._half[1])  # fmt: skip
        self._params = np.array([values[name] for name in PARAM_FIELDS], dtype=float)
        # the tick's matrices, filled in place: M, the feet's J and J̇ (rows 6k..6k+5 of foot
        # k), the trunk's rotational J and J̇, all views of one (nv + 12 nf + 6, nv) array,
        # the kernel's one argument for them; below them the CoM's J (3 rows) and the swing
        # leg's hip and ankle J and the hip's J̇ (9 rows): every Jacobian of the tick is a
        # row block of _jacobian_rows, which _frames fills in one call
        n_kin = nv + 12 * nf + 6
        self._jacobian_rows = np.zeros((n_kin + 12, nv))
        self._kin = self._jacobian_rows[:n_kin]
        self._mass, self._jac, self._jac_dot, self._trunk_jr, self._trunk_jrd = np.split(
            self._kin, np.cumsum([nv, 6 * nf, 6 * nf, 3])
        )
        self._jcom = self._jacobian_rows[n_kin : n_kin + 3]
        self._jac_views = [
            (self._jac[6 * k : 6 * k + 3], self._jac[6 * k + 3 : 6 * k + 6],
             self._jac_dot[6 * k : 6 * k + 3], self._jac_dot[6 * k + 3 : 6 * k + 6])
            for k in range(nf)
        ]  # fmt: skip
        # the Jacobians' requests (_jacobian_kernels.jacobians: a body, then the first row of
        # each block it fills, -1 none) and points: each foot's J and J̇ at its sole centre,
        # the trunk's rotational J and J̇, the CoM's J; in a swing planned by the swing-leg
        # RHC also its hip's J and J̇ and its ankle's J at their origins (_requests[swing])
        feet = [(idx.foot_bodies[k], nv + 6 * k, nv + 6 * k + 3, nv + 6 * nf + 6 * k,
                 nv + 6 * nf + 6 * k + 3, -1) for k in range(nf)]  # fmt: skip
        trunk_rows = (idx.trunk_body, -1, nv + 12 * nf, -1, nv + 12 * nf + 3, -1)
        common = [*feet, trunk_rows, (idx.base_body, -1, -1, -1, -1, n_kin)]
        self._requests = {None: np.array(common, dtype=np.int64)}
        self._request_points = np.zeros((len(common) + 2, 3))
        self._jacobian_model = model_tables(model)
        # M's sparse layout (mj_fullM's: rows' first entries and counts, columns), for _frames
        self._m_sparsity = np.concatenate([model.M_rowadr, model.M_rownnz,
                                           model.M_colind]).astype(np.int64)  # fmt: skip
        # the sole centres (nf, 3), the requests' first points, and rotations (nf, 9)
        self._points, self._rot = self._request_points[:nf], np.zeros((nf, 9))
        self._zero3 = np.zeros(3)
        # views into _data (its buffers never move), made once: each attribute access of an
        # MjData array makes a new view, which adds up over the tick's reads
        data = self._data
        self._qpos, self._qvel, self._qfrc_bias = data.qpos, data.qvel, data.qfrc_bias
        # what the Jacobians are computed from (after control_kinematics)
        self._jacobian_data = (data.cdof, data.cdof_dot, data.cvel, data.subtree_com,
                               data.xipos)  # fmt: skip
        self._sparse_mass = data.M  # (nM,) M's nonzeros
        # the plant's MjData last read and its qpos, qvel views (update makes them once)
        self._state: mujoco.MjData | None = None
        self._state_views: tuple[NDArray, NDArray] = (self._qpos, self._qvel)
        self._geom_xpos, self._geom_xmat = data.geom_xpos, data.geom_xmat
        self._xpos = data.xpos
        self._trunk_xmat = data.xmat[idx.trunk_body]
        self._com = data.subtree_com[idx.base_body]
        self._damping = model.dof_damping
        # the joints' dry friction (MJCF frictionloss): a constraint force the QP's dynamics
        # (M q̈ + h − q_passive) lack; on a light robot with geared joints it holds back every
        # slow motion (the CoM lags its plan by centimetres), so the motors add it along the
        # commanded motion. None: no friction loss (the QP's torques as they are)
        friction = model.dof_frictionloss[idx.actuator_dof] / idx.actuator_gear
        self._friction = friction.copy() if np.any(friction > 0.0) else None
        # the walking controller needs box soles (CoPs); their centre is half the box's
        # height below the geom's centre, along its z axis
        self._contact_geoms = np.asarray(idx.contact_geoms)
        self._sole_depth = model.geom_size[self._contact_geoms, 2].copy()  # (nf,)
        self._is_ground = np.zeros(model.ngeom, dtype=bool)
        self._is_ground[list(idx.ground_geoms)] = True
        self._foot_of_geom = np.asarray(idx.foot_of_body, dtype=np.int64)[model.geom_bodyid]
        self._phase_starts = [p.start for p in gait.phases]  # (footstep changes keep them)
        self._nfeet = nf
        # the contact test's kernel compiled (or loaded from numba's cache) now: its first use
        # is the first landing, well inside the loop's clock
        self._data.qpos[:] = stance_qpos
        mujoco.mj_kinematics(model, self._data)
        self._in_contact()
        left, right = self._side[Side.LEFT], self._side[Side.RIGHT]
        # each phase's planned stance feet and swinging foot, listed by phase (an Enum's hash,
        # for a lookup by kind, is Python code; footstep changes keep the kinds); each held
        # set as an array
        plan_of = {SupportPhase.DOUBLE: ((left, right), None),
                   SupportPhase.LEFT: ((left,), right),
                   SupportPhase.RIGHT: ((right,), left)}  # fmt: skip
        self._phase_plans = [plan_of[p.kind] for p in gait.phases]
        # the trunk's heading in each phase: the feet's mean (footstep changes keep the yaws)
        self._headings = [0.5 * (p.left.yaw + p.right.yaw) for p in gait.phases]
        self._held_ids = {
            held: np.array(held, dtype=np.int64) for held in ((left,), (right,), (left, right))
        }
        track = planner.track
        self._offset_t = np.ascontiguousarray(track.t, dtype=float)
        self._offset = np.ascontiguousarray(track.offset, dtype=float)  # (K, 2)
        self._zmp_offset = np.zeros(2)  # (2,) at the tick's t, filled by _frames
        self._held: tuple[int, ...] = tuple(range(nf))
        self._phase_index = 0
        self._phase_window = (math.inf, math.inf)  # where _phase_index holds (none yet)
        self._swing_start: dict[int, tuple[NDArray, float, float]] = {}  # foot → (p0, yaw0, t0)
        self._phase = gait.phases[0]
        self._stance_qpos = np.asarray(stance_qpos, dtype=float).copy()
        self.last_plan = None
        self.last_zmp_command = np.zeros(2)  # (2,) [m] the CoPs' ZMP, each tick in place
        # ground height and sole pitch under each foot's planned footstep, filled per tick
        self._foot_ground = np.full(nf, self.ground)
        self._foot_pitch = np.zeros(nf)
        self._pitch = 0.0 if self.terrain is None else self.terrain.pitch
        # footstep adjustment (StepAdjustment): ω of the planner's walking height, the
        # weights of the ξ_ref integral (trapezoid, the tail folded into the last one,
        # normalised: a constant ZMP is its own ξ), the changes made
        self.adjustment = adjustment
        self.adjustments: list[FootstepAdjustment] = []
        self._omega = math.sqrt(self.gravity / float(planner.height.walk))
        n = max(2, round(adjustment.horizon / 0.01))
        self._dcm_tau = np.linspace(0.0, adjustment.horizon, n + 1)
        w = self._omega * np.exp(-self._omega * self._dcm_tau) * (adjustment.horizon / n)
        w[0] *= 0.5
        w[-1] = 0.5 * w[-1] + math.exp(-self._omega * adjustment.horizon)
        self._dcm_w = w / w.sum()
        self._share_x, self._share_y = (float(v) for v in adjustment.zmp_share * self._half)
        self._step_shift: dict[int, NDArray[np.float64]] = {}  # phase → its footstep's change
        # the seed's swing-leg RHC (None: the swing foot follows its path by PD): each tick
        # of a swing it takes the swing leg's hip and ankle (positions and velocities,
        # through their Jacobians) and gives the swing foot's sagittal acceleration
        self.swing_rhc = swing_rhc
        # the appended formulation: one planner for the CoG and the swing leg, which measures
        # the leg before it plans (see _measure_appended)
        self._appended = isinstance(planner, AppendedPlanner)
        if swing_rhc is not None or self._appended:
            legs = {side: robot.description.leg(side.value) for side in Side}
            self._leg_bodies = {
                self._side[side]: (model.jnt_bodyid[model.joint(leg.hip_pitch).id],
                                   model.body(leg.foot).id)
                for side, leg in legs.items()
            }  # fmt: skip
            # hip, ankle (the last requests'): the points and Jacobians the RHC measures
            self._leg_points = self._request_points[-2:]
            if swing_rhc is not None:  # the plan it follows
                self._local_plan = LocalPlan(swing_rhc.settings.horizon)
            self._leg_jacs = self._jacobian_rows[n_kin + 3 : n_kin + 9].reshape(2, 3, nv)
            self._hip_jac_dot = self._jacobian_rows[n_kin + 9 :]
            for foot, (hip, ankle) in self._leg_bodies.items():
                leg = [(hip, n_kin + 3, -1, n_kin + 9, -1, -1), (ankle, n_kin + 6, -1, -1, -1, -1)]
                self._requests[foot] = np.array([*common, *leg], dtype=np.int64)
            self._swing_path: tuple = (None, None, None)  # phase, lift-off, leg_path rows
        # what _frames hands the kernel for each swinging foot (None: none): the requests and
        # the swing leg's hip and ankle bodies (-1: its points not wanted)
        none = (self._requests[None], np.full(2, -1, dtype=np.int64))
        self._frame_requests = dict.fromkeys((None, *range(nf)), none)
        if swing_rhc is not None or self._appended:
            for foot, bodies in self._leg_bodies.items():
                self._frame_requests[foot] = (self._requests[foot],
                                              np.array(bodies, dtype=np.int64))  # fmt: skip

    @property
    def stance_qpos(self) -> NDArray[np.float64]:
        """(nq,) the starting posture."""
        return self._stance_qpos.copy()

    # ------------------------------------------------------------------ kinematics helpers

    def _frames(
        self, t: float, swing: int | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Sole centres (nfeet, 3) and sole rotations (nfeet, 9), with M into ``_mass``
        (nv, nv), every foot's J and J̇ into ``_jac`` and ``_jac_dot`` (6 nfeet, nv), the
        trunk's into ``_trunk_jr`` and ``_trunk_jrd`` (3, nv), the CoM's into ``_jcom`` and,
        in a swing the swing-leg RHC plans, the swing leg's hip and ankle J and the hip's J̇
        into ``_leg_jacs`` and ``_hip_jac_dot``, at ``_leg_points``; and the planner track's
        multibody ZMP offset at t (its ``offset_at``) into ``_zmp_offset`` (2,).

        Every foot is held, swinging or descending, so each tick needs all of them. The sole
        centre is :meth:`Robot.foot_pose`'s (bottom face of the box sole), for all feet at once;
        M is ``mj_fullM``'s and the Jacobians are MuJoCo's (``mj_jac``, ``mj_jacDot``,
        ``mj_jacSubtreeCom``) bit for bit, all in one compiled call
        (:func:`~zmpwalk._walking_kernels.frames`) instead of a dozen binding calls.
        """
        requests, leg = self._frame_requests[swing]
        frames(self._geom_xpos, self._geom_xmat, self._contact_geoms, self._sole_depth,
               self._rot, self._xpos, leg, requests, self._request_points, self._jacobian_rows,
               *self._jacobian_model, *self._jacobian_data, self._sparse_mass,
               self._m_sparsity, t, self._offset_t, self._offset, self._zmp_offset)  # fmt: skip
        return self._points, self._rot

    def _in_contact(self) -> NDArray[np.bool_]:
        """(nfeet,) the feet touching a ground geom (:func:`feet_in_contact`)."""
        return feet_in_contact(self.robot.model, self._data, self._is_ground,
                               self._foot_of_geom, self._nfeet)  # fmt: skip

    # ------------------------------------------------------------------ schedule

    def _support(self, t: float) -> tuple[NDArray[np.int64], int | None]:
        """Held feet (nh,) and the swinging foot (None in double support) at t: the phase's
        planned stance feet that were held already or touch the ground now."""
        # the gait's phase_at, with the phase starts listed once, searched only when t leaves
        # the last phase's [start, next start) (footstep changes keep the starts)
        lo, hi = self._phase_window
        if lo <= t < hi:
            i = self._phase_index
        else:
            i, lo, hi = phase_span(self._phase_starts, t)
            self._phase_window = (lo, hi)
        self._phase, self._phase_index = self.gait.phases[i], i
        planned, swing = self._phase_plans[i]
        self._held = held = held_feet(planned, self._held, self._in_contact)
        return self._held_ids[held], swing

    def _swing_target(self, foot: int, t: float):
        """Position, velocity, acceleration (3,) and yaw of the swing foot's path at t, from
        the foot's sole centre (3,) and rotation (9,) (row-major, :meth:`_frames`') where it
        lifts off."""
        phase = self._phase
        start = self._swing_start.get(foot)
        if start is None or start[2] != phase.start:  # lift-off: its sole's frame read once
            rotation = self._rot[foot]
            yaw0 = math.atan2(rotation[3], rotation[0])
            start = self._swing_start[foot] = (self._points[foot].copy(), yaw0, phase.start)
        p0, yaw0, _ = start
        lift = 0.0
        if self.terrain is not None and self.terrain.crosses_step(p0[0], phase.swing_to):
            lift = STEP_LIFT
        return swing_path(phase, t, p0, yaw0, self._ground_under(phase.swing_to),
                          self.gait.swing_height, lift)  # fmt: skip

    def _ground_under(self, step: Footstep) -> float:
        """Ground height [m] under a footstep."""
        if self.terrain is None:
            return self.ground
        return float(self.terrain.height(*step.position))

    def _adjust_step(self, t: float, com, com_vel) -> None:
        """Move the swing foot's footstep (and the later ones) by what the capture point's
        error at touchdown leaves once the stance sole's ZMP has taken its share
        (:class:`StepAdjustment`)."""
        cfg = self.adjustment
        phase = self._phase
        remaining = phase.end - t
        if not cfg.enabled or remaining <= cfg.freeze or phase.swing_to is None:
            return
        track = self.planner.track
        stance = phase.left if phase.kind is SupportPhase.LEFT else phase.right
        # at touchdown, in the stance foot's frame, less what the sole's ZMP takes back; ξ_ref
        # from the point mass's ZMP plan: the track's table (what track(t + τ) interpolates)
        rx, ry = step_residual(t, remaining, stance.yaw, com, com_vel, self._omega,
                               self._share_x, self._share_y, self._dcm_tau, self._dcm_w,
                               track.t, track.xy)  # fmt: skip
        if abs(rx) < cfg.tolerance and abs(ry) < cfg.tolerance:
            return
        c, s = math.cos(stance.yaw), math.sin(stance.yaw)
        residual = np.array([rx, ry])
        i = self._phase_index
        before = self._step_shift.get(i, np.zeros(2))
        total = before + residual
        total[0] = min(max(total[0], -cfg.max_shift), cfg.max_shift)
        # the lateral distance between the feet, on the swing foot's side of the stance foot
        rel = np.array(phase.swing_to.position) - np.array(stance.position)
        lateral = -s * rel[0] + c * rel[1] - before[1]  # as planned before any change
        side = 1.0 if phase.swing_to.side is Side.LEFT else -1.0
        wide = min(max(side * (lateral + total[1]), cfg.min_width), cfg.max_width)
        total[1] = side * wide - lateral
        step = total - before
        if np.all(np.abs(step) < cfg.tolerance):
            return
        delta = (c * step[0] - s * step[1], s * step[0] + c * step[1])
        self.gait = shift_footsteps(self.gait, i, delta)
        track.retarget(self.gait, after=phase.end)
        self._step_shift[i] = total
        self._phase = phase = self.gait.phases[i]
        n = sum(1 for p in self.gait.phases[:i] if p.swing_to is not None)
        self.adjustments.append(
            FootstepAdjustment(t=t, step=n, side=phase.swing_to.side.value,
                               delta=(float(delta[0]), float(delta[1])),
                               position=phase.swing_to.position)
        )  # fmt: skip

    def _plan_swing(self, t: float, swing: int, com, com_vel, acc_des) -> None:
        """Measure the swing leg (its hip and ankle, their velocities from the Jacobians
        :meth:`_frames` computed) and re-plan it with the swing-leg RHC."""
        rot = self._trunk_xmat
        rhc = self.swing_rhc
        rhc.measure_jacobians(math.atan2(rot[3], rot[0]), com, self._leg_points, self._leg_jacs,
                              self._qvel, self.ground)  # fmt: skip
        phase, start = self._phase, self._swing_start[swing]  # where the tracker's path starts
        cached = self._swing_path  # the path changes with the phase (footstep adjustments)
        if cached[0] is not phase or cached[1] is not start:
            p0, yaw0, _ = start
            path = ankle_path_spec(phase, self.ground, self.gait.swing_height,
                                   rhc.legs[0].sole, p0, yaw0)  # fmt: skip
            cached = self._swing_path = (phase, start, path[None])
        rhc.update(t, phase.start, cached[2], self._local_plan(t, com, com_vel, acc_des))

    def _measure_appended(self, t: float, swing: int, com) -> None:
        """Hand the appended planner the swing of this tick: its key (the phase's start), the
        swing ankle's path and the leg's hip and ankle, measured (velocities from the
        Jacobians :meth:`_frames` computed)."""
        phase, start = self._phase, self._swing_start[swing]
        cached = self._swing_path
        if cached[0] is not phase or cached[1] is not start:
            p0, yaw0, _ = start
            path = ankle_path_spec(phase, self.ground, self.gait.swing_height,
                                   self.planner.leg.sole, p0, yaw0)  # fmt: skip
            cached = self._swing_path = (phase, start, path[None])
        rot = self._trunk_xmat
        hip, end = self._leg_points
        qvel = self._qvel
        self.planner.set_swing(phase.start, cached[2], yaw=math.atan2(rot[3], rot[0]), com=com,
                               hip=hip, end=end, hip_vel=self._leg_jacs[0] @ qvel,
                               end_vel=self._leg_jacs[1] @ qvel)  # fmt: skip

    def _legged_swing(self, swing: int, pos, vel, acc, point):
        """The swing foot's task with its sagittal part from the swing-leg RHC, relative to
        the hip (:meth:`~zmpwalk.leg_planner.SwingLegRhc.swing_task`; ``_jac`` and ``_jac_dot``
        are changed in place)."""
        jac, _, jac_dot, _ = self._jac_views[swing]  # its position rows
        if self._appended:
            return self.planner.swing_task(jac, jac_dot, self._leg_jacs[0], self._hip_jac_dot,
                                           self._qvel, point, (pos, vel, acc))  # fmt: skip
        return self.swing_rhc.swing_task(0, jac, jac_dot, self._leg_jacs[0], self._hip_jac_dot,
                                         self._qvel, point, (pos, vel, acc))  # fmt: skip

    # ------------------------------------------------------------------ update

    def update(self, state: mujoco.MjData, t: float) -> TrackingOutput:
        """Motor commands at time t from the measured qpos and qvel.

        The schedule, references and MuJoCo kinematics here; the least-squares problem is
        assembled and solved, its CoPs pinned and the torques formed in one compiled kernel
        (:func:`zmpwalk._walking_kernels.control`).
        """
        model = self.robot.model
        idx = self.robot.index
        g = self.gains
        data = self._data
        qpos, qvel = self._qpos, self._qvel
        if state is not self._state:  # (the loop passes one MjData every tick)
            self._state, self._state_views = state, (state.qpos, state.qvel)
        qpos[:], qvel[:] = self._state_views
        control_kinematics(model, data, self._qfrc_bias)
        # the support first: the tick's Jacobians (the CoM's among them) come in one call,
        # which needs the swing leg
        held, swing = self._support(t)
        points, rot = self._frames(t, swing)
        com = self._com.copy()
        com_vel = self._jcom.dot(qvel)  # (the method: a third of @'s per-call cost)

        target = None  # the swing foot's path at t (position, velocity, acceleration, yaw)
        if self._appended:  # the leg is part of the plan: measured first
            if swing is not None:
                target = self._swing_target(swing, t)
                self._measure_appended(t, swing, com)
            else:
                self.planner.set_swing(None)
        plan = self.planner.update(t, com, com_vel)
        self.last_plan = plan
        acc_des = plan.com_acc  # the plan's own arrays (a Plan is a value: never changed)
        if plan.feedback:
            wc = g.com_omega
            acc_des = acc_des + (wc * wc * (plan.com - com) + 2 * wc * (plan.com_vel - com_vel))

        if swing is not None:
            self._adjust_step(t, com, com_vel)
        # the ground wrench: vertical force m (c̈_z + g) (in the kernel) and the ZMP at the
        # plan's (clipped into the support), split between the held feet with each foot's CoP
        # inside its sole (see _walking_kernels._cops); the horizontal force follows the plan's
        # m c̈_xy only as far as the trunk's orientation allows (soft), which is how the
        # multibody effects the point mass ignores (swing-leg momentum) are absorbed: by the
        # CoM, which the RHC re-plans from next tick, not by the ZMP
        # plan.zmp + offset by its two floats: the ufunc on two (2,) arrays, its code cold
        # after the planner, took ~2 µs in the loop (py-spy), this ~1 µs
        pz, off = plan.zmp, self._zmp_offset
        zmp_ref = np.array((pz[0] + off[0], pz[1] + off[1]))
        zmp = zmp_ref
        if self.terrain is not None:  # the ground and the soles' pitch under the footsteps
            phase = self._phase
            for side, step in ((Side.LEFT, phase.left), (Side.RIGHT, phase.right)):
                self._foot_ground[self._side[side]] = self._ground_under(step)
            self._foot_pitch[:] = self._pitch
        if plan.feedback:  # the preview: the ZMP of the commanded CoM acceleration
            h = com[2] - self.ground
            zmp = com[:2] - h * acc_des[:2] / (acc_des[2] + self.gravity)
        if swing is not None:
            pos, vel, acc, yaw = target or self._swing_target(swing, t)
            if self.swing_rhc is not None:
                self._plan_swing(t, swing, com, com_vel, acc_des)
            if (self.swing_rhc is not None and self.swing_rhc.ready) or (
                self._appended and self.planner.ready
            ):
                pos, vel, acc = self._legged_swing(swing, pos, vel, acc, points[swing])
        else:
            pos = vel = acc = self._zero3
            yaw = 0.0
            if self.swing_rhc is not None:
                self.swing_rhc.idle()
        ctrl, saturated, qacc = control(
            self._kin, self._qfrc_bias, qvel, qpos, self._damping, idx.base_dof,
            self._joint_index, self._joint_params, self._params, points, rot,
            self._trunk_xmat, held, -1 if swing is None else swing, zmp, acc_des, pos, vel,
            acc, yaw, self._pitch if swing is not None else 0.0,
            self._headings[self._phase_index], self._foot_ground, self._foot_pitch,
            self.last_zmp_command,
        )  # fmt: skip
        if self._friction is not None:
            dof = idx.actuator_dof
            motion = np.tanh((qvel[dof] + qacc[dof] * self.period) / FRICTION_VELOCITY)
            raw = ctrl + self._friction * motion
            ctrl = np.minimum(np.maximum(raw, idx.ctrl_low), idx.ctrl_high)
            saturated = saturated | (ctrl != raw)
        ref = PostureReference(
            qpos=qpos.copy(), qvel=qvel.copy(), qacc=qacc, com=plan.com, zmp=zmp_ref
        )
        return TrackingOutput(ctrl=ctrl, saturated=saturated, reference=ref)
