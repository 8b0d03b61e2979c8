"""The closed-loop run: scenario in, :class:`~zmpwalk.results.RunResult` out.

Each control tick k (t_k = k · control_period):

1. the disturbances active at t_k are written to ``xfrc_applied``;
2. the controller computes ctrl_k from the state (q_k, v_k), with its own model;
3. the first physics step with ctrl_k, split (``mj_step1``, ``mj_step2``), and the row k is
   recorded: the state (read before the step), ctrl, applied forces, and, from the kinematics
   and constraint forces the step computed before integrating, the contact forces and
   measured ZMP of *this* state and ctrl: what ``mj_forward`` gives, without computing it a
   second time (the same-instant convention of README: replaying qpos, qvel, ctrl,
   xfrc_applied of row k through ``mj_forward`` on ``model.mjb`` reproduces its
   ``zmp_measured``);
4. the tick's other ``control_period / timestep − 1`` physics steps (``mj_step``), then
   MuJoCo's warning counters and the accelerations are checked; no sleeping.

The run stops early when the robot falls (status ``fell``: base below half its initial height
above the ground, trunk tilted more than 45°, or a robot geom other than a foot touching the
ground) or the physics diverges (status ``diverged``: a MuJoCo warning or a non-finite
acceleration). Arrays are collected in memory and handed to the recorder in batched calls at
the end.

The posture controller (:mod:`zmpwalk.tracking`) runs gait kinds ``stand`` and ``sway``; it
feeds back joint states only, so ``robot_variation.force_noise`` (noise on the *measured*
contact forces a controller sees) has no effect yet, and the logged ``zmp_measured`` is always
the noise-free measurement (so that a replay reproduces it).

The whole-body-dynamics ZMP (``zmp_wbd``) uses no contact force: the CoM acceleration and the
rate of the centroidal angular momentum are central differences, over the neighbouring ticks,
of the logged CoM velocity and angular momentum about the CoM (``mj_subtreeVel``), then
:func:`zmpwalk.zmp.zmp_from_dynamics`. The difference quotient is the mean ground wrench over
[t_{k−1}, t_{k+1}], so it agrees with the instantaneous CoP to O(Δt²) in smooth motion; the
first and last rows are NaN.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import threading
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import mujoco
import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)
from zmpwalk import metrics as metrics_mod
from zmpwalk.errors import ScenarioError
from zmpwalk.gait import TrotGait, TrotPhase, plan_biped_walk
from zmpwalk.leg_planner import SwingLegRhc
from zmpwalk.planner import (
    AppendedPlanner,
    HeightProfile,
    PreviewPlanner,
    RhcPlanner,
    ZmpTrack,
)
from zmpwalk.quadruped import QuadrupedController, gait_metrics, quadruped_controller
from zmpwalk.recording import NullRecorder, Recorder
from zmpwalk.results import RunResult, RunStatus, make_summary
from zmpwalk.robot import FootKind, Robot, load_robot, write_foot_positions
from zmpwalk.robot_description import BIPED_LEGS, TRUNK
from zmpwalk.scenario import Scenario
from zmpwalk.solvers import CGMRES, SolverStatus
from zmpwalk.solvers.base import all_finite
from zmpwalk.terrain import Terrain
from zmpwalk.tracking import PostureController, SwayProfile
from zmpwalk.walking import (
    MODEL_LEG,
    StepAdjustment,
    WalkingController,
    WalkingGains,
    leg_geometry,
    multibody_zmp_offset,
    walking_height,
)
from zmpwalk.zmp import GroundPlane, ZmpMeter, ground_plane, zmp_from_dynamics

__all__ = ["POLYGON_SIZE", "initial_state", "run_scenario"]

POLYGON_SIZE = 16
HORIZON_EVERY = 10  # [ticks] the planner's horizon prediction is kept at 50 Hz
"""Rows P of ``support_polygon`` (K, P, 2): a hull of 4 sole corners × 2 feet has ≤ 8."""

FALL_TILT = math.radians(45.0)
FALL_HEIGHT_FRACTION = 0.5
SWAY_MIN_LOAD = 0.1  # each foot keeps ≥ 10 % of the weight at the sway's extremes


def _plane_height(plane: GroundPlane, point: np.ndarray) -> float:
    return float(plane.normal @ (point - plane.point))


def initial_state(robot: Robot, data: mujoco.MjData, seed: int, perturbation: float) -> np.ndarray:
    """The ``stand`` keyframe, perturbed (seeded), standing on the ground.

    A Gaussian perturbation of standard deviation ``perturbation`` is added to the joint angles
    [rad] and the base position [m] (``np.random.default_rng(seed)``); then the robot is moved
    vertically so that its lowest foot contact point lies on the floor plane. The vertical part
    of the base perturbation is therefore absorbed: the start is a perturbed posture resting on
    the ground, not a drop (a drop from a few mm excites contact transients that have nothing
    to do with the controller or the ZMP measurement).

    Returns:
        (nq,) the unperturbed standing posture on the ground.
    """
    model = robot.model
    idx = robot.index
    mujoco.mj_resetData(model, data)
    data.qpos[:] = robot.stand_qpos()
    _place_on_ground(robot, data)
    stance = data.qpos.copy()
    rng = np.random.default_rng(seed)
    data.qpos[idx.base_qpos : idx.base_qpos + 3] += rng.normal(0.0, perturbation, 3)
    joints = idx.actuator_qpos
    q = data.qpos[joints] + rng.normal(0.0, perturbation, len(joints))
    low = model.jnt_range[idx.actuator_joint, 0]
    high = model.jnt_range[idx.actuator_joint, 1]
    limited = model.jnt_limited[idx.actuator_joint].astype(bool)
    data.qpos[joints] = np.where(limited, np.clip(q, low, high), q)
    _place_on_ground(robot, data)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    return stance


def _place_on_ground(robot: Robot, data: mujoco.MjData) -> None:
    """Shift the base along z so that the lowest foot contact point is on the floor plane."""
    model = robot.model
    idx = robot.index
    mujoco.mj_kinematics(model, data)
    plane = ground_plane(model, data, idx.floor_geom)
    lowest = min(
        _plane_height(plane, p) for k in range(idx.nfeet) for p in robot.sole_corners(data, k)
    )
    data.qpos[idx.base_qpos + 2] -= lowest / plane.normal[2]
    mujoco.mj_kinematics(model, data)


def _controller(scenario: Scenario, robot: Robot, stance: np.ndarray, memo: dict | None = None):
    """The scenario's controller for ``robot`` standing at ``stance``. ``memo`` keeps set-up
    results that depend only on these arguments (the multibody ZMP pass), so a second
    controller of the same run (the warm-up's) reuses them instead of computing them again."""
    gait = scenario.gait
    appended = scenario.planner.formulation == "appended"
    if appended and not (scenario.planner.kind == "rhc" and gait.kind == "walk"):
        raise ScenarioError(
            'planner.formulation = "appended" is available for the biped\'s walk with '
            'planner.kind = "rhc": use "decoupled" here',
            path=scenario.source,
            key="planner.formulation",
        )
    if gait.kind == "walk" and robot.family == "biped":
        return _walking_controller(scenario, robot, stance, {} if memo is None else memo)
    if gait.kind in ("trot", "crawl") and robot.family == "quadruped":
        return quadruped_controller(scenario, robot, stance)
    if gait.kind not in ("stand", "sway"):
        needs = "a biped" if gait.kind == "walk" else "a quadruped"
        raise ScenarioError(
            f"gait kind {gait.kind!r} needs {needs}, and robot is a {robot.family}: use "
            '"walk" for a biped, "trot" or "crawl" for a quadruped, "stand" or "sway" for either',
            path=scenario.source,
            key="gait.kind",
        )
    sway = SwayProfile()
    if gait.kind == "sway":
        sway = SwayProfile(gait.sway_amplitude, gait.sway_period, gait.start_delay)
    controller = PostureController(robot, stance, sway, control_period=scenario.sim.control_period)
    if gait.kind == "sway":
        _check_sway(scenario, robot, controller)
    return controller


def _walking_controller(scenario: Scenario, robot: Robot, stance: np.ndarray, memo: dict):
    """Gait plan from the feet where they stand, planner, and the walking controller."""
    posture = PostureController(robot, stance, control_period=scenario.sim.control_period)
    q0 = posture.stance_qpos
    data = mujoco.MjData(robot.model)
    data.qpos[:] = q0
    mujoco.mj_forward(robot.model, data)
    left, right = (robot.foot_pose(data, side) for side in BIPED_LEGS)
    mid = 0.5 * (left.position + right.position)
    d = left.position - right.position
    # the walk heads along the world's +x (the initial heading of every scenario): a
    # perturbed start's small yaw is corrected by the first steps instead of walked along
    yaw = 0.0
    g = scenario.gait
    if scenario.planner.kind == "rhc" and scenario.planner.solver != "cgmres":
        raise ScenarioError(
            f"{scenario.planner.solver!r} is not available in the closed loop "
            'yet: use "cgmres" (the sweep and RHGM run the model-only reproductions)',
            path=scenario.source,
            key="planner.solver",
        )
    gait = plan_biped_walk(
        n_steps=g.n_steps, step_length=g.step_length, step_width=float(np.hypot(d[0], d[1])),
        lateral_step=g.lateral_step, turn_deg=g.turn, single_support=g.single_support,
        double_support=g.double_support, start_delay=g.start_delay, swing_height=g.swing_height,
        start=(float(mid[0]), float(mid[1])), start_yaw=yaw,
    )  # fmt: skip
    terrain = Terrain.from_config(scenario.terrain)
    if terrain.flat:
        terrain = None  # the feet's own height is the ground (bit-identical flat walks)
    elif scenario.planner.kind != "rhc":
        raise ScenarioError(
            "the preview baseline plans at one constant height on flat ground: walk on "
            'terrain (terrain.slope, terrain.step_height) with planner.kind = "rhc"',
            path=scenario.source,
            key="planner.kind",
        )
    else:
        q0 = _stance_on_terrain(robot, q0, data, terrain)
    com = robot.com_position(data)
    ground = float(mid[2]) if terrain is None else float(terrain.height(mid[0], mid[1]))
    stand = float(com[2] - ground)
    drop = walking_height(robot, q0, g.step_length)
    height = HeightProfile(stand=stand, walk=stand - drop, ramp_end=g.start_delay)
    if "multibody_zmp_offset" not in memo:
        memo["multibody_zmp_offset"] = multibody_zmp_offset(
            robot, q0, gait, ground=ground, height=height, terrain=terrain
        )
    offset = memo["multibody_zmp_offset"]
    track = ZmpTrack(gait, offset=offset, terrain=terrain)
    period = scenario.sim.control_period
    p = scenario.planner
    swing_rhc = None
    if p.kind == "rhc":
        settings = dict(height=height, dt=period, horizon=p.horizon, n_div=p.n_div, zeta=p.zeta,
                        gmres_iterations=p.gmres_iterations, ground=ground)  # fmt: skip
        if p.formulation == "appended":
            _check_appended(scenario, terrain)
            planner = AppendedPlanner(track, leg=leg_geometry(robot), **settings)
        else:
            planner = RhcPlanner(track, **settings)
        if p.swing_leg and p.formulation == "decoupled":
            if terrain is not None:
                raise ScenarioError(
                    "planner.swing_leg plans the swing over flat ground: set it false on "
                    "terrain (terrain.slope, terrain.step_height)",
                    path=scenario.source,
                    key="planner.swing_leg",
                )
            swing_rhc = SwingLegRhc([leg_geometry(robot)], [biped_hip_offset(robot)],
                                    dt=period)  # fmt: skip
            swing_rhc.warm_up()
    else:
        planner = PreviewPlanner(track, com[:2], height=height, ground=ground, dt=period)
    planner.warm_up(com, np.zeros(3))
    adjustment = StepAdjustment(enabled=g.adjust_steps)
    tr = scenario.tracking
    gains = WalkingGains(trunk_omega=tr.trunk_omega, w_trunk=tr.w_trunk,
                         swing_omega=tr.swing_omega, w_swing=tr.w_swing,
                         posture_omega=tr.posture_omega, w_posture=tr.w_posture,
                         cop_margin=tr.cop_margin)  # fmt: skip
    return WalkingController(
        robot, q0, gait, planner, control_period=period, ground=ground, gains=gains,
        adjustment=adjustment, terrain=terrain, swing_rhc=swing_rhc,
    )  # fmt: skip


def _check_appended(scenario: Scenario, terrain) -> None:
    """The appended formulation's limit, as a scenario error: flat ground."""
    if terrain is not None:
        raise ScenarioError(
            'planner.formulation = "appended" plans the swing over flat ground: use '
            '"decoupled" on terrain (terrain.slope, terrain.step_height)',
            path=scenario.source,
            key="planner.formulation",
        )


def biped_hip_offset(robot: Robot) -> tuple[float, float]:
    """(forward, up) [m] of the left hip's pitch axis from the CoM in the ``stand`` keyframe:
    the swing-leg RHC's hip offset. From the keyframe, not the run's (seeded, perturbed)
    start: the offset is a constant of the generated model, so a start of its own would
    compile a model of its own for every seed (some 10 s each)."""
    data = mujoco.MjData(robot.model)
    data.qpos[:] = robot.stand_qpos()
    mujoco.mj_kinematics(robot.model, data)
    mujoco.mj_comPos(robot.model, data)
    leg = robot.description.leg(MODEL_LEG)
    hip = data.xanchor[robot.model.joint(leg.hip_pitch).id] - robot.com_position(data)
    return float(hip[0]), float(hip[2])


def _stance_on_terrain(robot: Robot, q0: np.ndarray, data: mujoco.MjData, terrain) -> np.ndarray:
    """The stance q0 with each sole on the terrain under its centre (pitched with the slope),
    the trunk and the CoM where they are; ``data`` is left at the new stance's kinematics."""
    from zmpwalk.tracking import solve_stance_ik

    targets = []
    for name in robot.foot_names:
        pose = robot.foot_pose(data, name)
        p = pose.position
        rot = np.asarray(pose.rotation).reshape(3, 3)
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        z = float(terrain.height(p[0], p[1]))
        targets.append((np.array([p[0], p[1], z]), terrain.sole_rotation(yaw)))
    trunk = data.xmat[robot.index.trunk_body].reshape(3, 3).copy()
    com = robot.com_position(data)
    q = solve_stance_ik(robot, q0, targets, trunk, com)
    data.qpos[:] = q
    mujoco.mj_forward(robot.model, data)
    return q


def _swing_rhc_summary(ts: dict[str, np.ndarray], rhc: SwingLegRhc) -> dict[str, Any]:
    """The swing-leg RHC's ticks, residual and solve time (median, p99), and the swings it
    handed back to the path."""
    err, solve = ts["swing_opt_error"], ts["swing_solve_time"]
    solved = np.isfinite(err)

    def q(v, p):
        return float(np.quantile(v[solved], p)) if solved.any() else math.nan

    return {
        "ticks": int(solved.sum()),
        "opt_error_median": q(err, 0.5),
        "opt_error_p99": q(err, 0.99),
        "solve_time_median": q(solve, 0.5),
        "solve_time_p99": q(solve, 0.99),
        "fallbacks": rhc.fallbacks,
    }


def _appended_summary(ts: dict[str, np.ndarray], planner: AppendedPlanner) -> dict[str, Any]:
    """The appended RHC's residual (median, p99) over all ticks and over the single-support
    ones it solved, the residuals after its contact switches' solves (max), the planned
    swing sole's lowest height [m], and the swing ticks handed back to the path."""
    err = ts["opt_error"]
    switches = planner.switch_residuals
    swing = np.asarray(planner.swing_residuals, dtype=float)  # the appended problem's ticks

    def q(v, p):
        v = v[np.isfinite(v)]
        return float(np.quantile(v, p)) if v.size else math.nan

    return {
        "opt_error_median": q(err, 0.5),
        "opt_error_p99": q(err, 0.99),
        "swing_ticks": int(swing.size),
        "swing_opt_error_median": q(swing, 0.5),
        "swing_opt_error_p99": q(swing, 0.99),
        "switches": len(switches),
        "switch_residual_max": max(switches) if switches else math.nan,
        "min_planned_sole_height": planner.min_planned_sole_height,
        "fallbacks": planner.fallbacks,
    }


def _push_responses(scenario: Scenario, ts: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Each push's impulse and the robot's response in the second after it started."""
    out = []
    t = ts["t"]
    for d in scenario.disturbances:
        window = (t >= d.start) & (t < d.start + d.duration + 1.0)
        before = np.flatnonzero(t < d.start)
        entry: dict[str, Any] = {
            "body": d.body,
            "force": list(d.force),
            "start": d.start,
            "duration": d.duration,
            "impulse": float(np.linalg.norm(d.force) * d.duration),  # [N·s]
        }
        if window.any() and before.size:
            v0 = ts["com_velocity"][before[-1]]
            dv = np.linalg.norm(ts["com_velocity"][window] - v0, axis=1)
            entry["max_com_velocity_change"] = float(dv.max())  # [m/s]
            entry["max_tilt_deg"] = float(np.nanmax(ts["trunk_tilt"][window]))
            margin = ts["zmp_margin"][window]
            entry["min_zmp_margin"] = (
                float(np.nanmin(margin)) if np.isfinite(margin).any() else None
            )
        step = _step_after(ts, d.start)
        if step is not None:
            entry["step_after"] = step
        out.append(entry)
    return out


def _step_after(ts: dict[str, np.ndarray], start: float) -> dict[str, Any] | None:
    """The first biped touchdown (debounced phase) after ``start``: when, which foot, and
    where it landed relative to the other foot [m] (world x, y), as measured; a footstep
    the controller moved to catch a push shows here against the plan's step."""
    phase = ts.get("foot_phase")
    if phase is None or phase.shape[1] != 2:
        return None
    rows, feet = np.nonzero(phase[1:] & ~phase[:-1] & (ts["t"][1:, None] >= start))
    if not rows.size:
        return None
    # np.nonzero is row-major: the earliest touchdown comes first
    k, foot = int(rows[0]) + 1, int(feet[0])
    pos = ts["foot_position"][k]
    rel = pos[foot, :2] - pos[1 - foot, :2]
    return {"time": float(ts["t"][k]), "foot": BIPED_LEGS[foot],
            "relative_position": [float(rel[0]), float(rel[1])]}  # fmt: skip


def _heading_drift(ts, model: mujoco.MjModel, trunk: int, controller) -> float:
    """|final trunk yaw − the plan's final heading| [deg]."""
    data = mujoco.MjData(model)
    data.qpos[:] = ts["qpos"][-1]
    mujoco.mj_kinematics(model, data)
    rot = data.xmat[trunk].reshape(3, 3)
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    last = controller.gait.phases[-1]
    if isinstance(last, TrotPhase):
        planned = last.heading
    else:
        planned = 0.5 * (last.left.yaw + last.right.yaw)
    return abs(math.degrees(math.remainder(yaw - planned, 2 * math.pi)))


def _check_sway(scenario: Scenario, robot: Robot, controller: PostureController) -> None:
    """The sway keeps both (all) feet loaded: its LIPM ZMP stays between the feet."""
    gait = scenario.gait
    w = 2.0 * math.pi / gait.sway_period
    zmp_amplitude = gait.sway_amplitude * (1.0 + w * w * controller.com_height / controller.gravity)
    feet_y = controller.foot_positions[:, 1]
    c_y = controller.com0[1]
    reach = min(feet_y.max() - c_y, c_y - feet_y.min())  # lateral distance to the outer feet
    allowed = (1.0 - 2.0 * SWAY_MIN_LOAD) * reach
    if zmp_amplitude > allowed:
        a_max = allowed / (1.0 + w * w * controller.com_height / controller.gravity)
        raise ScenarioError(
            f"a sway of {gait.sway_amplitude:g} m every {gait.sway_period:g} s moves the ZMP "
            f"{zmp_amplitude:.3f} m sideways (CoM height {controller.com_height:.2f} m), beyond "
            f"the {allowed:.3f} m that keeps every foot loaded with ≥ "
            f"{100 * SWAY_MIN_LOAD:.0f} % of the weight: use gait.sway_amplitude ≤ "
            f"{a_max:.3f} or a longer gait.sway_period",
            path=scenario.source,
            key="gait.sway_amplitude",
        )


def _disturbance_bodies(scenario: Scenario, robot: Robot) -> list[int]:
    """Each disturbance's body id: ``"trunk"`` is the description's trunk, any other name a
    body of the model."""
    model = robot.model
    ids = []
    for i, d in enumerate(scenario.disturbances):
        if d.body == TRUNK:
            ids.append(robot.index.trunk_body)
            continue
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, d.body)
        if b < 0:
            names = [
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, j) for j in range(model.nbody)
            ]
            raise ScenarioError(
                f"unknown body {d.body!r}: expected {TRUNK!r} (the robot's trunk) or one of the "
                f"model's bodies ({', '.join(n for n in names if n and n != 'world')})",
                path=scenario.source,
                key=f"disturbances.{i}.body",
            )
        ids.append(b)
    return ids


