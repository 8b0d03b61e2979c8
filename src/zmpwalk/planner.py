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

from zmpwalk.gait import BipedGait
from zmpwalk.models.point_mass import GRAVITY, SPATIAL_PARAMS, point_mass_3d
from zmpwalk.ocp import compile_ocp
from zmpwalk.preview import PreviewController, preview_gains
from zmpwalk.solvers import CGMRES, HorizonSchedule, SolverStatus

__all__ = ["Plan", "PreviewPlanner", "RhcPlanner", "RhcWeights", "ZmpTrack"]


@dataclass(frozen=True)
class Plan:
    """The planner's output at one tick.

    Attributes:
        com: (3,) CoM reference [m]; com_vel (3,) [m/s]; com_acc (3,) [m/s²] to realise now.
        zmp: (2,) ZMP reference [m] (the plan's ZMP: RHC's u_zmp, the preview's cart-table ZMP).
        feedback: Whether the tracking layer should add CoM feedback towards ``com``/``com_vel``
            (the preview pattern runs open loop; the RHC re-plans from the measured state).
        solve_time: Wall time of the update [s]; opt_error: its optimality residual (NaN for
            the preview). status: the solver status (0 OK, see ``SolverStatus``).
        horizon_com, horizon_zmp: (N+1, 3) and (N, 2) the prediction over the horizon, or None.
    """

    com: NDArray[np.float64]
    com_vel: NDArray[np.float64]
    com_acc: NDArray[np.float64]
    zmp: NDArray[np.float64]
    feedback: bool
    solve_time: float = math.nan
    opt_error: float = math.nan
    status: int = 0
    horizon_com: NDArray[np.float64] | None = None
    horizon_zmp: NDArray[np.float64] | None = None


class ZmpTrack:
    """The gait's ZMP target as a piecewise-linear table, evaluated fast (np.interp).

    Sampled at every 1 ms and at each phase boundary; the target is linear between phase
    boundaries (and the start/end rest), so the table reproduces it exactly there.
    """

    def __init__(self, gait: BipedGait, resolution: float = 1e-3, swing_gain: float = 0.0):
        knots = [p.start for p in gait.phases] + [gait.duration]
        knots += [gait.phases[0].start + gait.start_delay, gait.duration - gait.start_delay]
        grid = np.arange(0.0, gait.duration + resolution, resolution)
        t = np.unique(np.clip(np.concatenate([grid, knots]), 0.0, gait.duration))
        self.t = t
        self.xy = gait.zmp_target(t)
        self.offset = np.zeros_like(self.xy)
        if swing_gain:
            self.offset = swing_gain * _swing_acceleration(gait, t)
            self.xy = self.xy - self.offset

    def offset_at(self, t: float) -> NDArray[np.float64]:
        """(2,) the multibody ZMP offset expected at t (the swing leg's reaction)."""
        return np.array(
            [np.interp(t, self.t, self.offset[:, 0]), np.interp(t, self.t, self.offset[:, 1])]
        )

    def __call__(self, times) -> NDArray[np.float64]:
        """(K, 2) targets at times (clamped to the plan's span)."""
        ts = np.asarray(times, dtype=float)
        return np.stack(
            [np.interp(ts, self.t, self.xy[:, 0]), np.interp(ts, self.t, self.xy[:, 1])], axis=-1
        )


def _swing_acceleration(gait: BipedGait, t: NDArray) -> NDArray[np.float64]:
    """(K, 2) horizontal acceleration of the swing foot's path at times t (0 in double support)."""
    h = 1e-3
    out = np.zeros((len(t), 2))
    for k, tk in enumerate(t):
        feet = [gait.swing_foot(tk + d) for d in (-h, 0.0, h)]
        if all(f is not None for f in feet) and all(f[0] == feet[1][0] for f in feet):
            pos = [f[1][:2] for f in feet]
            out[k] = (pos[0] - 2 * pos[1] + pos[2]) / (h * h)
    return out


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
    com_z: float = 100.0
    vel_xy: float = 0.1
    vel_z: float = 10.0
    acc: float = 1.0


