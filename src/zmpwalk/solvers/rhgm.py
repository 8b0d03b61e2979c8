"""Receding Horizon Gradient Method (seed §2.1), and the offline Fletcher–Reeves baseline.

RHGM, the seed's algorithm (1)-(11) with dτ = dt fixed, so the grid gets longer, not coarser:

1. t = 0: the trivial (zero-horizon) solution, u from H_u(x, u, φ_x(x)) = 0.
2. T_{i+1} = min(T_i + dτ, T_max): N grows by one stage per update up to N_max = T_max/dτ.
   (Extension, ``horizon=``: N = T(t)/dτ + 1 stages for another schedule T(t) of
   :class:`HorizonSchedule`, the stages staying dτ = dt; the default linear schedule is the
   seed's. A schedule with T(0) > 0 starts with N > 1 stages, which the first update converges
   with up to ``init_iterations`` steps, as C/GMRES converges its initial horizon.)
3. Rescale the input array (Fig. 2): with dτ = dt this is a shift by one sample (the applied
   first input drops out), padded with the last value up to the new length.
4.-6. States forward (Euler), co-states backward (discrete adjoint), gradient H_u per stage:
   with J = φ(x_N) + Σ L(x_i, u_i) dτ, ∂J/∂u_i = H_u(x_i, u_i, λ_{i+1}) dτ exactly.
7. Stop when the RMS of H_u over the stages is below ``tol``.
8.-9. Descent u ← u − α H_u (the seed prints "+ α · gradient"; docs/method.md §7). Step size
   (unspecified in the seed): Armijo backtracking, J(u − α g) ≤ J(u) − 1e-4 α dτ ‖g‖²,
   starting from twice the last accepted α and halving on failure; at most ``max_iterations``
   (Table 1: 40) gradient steps per update.
10.-11. Apply the first input; the plant moves to the next state.

**Metric (documented extension, ``metric="gauss-newton"``).** Plain steepest descent is
badly conditioned when the terminal weight dominates (3-link with S_f × 50: Hessian condition
~1e6, 40-100 steps do not converge). The descent direction is then the gradient measured in
the Gauss–Newton metric P (the Hessian of the cost's quadratic terms L_xx, L_uu, φ_xx on the
dynamics linearised along the rollout, the co-state curvature λᵀf_xx left out), d = −P⁻¹ ∇_U J;
P⁻¹ is applied by a Riccati recursion of the LQ problem whose gradient is ∇_U J (O(N)). This
makes each step a Gauss–Newton step. It is the same cost, the same adjoint gradient, the same
Armijo line search (starting from α = 1, the Newton-like scale) and the same per-update
iteration cap; only the metric of the descent differs. L_xx is evaluated as H_xx at λ = 0
(so the metric needs the second-order kernels).

Equality constraints are not handled by RHGM (it is unconstrained gradient descent): a problem
with C(x, u) = 0 is refused.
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
)

__all__ = ["RHGM", "GradientResult", "fletcher_reeves"]


def _build_kernels(ocp: CompiledOcp, substeps: int):
    k = ocp.kernels
    f, hx, hu, phix, huu = k.f, k.hx, k.hu, k.phix, k.huu
    fx, fu, phixx, hxx = k.fx, k.fu, k.phixx, k.hxx
    stage_cost, terminal_cost = k.stage_cost, k.terminal_cost
    nx, nu = ocp.nx, ocp.nu
    M = substeps  # Euler sub-steps per input sample (1 for RHGM)

    @numba.njit(cache=False)
    def cost(U, x0, dtau, P, N):
        """J = φ(x_NM) + Σ L dτ/M over N held inputs with M Euler sub-steps each."""
        x = x0.copy()
        dx = np.empty(nx)
        h = dtau / M
        J = 0.0
        for i in range(N):
            for _ in range(M):
                J += h * stage_cost(x, U[i], P[i])
                f(x, U[i], P[i], dx)
                x += h * dx
        return J + terminal_cost(x, P[N])

    @numba.njit(cache=False)
    def gradient(U, x0, dtau, P, N, G):
        """G[i] = Σ_substeps H_u / M (so ∂J/∂u_i = G[i] dτ). Returns J."""
        h = dtau / M
        X = np.empty((N * M + 1, nx))
        X[0] = x0
        dx = np.empty(nx)
        J = 0.0
        for i in range(N):
            for m in range(M):
                s = i * M + m
                J += h * stage_cost(X[s], U[i], P[i])
                f(X[s], U[i], P[i], dx)
                X[s + 1] = X[s] + h * dx
        J += terminal_cost(X[N * M], P[N])
        lmd = np.empty(nx)
        phix(X[N * M], P[N], lmd)
        rho = np.empty(0)
        g = np.empty(nu)
        for i in range(N - 1, -1, -1):
            G[i] = 0.0
            for m in range(M - 1, -1, -1):
                s = i * M + m
                hu(X[s], U[i], lmd, rho, P[i], g)
                G[i] += g / M
                hx(X[s], U[i], lmd, rho, P[i], dx)
                lmd = lmd + h * dx
        return J

    @numba.njit(cache=False)
    def trivial(x, p, u):
        """Newton on H_u(x, u, φ_x(x)) = 0 (zero horizon)."""
        lmd = np.empty(nx)
        phix(x, p, lmd)
        rho = np.empty(0)
        g = np.empty(nu)
        Huu = np.empty((nu, nu))
        for _ in range(30):
            hu(x, u, lmd, rho, p, g)
            if math.sqrt(np.sum(g * g)) < 1e-12:
                break
            huu(x, u, lmd, rho, p, Huu)
            u -= np.linalg.solve(Huu, g)

    @numba.njit(cache=False)
    def gn_direction(U, x0, dtau, P, N, G, D):
        """D = −P⁻¹ (G dτ): the gradient in the Gauss–Newton metric P of the cost.

        P is the Hessian of the quadratic model Σ_i [½ δx_iᵀ L_xx δx_i dτ + ½ δu_iᵀ L_uu δu_i dτ]
        + ½ δx_Nᵀ φ_xx δx_N on the stage map δx_{i+1} = A_i δx_i + B_i δu_i linearised over
        the held sub-steps (running state curvature taken at the stage starts). Adding the
        exact gradient as the linear term, min ½ dᵀPd + ∇Jᵀd is an LQ problem, solved by a
        Riccati recursion in O(N): this applies P⁻¹, it does not change the gradient.
        """
        h = dtau / M
        X = np.empty((N * M + 1, nx))
        X[0] = x0
        dx = np.empty(nx)
        A = np.empty((N, nx, nx))
        B = np.empty((N, nx, nu))
        Fx = np.empty((nx, nx))
        Fu = np.empty((nx, nu))
        eye = np.eye(nx)
        for i in range(N):
            Ai = np.eye(nx)
            Bi = np.zeros((nx, nu))
            for m in range(M):
                s = i * M + m
                fx(X[s], U[i], P[i], Fx)
                fu(X[s], U[i], P[i], Fu)
                step = eye + h * Fx
                Ai = step @ Ai
                Bi = step @ Bi + h * Fu
                f(X[s], U[i], P[i], dx)
                X[s + 1] = X[s] + h * dx
            A[i] = Ai
            B[i] = Bi
        Sv = np.empty((nx, nx))
        phixx(X[N * M], P[N], Sv)
        sv = np.zeros(nx)
        zero_l = np.zeros(nx)
        rho = np.empty(0)
        Lxx = np.empty((nx, nx))
        Luu = np.empty((nu, nu))
        K = np.empty((N, nu, nx))
        kff = np.empty((N, nu))
        for i in range(N - 1, -1, -1):
            hxx(X[i * M], U[i], zero_l, rho, P[i], Lxx)  # H_xx at λ = 0 is L_xx
            huu(X[i * M], U[i], zero_l, rho, P[i], Luu)
            SA = Sv @ A[i]
            SB = Sv @ B[i]
            Quu = Luu * dtau + B[i].T @ SB
            Qux = B[i].T @ SA
            qu = G[i] * dtau + B[i].T @ sv
            K[i] = -np.linalg.solve(Quu, Qux)
            kff[i] = -np.linalg.solve(Quu, qu)
            Sv = Lxx * dtau + A[i].T @ SA + Qux.T @ K[i]
            Sv = 0.5 * (Sv + Sv.T)
            sv = A[i].T @ sv + Qux.T @ kff[i]
        dxi = np.zeros(nx)
        for i in range(N):
            D[i] = K[i] @ dxi + kff[i]
            dxi = A[i] @ dxi + B[i] @ D[i]

    @numba.njit(cache=False)
    def descend_gn(U, x0, dtau, P, N, max_iter, tol):
        """Descent along the Gauss–Newton-metric gradient with Armijo backtracking from α = 1.
        Returns (RMS H_u, iterations, last α)."""
        G = np.empty((N, nu))
        D = np.empty((N, nu))
        Utrial = np.empty((N, nu))
        J = gradient(U, x0, dtau, P, N, G)
        err = math.sqrt(np.sum(G * G) / N)
        it = 0
        a = 1.0
        while it < max_iter and err > tol:
            gn_direction(U, x0, dtau, P, N, G, D)
            slope = dtau * np.sum(G * D)
            if not slope < 0.0:  # not a descent direction (numerically): plain gradient
                D[:, :] = -G
                slope = -dtau * np.sum(G * G)
            a = 1.0
            accepted = False
            for _ in range(30):
                Utrial[:] = U + a * D
                Jt = cost(Utrial, x0, dtau, P, N)
                if Jt <= J + 1e-4 * a * slope:
                    accepted = True
                    break
                a *= 0.5
            if not accepted:
                break
            U[:, :] = Utrial
            it += 1
            J = gradient(U, x0, dtau, P, N, G)
            err = math.sqrt(np.sum(G * G) / N)
        return err, it, a

    @numba.njit(cache=False)
    def descend(U, x0, dtau, P, N, alpha, max_iter, tol):
        """Gradient descent with Armijo backtracking. Returns (RMS H_u, iterations, α)."""
        G = np.empty((N, nu))
        Utrial = np.empty((N, nu))
        J = gradient(U, x0, dtau, P, N, G)
        gn2 = np.sum(G * G)
        err = math.sqrt(gn2 / N)
        it = 0
        while it < max_iter and err > tol:
            a = min(2.0 * alpha, 1e6)
            accepted = False
            for _ in range(40):
                Utrial[:] = U - a * G
                Jt = cost(Utrial, x0, dtau, P, N)
                if Jt <= J - 1e-4 * a * dtau * gn2:
                    accepted = True
                    break
                a *= 0.5
            if not accepted:
                break
            U[:, :] = Utrial
            alpha = a
            it += 1
            J = gradient(U, x0, dtau, P, N, G)
            gn2 = np.sum(G * G)
            err = math.sqrt(gn2 / N)
        return err, it, alpha

    return cost, gradient, trivial, descend, descend_gn, gn_direction


def _kernels(ocp: CompiledOcp, substeps: int):
    return cached_kernels(ocp, ("gradient", substeps), lambda: _build_kernels(ocp, substeps))


class RHGM(RecedingHorizonSolver):
    """Receding Horizon Gradient Method (see the module docstring).

    Args:
        ocp: The compiled, unconstrained problem.
        t_max: Maximum horizon T_max [s].
        dt: Sampling period [s], equal to the horizon step dτ.
        max_iterations: Gradient steps per update (Table 1: 40).
        tol: RMS of H_u below which an update stops early and reports OK (default 1e-3).
        params: Provider of stage parameters at absolute times (None: the model's defaults).
        substeps: Euler sub-steps per held input inside the optimiser (default 1: the seed's
            grid). More sub-steps make the optimised problem the sampled-data one the plant
            sees (inputs held for dt), which fast closed-loop modes need (the 3-link: 5).
        metric: ``"euclidean"`` (default: the seed's steepest descent, Armijo from twice the
            last step) or ``"gauss-newton"`` (a documented extension, see the module
            docstring: the gradient measured in the Gauss–Newton metric, Armijo from α = 1).
        horizon: Schedule T(t) with ``t_max`` equal to ``t_max`` (None: the seed's linear
            growth, one stage per update); N = T(t)/dt + 1 stages (module docstring, step 2).
        init_iterations: Step cap of the first update when it starts with N > 1 stages
            (default 1000: it has no previous solution to continue from).
    """

    name = "rhgm"

    def __init__(
        self,
        ocp: CompiledOcp,
        *,
        t_max: float,
        dt: float,
        max_iterations: int = 40,
        tol: float = 1e-3,
        params: ParamsFn | None = None,
        substeps: int = 1,
        metric: str = "euclidean",
        horizon: HorizonSchedule | None = None,
        init_iterations: int = 1000,
    ):
        if ocp.nc:
            raise SolverError(
                f"{ocp.name}: RHGM handles unconstrained problems only (nc = {ocp.nc})"
            )
        if not (dt > 0 and t_max >= dt):
            raise SolverError(f"RHGM needs 0 < dt ≤ t_max, got dt={dt}, t_max={t_max}")
        self.ocp = ocp
        self.dt = float(dt)
        self.n_max = round(t_max / dt)
        self.max_iterations = int(max_iterations)
        self.tol = float(tol)
        if substeps < 1:
            raise SolverError(f"substeps must be ≥ 1, got {substeps}")
        self.substeps = int(substeps)
        if metric not in ("euclidean", "gauss-newton"):
            raise SolverError(f"metric {metric!r}: expected 'euclidean' or 'gauss-newton'")
        self.metric = metric
        if horizon is None:
            horizon = HorizonSchedule(t_max, "linear")  # the seed's T_{i+1} = T_i + dτ
        elif abs(horizon.t_max - t_max) > 1e-12:
            raise SolverError(f"horizon t_max {horizon.t_max} differs from t_max {t_max}")
        self.horizon = horizon
        self.init_iterations = int(init_iterations)
        _, _, self._trivial, self._descend, self._descend_gn, _ = _kernels(ocp, self.substeps)
        self._params = ParameterTrack(ocp.np, ocp.default_params, params, self.n_max + 1)
        self.U = np.zeros((self.n_max, ocp.nu))  # (N_max, nu); the first N are in use
        self.n = 0
        self._alpha = 0.5
        self._start_report(0.0)

    def reset(self) -> None:
        self.n = 0
        self.status = SolverStatus.NOT_STARTED

    def update(self, t: float, x) -> np.ndarray:
        x = check_state(x, self.ocp.nx)
        n_old = self.n
        # Step (2): N = T(t)/dτ + 1 stages of dτ = dt (the seed's one stage at T = 0).
        n_new = min(self.n_max, round(self.horizon(t) / self.dt) + 1)
        iterations = self.max_iterations
        if n_old == 0:  # step (1): the trivial solution fills the first stage(s)
            u0 = np.zeros(self.ocp.nu)
            self._trivial(x, self._params.at(t, 0.0, 0)[0], u0)
            self.U[:n_new] = u0
            if n_new > 1:  # a horizon from the start: converge it before the first input
                iterations = max(iterations, self.init_iterations)
        else:  # step (3): shift by one sample, pad with the last value
            self.U[: n_old - 1] = self.U[1:n_old]
            self.U[n_old - 1 : max(n_new, n_old)] = self.U[max(n_old - 2, 0)]
        self.n = n_new
        T = n_new * self.dt
        P = self._params.at(t, T, n_new)
        if self.metric == "gauss-newton":
            err, iters, _ = self._descend_gn(
                self.U[:n_new], x, self.dt, P, n_new, iterations, self.tol
            )
        else:
            err, iters, self._alpha = self._descend(
                self.U[:n_new], x, self.dt, P, n_new, self._alpha, iterations, self.tol
            )
        # OK up to the same 1e-2 residual as the other solvers; ``tol`` only stops iterating.
        self._report(t, T, err, iters, max(self.tol, 1e-2))
        return self.U[0].copy()

    def _first_input(self) -> np.ndarray:
        return self.U[0]


class GradientResult:
    """Result of the offline gradient method over the whole interval.

    Attributes:
        u: Held inputs, (N, nu), one per input interval of length ``dt``.
        cost: Final cost of the discretised problem.
        gradient_norm: RMS of H_u over the intervals at the end.
        iterations: Conjugate-gradient iterations performed.
        history: Cost after each iteration, (iterations + 1,).
    """

    def __init__(self, u, cost, gradient_norm, iterations, history, dt):
        self.u = u
        self.cost = cost
        self.gradient_norm = gradient_norm
        self.iterations = iterations
        self.history = history
        self.dt = dt

    def input_at(self, t: float) -> np.ndarray:
        """The held input at time t (zero-order hold; the last one past the end)."""
        i = min(max(math.floor(t / self.dt + 1e-9), 0), len(self.u) - 1)
        return self.u[i].copy()


def fletcher_reeves(
    ocp: CompiledOcp,
    x0,
    *,
    t_final: float,
    dt: float,
    iterations: int = 30,
    substeps: int = 10,
    params=None,
) -> GradientResult:
    """The conventional gradient method over the whole interval (the seed's baseline, Table 1).

    Minimises J = φ(x(t_f)) + ∫ L dt over inputs held for ``dt`` (Table 1: 50 ms), states by
    Euler with ``substeps`` sub-steps per interval, by Fletcher–Reeves conjugate gradients with
    an exact line search (bracketing, then golden section to 1e-10 relative), restarting along
    the steepest descent every N iterations or when the direction is not one of descent.

    Args:
        ocp: The compiled, unconstrained problem.
        x0: Initial state, (nx,).
        t_final: Interval length [s].
        dt: Input hold interval [s].
        iterations: Conjugate-gradient iterations (Table 1: 30).
        substeps: Euler sub-steps per interval (accuracy of the state integration).
        params: Stage parameters, (np,) (None: the model's defaults).
    """
    if ocp.nc:
        raise SolverError(f"{ocp.name}: the gradient method handles unconstrained problems only")
    x0 = check_state(x0, ocp.nx)
    n = round(t_final / dt)
    cost, gradient, _, _, _, _ = _kernels(ocp, int(substeps))
    p = ocp.default_params if params is None else np.asarray(params, dtype=float)
    P = np.tile(p, (n + 1, 1))
    U = np.zeros((n, ocp.nu))
    G = np.empty_like(U)
    J = gradient(U, x0, dt, P, n, G)
    history = [J]
    d = -G
    g2_old = float(np.sum(G * G))

    def phi(a):
        return cost(U + a * d, x0, dt, P, n)

    for it in range(int(iterations)):
        slope = float(np.sum(G * d))
        if slope >= 0.0:  # not a descent direction: restart
            d = -G
            slope = -float(np.sum(G * G))
        # Bracket a minimum along d, then golden-section search.
        a0, a1 = 0.0, 1e-3 / max(math.sqrt(-slope), 1e-12)
        j0, j1 = J, phi(a1)
        while j1 < j0:
            a0, j0 = a1, j1
            a1 *= 2.0
            j1 = phi(a1)
        lo, hi = max(a0 / 2.0 if a0 > 0 else 0.0, 0.0), a1
        golden = (math.sqrt(5.0) - 1.0) / 2.0
        c1, c2 = hi - golden * (hi - lo), lo + golden * (hi - lo)
        f1, f2 = phi(c1), phi(c2)
        while hi - lo > 1e-10 * max(hi, 1e-12):
            if f1 < f2:
                hi, c2, f2 = c2, c1, f1
                c1 = hi - golden * (hi - lo)
                f1 = phi(c1)
            else:
                lo, c1, f1 = c1, c2, f2
                c2 = lo + golden * (hi - lo)
                f2 = phi(c2)
        a = 0.5 * (lo + hi)
        if phi(a) >= J:
            break
        U = U + a * d
        J = gradient(U, x0, dt, P, n, G)
        history.append(J)
        g2 = float(np.sum(G * G))
        beta = g2 / g2_old if (it + 1) % n else 0.0
        d = -G + beta * d
        g2_old = g2
    return GradientResult(
        u=U,
        cost=J,
        gradient_norm=math.sqrt(float(np.sum(G * G)) / n),
        iterations=len(history) - 1,
        history=np.asarray(history),
        dt=dt,
    )
