"""Continuation with the backward sweep (Ohtsuka and Fujii 1997; seed §3.1), from its principle.

The seed's eq. 3.15-3.23 are garbled (docs/method.md §7); this is the derivation implemented here.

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
sampling period; u(t) comes from H_u = 0, C = 0 at τ = 0.

**Discretisation.** (EL) is integrated by forward Euler on N stages of Δτ = T/N,

    x_{i+1} = x_i + Δτ f_i,   λ_{i+1} = λ_i − Δτ H_x,i,   i = 0..N−1,

and F is computed from that march, so the sweep uses the exact derivative of the march instead
of a discretisation of (3.26, 3.27): δ[x; λ]_{i+1} = (I + Δτ [A B; C D]_i) δ[x; λ]_i + (Ṫ/N)
[f_i; −H_x,i] (the last term: every stage stretches with T). Substituting Λ_i = S_i X_i + c_i,

    M_i = I + Δτ D_i − Δτ S_{i+1} B_i,
    S_i = M_i⁻¹ (S_{i+1} (I + Δτ A_i) − Δτ C_i),
    c_i = M_i⁻¹ (c_{i+1} + (Ṫ/N)(S_{i+1} f_i + H_x,i)),   S_N = φ_xx, c_N = −ζ F.

(Backward Euler on (3.26, 3.27), an earlier version, differs from this by O(Δτ); on Table 3's
5-division grid that mismatch held ‖F‖ at 2.4e-2 where dF/dt = −ζF asks for less.)

**Newton correction (optional, ``newton_steps``).** The same recursion with c_N = −F, Ṫ = 0 and
ẋ = 0 gives the Newton step δλ(0) = c(0) of F(λ(t)) = 0 at the current (t, x) (S is shared).
Before the continuation step, while ‖F‖ > ``newton_tol``, up to ``newton_steps`` such steps are
taken (halved while they do not reduce ‖F‖), so the applied input and the reported residual are
those of the corrected λ(t); the continuation then carries the corrected λ to the next update.
With ``newton_steps = 0`` (default) the method is the seed's pure continuation.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)
from zmpwalk.errors import SolverError
from zmpwalk.ocp import CompiledOcp
from zmpwalk.solvers._kernel_cache import cached_kernels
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
    def march(lmd, z0, x, dtau, P, N, X, Lm, Z, A, B, C, D, Fv, Hv, F):
        """(EL) forward from (x, λ) by Euler, linearised at the nodes 0..N−1; F at τ = T.

        Returns ‖F‖ (inf if an input solve failed). z0 is the Newton warm start of [u, ρ].
        """
        X[0] = x
        Lm[0] = lmd
        z = z0.copy()
        for i in range(N):
            err = solve_input(X[i], Lm[i], P[i], z, 1e-12, 30)
            if not math.isfinite(err):
                return math.inf
            Z[i] = z
            linearise(X[i], Lm[i], z, P[i], A[i], B[i], C[i], D[i])
            f(X[i], z[:nu], P[i], Fv[i])
            hx(X[i], z[:nu], Lm[i], z[nu:], P[i], Hv[i])
            for j in range(nx):
                X[i + 1, j] = X[i, j] + dtau * Fv[i, j]
                Lm[i + 1, j] = Lm[i, j] - dtau * Hv[i, j]
        phi_x = np.empty(nx)
        phix(X[N], P[N], phi_x)
        for j in range(nx):
            F[j] = Lm[N, j] - phi_x[j]
        ferr = math.sqrt(np.sum(F * F))
        return ferr if math.isfinite(ferr) else math.inf

    @numba.njit(cache=False)
    def sweep_back(X, dtau, P, N, A, B, C, D, Fv, Hv, F, zeta, Tdot, c_newton):
        """The discrete Riccati sweep of the Euler march (see the module docstring).

        Returns (S_0, c_0) of the continuation; c_newton receives c_0 of the Newton
        correction (terminal value −F, ẋ = 0, Ṫ = 0), which shares S.
        """
        eye = np.eye(nx)
        S = np.empty((nx, nx))
        phixx(X[N], P[N], S)
        cv = -zeta * F
        cn = -F.copy()
        rhs = np.empty((nx, nx + 2))
        for i in range(N - 1, -1, -1):
            M = eye + dtau * D[i] - dtau * (S @ B[i])
            rhs[:, :nx] = S @ (eye + dtau * A[i]) - dtau * C[i]
            rhs[:, nx] = cv + (Tdot / N) * (S @ Fv[i] + Hv[i])
            rhs[:, nx + 1] = cn
            sol = np.linalg.solve(M, rhs)
            S = np.ascontiguousarray(sol[:, :nx])
            cv = sol[:, nx].copy()
            cn = sol[:, nx + 1].copy()
        c_newton[:] = cn
        return S, cv

    @numba.njit(cache=False)
    def step(lmd, z0, x, t, dt, zeta, hcode, tmax, hrate, ht0, P, N, newton, newton_tol, u_out):
        """One update. Returns (‖F‖, Newton corrections, status code: 0 ok, 2 non-finite)."""
        T = horizon_at(hcode, tmax, hrate, ht0, t)
        Tdot = horizon_rate_at(hcode, tmax, hrate, ht0, t)
        dtau = T / N
        X = np.empty((N + 1, nx))
        Lm = np.empty((N + 1, nx))
        Z = np.empty((N, nb))
        A = np.empty((N, nx, nx))
        B = np.empty((N, nx, nx))
        C = np.empty((N, nx, nx))
        D = np.empty((N, nx, nx))
        Fv = np.empty((N, nx))
        Hv = np.empty((N, nx))
        F = np.empty(nx)
        dl = np.empty(nx)
        ferr = march(lmd, z0, x, dtau, P, N, X, Lm, Z, A, B, C, D, Fv, Hv, F)
        if not math.isfinite(ferr):
            return math.inf, 0, 2
        S, cv = sweep_back(X, dtau, P, N, A, B, C, D, Fv, Hv, F, zeta, Tdot, dl)
        corrections = 0
        trial = np.empty(nx)
        while corrections < newton and ferr > newton_tol:
            # Newton on F(λ) = 0 at the current (t, x): δλ(0) = c_newton(0), halved while it
            # does not reduce ‖F‖ (the march is the exact discrete map, so near the solution
            # the full step converges quadratically).
            a = 1.0
            accepted = False
            for _ in range(6):
                trial[:] = lmd + a * dl
                terr = march(trial, z0, x, dtau, P, N, X, Lm, Z, A, B, C, D, Fv, Hv, F)
                if terr < ferr:
                    accepted = True
                    break
                a *= 0.5
            if not accepted:  # restore the arrays of the last accepted λ
                march(lmd, z0, x, dtau, P, N, X, Lm, Z, A, B, C, D, Fv, Hv, F)
                S, cv = sweep_back(X, dtau, P, N, A, B, C, D, Fv, Hv, F, zeta, Tdot, dl)
                break
            lmd[:] = trial
            ferr = terr
            corrections += 1
            S, cv = sweep_back(X, dtau, P, N, A, B, C, D, Fv, Hv, F, zeta, Tdot, dl)
        z0[:] = Z[0]
        for j in range(nu):
            u_out[j] = Z[0, j]
        xdot = np.empty(nx)
        f(x, Z[0, :nu], P[0], xdot)
        lmd += dt * (S @ xdot + cv)
        if not np.all(np.isfinite(lmd)):
            return math.inf, corrections, 2
        return ferr, corrections, 0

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
        newton_steps: Newton corrections of λ(t) per update (default 0: the seed's pure
            continuation); each costs one more forward march and sweep (see the module doc).
        newton_tol: ‖F‖ above which a correction is taken (default tol / 10).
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
        newton_steps: int = 0,
        newton_tol: float | None = None,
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
        if newton_steps < 0:
            raise SolverError(f"newton_steps must be ≥ 0, got {newton_steps}")
        self.newton_steps = int(newton_steps)
        self.newton_tol = float(0.1 * tol if newton_tol is None else newton_tol)
        self._step = cached_kernels(ocp, ("sweep",), lambda: _build_kernels(ocp))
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
        err, corrections, code = self._step(
            self.lmd, self._z, x, t, self.dt, self.zeta,
            hz.code, hz.t_max, hz.rate, hz.t0, P, self.n_div,
            self.newton_steps, self.newton_tol, self._u,
        )  # fmt: skip
        self._report(t, T, math.inf if code == 2 else err, 1 + corrections, self.tol)
        return self._u.copy()

    def _first_input(self) -> np.ndarray:
        return self._u