class RhcPlanner:
    """The seed's RHC on the 3D point mass, C/GMRES every tick (see the module docstring).

    Args:
        track: The gait's ZMP target.
        height: Nominal CoM height above the ground [m] (the CoG target z_f).
        dt: Control period [s]. horizon: T [s]. n_div: N. zeta: ζ [1/s].
        gmres_iterations: Krylov size per update.
        ground: Ground height under the robot [m] (flat ground).
    """

    def __init__(
        self,
        track: ZmpTrack,
        *,
        height: float,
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
        self.height = float(height)
        definition = point_mass_3d(height=height)
        self.ocp = compile_ocp(definition)
        idx = {n: i for i, n in enumerate(SPATIAL_PARAMS)}
        base = np.asarray(definition.default_params, dtype=float).copy()
        w = weights
        base[idx["xf_z"]] = height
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
        self._ix = (idx["uf_u_zmp_x"], idx["uf_u_zmp_y"], idx["xf_x"], idx["xf_y"])
        self.solver = CGMRES(
            self.ocp,
            HorizonSchedule(horizon, "fixed"),
            n_div=n_div,
            dt=dt,
            zeta=zeta,
            gmres_iterations=gmres_iterations,
            params=self._params,
        )
        self._state = np.zeros(6)

    def _params(self, times) -> NDArray[np.float64]:
        zmp = self.track(times)
        p = np.tile(self._base, (len(zmp), 1))
        a, b, c, d = self._ix
        p[:, a] = p[:, c] = zmp[:, 0]
        p[:, b] = p[:, d] = zmp[:, 1]
        return p

    def update(self, t: float, com, com_vel) -> Plan:
        """Re-plan from the measured CoM position and velocity (world frame) at time t."""
        s = self._state
        s[:3] = com
        s[2] -= self.ground
        s[3:] = com_vel
        start = time.perf_counter()
        u = self.solver.update(t, s)
        elapsed = time.perf_counter() - start
        acc = np.array([u[0], u[1], u[2] - GRAVITY])
        return Plan(
            com=np.asarray(com, dtype=float).copy(),
            com_vel=np.asarray(com_vel, dtype=float).copy(),
            com_acc=acc,
            zmp=np.array([u[3], u[4]]),
            feedback=False,
            solve_time=elapsed,
            opt_error=float(self.solver.opt_error),
            status=int(self.solver.status),
        )

    @property
    def diverged(self) -> bool:
        return self.solver.status == SolverStatus.DIVERGED


class PreviewPlanner:
    """Kajita's preview control on the LIPM at constant height (the baseline).

    Args:
        track: The gait's ZMP target. com_xy: initial CoM (x, y) [m]. height: z_c [m] above
            the ground; com_z: the CoM's world height, held. dt: control period [s].
        preview_time: Preview window [s].
    """

    def __init__(self, track: ZmpTrack, com_xy, *, height: float, com_z: float, dt: float,
                 preview_time: float = 1.6):  # fmt: skip
        self.track = track
        self.dt = float(dt)
        self.gains = preview_gains(dt, height, preview_time=preview_time)
        self.controller = PreviewController(self.gains, com_xy)
        self.com_z = float(com_z)
        self._offsets = np.arange(self.gains.n_preview + 1) * self.dt

    def update(self, t: float, com=None, com_vel=None) -> Plan:
        """Advance the pattern by one tick from time t (the measured state is not used)."""
        start = time.perf_counter()
        state, zmp = self.controller.state.copy(), self.controller.zmp()  # the pattern at t
        self.controller.step(self.track(t + self._offsets))  # ... and its next tick
        elapsed = time.perf_counter() - start
        return Plan(
            com=np.array([state[0, 0], state[1, 0], self.com_z]),
            com_vel=np.array([state[0, 1], state[1, 1], 0.0]),
            com_acc=np.array([state[0, 2], state[1, 2], 0.0]),
            zmp=zmp,
            feedback=True,
            solve_time=elapsed,
        )

    @property
    def diverged(self) -> bool:
        return False
