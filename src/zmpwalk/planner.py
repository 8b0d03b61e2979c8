"""CoG/ZMP planners for the closed loop: the seed's RHC and the preview-control baseline.

Each control tick a planner receives the measured CoM state and returns a :class:`Plan`: the
CoM acceleration to realise now, the ZMP reference it implies, and the CoM reference.

- :class:`RhcPlanner` (the seed's method, Fig. 10's upper block): the 3D point mass of
  :func:`zmpwalk.models.point_mass.point_mass_3d`, ZMP as an input under its equality
  constraint, solved every tick by C/GMRES from the *measured* CoM position and velocity (it
  re-plans; nothing is precomputed). The footstep plan enters as stage parameters along the
  horizon: u_f(u_zmp) is the gait's ZMP target at t + τ, heavily weighted, and the CoG target
  x_f(x, y) is the same point, lightly weighted (it keeps the CoG over its support without
  fighting the ZMP). The plan's acceleration is the solution's first input (u_x, u_y, u_z − g);
  its ZMP is u_zmp.
- :class:`PreviewPlanner` (the baseline of the comparison): Kajita's ZMP preview control on the
  linear inverted pendulum at constant height (:mod:`zmpwalk.preview`), run open loop as a
  pattern generator; the tracking layer's CoM feedback follows it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from zmpwalk._planner_kernels import (
    cog_params,
    end_acceleration,
    horizon_plan,
    interp_pair,
    leg_angles,
    leg_paths,
    plan_nodes,
)
from zmpwalk.gait import BipedGait
from zmpwalk.leg_planner import leg_path, relative_swing_task
from zmpwalk.models.appended import APPENDED_PARAMS, appended_model
from zmpwalk.models.point_mass import GRAVITY, SPATIAL_PARAMS, point_mass_3d
from zmpwalk.models.swing_leg import SwingLeg
from zmpwalk.ocp import compile_ocp
from zmpwalk.preview import PreviewController, preview_gains
from zmpwalk.solvers import CGMRES, HorizonSchedule
from zmpwalk.solvers.base import CompiledParams, SolverStatus, node_times_into

__all__ = [
    "AppendedPlanner",
    "AppendedWeights",
    "HeightProfile",
    "Plan",
    "PreviewPlanner",
    "RhcPlanner",
    "RhcWeights",
    "ZmpTrack",
]


# made every tick: slots, not frozen (a frozen dataclass's __init__ sets each field through
# object.__setattr__, ~0.8 us more a construction); treat it as read-only
@dataclass(slots=True)
class Plan:
    """The planner's output at one tick.

    Attributes:
        com: (3,) CoM reference [m]; com_vel (3,) [m/s]; com_acc (3,) [m/s²] to realise now.
        zmp: (2,) ZMP reference [m] (the plan's ZMP: RHC's u_zmp, the preview's cart-table ZMP).
        feedback: Whether the tracking layer should add CoM feedback towards ``com``/``com_vel``
            (the preview pattern runs open loop; the RHC re-plans from the measured state).
        solve_time: Wall time of the update [s]; opt_error: its optimality residual (NaN for
            the preview). status: the solver status (0 OK, see ``SolverStatus``).
    """

    com: NDArray[np.float64]
    com_vel: NDArray[np.float64]
    com_acc: NDArray[np.float64]
    zmp: NDArray[np.float64]
    feedback: bool
    solve_time: float = math.nan
    opt_error: float = math.nan
    status: int = 0


class ZmpTrack:
    """The gait's ZMP target as a piecewise-linear table, evaluated fast (np.interp).

    Sampled at every 1 ms and at each phase boundary; the target is linear between phase
    boundaries (and the start/end rest), so the table reproduces it exactly there.
    """

    def __init__(self, gait: BipedGait, resolution: float = 1e-3, offset=None, terrain=None):
        knots = [p.start for p in gait.phases] + [gait.duration]
        knots += [gait.phases[0].start + gait.start_delay, gait.duration - gait.start_delay]
        grid = np.arange(0.0, gait.duration + resolution, resolution)
        t = np.unique(np.clip(np.concatenate([grid, knots]), 0.0, gait.duration))
        self.t = t
        self.target = gait.zmp_target(t)
        self.offset = np.zeros_like(self.target)
        if offset is not None:
            ot, ov = offset
            self.offset = np.stack([np.interp(t, ot, ov[:, 0]), np.interp(t, ot, ov[:, 1])], -1)
        self.xy = self.target - self.offset
        # contiguous columns: np.interp would copy a strided column of the table every call
        self._x, self._y = (np.ascontiguousarray(c) for c in self.xy.T)
        self._ox, self._oy = (np.ascontiguousarray(c) for c in self.offset.T)
        # the ZMP plane's height along the walk (None: flat ground, the planner's constant)
        self.terrain = terrain
        self.ground = None if terrain is None else self._ground(gait, terrain, t)

    @staticmethod
    def _knots(gait: BipedGait) -> NDArray[np.float64]:
        knots = [p.start for p in gait.phases] + [gait.duration]
        knots += [gait.phases[0].start + gait.start_delay, gait.duration - gait.start_delay]
        return np.unique(np.clip(knots, 0.0, gait.duration))

    @classmethod
    def _ground(cls, gait: BipedGait, terrain, times) -> NDArray[np.float64]:
        """(K,) the ZMP plane's height at times: the stance footstep's ground in single
        support, blended linearly between the feet's grounds as the target moves from foot to
        foot (so a step's edge between two footsteps is no jump)."""
        knots = cls._knots(gait)
        values = np.empty(len(knots))
        for k, tk in enumerate(knots):
            phase = gait.phase_at(float(tk) - 1e-9 if tk > 0 else float(tk))
            target = gait.zmp_target(float(tk))
            a, b = np.array(phase.left.position), np.array(phase.right.position)
            ha, hb = float(terrain.height(a[0], a[1])), float(terrain.height(b[0], b[1]))
            d = b - a
            s = float(np.clip((target - a) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
            values[k] = (1.0 - s) * ha + s * hb
        return np.interp(times, knots, values)

    def ground_at(self, times) -> NDArray[np.float64]:
        """The ZMP plane's height [m] at times (terrain only)."""
        return np.interp(times, self.t, self.ground)

    def retarget(self, gait: BipedGait, after: float) -> None:
        """Take the targets of an adjusted gait from ``after`` [s] on (in place; the table's
        times and the multibody offset stay). The target is linear between the knots (phase
        boundaries and the start and end rests), so evaluating the gait there and
        interpolating onto the table is exact and costs a few dozen evaluations, not one per
        row."""
        knots = self._knots(gait)
        values = gait.zmp_target(knots)  # (M, 2)
        rows = self.t >= after
        for i in range(2):
            self.target[rows, i] = np.interp(self.t[rows], knots, values[:, i])
        self.xy = self.target - self.offset
        self._x, self._y = (np.ascontiguousarray(c) for c in self.xy.T)
        if self.terrain is not None:
            self.ground[rows] = self._ground(gait, self.terrain, self.t[rows])

    def offset_at(self, t: float) -> NDArray[np.float64]:
        """(2,) the multibody ZMP offset expected at t (what the point mass does not see)."""
        return np.array([np.interp(t, self.t, self._ox), np.interp(t, self.t, self._oy)])

    def __call__(self, times) -> NDArray[np.float64]:
        """(K, 2) the point mass's ZMP targets at times (the gait's, less the offset):
        np.interp's values, the knots searched forward (:func:`interp_pair`)."""
        ts = np.asarray(times, dtype=float)
        flat = np.ascontiguousarray(ts.reshape(-1))
        return interp_pair(flat, self.t, self._x, self._y).reshape(*ts.shape, 2)


@dataclass(frozen=True)
class HeightProfile:
    """CoG height above the ground along a walk [m]: ``stand`` at t = 0, lowered smoothly
    (minimum jerk) to ``walk`` by ``ramp_end`` (the start delay), held after."""

    stand: float
    walk: float
    ramp_end: float

    def __call__(self, times) -> NDArray[np.float64]:
        ts = np.asarray(times, dtype=float)
        if self.ramp_end <= 0:
            return np.full(ts.shape, self.walk)
        s = np.clip(ts / self.ramp_end, 0.0, 1.0)
        return self.stand + (self.walk - self.stand) * s**3 * (10 - 15 * s + 6 * s * s)


@dataclass(frozen=True)
class RhcWeights:
    """Weights of the RHC's cost (diagonal; see ``point_mass_3d``).

    Attributes:
        zmp: R of u_zmp towards the ZMP target (dominant: the ZMP follows the footstep plan).
        com_xy: Q and S_f of the CoG (x, y) towards the ZMP target (light).
        com_z: Q and S_f of the CoG height towards its nominal value.
        vel_xy / vel_z: Q of the CoG velocity (damping of the plan), S_f uses 10×.
        acc: R of u_x, u_y and of u_z − g.
    """

    zmp: float = 3000.0
    com_xy: float = 1.0
    com_z: float = 1000.0
    vel_xy: float = 0.1
    vel_z: float = 100.0
    acc: float = 1.0


class RhcPlanner:
    """The seed's RHC on the 3D point mass, C/GMRES every tick (see the module docstring).

    Args:
        track: The gait's ZMP target.
        height: Nominal CoM height above the ground [m] (the CoG target z_f).
        dt: Control period [s]. horizon: T [s]. n_div: N. zeta: ζ [1/s].
        gmres_iterations: Krylov size per update.
        ground: Ground height under the robot [m] (flat ground); on terrain (the track's
            ``ground``) the point mass's height is above the ZMP plane of the tick instead,
            and the CoG target along the horizon follows the plane's height there.
    """

    def __init__(
        self,
        track: ZmpTrack,
        *,
        height: float | HeightProfile,
        dt: float,
        horizon: float = 1.0,
        n_div: int = 20,
        zeta: float | None = None,
        gmres_iterations: int = 10,
        weights: RhcWeights = RhcWeights(),
        ground: float = 0.0,
    ):
        self.track = track
        self.ground = float(ground)
        if not isinstance(height, HeightProfile):
            height = HeightProfile(float(height), float(height), 0.0)
        self.height = height
        definition = point_mass_3d(height=height.walk)
        self.ocp = compile_ocp(definition)
        idx = {n: i for i, n in enumerate(SPATIAL_PARAMS)}
        base = np.asarray(definition.default_params, dtype=float).copy()
        w = weights
        base[idx["xf_z"]] = height.walk
        for name, value in (
            ("q_x", w.com_xy), ("q_y", w.com_xy), ("q_z", w.com_z),
            ("q_dx", w.vel_xy), ("q_dy", w.vel_xy), ("q_dz", w.vel_z),
            ("sf_x", w.com_xy), ("sf_y", w.com_xy), ("sf_z", w.com_z),
            ("sf_dx", 10 * w.vel_xy), ("sf_dy", 10 * w.vel_xy), ("sf_dz", 10 * w.vel_z),
            ("r_u_x", w.acc), ("r_u_y", w.acc), ("r_u_z", w.acc),
            ("r_u_zmp_x", w.zmp), ("r_u_zmp_y", w.zmp), ("support_w", 0.0),
        ):  # fmt: skip
            base[idx[name]] = value
        self._base = base
        self._cols = np.array([idx["uf_u_zmp_x"], idx["uf_u_zmp_y"], idx["xf_x"], idx["xf_y"],
                               idx["xf_z"]])  # fmt: skip
        self._iz = idx["xf_z"]
        # on flat ground the parameters are cog_params' alone, called inside the update
        flat = track.ground is None
        params = CompiledParams(cog_params, self._cog_args) if flat else self._params
        self.solver = CGMRES(
            self.ocp,
            HorizonSchedule(horizon, "fixed"),
            n_div=n_div,
            dt=dt,
            zeta=zeta,
            gmres_iterations=gmres_iterations,
            params=params,
        )
        self._state = np.zeros(6)
        self._plane = self.ground  # the tick's ZMP plane height [m]
        n = self.solver.n_div  # plan_states' arrays
        self._plan = (np.zeros(n + 1), np.zeros((n + 1, 6)), np.zeros((n, 5)))

    def predict(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The plan over the horizon from the last update's state: CoM (N+1, 3) in the world
        frame [m] and the robot's expected ZMP (N, 2) [m] (the point mass's plus the offset)."""
        states, inputs = self.solver.predicted(t, self._state)
        track = self.track
        return horizon_plan(states, inputs, self._plane, t, self.solver.horizon(t), track.t,
                            track._ox, track._oy)  # fmt: skip

    def plan_states(self, t: float):
        """The last update's plan over its horizon: node times (N+1,), the point mass's
        states (N+1, 6) [x, y, z, ẋ, ẏ, ż] in the world frame and its inputs (N, 5)
        [u_x, u_y, u_z, u_zmp_x, u_zmp_y] (the point mass's ZMP, without the offset). The
        same three arrays every call, re-filled (the swing-leg RHC reads them within its
        update; a copy each cost ~2 us a tick)."""
        solver = self.solver
        X, T = solver.rollout(t, self._state)
        times, states, inputs = self._plan
        node_times_into(t, T, times)
        plan_nodes(X, solver.U, solver.substeps, self._plane, states, inputs)
        return self._plan

    def warm_up(self, com, com_vel) -> None:
        """Compile the solver's kernels (numba, on their first call; or load them from its
        cache) outside the loop: one update from the given state and one :meth:`predict` (the
        loop's recording calls it from its first tick on), then forget them (the next update
        starts afresh)."""
        self.update(0.0, com, com_vel)
        self.predict(0.0)
        self.solver.reset()

    def _cog_args(self) -> tuple:
        """:func:`~zmpwalk._planner_kernels.cog_params`' arguments after the times: the ZMP
        track's table as it is now (a footstep adjustment replaces it), the height profile."""
        track, height = self.track, self.height
        return (self._base, track.t, track._x, track._y, self._cols, height.stand, height.walk,
                height.ramp_end)  # fmt: skip

    def _params(self, times) -> NDArray[np.float64]:
        """(K, np) stage parameters at times (K,): the ZMP target in u_f(u_zmp) and x_f(x, y),
        the height profile in x_f(z) (one compiled call: :mod:`zmpwalk._planner_kernels`),
        on uneven ground plus its height under the ZMP target less the tick's plane."""
        p = cog_params(np.asarray(times, dtype=float), *self._cog_args())
        if self.track.ground is not None:
            p[:, self._iz] += self.track.ground_at(times) - self._plane
        return p

    def update(self, t: float, com, com_vel) -> Plan:
        """Re-plan from the measured CoM position and velocity (world frame) at time t."""
        s = self._state
        s[:3] = com
        if self.track.ground is not None:
            self._plane = float(self.track.ground_at(t))
        s[2] -= self._plane
        s[3:] = com_vel
        start = time.perf_counter()
        u = self.solver.update(t, s)
        elapsed = time.perf_counter() - start
        ux, uy, uz, a, b = u.tolist()  # floats: numpy's scalars cost more per operation
        return Plan(
            com=np.array(com, dtype=float),
            com_vel=np.array(com_vel, dtype=float),
            com_acc=np.array([ux, uy, uz - GRAVITY]),
            zmp=self._input_zmp(t, a, b),
            feedback=False,
            solve_time=elapsed,
            opt_error=float(self.solver.opt_error),
            status=int(self.solver.status),
        )

    def _input_zmp(self, t: float, a: float, b: float) -> NDArray[np.float64]:
        """(2,) the plan's ZMP at t from the first input's ZMP columns (a, b): here the ZMP
        itself; a problem whose inputs parametrise the ZMP (the trot's line) maps them."""
        return np.array([a, b])


class PreviewPlanner:
    """Kajita's preview control on the LIPM at constant height (the baseline).

    Args:
        track: The gait's ZMP target. com_xy: initial CoM (x, y) [m]. height: the CoG height
            above the ground (the LIPM's z_c is its walking value). ground: ground height [m].
            dt: control period [s].
        preview_time: Preview window [s].
    """

    def __init__(self, track: ZmpTrack, com_xy, *, height: HeightProfile, ground: float,
                 dt: float, preview_time: float = 1.6):  # fmt: skip
        self.track = track
        self.dt = float(dt)
        self.gains = preview_gains(dt, height.walk, preview_time=preview_time)
        self.controller = PreviewController(self.gains, com_xy)
        self.height = height
        self.ground = float(ground)
        self._offsets = np.arange(self.gains.n_preview + 1) * self.dt

    def update(self, t: float, com=None, com_vel=None) -> Plan:
        """Advance the pattern by one tick from time t (the measured state is not used)."""
        start = time.perf_counter()
        state, zmp = self.controller.state.copy(), self.controller.zmp()  # the pattern at t
        self.controller.step(self.track(t + self._offsets))  # ... and its next tick
        elapsed = time.perf_counter() - start
        h = float(self.height(t))
        dh = (float(self.height(t + 1e-3)) - float(self.height(t - 1e-3))) / 2e-3
        ddh = (float(self.height(t + 1e-3)) - 2 * h + float(self.height(t - 1e-3))) / 1e-6
        return Plan(
            com=np.array([state[0, 0], state[1, 0], self.ground + h]),
            com_vel=np.array([state[0, 1], state[1, 1], dh]),
            com_acc=np.array([state[0, 2], state[1, 2], ddh]),
            zmp=zmp,
            feedback=True,
            solve_time=elapsed,
        )

    def warm_up(self, com, com_vel) -> None:
        """Nothing to compile."""


@dataclass(frozen=True)
class AppendedWeights:
    """Weights of the appended swing leg's cost (:func:`~zmpwalk.models.appended.appended_model`)
    and its clearance.

    Attributes:
        end: Q of the leg's end point (the ankle) towards its swing path, forward and up
            [1/m²]: heavy, as the path is where the foot must be at touchdown.
        end_vel: Q of its velocity towards the path's.
        terminal: S_f of the end point's terms as a multiple of one stage's (T/N) Q.
        joint_rates: Q of Θ̇ (damping of the plan); slack_rate: Q of ḋ.
        torque: R of the torque beyond holding the leg (gravity and the hip's acceleration).
        slack_acc: R of u_slack: well under the others, so the clearance's equation is met by
            the slack, not by the CoG or the leg.
        baumgarte: ω [1/s] of the clearance's stabilisation (k1 = 2ω, k0 = ω²).
        margin: ε [m] the end point may go below its height over a flat sole on the ground (a
            foot on the ground has slack √ε, never the singular 0).
        cost_scale: Factor on every weight of the appended problem (the point mass's
            included): the same solution, its costates (and so the input rows of the
            optimality residual) scaled by it. The leg's costates reach the CoG's inputs
            through the hip's acceleration; at 1 they dominate the residual.
    """

    end: float = 3000.0
    end_vel: float = 1000.0
    terminal: float = 1.0
    joint_rates: float = 0.1
    slack_rate: float = 0.1
    torque: float = 0.1
    slack_acc: float = 0.1
    baumgarte: float = 20.0
    margin: float = 0.02
    cost_scale: float = 0.1


class AppendedPlanner:
    """The seed's appended model in the loop: one RHC of the CoG with the swing leg appended.

    In single support the problem is :func:`~zmpwalk.models.appended.appended_model` (the 3D
    point mass, the swing leg's nonlinear dynamics with its hip receiving the CoG's
    acceleration, the slack-variable clearance and the ZMP as an input under its equality
    constraint), solved by C/GMRES every tick from the measured CoM and leg; in double support
    it is the point mass alone (:class:`RhcPlanner`). The leg's end point follows the swing
    path (world frame) along the horizon, held at the touchdown point after it.

    **Contact switches.** The leg set changes at lift-off and touchdown; the CoG part of the
    state and of the solution carries over and only the leg's part is new:

    - lift-off (:meth:`set_swing` with a new key): the appended solution's CoG columns (the
      point mass's inputs u_x, u_y, u_z, u_zmp and the ZMP constraints' multipliers, with
      their continuation rates U̇) are the point mass's last ones; the leg's inputs are the
      ones that make the measured leg follow its path (:meth:`_leg_guess`: the torques and
      u_slack of a PD-tracked inverse kinematics of the path, rolled out as the solver
      does), the clearance's multiplier 0. A short damped Newton–GMRES solve
      (:meth:`~zmpwalk.solvers.CGMRES.refine`, ``switch_iterations`` steps) from the
      measured leg then brings the new part onto the problem before the continuation takes
      over.
    - touchdown (:meth:`set_swing` with None): the point mass's solution is the appended
      one's CoG columns, and the same short Newton solve (the leg's costates acted on the
      CoG's inputs, and no longer do) starts its continuation again.

    For the whole-body layer it is also the swing's planner (what :class:`SwingLegRhc` is to
    the decoupled formulation): :meth:`swing_task` gives the swing foot's task with the
    plan's end acceleration relative to the hip, J Θ̈ + J̇ Θ̇ from the appended RHC's leg state
    and first input (Θ̈ = f(x, u)'s joint rows).

    Args:
        track, height, dt, horizon, n_div, zeta, gmres_iterations, weights, ground: as
            :class:`RhcPlanner` (flat ground only).
        leg: The swing leg as a 2-link leg (lengths and lumped masses from the robot
            description's bodies, the sole under its end point, the knee's side).
        leg_weights: The leg's cost and clearance.
        appended_gmres_iterations, appended_zeta: the appended solver's Krylov size and ζ
            (None: ``zeta``): its 440 unknowns (N = 40) need more iterations than the point
            mass's, and a stiffer ζ holds its residual against the tracker's deviations from
            the plan.
        preconditioner, refactor_every: the appended solver's (:class:`~zmpwalk.solvers.CGMRES`).
        switch_iterations: Newton steps of the solve at a lift-off.
        max_residual: A plan whose residual exceeds it (or is not finite) does not drive the
            leg: the swing foot follows its path for that tick (``fallbacks`` counts them).
    """

    def __init__(
        self,
        track: ZmpTrack,
        *,
        height: HeightProfile,
        dt: float,
        leg,
        horizon: float = 1.0,
        n_div: int = 20,
        zeta: float | None = None,
        gmres_iterations: int = 10,
        weights: RhcWeights = RhcWeights(),
        leg_weights: AppendedWeights = AppendedWeights(),
        ground: float = 0.0,
        appended_gmres_iterations: int = 60,
        appended_zeta: float | None = 400.0,
        preconditioner: str = "block-jacobi",
        refactor_every: int = 1,
        switch_iterations: int = 20,
        max_residual: float = 1e3,
    ):
        if track.ground is not None:
            raise ValueError("the appended formulation plans over flat ground")
        self.cog = RhcPlanner(track, height=height, dt=dt, horizon=horizon, n_div=n_div,
                              zeta=zeta, gmres_iterations=gmres_iterations, weights=weights,
                              ground=ground)  # fmt: skip
        self.track, self.height, self.ground = track, self.cog.height, float(ground)
        self.leg = leg
        self.leg_weights = lw = leg_weights
        self.ocp = compile_ocp(
            appended_model(SwingLeg(lengths=leg.lengths, masses=leg.masses), height=height.walk)
        )
        idx = self._idx = {n: i for i, n in enumerate(APPENDED_PARAMS)}
        base = np.asarray(self.ocp.default_params, dtype=float).copy()
        base[: len(SPATIAL_PARAMS)] = self.cog._base
        dtau = horizon / n_div
        for name, value in (
            ("q_end", lw.end), ("q_end_z", lw.end), ("q_end_vel", lw.end_vel),
            ("q_rate", lw.joint_rates), ("q_slack_rate", lw.slack_rate),
            ("r_torque", lw.torque), ("r_slack", lw.slack_acc),
            ("sf_end", lw.terminal * lw.end * dtau),
            ("sf_end_vel", lw.terminal * lw.end_vel * dtau),
            ("k0", lw.baumgarte**2), ("k1", 2.0 * lw.baumgarte),
            ("floor", leg.sole[1] - lw.margin),
        ):  # fmt: skip
            base[idx[name]] = value
        # scaling (the solution is the same): the cost by cost_scale, every weight of it; the
        # clearance's constraint by 1/k0 (in metres)
        weights_at = [k for k, n in enumerate(APPENDED_PARAMS)
                      if n.split("_")[0] in ("q", "r", "sf")]  # fmt: skip
        base[weights_at] *= lw.cost_scale
        base[idx["c_scale"]] = 1.0 / max(lw.baumgarte**2, 1.0)
        self._base = base
        self._cols = self.cog._cols  # the point mass's columns come first
        self.solver = CGMRES(
            self.ocp, HorizonSchedule(horizon, "fixed"), n_div=n_div, dt=dt,
            zeta=zeta if appended_zeta is None else appended_zeta,
            gmres_iterations=appended_gmres_iterations, params=self._params,
            preconditioner=preconditioner, refactor_every=refactor_every,
        )  # fmt: skip
        self.solver.enable_fallback(max_residual=max_residual)
        self.cog.solver.enable_fallback(max_residual=max_residual)
        self.switch_iterations = int(switch_iterations)
        self.max_residual = float(max_residual)
        self.x = np.zeros(self.ocp.nx)  # the appended state of the last measurement
        self.u = np.zeros(self.ocp.nu)  # the last plan's first input
        self.heading = (1.0, 0.0)
        self._path: NDArray | None = None  # (1, 14) the swing's leg_path row
        self._hip_f = 0.0  # [m] the measured hip's forward offset from the CoM
        self._pred_t = np.zeros(2)  # the hip's planned motion (_predict_hip)
        self._pred = np.zeros((4, 2))
        self._key: object = None  # the swing being planned (None: double support)
        self._started: object = None  # the swing the appended solution was started for
        self._swinging = False  # whether the last update solved the appended problem
        self.ready = False  # whether the last plan may drive the swing leg
        self.fallbacks = 0  # swing ticks handed back to the path
        self.switch_residuals: list[float] = []  # the residual after each switch's solve
        self.swing_residuals: list[float] = []  # the residual of each single-support tick
        # the swing sole's lowest planned height above the ground [m] (the plans' horizons,
        # from each tick's state and solution; inf: no swing planned yet)
        self.min_planned_sole_height = math.inf

    # ------------------------------------------------------------------ measurement

    def set_swing(self, key, path=None, *, yaw=0.0, com=None, hip=None, end=None,
                  hip_vel=None, end_vel=None) -> None:  # fmt: skip
        """The swing of this tick: ``key`` names it (its lift-off time; None: double support,
        no leg), ``path`` (1, 14) its end point's :func:`~zmpwalk.leg_planner.leg_path`; the
        leg measured by its hip (pitch axis) and end point (the ankle), world positions and
        velocities (3,), the CoM (3,), and the heading ``yaw`` [rad] of its plane."""
        if key is None:
            self._key = None
            return
        c, s = math.cos(yaw), math.sin(yaw)
        self.heading = (c, s)
        self._path = path
        self._key = key
        lg, x, b, i = self.leg, self.x, self._base, self._idx
        rel, rel_v = end - hip, end_vel - hip_vel
        th1, th2, w1, w2 = leg_angles(c * rel[0] + s * rel[1], float(rel[2]),
                                      c * rel_v[0] + s * rel_v[1], float(rel_v[2]),
                                      float(lg.lengths[0]), float(lg.lengths[1]),
                                      float(lg.knee))  # fmt: skip
        b[i["heading_c"]], b[i["heading_s"]] = c, s
        self._hip_f = c * (hip[0] - com[0]) + s * (hip[1] - com[1])
        b[i["hip_z"]] = hip[2] - com[2]
        x[3], x[4], x[8], x[9] = th1, th2, w1, w2
        # the slack consistent with the measured clearance h (S = Ṡ = 0): d = √h, ḋ = ḣ / 2d
        h = end[2] - self.ground - b[i["floor"]]
        d = math.sqrt(max(h, 1e-4))
        x[10], x[11] = d, float(end_vel[2]) / (2.0 * d)

    def _predict_hip(self, t: float, plan: bool = True) -> None:
        """The hip's planned motion over the horizon in the leg's plane (forward, up, and
        their rates) from the current solution and state: the CoG's predicted states plus the
        measured hip offset, at the node times. ``plan``: the solution is a plan (not a
        lift-off's CoG-only start), whose sole height counts in ``min_planned_sole_height``."""
        X, T = self.solver.rollout(t, self.x)
        N = self.solver.n_div
        c, s = self.heading
        # the planned sole's lowest height above the ground over the horizon [m]
        (l1, l2), hip_z = self.leg.lengths, self._base[self._idx["hip_z"]]
        ankle = X[:, 2] + hip_z + l1 * np.sin(X[:, 3]) + l2 * np.sin(X[:, 3] + X[:, 4])
        if plan:
            lowest = float(ankle.min()) - self.leg.sole[1]
            self.min_planned_sole_height = min(self.min_planned_sole_height, lowest)
        self._pred_t = t + np.arange(N + 1) * (T / N)
        self._pred = np.stack([c * X[:, 0] + s * X[:, 1] + self._hip_f,
                               X[:, 2] + self._base[self._idx["hip_z"]],
                               c * X[:, 5] + s * X[:, 6], X[:, 7]])  # fmt: skip

    def _params(self, times) -> NDArray[np.float64]:
        """(K, np) stage parameters at times (K,): the point mass's (:func:`cog_params`) and
        the swing path's end point, position and velocity (central differences over ±2 ms),
        relative to the hip's planned motion (:meth:`_predict_hip`), in the leg's plane."""
        track, height, i = self.track, self.height, self._idx
        times = np.asarray(times, dtype=float)
        p = cog_params(times, self._base, track.t, track._x, track._y, self._cols,
                       height.stand, height.walk, height.ramp_end)  # fmt: skip
        if self._path is None:
            return p
        c, s = self.heading
        h = 2e-3
        pos = leg_paths(self._path, times)[:, 0]
        vel = leg_paths(self._path, times + h)[:, 0] - leg_paths(self._path, times - h)[:, 0]
        vel /= 2 * h
        hip = [np.interp(times, self._pred_t, row) for row in self._pred]
        p[:, i["end_f"]] = c * pos[:, 0] + s * pos[:, 1] - hip[0]
        p[:, i["end_z"]] = pos[:, 2] - self.ground - hip[1]
        p[:, i["end_vf"]] = c * vel[:, 0] + s * vel[:, 1] - hip[2]
        p[:, i["end_vz"]] = vel[:, 2] - hip[3]
        return p

    # ------------------------------------------------------------------ update

    def update(self, t: float, com, com_vel) -> Plan:
        """Re-plan at t from the measured CoM (and the leg of :meth:`set_swing`)."""
        if self._key is None:
            if self._swinging:
                self._to_point_mass(t, com, com_vel)
            self._swinging = self.ready = False
            return self.cog.update(t, com, com_vel)
        x = self.x
        x[0:3] = com
        x[2] -= self.ground
        x[5:8] = com_vel
        start = time.perf_counter()
        if not self._swinging or self._key != self._started:
            self._to_appended(t)
        else:
            self._predict_hip(t)
        u = self.solver.update(t, x)
        elapsed = time.perf_counter() - start
        self._swinging = True
        err = float(self.solver.opt_error)
        self.swing_residuals.append(err)
        self.ready = bool(np.all(np.isfinite(u)) and err <= self.max_residual)
        if self.ready:
            self.u = u
        else:
            self.fallbacks += 1
        ux, uy, uz, a, b = u[:5].tolist()
        return Plan(
            com=np.array(com, dtype=float), com_vel=np.array(com_vel, dtype=float),
            com_acc=np.array([ux, uy, uz - GRAVITY]), zmp=np.array([a, b]), feedback=False,
            solve_time=elapsed, opt_error=err, status=int(self.solver.status),
        )  # fmt: skip

    def _cog_columns(self) -> NDArray[np.int64]:
        """The point mass's (u, ρ) columns in the appended stage's (u, ρ)."""
        nu = self.ocp.nu
        return np.array([0, 1, 2, 3, 4, nu, nu + 1])

    @property
    def _cog_scale(self) -> NDArray[np.float64]:
        """(7,) the appended solution's CoG columns per the point mass's: the inputs the
        same, the ZMP constraints' multipliers scaled with the cost (``cost_scale``)."""
        return np.array([1.0] * 5 + [self.leg_weights.cost_scale] * 2)

    def _to_appended(self, t: float) -> None:
        """Lift-off: the appended solution from the point mass's and the measured leg (class
        docstring), then the short Newton solve."""
        cog, solver = self.cog.solver, self.solver
        N, nb = solver.n_div, self.ocp.nu + self.ocp.nc
        if cog.status is SolverStatus.NOT_STARTED:  # a swing first: the point mass's start
            cog.initialise(t, self.x[[0, 1, 2, 5, 6, 7]])
        cols = self._cog_columns()
        U = np.zeros((N, nb))
        U[:, cols] = cog.U.reshape(N, -1) * self._cog_scale
        solver.warm_start(U)
        self._predict_hip(t, plan=False)  # the CoG's rollout does not need the leg's inputs
        U[:, 5:8] = self._leg_guess(t)
        solver.warm_start(U)
        udot = np.zeros((N, nb))
        udot[:, cols] = cog.Udot.reshape(N, -1) * self._cog_scale
        self.switch_residuals.append(solver.refine(t, self.x, iterations=self.switch_iterations))
        solver.Udot[:] = udot.reshape(-1)  # the CoG's continuation rate carries over
        self._started = self._key

    def _leg_guess(self, t: float, omega: float = 10.0) -> NDArray[np.float64]:
        """(N, 3) the leg's inputs (u_θ1, u_θ2, u_slack) along the horizon that follow its
        path: from the measured leg, Euler over the stages (as the solver's rollout), the joint
        accelerations that track the path's joint angles by inverse kinematics relative to the
        planned hip (PD at ``omega`` [rad/s] about the path's own accelerations), turned into
        torques by the model's dynamics (affine in them) and the slack's input that meets the
        clearance's constraint (affine in it, coefficient −2d)."""
        solver, ocp, lg, i = self.solver, self.ocp, self.leg, self._idx
        N, T = solver.n_div, solver.horizon(t)
        dtau = T / N
        times = t + np.arange(N + 1) * dtau
        P = self._params(times)
        l1, l2 = (float(v) for v in lg.lengths)
        ref = np.array([leg_angles(*(float(v) for v in P[k, [i["end_f"], i["end_z"],
                                                              i["end_vf"], i["end_vz"]]]),
                                   l1, l2, float(lg.knee)) for k in range(N + 1)])  # fmt: skip
        acc_ref = np.gradient(ref[:, 2:], dtau, axis=0)  # (N+1, 2)
        x = self.x.copy()
        U = solver.U.reshape(N, -1)
        out = np.zeros((N, 3))
        kp, kd = omega * omega, 2.0 * omega
        for k in range(N):
            u = U[k, : ocp.nu].copy()
            want = acc_ref[k] + kp * (ref[k, :2] - x[3:5]) + kd * (ref[k, 2:] - x[8:10])
            u[5:7] = 0.0
            b = ocp.dynamics(x, u, P[k])[8:10]
            a = np.empty((2, 2))
            for j in range(2):
                u[5 + j] = 1.0
                a[:, j] = ocp.dynamics(x, u, P[k])[8:10] - b
                u[5 + j] = 0.0
            u[5:7] = np.linalg.solve(a, want - b)
            u[7] = 0.0
            u[7] = ocp.constraint(x, u, P[k])[2] / (2.0 * max(x[10], 1e-2))
            out[k] = u[5:8]
            x = x + dtau * ocp.dynamics(x, u, P[k])
        return out

    def _to_point_mass(self, t: float, com, com_vel) -> None:
        """Touchdown: the point mass's solution from the appended one's CoG columns, then a
        short Newton solve (the leg's costates no longer act on the CoG's inputs)."""
        cog, solver = self.cog.solver, self.solver
        N, nb = solver.n_div, self.ocp.nu + self.ocp.nc
        cog.warm_start(solver.U.reshape(N, nb)[:, self._cog_columns()] / self._cog_scale)
        state = np.concatenate([com, com_vel])
        state[2] -= self.ground
        self.switch_residuals.append(cog.refine(t, state, iterations=self.switch_iterations))

    # ------------------------------------------------------------------ the swing's task

    def joint_accelerations(self) -> NDArray[np.float64]:
        """(2,) Θ̈ [rad/s²] of the last plan's first input: f(x, u)'s joint rows (f reads only
        the heading of the parameters, the tick's)."""
        return self.ocp.dynamics(self.x, self.u, self._base)[8:10]

    def end_acceleration(self) -> NDArray[np.float64]:
        """(3,) the leg's end point's world acceleration relative to its hip [m/s²] in the
        last plan, in the heading plane: J(Θ) Θ̈ + J̇ Θ̇ at the measured Θ, Θ̇."""
        a1, a2 = self.joint_accelerations().tolist()
        l1, l2 = self.leg.lengths
        c, s = self.heading
        return end_acceleration(self.x, 3, 8, a1, a2, float(l1), float(l2), c, s)

    def swing_task(self, jac, jac_dot, hip_jac, hip_jac_dot, qvel, point, path):
        """The swing foot's task relative to its hip with the plan's :meth:`end_acceleration`
        as its target (:func:`~zmpwalk.leg_planner.relative_swing_task`; ``jac`` and
        ``jac_dot`` changed in place)."""
        return relative_swing_task(self.heading, jac, jac_dot, hip_jac, hip_jac_dot, qvel,
                                   point, path, self.end_acceleration())  # fmt: skip

    # ------------------------------------------------------------------ the rest

    def predict(self, t: float):
        """:meth:`RhcPlanner.predict` of the problem being solved."""
        if not self._swinging:
            return self.cog.predict(t)
        states, inputs = self.solver.predicted(t, self.x)
        return horizon_plan(states, inputs, self.ground, t, self.solver.horizon(t), self.track.t,
                            self.track._ox, self.track._oy)  # fmt: skip

    def warm_up(self, com, com_vel) -> None:
        """Compile both problems' kernels outside the loop: the point mass's
        (:meth:`RhcPlanner.warm_up`), and a swing of a leg hanging under its hip (a lift-off,
        two updates, a prediction, a touchdown); then forget them."""
        com = np.asarray(com, dtype=float)
        self.cog.warm_up(com, com_vel)
        self.cog.update(0.0, com, com_vel)
        hip = com + np.array([0.0, 0.0, -0.1])
        end = hip - np.array([0.0, 0.0, 0.8 * sum(self.leg.lengths)])
        path = leg_path(end, end, 0.0, 1.0, 0.0)[None]
        zero = np.zeros(3)
        self.set_swing(0.0, path, com=com, hip=hip, end=end, hip_vel=zero, end_vel=zero)
        self.update(0.0, com, com_vel)
        self.update(self.solver.dt, com, com_vel)
        self.predict(0.0)
        self.set_swing(None)
        self.update(2 * self.solver.dt, com, com_vel)
        self.cog.solver.reset()
        self.solver.reset()
        self._swinging = self.ready = False
        self._started = None
        self.fallbacks = 0
        self.switch_residuals.clear()
        self.swing_residuals.clear()
        self.min_planned_sole_height = math.inf
        self.cog.solver.fallbacks = self.cog.solver.reinitialisations = 0
        self.solver.fallbacks = self.solver.reinitialisations = 0
