"""The seed's swing-leg RHC (§4) in the walking loop: the swing legs' joint plans every tick.

During each swing, :class:`SwingLegRhc` solves the seed's own swing-leg model
(:func:`zmpwalk.models.swing_leg.swing_leg_model`: the sagittal CoG with the ZMP input and the
swinging legs appended as 2-link legs, their hips receiving the CoG acceleration, each foot
kept above the floor by its slack variable; for one leg Table 3's 10 states and 6 inputs) by
C/GMRES, with Table 3's horizon (T_f = 0.1 s, 5 divisions, ζ = 450) growing from 0 at each
lift-off as the seed's T(t), in the walking direction's vertical plane. The biped appends its
swing leg, the trot its swinging diagonal pair (front leg, then rear). The leg is the linear
case of Table 3 (joint accelerations as inputs): with the nonlinear one (torques, eq. 4.15)
the first updates diverged at the weights the loop needs.

Its references come from the CoG RHC's plan (the CoG, its velocity and acceleration; the ZMP
of that motion) and from the swing path (the joint angles, rates and accelerations that put
each leg's end on it, by inverse kinematics from the planned hip). It re-plans from the
measured legs every tick.

Why a second RHC and not the legs appended to the 3D CoG RHC: the CoG needs a horizon of
about a step (1 s, 25 ms stages) and the leg Table 3's 0.1 s (a 0.6 s swing is 24 of the CoG's
stages wide); the 3D point mass with both legs appended (18 states, 11 inputs, 4 constraints,
tried first) took 0.8 ms per update and its residual did not settle at 10 GMRES iterations.
The coupling is the seed's: the legs' masses do not enter the CoG equations, so a leg sees the
CoG's motion and the CoG does not see the leg (here the CoG part of the leg model is held to
the CoG RHC's plan by its weights).

The tracker takes the plan's first input: each leg's Θ̈ (the model's joint rows of f(x, u))
gives its end's acceleration relative to the hip in the plane, J(Θ) Θ̈ + J̇ Θ̇
(:meth:`SwingLegRhc.end_acceleration`), which the tracker imposes on the foot relative to the
hip; the foot's lateral motion and its yaw stay on the gait's path (the leg is planar, as the
seed's).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from zmpwalk import _planner_kernels as _kernels
from zmpwalk._planner_kernels import PATH_COLUMNS, leg_paths, swing_params, swing_path
from zmpwalk.gait import Phase
from zmpwalk.models.point_mass import GRAVITY
from zmpwalk.models.swing_leg import SwingLeg, params_layout, swing_leg_model
from zmpwalk.ocp import compile_ocp
from zmpwalk.solvers import CGMRES, HorizonSchedule
from zmpwalk.solvers.base import CompiledParams, all_finite

__all__ = [
    "LegGeometry",
    "LocalPlan",
    "SwingLegRhc",
    "SwingLegSettings",
    "ankle_path",
    "ankle_path_spec",
    "leg_angles",
    "leg_path",
    "leg_paths",
    "local_plan",
    "relative_swing_task",
]

DELTA = 2e-3  # [s] the time step of the joint references' differences


@dataclass(frozen=True)
class LegGeometry:
    """The robot's leg as the swing-leg RHC sees it (the seed's Fig. 13 model).

    Attributes:
        lengths: (l1, l2) [m]: hip pitch axis to knee, knee to ankle.
        masses: (m1, m2) [kg] at the knee and the ankle (l_c = l, as Fig. 13): each lumped
            so that the link's gravity moment about its proximal joint is the robot's.
        sole: (forward, down) [m] of the sole's centre (the contact point) from the leg's end
            point (the biped's ankle, the quadruped's foot centre), in the foot's frame.
        knee: −1: the knee ahead of the hip-to-end line (θ2 ≤ 0, the biped's); +1: behind
            it (θ2 ≥ 0, the quadruped's).
    """

    lengths: tuple[float, float] = (0.5, 0.5)
    masses: tuple[float, float] = (2.0, 2.25)
    sole: tuple[float, float] = (0.02, 0.06)
    knee: float = -1.0


@dataclass(frozen=True)
class SwingLegSettings:
    """Horizon, solver and weights of the swing-leg RHC.

    Attributes:
        horizon, n_div, zeta: Table 3's T_f [s], divisions and ζ [1/s].
        growth: The horizon's growth from each lift-off ("linear": the seed's T(t)).
        min_horizon: The horizon [s] a plan needs before it drives the legs (until then,
            just after lift-off, the feet follow their paths).
        gmres_iterations: Krylov size per update.
        preconditioner: GMRES's (:class:`~zmpwalk.solvers.CGMRES`): ``"none"`` (the seed's
            plain C/GMRES) or ``"block-jacobi"`` (the stages' own blocks; the trot's pair: its
            60 unknowns then need a fifth of the iterations); refactor_every: the updates
            one factorisation of it serves.
        nonlinear: Joint torques as inputs (eq. 4.15); False: joint accelerations.
        margin: ε [m]: the ankle may go ε below its height over a flat sole on the ground, so
            the slack of a foot on the ground is √ε, never the singular 0.
        joints / joint_rates: Q (and S_f) of Θ towards the path's angles and of Θ̇.
        cog / cog_rates: Q (and S_f) of the CoG (x, z) and (ẋ, ż) towards the CoG RHC's plan.
        torque: R of u_θ; cog_acc: R of u_x, u_z − g and u_zmp.
        slack_rate / slack_acc: Q of ḋ and R of u_slack. The slack must be the cheapest way
            to meet the clearance's equation (R of u_slack well under those of u_z and u_θ):
            else the optimiser meets it by moving the CoG (measured: the model's CoG dipped
            4.5 cm in a swing with R(u_slack) = 1) or the leg.
        baumgarte: ω [1/s] of the clearance's stabilisation (k1 = 2ω, k0 = ω²).
    """

    horizon: float = 0.1
    growth: str = "linear"
    min_horizon: float = 0.02
    n_div: int = 5
    zeta: float = 450.0
    gmres_iterations: int = 16  # 20: every biped criterion the same, residual p99 5-8 % lower
    preconditioner: str = "none"
    refactor_every: int = 1
    nonlinear: bool = False
    margin: float = 0.02
    joints: float = 1e4
    joint_rates: float = 100.0
    cog: float = 1e3
    cog_rates: float = 10.0
    torque: float = 0.1
    cog_acc: float = 1.0
    slack_rate: float = 0.1
    slack_acc: float = 1e-3
    baumgarte: float = 20.0


def leg_angles(rel, rel_vel, lengths, knee: float = -1.0) -> tuple[float, float, float, float]:
    """(θ1, θ2, θ̇1, θ̇2) of a 2-link leg whose end is at ``rel`` (forward, up) from the
    hip, moving at ``rel_vel`` [m, m/s]; θ1 from the horizontal; ``knee`` as
    :class:`LegGeometry`'s (−1: knee forward, θ2 ≤ 0)."""
    l1, l2 = lengths
    return _kernels.leg_angles(float(rel[0]), float(rel[1]), float(rel_vel[0]),
                               float(rel_vel[1]), float(l1), float(l2), float(knee))  # fmt: skip


