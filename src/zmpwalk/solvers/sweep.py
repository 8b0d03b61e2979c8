"""Continuation with the backward sweep (Ohtsuka and Fujii 1997; seed §3.1), from its principle.

The seed's eq. 3.15-3.23 are garbled (DESIGN.md §2); this is the derivation implemented here.

**Unknown.** At real time t the optimal trajectory over τ ∈ [0, T(t)] is fixed by the initial
co-state λ(t) = λ*(t, 0): integrating the Euler–Lagrange equations forward in τ from (x(t), λ(t)),

    x_τ = f(x, u),   λ_τ = −H_x(x, u, λ, ρ),   with u, ρ from H_u = 0, C(x, u) = 0,     (EL)

gives x*(t, T), λ*(t, T) and the transversality error F(t) = λ*(t, T) − φ_x(x*(t, T)) (seed eq.
2.6, 3.14). Instead of solving F = 0 at every instant, λ(t) is integrated in real time so that
dF/dt = −ζ F (seed eq. 3.24).

**Linearisation.** Perturbing (EL) with the constraint, H_u = 0 and C = 0 give

    [H_uu  C_uᵀ] [δu]     [H_ux δx + f_uᵀ δλ]
    [C_u    0  ] [δρ] = − [C_x δx           ],

so δu = E_ux δx + E_uλ δλ and δρ = E_ρx δx + E_ρλ δλ, and

    d/dτ [δx; δλ] = [A B; C D] [δx; δλ],   A = f_x + f_u E_ux,   B = f_u E_uλ,
    C = −(H_xx + H_xu E_ux + C_xᵀ E_ρx),   D = −(f_xᵀ + H_xu E_uλ + C_xᵀ E_ρλ).

**Sweep.** The real-time sensitivities X = ∂x*/∂t, Λ = ∂λ*/∂t obey the same linear system in τ,
with X(0) = ẋ(t) and Λ(0) = λ̇(t). With Λ = S X + c (seed eq. 3.25),

    S_τ = C + D S − S A − S B S,   c_τ = (D − S B) c               (seed eq. 3.26, 3.27)

and dF/dt = Λ(T) − φ_xx X(T) + (λ_τ(T) − φ_xx x_τ(T)) Ṫ = −ζ F gives the terminal values

    S(T) = φ_xx,   c(T) = −ζ F − (λ_τ(T) − φ_xx x_τ(T)) Ṫ.

Integrating S and c backward to τ = 0 gives λ̇(t) = S(0) ẋ(t) + c(0), integrated over one
sampling period; u(t) comes from H_u = 0, C = 0 at τ = 0. (EL) is integrated by forward Euler
on N stages, S and c by backward Euler on the same nodes.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from zmpwalk.errors import SolverError
from zmpwalk.ocp import CompiledOcp
from zmpwalk.solvers.base import (
    HorizonSchedule,
    ParameterTrack,
    ParamsFn,
    RecedingHorizonSolver,
    SolverStatus,
    check_state,
    horizon_at,
    horizon_rate_at,
)

__all__ = ["BackwardSweep"]


def _build_kernels(ocp: CompiledOcp):
    k = ocp.kernels
    f, fx, fu, hx, hu, c, cx, cu = k.f, k.fx, k.fu, k.hx, k.hu, k.c, k.cx, k.cu
    hxx, hxu, huu, phix, phixx = k.hxx, k.hxu, k.huu, k.phix, k.phixx
    nx, nu, nc = ocp.nx, ocp.nu, ocp.nc
    nb = nu + nc

    @numba.njit(cache=False)
    def solve_input(x, lmd, p, z, tol, max_iter):
        """Newton on [H_u(x, u, λ, ρ); C(x, u)] = 0 for z = [u, ρ] (in place). Returns ‖res‖."""
        res = np.empty(nb)
        jac = np.zeros((nb, nb))
        hb = np.empty((nu, nu))
        cb = np.empty((nc, nu))
        err = math.inf
        for _ in range(max_iter):
            hu(x, z[:nu], lmd, z[nu:], p, res[:nu])
            c(x, z[:nu], p, res[nu:])
            err = math.sqrt(np.sum(res * res))
            if err < tol or not math.isfinite(err):
                return err
            huu(x, z[:nu], lmd, z[nu:], p, hb)
            cu(x, z[:nu], p, cb)
            jac[:nu, :nu] = hb
            jac[:nu, nu:] = cb.T
            jac[nu:, :nu] = cb
            z -= np.linalg.solve(jac, res)
        hu(x, z[:nu], lmd, z[nu:], p, res[:nu])
        c(x, z[:nu], p, res[nu:])
        return math.sqrt(np.sum(res * res))

    @numba.njit(cache=False)
    def linearise(x, lmd, z, p, A, B, C, D):
        """A, B, C, D of the constrained, linearised EL equations at one node."""
        u = z[:nu]
        rho = z[nu:]
        Fx = np.empty((nx, nx))
        Fu = np.empty((nx, nu))
        Hxx = np.empty((nx, nx))
        Hxu = np.empty((nx, nu))
        Huu = np.empty((nu, nu))
        Cx = np.empty((nc, nx))
        Cu = np.empty((nc, nu))
        fx(x, u, p, Fx)
        fu(x, u, p, Fu)
        hxx(x, u, lmd, rho, p, Hxx)
        hxu(x, u, lmd, rho, p, Hxu)
        huu(x, u, lmd, rho, p, Huu)
        cx(x, u, p, Cx)
        cu(x, u, p, Cu)
        K = np.zeros((nb, nb))
        K[:nu, :nu] = Huu
        K[:nu, nu:] = Cu.T
        K[nu:, :nu] = Cu
        rhs = np.zeros((nb, 2 * nx))  # [J_x, J_λ]
        rhs[:nu, :nx] = Hxu.T
        rhs[nu:, :nx] = Cx
        rhs[:nu, nx:] = Fu.T
        E = -np.linalg.solve(K, rhs)
        Eux = np.ascontiguousarray(E[:nu, :nx])
        Eul = np.ascontiguousarray(E[:nu, nx:])
        Erx = np.ascontiguousarray(E[nu:, :nx])
        Erl = np.ascontiguousarray(E[nu:, nx:])
        CxT = np.ascontiguousarray(Cx.T)
        A[:, :] = Fx + Fu @ Eux
        B[:, :] = Fu @ Eul
        C[:, :] = -(Hxx + Hxu @ Eux + CxT @ Erx)
        D[:, :] = -(np.ascontiguousarray(Fx.T) + Hxu @ Eul + CxT @ Erl)

    @numba.njit(cache=False)
    def step(lmd, z0, x, t, dt, zeta, hcode, tmax, hrate, ht0, P, N, u_out):
        """One update. Returns (‖F‖, status code: 0 ok, 2 non-finite)."""
        T = horizon_at(hcode, tmax, hrate, ht0, t)
        Tdot = horizon_rate_at(hcode, tmax, hrate, ht0, t)
        dtau = T / N
        X = np.empty((N + 1, nx))
        Lm = np.empty((N + 1, nx))
        Z = np.empty((N + 1, nb))
        A = np.empty((N + 1, nx, nx))
        B = np.empty((N + 1, nx, nx))
        C = np.empty((N + 1, nx, nx))
        D = np.empty((N + 1, nx, nx))
        dx = np.empty(nx)
        dl = np.empty(nx)
        X[0] = x
        Lm[0] = lmd
        z = z0.copy()
        for i in range(N + 1):
            err = solve_input(X[i], Lm[i], P[i], z, 1e-12, 30)
            if not math.isfinite(err):
                return math.inf, 2
            Z[i] = z
            if i == 0:
                z0[:] = z
                for j in range(nu):
                    u_out[j] = z[j]
            linearise(X[i], Lm[i], z, P[i], A[i], B[i], C[i], D[i])
            f(X[i], z[:nu], P[i], dx)
            hx(X[i], z[:nu], Lm[i], z[nu:], P[i], dl)
            if i < N:
                for j in range(nx):
                    X[i + 1, j] = X[i, j] + dtau * dx[j]
                    Lm[i + 1, j] = Lm[i, j] - dtau * dl[j]
        # At τ = T: dx = x_τ(T), dl = H_x so λ_τ(T) = −dl.
        phi_x = np.empty(nx)
        phi_xx = np.empty((nx, nx))
        phix(X[N], P[N], phi_x)
        phixx(X[N], P[N], phi_xx)
        F = Lm[N] - phi_x
        S = phi_xx.copy()
        cv = -zeta * F - (-dl - phi_xx @ dx) * Tdot
        for i in range(N, 0, -1):
            Sdot = C[i] + D[i] @ S - S @ A[i] - S @ B[i] @ S
            cdot = (D[i] - S @ B[i]) @ cv
            S = S - dtau * Sdot
            cv = cv - dtau * cdot
        xdot = np.empty(nx)
        f(x, z0[:nu], P[0], xdot)
        lmd += dt * (S @ xdot + cv)
        ferr = math.sqrt(np.sum(F * F))
        if not math.isfinite(ferr) or not np.all(np.isfinite(lmd)):
            return math.inf, 2
        return ferr, 0

    return step


class BackwardSweep(RecedingHorizonSolver):
    """Continuation with the backward sweep (see the module docstring).

    Args:
        ocp: The compiled problem (with second-order kernels).
        horizon: Horizon schedule T(t); growing schedules start from the exact trivial solution
            λ = φ_x(x) at T = 0.
        n_div: Number of stages N along the horizon (default 20).
        dt: Sampling period [s] over which λ is integrated per update.
        zeta: Stabilisation ζ [1/s] of the transversality error (default 1/(2 dt)).
        params: Provider of stage parameters at absolute times (None: the model's defaults).
        tol: Transversality error below which the status is OK (default 1e-2).
    """

    name = "sweep"

    def __init__(
        self,
        ocp: CompiledOcp,
        horizon: HorizonSchedule,
        *,
        n_div: int = 20,
        dt: float,
        zeta: float | None = None,
        params: ParamsFn | None = None,
        tol: float = 1e-2,
    ):
        if not hasattr(ocp.kernels, "hxx"):
            raise SolverError(f"{ocp.name}: the backward sweep needs second-order kernels")
        if n_div < 1 or not dt > 0:
            raise SolverError("n_div must be ≥ 1 and dt positive")
        self.ocp = ocp
        self.horizon = horizon
        self.n_div = int(n_div)
        self.dt = float(dt)
        self.zeta = float(0.5 / dt if zeta is None else zeta)
        self.tol = float(tol)
        key = ("sweep",)
        if key not in ocp._solver_cache:
            ocp._solver_cache[key] = _build_kernels(ocp)
        self._step = ocp._solver_cache[key]
        self._params = ParameterTrack(ocp.np, ocp.default_params, params, self.n_div + 1)
        self.lmd = np.zeros(ocp.nx)  # λ(t) = λ*(t, 0)
        self._z = np.zeros(ocp.nu + ocp.nc)  # [u, ρ] at τ = 0 (Newton warm start)
        self._u = np.zeros(ocp.nu)
        self._initialised = False
        self._start_report(math.nan)

    def reset(self) -> None:
        self._initialised = False
        self.status = SolverStatus.NOT_STARTED

    def initialise(self, t: float, x) -> None:
        """λ(t) = φ_x(x): the exact solution at zero horizon."""
        x = check_state(x, self.ocp.nx)
        p = self._params.at(t, 0.0, 0)[0]
        self.ocp.kernels.phix(x, p, self.lmd)
        self._initialised = True

    def warm_start(self, lmd) -> None:
        lmd = np.asarray(lmd, dtype=float)
        if lmd.shape != self.lmd.shape:
            raise SolverError(f"warm start λ has shape {lmd.shape}, expected {self.lmd.shape}")
        self.lmd[:] = lmd
        self._initialised = True

    def update(self, t: float, x) -> np.ndarray:
        x = check_state(x, self.ocp.nx)
        if not self._initialised:
            self.initialise(t, x)
        hz = self.horizon
        T = hz(t)
        P = self._params.at(t, T, self.n_div)
        err, code = self._step(
            self.lmd, self._z, x, t, self.dt, self.zeta,
            hz.code, hz.t_max, hz.rate, hz.t0, P, self.n_div, self._u,
        )  # fmt: skip
        self._report(t, T, math.inf if code == 2 else err, 1, self.tol)
        return self._u.copy()

    def _first_input(self) -> np.ndarray:
        return self._u