# the kernels below call other modules' (solvers.base.all_finite, robot.write_foot_positions):
# numba's cache of a kernel does not follow an edit of another module's (clear the cache after
# one)
@numba.njit(cache=True)
def _send_and_log_state(ctrl, out, k, qpos, qvel, log_qpos, log_qvel) -> bool:
    """Row k of the state logs (K, nq) and (K, nv) from qpos and qvel, and ctrl copied into
    out (the motors' ``data.ctrl``) if every value is finite, in one call."""
    log_qpos[k] = qpos
    log_qvel[k] = qvel
    if not all_finite(ctrl):
        return False
    out[:] = ctrl
    return True


@numba.njit(cache=True)
def _physics_ok(warning_counts: np.ndarray, warnings0: int, qacc: np.ndarray) -> bool:
    """No MuJoCo warning since the start (their count still ``warnings0``) and a finite qacc."""
    return warning_counts.sum() == warnings0 and all_finite(qacc)


@numba.njit(cache=True)
def _log_tick(k, ctrl, com, com_velocity, momentum, zmp_ref, com_ref, saturated, geom_xpos,
              geom_xmat, foot_geoms, foot_depth, sole, base_position, level_height,
              trunk_rotation, log_ctrl, log_cog, log_com_velocity, log_momentum, log_zmp_ref,
              log_cog_ref, log_saturated, log_feet, log_base_height, log_trunk_z, xpos, xquat,
              bodies, log_body_pos, log_body_quat):  # fmt: skip
    """Row k of the loop's per-tick logs but the measurement's and the state's, in one call
    (a numpy row assignment costs some 0.3 µs in the loop, a kernel's argument 0.05 µs):
    ctrl (nu,), the CoM (3,), its velocity (3,), the angular momentum (3,), the references'
    ZMP (2,) and CoM (3,), the saturation flags (nu,) as given; the feet (nfeet, 3) as
    ``Robot.foot_positions`` (:func:`~zmpwalk.robot.write_foot_positions` of the geoms' poses
    geom_xpos (ngeom, 3), geom_xmat (ngeom, 9) and the robot's ``foot_points``); the base's
    height above a level ground (``ZmpMeter.level_height``) as ``ZmpMeter.plane_height``
    computes it there; the z component of the trunk's z axis (``trunk_rotation`` (9,)); the
    poses of ``bodies`` (B,) from xpos (nbody, 3) and xquat (nbody, 4), for the recording
    (B = 0 without one: the logs (0, 0, 3), (0, 0, 4)).

    Returns:
        The base's height [m] (NaN where ``ZmpMeter.plane_height`` decides: not written), and
        the trunk's z component.
    """
    log_ctrl[k] = ctrl
    log_cog[k] = com
    log_com_velocity[k] = com_velocity
    log_momentum[k] = momentum
    log_zmp_ref[k] = zmp_ref
    log_cog_ref[k] = com_ref
    log_saturated[k] = saturated
    write_foot_positions(geom_xpos, geom_xmat, foot_geoms, foot_depth, sole, log_feet[k])
    z = trunk_rotation[8]
    log_trunk_z[k] = z
    for j in range(bodies.shape[0]):
        b = bodies[j]
        log_body_pos[k, j] = xpos[b]
        log_body_quat[k, j] = xquat[b]
    height = base_position[2] - level_height  # NaN on a tilted plane
    if height != 0.0 and math.isfinite(height):
        log_base_height[k] = height
        return height, z
    return math.nan, z


