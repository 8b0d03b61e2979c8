"""Backward-sweep continuation in multiple-shooting (Riccati) form.

Why it exists: the backward sweep of ``sweep.py`` (seed §3.1) has the initial co-state λ(t) as
its only unknown and integrates the Euler–Lagrange equations forward in τ from (x, λ(t)). On
the 3-link arm with S_f × 50 the optimal closed loop has a −430 1/s mode, which that forward
march sees as +430 1/s: over T = 0.5 s it amplifies by ~e^215 and no finite-precision λ(t) can
be continued. Here the sweep's principle is kept and the march is turned around.

**Unknowns.** As in ``mscgmres.py``: states X_1..X_N and co-states Λ_1..Λ_N at the stage
boundaries and the held inputs U_i, on the same sub-stepped stages with the gaps
R_x,i = X_{i+1} − Φ(X_i, U_i), R_λ,i = Λ_i − Ψ(X_i, U_i, Λ_{i+1}), R_λ,N = Λ_N − φ_x(X_N) (the
transversality error, seed eq. 2.6) and the stationarity F_i (mean H_u over the sub-steps).

**Sweep (the seed's principle: linearise, eliminate δu by H_u = 0, sweep backward).** Every
condition obeys dR/dt = −ζR. Linearised stage by stage (Jacobians of Φ, Ψ, F by forward
differences of one stage, step h) this reads

    Ẋ_{i+1} = Φ_x Ẋ_i + Φ_u U̇_i − ζR_x,i,     F_x Ẋ_i + F_u U̇_i + F_λ Λ̇_{i+1} = −ζF_i,
    Λ̇_i = Ψ_x Ẋ_i + Ψ_u U̇_i + Ψ_λ Λ̇_{i+1} − ζR_λ,i,     Λ̇_N = φ_xx Ẋ_N − ζR_λ,N.

With Λ̇_i = S_i Ẋ_i + c_i (seed eq. 3.25) the backward sweep from S_N = φ_xx, c_N = −ζR_λ,N
eliminates U̇_i = E_i Ẋ_i + e_i from the stationarity row,

    W = F_u + F_λ S Φ_u,   E = −W⁻¹(F_x + F_λ S Φ_x),   e = −W⁻¹(F_λ (S p + c) + ζF_i),
    S_i = Ψ_x + Ψ_u E + Ψ_λ S (Φ_x + Φ_u E),   c_i = Ψ_u e + Ψ_λ (S (Φ_u e + p) + c) − ζR_λ,i,

(S, c at i + 1 on the right, p = −ζR_x,i), and the forward pass from Ẋ_0 = ẋ runs the closed
loop Φ_x + Φ_u E, whose fast mode decays: the unstable direction is carried by S backward, never
marched forward. U, X and Λ are integrated over one sampling period. The report is the RMS of
F over the stages, as for C/GMRES: the transversality gap R_λ,N alone says little here (with a
quadratic φ, φ_x is linear and Λ̇_N = φ_xx Ẋ_N keeps it at round-off); it and the other gaps
are attributes.

**Initialisation.** As ``mscgmres.py``: fixed horizon, a damped Gauss–Newton on the full
horizon at the first update, X and Λ from its rollout and adjoint.
"""

from __future__ import annotations

import math

import numpy as np

from zmpwalk.ocp import CompiledOcp
from zmpwalk.solvers.base import HorizonSchedule, ParamsFn
from zmpwalk.solvers.mscgmres import _MultipleShooting

__all__ = ["MultipleShootingSweep"]


class MultipleShootingSweep(_MultipleShooting):
    """Backward-sweep continuation in multiple-shooting form (see the module docstring).

    Args:
        ocp: The compiled problem (unconstrained, with second-order kernels).
        horizon: Horizon schedule; only ``"fixed"``.
        n_div: Stages N (Δτ = T/N; equal to dt for the sampled-data grid).
        dt: Sampling period [s].
        zeta: Stabilisation ζ [1/s] of dR/dt = −ζR (default 1/dt).
        h: Forward-difference step of the stage Jacobians (default 1e-7).
        substeps: Euler sub-steps per stage with its input held (default 1).
        params: Provider of stage parameters at absolute times (None: the model's defaults).
        tol: Residual (RMS of F) below which the status is OK (default 1e-2).
        init_iterations / init_tol: Gauss–Newton iterations and target of the initialisation.

    Attributes:
        transversality_error: ‖R_λ,N‖ = ‖Λ_N − φ_x(X_N)‖ of the last update (seed eq. 2.6).
        state_residual, costate_residual: max |R_x|, max |R_λ,i| (i < N) of the last update.
        init_residual, init_iterations_used: the initialisation's outcome (RMS F).
    """

    name = "sweep"
    variant = "multiple-shooting, Riccati form"
    _label = "the multiple-shooting sweep"

    def __init__(
        self,
        ocp: CompiledOcp,
        horizon: HorizonSchedule,
        *,
        n_div: int,
        dt: float,
        zeta: float | None = None,
        h: float = 1e-7,
        substeps: int = 1,
        params: ParamsFn | None = None,
        tol: float = 1e-2,
        init_iterations: int = 500,
        init_tol: float = 1e-6,
    ):
        super().__init__(
            ocp,
            horizon,
            n_div=n_div,
            dt=dt,
            zeta=zeta,
            h=h,
            substeps=substeps,
            params=params,
            tol=tol,
            init_iterations=init_iterations,
            init_tol=init_tol,
        )
        self._sweep = self._kernels.sweep_step
        N, nx, nu = self.n_div, ocp.nx, ocp.nu
        self._S = np.zeros((N + 1, nx, nx))
        self._c = np.zeros((N + 1, nx))
        self._E = np.zeros((N, nu, nx))
        self._e = np.zeros((N, nu))
        self._Phx = np.zeros((N, nx, nx))
        self._Phu = np.zeros((N, nx, nu))
        self.transversality_error = math.nan

    def _advance(self, x: np.ndarray, T: float, P: np.ndarray) -> tuple[float, int]:
        try:
            tr, err, ex, el = self._sweep(
                self.U, self.X, self.Lmd, x, P, self.n_div, T / (self.n_div * self.substeps),
                self.dt, self.zeta, self.h, self._Rx, self._Rl, self._Fu, self._S, self._c,
                self._E, self._e, self._Phx, self._Phu, self._Xd, self._Ud, self._u,
            )  # fmt: skip
        except np.linalg.LinAlgError:  # a singular or non-finite stage elimination
            tr, err, ex, el = math.inf, math.inf, math.inf, math.inf
        self.transversality_error = float(tr)
        self.state_residual, self.costate_residual = float(ex), float(el)
        return err, 0
