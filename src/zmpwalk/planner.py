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

from zmpwalk._planner_kernels import cog_params, horizon_plan, interp_pair, plan_nodes
from zmpwalk.gait import BipedGait
from zmpwalk.models.point_mass import GRAVITY, SPATIAL_PARAMS, point_mass_3d
from zmpwalk.ocp import compile_ocp
from zmpwalk.preview import PreviewController, preview_gains
from zmpwalk.solvers import CGMRES, HorizonSchedule
from zmpwalk.solvers.base import CompiledParams, node_times_into

__all__ = ["HeightProfile", "Plan", "PreviewPlanner", "RhcPlanner", "RhcWeights", "ZmpTrack"]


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