def local_plan(t: float, com, com_vel, com_acc, horizon: float, nodes: int = 6):
    """The CoG RHC's plan over the swing-leg RHC's short horizon, from its first input: the
    measured CoM moving with the planned acceleration ``com_acc`` (3,) held, in the layout
    of :meth:`~zmpwalk.planner.RhcPlanner.plan_states` (node times, states (nodes, 6),
    inputs (nodes − 1, 5) with u_z = c̈_z + g; the ZMP columns unused). Over 0.1 s this is
    the plan to within the change of its acceleration, and costs no second evaluation of
    the CoG RHC's horizon."""
    return _kernels.local_plan(float(t), np.asarray(com, dtype=float),
                               np.asarray(com_vel, dtype=float), np.asarray(com_acc, dtype=float),
                               float(horizon), int(nodes), GRAVITY)  # fmt: skip


class LocalPlan:
    """:func:`local_plan` into arrays of its own, re-filled at each call (a swing tick's plan
    without new arrays: numba's boxing of the three cost ~1 us a call)."""

    def __init__(self, horizon: float, nodes: int = 6):
        self.horizon = float(horizon)
        self.arrays = (np.zeros(nodes), np.zeros((nodes, 6)), np.zeros((nodes - 1, 5)))

    def __call__(self, t: float, com, com_vel, com_acc) -> tuple:
        """The plan at t (:func:`local_plan`'s layout), float64 arrays (3,) only; the same
        three arrays every call."""
        _kernels.local_plan_into(t, com, com_vel, com_acc, self.horizon, GRAVITY, *self.arrays)
        return self.arrays