WARM_UP_SPAN = 0.8  # [s] of the schedule a copy of the controller runs before the clock
WARM_UP_STRIDE = 0.01  # [s] between its updates (a swing's plan is ready 20 ms in)


def _warm_up(make_controller, data: mujoco.MjData, span: float, period: float) -> None:
    """Compile the controller's kernels (numba, on their first call; or load them from numba's
    cache) before the loop's clock starts: a controller made for it (``make_controller()``,
    as the run's) updates from the initial state every ``WARM_UP_STRIDE`` over the first
    ``span`` of its schedule (standing, then the first swings' code), so its kernels meet the
    loop's argument types. The run's controller and state are untouched. Without it a first
    run on an empty cache compiled some 20 s of kernels inside the loop (0.5x real time).

    The state stays the initial one, so the plans it makes are not the run's: its solvers may
    fall back or find a problem singular there; whatever it meets ends the warm-up, not the
    run (the kernels it did not reach compile in the loop)."""
    stride = max(1, round(WARM_UP_STRIDE / period))
    try:
        twin = make_controller()
        for k in range(0, int(span / period) + 1, stride):
            twin.update(data, k * period)
    except Exception:  # see the docstring: the twin's failures are not the run's
        return


def _warning_names(data: mujoco.MjData, before: np.ndarray) -> list[str]:
    now = np.array(data.warning.number)
    return [mujoco.mjtWarning(i).name for i in np.flatnonzero(now > before)]


def run_scenario(
    scenario: Scenario,
    *,
    recorder: Recorder = NullRecorder(),  # noqa: B008 (stateless)
    progress: Callable[[float, float], None] | None = None,
    stop: threading.Event | None = None,
) -> RunResult:
    """Run one closed-loop scenario.

    Faults end the run instead of being hidden (status ``diverged``, ``reason`` and
    ``stopped_at_tick`` in the summary): a MuJoCo warning or a non-finite acceleration during
    the tick's physics steps; a controller whose torques are non-finite for 10 ms in a row
    (such torques are never sent: the motors hold the previous tick's torques, each such tick
    counted in ``ctrl_rejected``); an RHC solver whose fallback failed too. The RHC solver
    falls back on an unusable update (non-finite, or residual above 1e3: over 40× the largest of
    the bundled walks, 22 in biped_push) to its previous solution shifted, else a re-initialisation
    (:class:`~zmpwalk.solvers.CGMRES`); ``solver_fallbacks`` counts those updates.

    Args:
        scenario: The validated scenario.
        recorder: Receives the run's arrays in batched calls at the end.
        progress: Called as ``progress(t_sim, duration)`` at most every 0.1 s of simulated
            time (and once at the end).
        stop: Once set, the loop stops before its next tick as on Ctrl-C (status
            ``interrupted``, the ticks done kept): a request (the CLI's SIGTERM) that, unlike
            an exception raised by a signal handler, never lands inside other code (a kernel
            compiling, a library's lock).

    Returns:
        Status, summary (``results.make_summary``), the per-tick arrays of README plus
        extras (``zmp_wbd``, ``contact_force_total``, ``foot_contact`` (raw, 2 % of the
        weight), ``foot_phase`` (debounced over 40 ms), ``foot_force``,
        ``com_velocity``, ``angular_momentum``, ``base_height``, ``trunk_tilt``,
        ``saturation``), and the compiled model simulated.

    Raises:
        ScenarioError: A disturbance names an unknown body, or the gait is not available.
        ModelError: The robot model is malformed or the variation does not apply.
    """
    robot = load_robot(scenario.robot, scenario.robot_variation, scenario.terrain)
    model = robot.model
    model.opt.timestep = scenario.sim.timestep
    idx = robot.index
    data = mujoco.MjData(model)
    initial_state(robot, data, scenario.seed, scenario.initial_perturbation)
    # the controller's stance starts from the perturbed state: it keeps the feet where they
    # are (put flat) and the trunk upright, so its reference is consistent with the ground
    # the controller's own model: the robot as designed (sole size and terrain are known to
    # it), without the plant-only errors mass_scale, com_offset and friction
    variation = scenario.robot_variation
    known = SimpleNamespace(sole_length=variation.sole_length, sole_width=variation.sole_width)
    nominal = load_robot(scenario.robot, known, scenario.terrain)
    stance = data.qpos.copy()

    memo: dict = {}

    def make_controller():  # the run's, and the warm-up's own
        made = _controller(scenario, nominal, stance.copy(), memo)
        solver = getattr(getattr(made, "planner", None), "solver", None)
        if isinstance(solver, CGMRES):
            solver.enable_fallback(max_residual=1e3)  # > 40× the largest residual of the walks
        return made

    controller = make_controller()
    solver = getattr(getattr(controller, "planner", None), "solver", None)
    swing_rhc = getattr(controller, "swing_rhc", None)
    planned = hasattr(controller, "last_plan")  # (a getattr's default costs a raise a tick)
    # start in that stance (the perturbed posture projected onto flat feet and an upright
    # trunk), so the start is consistent with the ground; the perturbation survives in the
    # foot placement, the heading and the posture's CoM
    data.qpos[:] = controller.stance_qpos
    _place_on_ground(robot, data)
    mujoco.mj_forward(model, data)
    dist_bodies = _disturbance_bodies(scenario, robot)
    plane = ground_plane(model, data, idx.floor_geom)

    period = scenario.sim.control_period
    n_sub = round(period / scenario.sim.timestep)
    n_ticks = max(1, round(scenario.duration / period))
    nq, nv, nu, nb, nf = model.nq, model.nv, model.nu, model.nbody, idx.nfeet
    ts: dict[str, np.ndarray] = {
        "t": np.zeros(n_ticks),
        "qpos": np.zeros((n_ticks, nq)),
        "qvel": np.zeros((n_ticks, nv)),
        "ctrl": np.zeros((n_ticks, nu)),
        "xfrc_applied": np.zeros((n_ticks, nb, 6)),
        "zmp_ref": np.zeros((n_ticks, 2)),
        "zmp_measured": np.full((n_ticks, 2), np.nan),
        "zmp_margin": np.full(n_ticks, np.nan),
        "support_polygon": np.full((n_ticks, POLYGON_SIZE, 2), np.nan),
        "cog_ref": np.zeros((n_ticks, 3)),
        "cog": np.zeros((n_ticks, 3)),
        "solver_time": np.full(n_ticks, np.nan),  # no solver in the posture controller
        "opt_error": np.full(n_ticks, np.nan),
        "swing_opt_error": np.full(n_ticks, np.nan),  # the swing-leg RHC's; NaN: not solved
        "swing_solve_time": np.full(n_ticks, np.nan),
        "solver_status": np.full(n_ticks, -1, dtype=np.int8),  # SolverStatus; −1: no solver
        "zmp_wbd": np.full((n_ticks, 2), np.nan),
        "contact_force_total": np.zeros((n_ticks, 3)),
        "foot_contact": np.zeros((n_ticks, nf), dtype=bool),
        "foot_force": np.zeros((n_ticks, nf, 3)),
        "foot_position": np.zeros((n_ticks, nf, 3)),
        "com_velocity": np.zeros((n_ticks, 3)),
        "angular_momentum": np.zeros((n_ticks, 3)),
        "external_force": np.zeros((n_ticks, 3)),
        "external_moment": np.zeros((n_ticks, 3)),
        "base_height": np.zeros(n_ticks),
        "trunk_tilt": np.zeros(n_ticks),
        "saturation": np.zeros(n_ticks, dtype=int),
    }
    base_height0 = _plane_height(plane, data.xpos[idx.base_body])
    meter = ZmpMeter(robot, data, plane)
    # logged per tick, turned into the trunk_tilt and saturation columns after the loop
    trunk_z = np.zeros(n_ticks)  # vertical component of the trunk's z axis
    saturated = np.zeros((n_ticks, nu), dtype=bool)
    # the robot's body poses for the recording, from the kinematics mj_step1 computes of each
    # tick's state (the same numbers as forward kinematics of the logged qpos after the loop,
    # at a tenth of its cost); none without a recording
    pose_bodies = np.asarray(
        [] if isinstance(recorder, NullRecorder) else idx.robot_bodies, dtype=np.int64
    )
    n_posed = n_ticks if pose_bodies.size else 0
    body_pos = np.zeros((n_posed, pose_bodies.size, 3))
    body_quat = np.zeros((n_posed, pose_bodies.size, 4))
    # each log is uniform: refill it with its value
    for log in (*ts.values(), trunk_z, saturated, body_pos, body_quat):
        if log.size:  # commits np.zeros' lazily mapped pages: the loop's memory stays flat
            log.fill(log.flat[0])
    upright = math.cos(FALL_TILT) + 1e-9  # a trunk z above this is tilted < 45° for certain
    status = RunStatus.OK
    reason = ""
    last_progress = -math.inf
    warning_counts = data.warning.number  # (mjNWARNING,) a live view of MuJoCo's counters
    warnings_start = warning_counts.copy()
    warnings0 = int(warnings_start.sum())
    # live views of what the loop reads and logs every tick (MjData's arrays do not move)
    qpos, qvel, ctrl, qacc = data.qpos, data.qvel, data.ctrl, data.qacc
    xfrc = data.xfrc_applied
    # and the rows it reads, as views made once (indexing a MuJoCo array makes a view each
    # time): robot.com_position and robot.momentum (after mj_subtreeVel), the base's position,
    # the trunk's rotation (9,) row-major, whose [8] is the z component of its z axis
    base = idx.base_body
    com, com_velocity = data.subtree_com[base], data.subtree_linvel[base]
    momentum, base_position = data.subtree_angmom[base], data.xpos[base]
    trunk_rotation = data.xmat[idx.trunk_body]
    # the logs written every tick, bound once (a dict lookup each costs as much as the copy)
    log_qpos, log_qvel, log_ctrl = ts["qpos"], ts["qvel"], ts["ctrl"]
    log_zmp, log_force, log_margin = ts["zmp_measured"], ts["contact_force_total"], ts["zmp_margin"]
    log_foot_force, log_contact = ts["foot_force"], ts["foot_contact"]
    log_polygon, log_feet = ts["support_polygon"], ts["foot_position"]
    log_cog, log_com_velocity, log_momentum = ts["cog"], ts["com_velocity"], ts["angular_momentum"]
    log_zmp_ref, log_cog_ref, log_base_height = ts["zmp_ref"], ts["cog_ref"], ts["base_height"]
    log_solve_time, log_opt_error = ts["solver_time"], ts["opt_error"]
    log_solver_status = ts["solver_status"]
    log_swing_error, log_swing_time = ts["swing_opt_error"], ts["swing_solve_time"]
    # pushes: the tick's forces are written to xfrc_applied, which nothing else writes (without
    # pushes it keeps its zeros and so does its log); a tick no push acts in keeps its rows of
    # zeros too: xfrc_applied's, and the external force and moment the sums of its zeros give
    # (+0: a −0 of the cross products plus the torques' +0 is +0)
    pushes = list(zip(scenario.disturbances, dist_bodies, strict=True))
    # the measurement's compiled parts, compiled (or loaded from numba's cache) before the
    # clock, also on a copy of the state lowered 1 cm into the ground: MuJoCo's contact fields
    # are strided views (numba's layout "A") with contacts and contiguous without (ncon = 0
    # at the start, the feet just on the ground), and a meter warmed without contacts alone
    # loaded a second version of its kernel at the loop's first tick with them (7 ms)
    twin = mujoco.MjData(model)
    mujoco.mj_copyData(twin, model, data)
    twin.qpos[idx.base_qpos + 2] -= 0.01
    mujoco.mj_forward(model, twin)
    rows = (np.empty(2), np.empty(3), np.empty((nf, 3)), np.empty(nf, dtype=bool),
            np.empty((POLYGON_SIZE, 2)))  # fmt: skip
    meter(*rows)
    ZmpMeter(robot, twin, plane)(*rows)
    robot.foot_positions(data)
    # the rest of the tick's logging, bound once: the feet's geoms (robot.foot_positions'
    # inputs) and the ground's height if level (else NaN: meter.plane_height decides)
    geom_xpos, geom_xmat = data.geom_xpos, data.geom_xmat
    foot_geoms, foot_depth, sole = robot.foot_points
    level_height = meter.level_height
    tick_logs = (log_ctrl, log_cog, log_com_velocity, log_momentum, log_zmp_ref, log_cog_ref,
                 saturated, log_feet, log_base_height, trunk_z, data.xpos, data.xquat,
                 pose_bodies, body_pos, body_quat)  # fmt: skip
    # (into row 0, which the first tick rewrites)
    _send_and_log_state(ctrl, ctrl, 0, qpos, qvel, log_qpos, log_qvel)
    _log_tick(0, ctrl, com, com_velocity, momentum, np.zeros(2), np.zeros(3),
              np.zeros(nu, dtype=bool), geom_xpos, geom_xmat, foot_geoms, foot_depth, sole,
              base_position, level_height, trunk_rotation, *tick_logs)  # fmt: skip
    _physics_ok(warning_counts, warnings0, qacc)
    _warm_up(make_controller, data, min(scenario.duration, WARM_UP_SPAN), period)
    wall0 = time.perf_counter()
    k = 0
    # the RHC's prediction over its horizon, kept every HORIZON_EVERY ticks for the recording
    # (preallocated at the first prediction, like the other logs: a long run's memory is flat)
    predictor = getattr(getattr(controller, "planner", None), "predict", None)
    n_horizon = 0
    horizon_t = np.full((n_ticks + HORIZON_EVERY - 1) // HORIZON_EVERY, np.nan)
    horizon_com: np.ndarray | None = None  # (len(horizon_t), N+1, 3)
    horizon_zmp: np.ndarray | None = None  # (len(horizon_t), N, 2)
    # non-finite torques are never sent: hold the previous ones; 10 ms in a row ends the run
    ctrl_rejected = 0
    ctrl_streak = 0
    ctrl_fault_limit = max(1, round(0.01 / period))
    clock = time.perf_counter
    # the stages' wall times [s]: planner, tracking, physics, measurement and logging
    planner_total = tracking_total = physics_total = measurement_total = 0.0
    stop_requested = stop.is_set if stop is not None else None
    # the enum members the loop compares with, bound once (an enum class's attribute costs
    # 0.1 µs a lookup)
    solver_diverged, diverged = SolverStatus.DIVERGED, RunStatus.DIVERGED
    # everything made so far (the models, the generated problems' sympy trees, the logs: some
    # 250 000 objects) out of the cyclic garbage collector's sight until the loop ends: its
    # full collections, triggered by the loop's short-lived objects, traversed them all (2-7
    # us a tick on biped_walk). The loop's own objects are still collected.
    gc.freeze()
    try:
        for k in range(n_ticks):
            if stop_requested is not None and stop_requested():
                raise KeyboardInterrupt  # handled below, as Ctrl-C
            t = k * period
            pushing = False
            if pushes:
                xfrc[:] = 0.0
                for d, b in pushes:
                    if d.start <= t < d.start + d.duration:
                        xfrc[b, :3] += d.force
                        pushing = True
            c0 = clock()
            out = controller.update(data, t)  # reads qpos, qvel of the state at t_k
            c1 = clock()
            # row k's state, as the controller read it (before mj_step1 checks it, and mj_step2
            # integrates it)
            if _send_and_log_state(out.ctrl, ctrl, k, qpos, qvel, log_qpos, log_qvel):
                ctrl_streak = 0
            else:  # data.ctrl keeps the previous tick's torques (zero before the first)
                ctrl_rejected += 1
                ctrl_streak += 1
            # the tick's first physics step, split: mj_step1 computes the kinematics and
            # contacts of the state, mj_step2 the constraint forces of this state and ctrl (the
            # ones an mj_forward gives, computed once instead of twice), then integrates; what
            # the measurement below reads (xpos, contacts, efc_force, subtree_com, cvel) stays
            # that of t_k
            p0 = clock()
            mujoco.mj_step1(model, data)
            mujoco.mj_step2(model, data)
            p1 = clock()
            other = meter.log(k, log_zmp, log_force, log_foot_force, log_contact, log_polygon,
                              log_margin)  # fmt: skip
            # robot.com_position and robot.momentum, read into the logs
            mujoco.mj_subtreeVel(model, data)
            reference = out.reference
            height, z = _log_tick(k, ctrl, com, com_velocity, momentum, reference.zmp,
                                  reference.com, out.saturated, geom_xpos, geom_xmat, foot_geoms,
                                  foot_depth, sole, base_position, level_height, trunk_rotation,
                                  *tick_logs)  # fmt: skip
            if height != height:  # not decided by the kernel (a tilted plane, a zero)
                log_base_height[k] = height = meter.plane_height(base_position)
            plan = controller.last_plan if planned else None
            planner_s = 0.0  # the planners' share of controller.update [s]
            if plan is not None:
                log_solve_time[k] = planner_s = plan.solve_time
                log_opt_error[k] = plan.opt_error
                log_solver_status[k] = plan.status
            if swing_rhc is not None:
                log_swing_error[k] = swing_rhc.opt_error
                log_swing_time[k] = swing_s = swing_rhc.solve_time
                if swing_s == swing_s:  # not NaN: the swing-leg RHC is planning too
                    planner_s += swing_s
            if predictor is not None and k % HORIZON_EVERY == 0:
                hc, hz = predictor(t)
                if horizon_com is None or horizon_zmp is None:
                    horizon_com = np.full((len(horizon_t), *np.shape(hc)), np.nan)
                    horizon_zmp = np.full((len(horizon_t), *np.shape(hz)), np.nan)
                horizon_t[n_horizon] = t
                horizon_com[n_horizon] = hc
                horizon_zmp[n_horizon] = hz
                n_horizon += 1
            if pushing:
                ts["xfrc_applied"][k] = xfrc
                f = xfrc[:, :3]
                arm = data.xipos - com
                ts["external_force"][k] = f.sum(axis=0)
                ts["external_moment"][k] = np.cross(arm, f).sum(axis=0) + xfrc[:, 3:].sum(axis=0)
            if progress is not None and t - last_progress >= 0.1:
                progress(t, scenario.duration)
                last_progress = t
            if ctrl_streak >= ctrl_fault_limit:
                status = diverged
                first = (k - ctrl_streak + 1) * period
                reason = (
                    f"the controller's torques were non-finite for {ctrl_streak} ticks from "
                    f"t = {first:.3f} s to {t:.3f} s (never sent: the previous ones were held)"
                )
                break
            if plan is not None and plan.status == solver_diverged:
                status = diverged
                reason = (
                    f"the RHC solver diverged at t = {t:.3f} s (residual {plan.opt_error:.3g}) "
                    "and neither its previous solution nor a re-initialisation was usable"
                )
                break
            # the exact tilt only near the limit: far above it, arccos is surely < 45°
            tilt = robot.trunk_tilt(data) if not z > upright else 0.0
            if other or tilt > FALL_TILT or height < FALL_HEIGHT_FRACTION * base_height0:
                status = RunStatus.FELL
                reason = (
                    "a robot geom other than a foot touches the ground"
                    if other
                    else f"trunk tilted {math.degrees(tilt):.0f}° (> 45°)"
                    if tilt > FALL_TILT
                    else f"base {height:.3f} m above the ground (< half of {base_height0:.3f} m)"
                )
                break
            c2 = clock()
            mujoco.mj_step(model, data, n_sub - 1)  # the tick's other steps, looped in C
            c3 = clock()
            planner_total += planner_s
            tracking_total += (c1 - c0) - planner_s
            physics_total += (c3 - c2) + (p1 - p0)
            measurement_total += (c2 - c1) - (p1 - p0)
            # MuJoCo counts warnings (and resets the state on a bad acceleration): checking the
            # counters once per tick catches every one of the tick's steps
            if not _physics_ok(warning_counts, warnings0, qacc):
                status = diverged
                names = _warning_names(data, warnings_start) or ["non-finite qacc"]
                reason = f"physics diverged between t = {t:.3f} s and {t + period:.3f} s: "
                reason += ", ".join(names)
                break
    except KeyboardInterrupt:
        status = RunStatus.INTERRUPTED
        reason = f"interrupted at t = {k * period:.3f} s"
        k -= 1
    finally:
        gc.unfreeze()
    wall = time.perf_counter() - wall0
    n_done = k + 1
    ts = {key: value[:n_done] for key, value in ts.items()}
    ts["t"][:] = np.arange(n_done) * period  # = k * period, row by row
    # Robot.trunk_tilt in degrees and the count of saturated motors, for every tick at once
    # (elementwise, so the same values as per tick)
    tilt_rad = np.arccos(np.clip(trunk_z[:n_done], -1.0, 1.0))
    ts["trunk_tilt"] = tilt_rad * (180.0 / math.pi)  # = math.degrees
    ts["saturation"] = saturated[:n_done].sum(axis=1, dtype=int)
    gravity = model.opt.gravity.copy()
    ts["zmp_wbd"] = _wbd_zmp(ts, robot.total_mass(), gravity, plane, period)
    # contact phases debounced over 40 ms (docs/method.md §6); foot_contact stays the raw per-tick
    # threshold, which is what the support polygon of the same row uses
    debounce_ticks = max(1, round(metrics_mod.TOUCHDOWN_DEBOUNCE / period))
    ts["foot_phase"] = metrics_mod.debounce(ts["foot_contact"], debounce_ticks)
    sim_time = n_done * period
    if progress is not None:
        progress(min(sim_time, scenario.duration), scenario.duration)

    quat = ts["qpos"][:, idx.base_qpos + 3 : idx.base_qpos + 7]
    w, x, y, z = quat.T
    ts["trunk_yaw"] = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))  # base = trunk
    values = metrics_mod.run_metrics(
        ts, mass=robot.total_mass(), gravity=float(np.linalg.norm(gravity))
    )
    values["realtime_factor"] = sim_time / wall if wall > 0 else math.nan
    values["solver_fallbacks"] = solver.fallbacks if isinstance(solver, CGMRES) else 0
    values["ctrl_rejected"] = ctrl_rejected
    if isinstance(controller, WalkingController | QuadrupedController):
        values["max_heading_drift_deg"] = _heading_drift(ts, model, idx.trunk_body, controller)
    if isinstance(controller, QuadrupedController):
        values.update(gait_metrics(ts, controller.gait, period))
    extra: dict[str, Any] = {
        "robot": robot.family,
        "robot_mass": robot.total_mass(),
        "simulated_time": sim_time,
        "wall_time": wall,
        "ticks": n_done,
        "controller": (
            "walking (planner + floating-base computed torque)"
            if isinstance(controller, WalkingController | QuadrupedController)
            else "posture (computed torque)"
        ),
        "gait": scenario.gait.kind,
        "formulation": scenario.planner.formulation,
        "solver_fallbacks": values["solver_fallbacks"],
        "ctrl_rejected": ctrl_rejected,
    }
    if swing_rhc is not None:
        extra["swing_leg_rhc"] = _swing_rhc_summary(ts, swing_rhc)
    appended = getattr(controller, "planner", None)
    if isinstance(appended, AppendedPlanner):
        extra["appended_rhc"] = _appended_summary(ts, appended)
    if scenario.disturbances:
        extra["pushes"] = _push_responses(scenario, ts)
    moved = getattr(controller, "adjustments", None)
    if moved is not None:  # the footsteps the walking controller moved, in order
        extra["footstep_adjustments"] = [dataclasses.asdict(a) for a in moved]
    if reason:
        extra["reason"] = reason
        extra["stopped_at_tick"] = n_done - 1
        extra["stopped_at_time"] = (n_done - 1) * period
    summary = make_summary(status, scenario, values, extra)
    if n_horizon and horizon_com is not None and horizon_zmp is not None:
        ts["horizon_t"] = horizon_t[:n_horizon]
        ts["horizon_com"] = horizon_com[:n_horizon]
        ts["horizon_zmp"] = horizon_zmp[:n_horizon]
    c_rec = clock()
    poses = (body_pos[:n_done], body_quat[:n_done]) if pose_bodies.size else None
    _record(recorder, ts, robot, scenario, controller, poses)
    summary["stage_times"] = {
        "planner": planner_total,
        "tracking": tracking_total,
        "physics": physics_total,
        "measurement": measurement_total,
        "recording": clock() - c_rec,
    }
    return RunResult(status=status, summary=summary, timeseries=ts, model=model,
                     robot=robot.description.to_json())  # fmt: skip