def swing_positions(p0, p1, start: float, duration: float, times, height: float):
    """(K, 3) positions along the trackers' swing path at times, and the blend (K,): from p0
    to p1 (3,) by a minimum-jerk blend b(s) of s = (t − start) / duration (clamped to [0, 1]),
    plus height · sin²(π s) upwards (``walking.swing_path``, ``QuadrupedController``'s)."""
    return swing_path(np.asarray(p0, dtype=float), np.asarray(p1, dtype=float), float(start),
                      float(duration), np.asarray(times, dtype=float), float(height))  # fmt: skip


def leg_path(p0, p1, start: float, duration: float, height: float, *, yaw0: float = 0.0,
             yaw1: float = 0.0, back: float = 0.0, up: float = 0.0,
             depth: float = 0.0) -> NDArray[np.float64]:  # fmt: skip
    """(14,) a leg's swing path as :func:`leg_paths` evaluates it (the swing-leg RHC's
    ``paths`` rows): :func:`swing_positions` from p0 to p1 (3,), the end point ``back``
    behind it along the yaw blended from yaw0 to yaw1, ``up`` above it, ending ``depth``
    under p1 by the path's own blend."""
    spec = np.empty(PATH_COLUMNS)
    spec[0:3] = p0
    spec[3:6] = p1
    spec[6:] = (start, duration, height, yaw0, yaw1, back, up, depth)
    return spec


def ankle_path_spec(phase: Phase, ground: float, swing_height: float, sole, start=None,
                    start_yaw=None) -> NDArray[np.float64]:  # fmt: skip
    """(14,) the swing ankle's :func:`leg_path` along the tracker's swing path: the sole's
    centre from the lift-off point to the touchdown footstep on the ground, the ankle at
    ``sole`` (forward, down) [m] from it. ``start`` (3,) and ``start_yaw``: the sole's centre
    and yaw where the foot lifted off (the tracker's; default: the phase's lift-off footstep
    on the ground)."""
    a, b = phase.swing_from, phase.swing_to
    p0 = (a.position[0], a.position[1], ground) if start is None else start
    yaw0 = a.yaw if start_yaw is None else start_yaw
    return leg_path(p0, (*b.position, ground), phase.start, phase.duration, swing_height,
                    yaw0=yaw0, yaw1=b.yaw, back=sole[0], up=sole[1])  # fmt: skip


def ankle_path(
    phase: Phase, times, ground: float, swing_height: float, sole, start=None, start_yaw=None
) -> NDArray:
    """(K, 3) the swing ankle's world positions at times along :func:`ankle_path_spec`."""
    spec = ankle_path_spec(phase, ground, swing_height, sole, start, start_yaw)
    return leg_paths(spec[None], np.asarray(times, dtype=float))[:, 0]


def relative_swing_task(heading, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point, path, rel_acc):
    """A swing foot's task rows and targets with their sagittal part relative to the hip.

    In the vertical plane of ``heading`` (cos, sin) the foot's position rows ``jac`` and
    ``jac_dot`` (3, nv) become the foot's less the hip's (``hip_jac``, ``hip_jac_dot``),
    changed in place, and their target is the plan's relative acceleration ``rel_acc`` (3,)
    with no PD there (the swing-leg RHC re-plans from the measured leg each tick); across the
    plane the foot stays on ``path`` (position, velocity, acceleration (3,) each). ``point``
    (3,) is the foot's measured point. Returns the rows' target position, velocity and
    acceleration."""
    c, s = heading
    pos, vel, acc = path
    return _kernels.relative_swing_task(float(c), float(s), jac, jac_dot, hip_jac, hip_jac_dot,
                                        qvel, point, pos, vel, acc, rel_acc)  # fmt: skip


class SwingLegRhc:
    """The seed's swing-leg RHC for the swinging legs (module docstring): one leg for the
    biped, the diagonal pair (front, then rear) for the trotting quadruped.

    Args:
        legs: Each swinging leg as the model sees it (all of one robot: the same sole depth).
        hip_offsets: (o_f, o_z) [m] of each leg's hip from the CoG in the model.
        dt: Control period [s].
        settings: Horizon, solver and weights.
        max_residual: A plan whose residual exceeds it (or is not finite) is not used: the
            swing goes on along its path (``fallbacks`` counts such swings).
    """

    def __init__(
        self,
        legs: Sequence[LegGeometry],
        hip_offsets: Sequence[tuple[float, float]],
        *,
        dt: float,
        settings: SwingLegSettings = SwingLegSettings(),
        max_residual: float = 1e4,
    ):
        if len(legs) != len(hip_offsets) or not legs:
            raise ValueError("one hip offset per leg, at least one leg")
        if len({g.sole[1] for g in legs}) != 1:
            raise ValueError("the legs' soles must lie equally deep under their end points")
        self.legs = tuple(legs)
        self.settings = st = settings
        self.hip_offsets = np.array(hip_offsets, dtype=float).reshape(-1, 2)
        n = self.n = len(legs)
        model_legs = tuple(
            SwingLeg(name=f"leg{k}", hip_offset=tuple(self.hip_offsets[k]),
                     lengths=g.lengths, masses=g.masses)
            for k, g in enumerate(legs)
        )  # fmt: skip
        self.ocp = compile_ocp(swing_leg_model(model_legs, nonlinear=st.nonlinear))
        lay = self._layout = params_layout(model_legs)
        # state and input columns (swing_leg_model's order)
        self._th = 2 + 2 * np.arange(n)  # θ1 of each leg (θ2 next to it)
        self._w = 4 + 2 * n + 2 * np.arange(n)  # θ̇1 of each leg
        self._d = 4 + 4 * n + 2 * np.arange(n)  # d of each leg (ḋ next to it)
        self._ut = 3 + 2 * np.arange(n)  # u_θ1 of each leg
        self._ut2 = np.stack([self._ut, self._ut + 1], axis=1)  # (n, 2) u_θ1, u_θ2
        # the same columns as ints, for the per-tick reads (numpy's indices cost more)
        self._th_list, self._w_list = self._th.tolist(), self._w.tolist()
        self._ut_list = self._ut.tolist()
        base = np.asarray(self.ocp.default_params, dtype=float).copy()
        q = np.zeros(self.ocp.nx)
        q[0:2] = st.cog
        q[2 : 2 + 2 * n] = st.joints
        q[2 + 2 * n : 4 + 2 * n] = st.cog_rates
        q[4 + 2 * n : 4 + 4 * n] = st.joint_rates
        q[self._d + 1] = st.slack_rate  # no Q on d itself
        base[lay["q"]] = q
        # the terminal weight stands for one more stage's running cost: with the horizon
        # growing from 0, u = u_f − R⁻¹ f_uᵀ φ_x at T = 0, and a heavier S_f makes that
        # first input violent
        base[lay["sf"]] = q * (st.horizon / st.n_div)
        r = np.full(self.ocp.nu, st.cog_acc)
        r[3 : 3 + 2 * n] = st.torque
        r[3 + 2 * n :] = st.slack_acc
        base[lay["r"]] = r
        uf = np.zeros(self.ocp.nu)
        uf[1] = GRAVITY
        base[lay["uf"]] = uf
        base[lay["baumgarte"]] = np.tile([st.baumgarte**2, 2.0 * st.baumgarte], n)
        self._base = base
        self._xf, self._uf = lay["xf"].start, lay["uf"].start  # x_f's and u_f's first columns
        self._lengths = np.array([g.lengths for g in legs], dtype=float)  # (n, 2)
        self._knees = np.array([g.knee for g in legs], dtype=float)
        # each hip's measured position and velocity (forward, up) less the model's rigid hip
        # on its CoG (zero for one leg; for a pair, what the trunk's pitch and roll move)
        self._hip_dev = np.zeros((n, 2))
        self._hip_vel_dev = np.zeros((n, 2))
        self._t = 0.0  # the time of the measurement
        # the model's heights are above the floor the legs' end points must stay over: the
        # sole's depth under them, less the margin
        self.floor = legs[0].sole[1] - st.margin
        self.solver = CGMRES(
            self.ocp, HorizonSchedule(st.horizon, st.growth), n_div=st.n_div, dt=dt,
            zeta=st.zeta, gmres_iterations=st.gmres_iterations,
            preconditioner=st.preconditioner, refactor_every=st.refactor_every,
            params=CompiledParams(swing_params, self._param_args),
            init_continuation_steps=4,
            init_gmres_iterations=min(30, 2 * st.gmres_iterations),
        )  # fmt: skip
        self.max_residual = float(max_residual)
        self.fallbacks = 0  # swings handed back to their paths (see update)
        self.active = False  # whether this swing is being planned (no fallback yet)
        self.ready = False  # whether the last update's plan may drive the legs
        self.opt_error = self.solve_time = math.nan  # of the last update (NaN: none)
        self.x = np.zeros(self.ocp.nx)
        self.u = np.zeros(self.ocp.nu)
        self.heading = (1.0, 0.0)
        self.plane = 0.0
        self.shift = np.zeros(2)
        self._key: object = None
        self._paths = np.zeros((n, PATH_COLUMNS))
        self._plan: tuple | None = None  # the CoG RHC's plan of the tick
        self._vels = np.zeros((2 * n, 3))  # measure_jacobians' hip and end velocities

    # ------------------------------------------------------------------ state

    def measure(self, yaw: float, com, hips, ends, hip_vels, end_vels, plane: float) -> None:
        """The model's state from the measured CoM (3,) and each swinging leg's hip (pitch
        axis) and end point (the biped's ankle, the quadruped's foot centre), world
        positions and velocities (n, 3), in the heading plane of ``yaw``; ``plane`` is the
        ground height.

        The model's CoG is put where its hips are the measured ones less the model's
        offsets (on average, for two legs), so each leg's end point (and so its clearance)
        is the measured one; the CoG RHC's plan is moved by the same amount (``shift``)."""
        c, s = self._frame(yaw, plane)
        hips = np.asarray(hips, dtype=float).reshape(-1, 3)
        ends = np.asarray(ends, dtype=float).reshape(-1, 3)
        hip_vels = np.asarray(hip_vels, dtype=float).reshape(-1, 3)
        end_vels = np.asarray(end_vels, dtype=float).reshape(-1, 3)
        _kernels.swing_state(
            self.x, self.shift, self._hip_dev, self._hip_vel_dev, c, s,
            np.asarray(com, dtype=float), hips, ends, hip_vels, end_vels, self.plane,
            self.floor, self.hip_offsets, self._lengths, self._knees, self._th, self._w,
            self._d,
        )  # fmt: skip

    def measure_jacobians(self, yaw: float, com, points, jacs, qvel, plane: float) -> None:
        """:meth:`measure` from the legs' hips and end points ``points`` (2n, 3) (the hips
        first) and their position Jacobians ``jacs`` (2n, 3, nv) at the joint velocities
        ``qvel`` (nv,): the velocities J q̇ (numpy's np.dot, to the bit) and the state in one
        compiled call; float64 C-contiguous arrays only (the controller's own buffers)."""
        c, s = self._frame(yaw, plane)
        _kernels.swing_state_jacobians(
            self.x, self.shift, self._hip_dev, self._hip_vel_dev, self._vels, c, s, com, points,
            jacs, qvel, self.plane, self.floor, self.hip_offsets, self._lengths, self._knees,
            self._th, self._w, self._d,
        )  # fmt: skip

    def _frame(self, yaw: float, plane: float) -> tuple[float, float]:
        """The measurement's heading (cos, sin of ``yaw``) and ground height, kept."""
        self.heading = c_s = (math.cos(yaw), math.sin(yaw))
        self.plane = float(plane)
        return c_s

    # ------------------------------------------------------------------ references

    def _params(self, times) -> NDArray[np.float64]:
        """(K, np) stage parameters at times (K,): the CoG RHC's plan in the heading plane
        (x_f of the CoG, u_f of its accelerations and of the ZMP of its motion), the joint
        angles that put each end point on its path from its hip, as measured and moved as the
        plan moves the CoG, in x_f(Θ), their
        rates (central differences over ±DELTA) in x_f(Θ̇) and accelerations in u_f(u_θ): no
        lag behind the path. One compiled call (:func:`zmpwalk._planner_kernels.swing_params`),
        the paths evaluated inside it."""
        return swing_params(np.asarray(times, dtype=float), *self._param_args())

    def _param_args(self) -> tuple:
        """:func:`~zmpwalk._planner_kernels.swing_params`' arguments after the times, as of
        the last :meth:`measure` and :meth:`update` (C/GMRES calls the kernel inside its
        compiled update with them: :class:`~zmpwalk.solvers.base.CompiledParams`)."""
        c, s = self.heading
        plan_t, states, inputs = self._plan
        return (self._base, plan_t, states, inputs, c, s, self.shift, self.plane,
                self.plane + self.floor, self._paths, self.hip_offsets, self._lengths,
                self._knees, self._xf, self._uf, self._th, self._w, self._d, self._ut, DELTA,
                self._t, self.x, self._hip_dev, self._hip_vel_dev)  # fmt: skip

    # ------------------------------------------------------------------ update

    def update(self, t: float, key, paths, plan) -> None:
        """Re-plan at t from the last :meth:`measure`, along the CoG RHC's ``plan`` (its
        :meth:`~zmpwalk.planner.RhcPlanner.plan_states`, or :func:`local_plan`) and ``paths``
        ((n, 14), each leg's :func:`leg_path`: its end point's world reference). ``key`` names the
        swing (its lift-off time): a new one starts the solution afresh with the horizon
        growing from 0 there (the seed's T(t), Table 3), where the zero-horizon solution is
        exact. ``ready`` says whether the plan may drive the legs."""
        # checked when new (a swing's paths are one array, passed every tick: an array's shape
        # and dtype cannot change in place)
        if paths is not self._paths and (
            paths.shape != (self.n, PATH_COLUMNS) or paths.dtype != np.float64
        ):
            raise ValueError(f"paths must be ({self.n}, {PATH_COLUMNS}) floats (leg_path rows)")
        self._plan = plan
        self._paths = paths
        self._t = float(t)
        if key != self._key:  # a new swing (a footstep adjustment keeps the key)
            self._key = key
            self.solver.horizon = replace(self.solver.horizon, t0=float(key))
            self._restart(t)
            self.active = True
        self.opt_error = self.solve_time = math.nan
        self.ready = False
        if not self.active:
            return
        start = time.perf_counter()
        u = self.solver.update(t, self.x)
        self.solve_time = time.perf_counter() - start
        self.opt_error = float(self.solver.opt_error)
        if not (all_finite(u) and self.opt_error <= self.max_residual):
            self.active = False  # the rest of this swing follows the path
            self.fallbacks += 1
            return
        self.u = u
        # a plan drives the legs once its horizon has grown to min_horizon: just after
        # lift-off (T ≈ 0) it is myopic and its residual still settling (the update's
        # horizon_length is T(t))
        self.ready = self.solver.horizon_length >= self.settings.min_horizon - 1e-12

    @property
    def task_columns(self) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """What a compiled swing task reads of the model, fixed at construction: each leg's
        θ1 state column (θ2 next to it), θ̇1 state column and u_θ1 input column (n,), and its
        links (n, 2) (:func:`~zmpwalk._quadruped_kernels.pair_swing_tasks`)."""
        return self._th, self._w, self._ut, self._lengths

    def warm_up(self) -> None:
        """Compile the solver's kernels (numba, on their first call; or load them from its
        cache) outside the loop: a swing started at its first update (horizon 0: the
        zero-horizon solution) and one started before it (a horizon already grown:
        initialise's Newton steps, met in the loop when a swing's first tick falls after its
        lift-off), a leg hanging under its hip; then forget them (counters included)."""
        n = self.n
        o = self.hip_offsets
        hips = np.column_stack((o[:, 0], np.zeros(n), 1.0 + o[:, 1]))  # the CoG at 1 m
        reach = 0.8 * sum(self.legs[0].lengths)
        ends = hips - np.array([0.0, 0.0, reach])
        self.measure(0.0, (0.0, 0.0, 1.0), hips, ends, np.zeros((n, 3)), np.zeros((n, 3)), 0.0)
        plan = local_plan(0.0, (0.0, 0.0, 1.0), np.zeros(3), np.zeros(3), self.settings.horizon)
        still = np.array([leg_path(end, end, 0.0, 1.0, 0.0) for end in ends])  # held in place
        self.update(0.0, 0.0, still, plan)
        self.update(0.01, 0.005, still, plan)
        self.solver.reset()
        self._key = None
        self.active = self.ready = False
        self.fallbacks = 0
        self.opt_error = self.solve_time = math.nan

    def idle(self) -> None:
        """No swing this tick (double support): no plan, nothing to report."""
        self.opt_error = self.solve_time = math.nan

    def _restart(self, t: float) -> None:
        """Solve the zero-horizon problem afresh, from the reference inputs: Newton from
        u = 0 (the solver's own start) sits on u_z = 0, where the ZMP constraint
        degenerates, and sometimes ends on a wrong root."""
        ocp, solver = self.ocp, self.solver
        guess = np.zeros((solver.n_div, ocp.nu + ocp.nc))
        guess[:, : ocp.nu] = self._params(np.array([t]))[0, self._layout["uf"]]
        solver.reset()
        solver.warm_start(guess)
        solver.initialise(t, self.x)

    def joint_accelerations(self) -> NDArray[np.float64]:
        """(n, 2) Θ̈ [rad/s²] of the last plan's first input: the model's joint rows of
        f(x, u) (the forward dynamics of the torques, eq. 4.15, or u_θ itself)."""
        if not self.settings.nonlinear:  # the linear leg's inputs are its accelerations
            return self.u[self._ut2]
        f = self.ocp.dynamics(self.x, self.u)  # f does not depend on the parameters
        return np.stack([f[self._w], f[self._w + 1]], axis=1)

    def swing_task(self, k: int, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point, path):
        """Leg k's end's task relative to its hip (:func:`relative_swing_task`, ``jac`` and
        ``jac_dot`` changed in place) with the last plan's :meth:`end_acceleration` as its
        target, in one compiled call for the linear leg (its Θ̈ are the plan's inputs): the
        two calls' Python cost twice a trot's swing tick as much as their arithmetic."""
        if self.settings.nonlinear:
            return relative_swing_task(self.heading, jac, jac_dot, hip_jac, hip_jac_dot, qvel,
                                       point, path, self.end_acceleration(k))  # fmt: skip
        m = self._ut_list[k]
        u = self.u
        l1, l2 = self.legs[k].lengths
        c, s = self.heading
        pos, vel, acc = path
        return _kernels.swing_task(self.x, self._th_list[k], self._w_list[k], float(u[m]),
                                   float(u[m + 1]), l1, l2, float(c), float(s), jac, jac_dot,
                                   hip_jac, hip_jac_dot, qvel, point, pos, vel, acc)  # fmt: skip

    def end_acceleration(self, k: int) -> NDArray[np.float64]:
        """(3,) leg k's end point's world acceleration relative to its hip [m/s²] in the last
        plan, in the heading plane (no lateral part): J(Θ) Θ̈ + J̇ Θ̇ at the measured Θ, Θ̇.
        (The hip's own acceleration is the CoG RHC's and the tracker's business: the seed's
        hip receives the CoG's.)"""
        a1, a2 = self.joint_accelerations()[k].tolist()
        l1, l2 = self.legs[k].lengths
        c, s = self.heading
        return _kernels.end_acceleration(self.x, self._th_list[k], self._w_list[k], a1, a2,
                                         l1, l2, c, s)  # fmt: skip