def _wbd_zmp(
    ts: dict[str, np.ndarray], mass: float, gravity: np.ndarray, plane: GroundPlane, dt: float
) -> np.ndarray:
    """(K, 2) ZMP from central differences of CoM velocity and angular momentum (see module)."""
    n = len(ts["t"])
    out = np.full((n, 2), np.nan)
    if n < 3:
        return out
    v, ang = ts["com_velocity"], ts["angular_momentum"]
    acc = (v[2:] - v[:-2]) / (2.0 * dt)  # (K-2, 3)
    dl = (ang[2:] - ang[:-2]) / (2.0 * dt)
    # the external wrench is piecewise constant over ticks: its mean over [t_{k-1}, t_{k+1}]
    f_ext = 0.5 * (ts["external_force"][:-2] + ts["external_force"][1:-1])
    m_ext = 0.5 * (ts["external_moment"][:-2] + ts["external_moment"][1:-1])
    for i in range(n - 2):
        p = zmp_from_dynamics(
            mass, ts["cog"][i + 1], acc[i], dl[i], gravity, plane, f_ext[i], m_ext[i]
        )
        out[i + 1] = p[:2]
    return out


def _record(
    recorder: Recorder,
    ts: dict[str, np.ndarray],
    robot: Robot,
    scenario,
    controller,
    poses: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """Hand the run to the recorder (``zmpwalk.run_record``), one batched call per signal;
    ``poses`` the robot bodies' positions and orientations per tick, if logged."""
    from zmpwalk.run_record import record_run
    from zmpwalk.scenario import scenario_to_toml

    footsteps: list[tuple[float, float, float]] = []
    gait = getattr(controller, "gait", None)
    if isinstance(gait, TrotGait):  # point feet: where each stands, then every touchdown
        points = [p for _, p in gait.phases[0].feet] + [p for _, p, _ in gait.footsteps]
        footsteps = [(x, y, 0.0) for x, y in points]
    elif gait is not None:
        first = gait.phases[0]
        feet = [first.left, first.right, *gait.footsteps]
        footsteps = [(f.position[0], f.position[1], f.yaw) for f in feet]
    sole = tuple(robot.sole_size(0)) if robot.index.foot_kind is FootKind.SOLE else None
    adjustments = [
        (a.t, a.position[0] - a.delta[0], a.position[1] - a.delta[1], *a.delta)
        for a in getattr(controller, "adjustments", ())
    ]
    record_run(
        recorder, ts, robot.model, robot_bodies=robot.index.robot_bodies,
        foot_names=robot.foot_names, actuator_names=robot.index.actuator_names,
        scenario_text=scenario_to_toml(scenario), footsteps=footsteps, sole=sole,
        adjustments=adjustments, body_poses=poses,
    )  # fmt: skip
