"""Multiple-shooting C/GMRES (Shimizu, Ohtsuka & Diehl 2009), condensed in closed-loop form.

Why it exists: on the 3-link arm with S_f × 50 the single-shooting C/GMRES (``cgmres.py``)
cannot track its solution. There the optimality conditions F(U, x) = H_u are extremely
sensitive to the state (at the swing-up's start ‖F_x ẋ‖ ≈ 3.5e8 while the true U̇ is ≈ 2e2; F_U
has norm 5.7e5 and condition 2e7), so the continuation's right-hand side is a huge number
that F_U must cancel to seven digits: forward differences (relative accuracy ~1e-6 at best)
give a U̇ wrong by 1e3-1e4 and the loop diverges at the second update, with or without
preconditioning and for any difference step. The cancellation comes from propagating the
state perturbation through the open-loop arm over the horizon.

**Unknowns.** States X_1..X_N and co-states Λ_1..Λ_N at the stage boundaries as well as the
inputs U_0..U_{N−1} (X_0 is the measured state). Each stage holds u_i over ``substeps`` Euler
sub-steps of length Δτ/M (the sampled-data grid the plant sees; Δτ = T/N), so the stage map is
x_{i+1} = Φ(x_i, u_i) and its discrete adjoint μ_i = Ψ(x_i, u_i, λ_{i+1}) (the same discrete
adjoint as ``cgmres.py``). The conditions are

    R_x,i = X_{i+1} − Φ(X_i, U_i),   R_λ,i = Λ_i − Ψ(X_i, U_i, Λ_{i+1}),   R_λ,N = Λ_N − φ_x(X_N),
    F_i = mean over the sub-steps of H_u(s, U_i, μ)          (the same F as ``cgmres.py``).

**Continuation.** All of them obey dR/dt = −ζR (Ohtsuka's stabilisation). Given U̇, this fixes
Ẋ by a forward recursion (Ẋ_0 = ẋ) and Λ̇ by a backward one, each a forward difference of one
stage's map (step h) — the condensing of Shimizu et al.; U̇ then solves dF/dt = −ζF by GMRES
with forward-difference products, and U, X, Λ are integrated over one sampling period.

**Closed-loop condensing (this module's addition).** The forward recursion with U̇ free
propagates Ẋ through the open-loop arm, which is what makes the right-hand side huge. U̇ is
therefore written as U̇_i = V̇_i + K_i Ẋ_i with K_i the Riccati feedback gains of the
Gauss–Newton model of the cost on the stage maps linearised along (X, U) (L_xx, L_uu, φ_xx: the
preconditioner of ``cgmres.py``), and GMRES solves for V̇. Ẋ then follows the closed loop,
whose fast mode decays, and the right-hand side drops from ~3.5e8 to ~2e2. GMRES is right-
preconditioned by the feed-forward part of the same Riccati recursion (in these coordinates
that is the Gauss–Newton inverse). This is a change of the unknown's coordinates: the
conditions, ζ, the forward differences and the residual are those of C/GMRES.

**Initialisation.** The horizon is fixed (T(t) = T_max from t0; Δτ = T/N should equal the
sampling period for the sampled-data grid). At the first update a damped Gauss–Newton on the
single-shooting cost (Armijo backtracking on J, the metric above) converges F at (t0, x0); X
and Λ come from its rollout and adjoint, so every R starts at zero. The report is the RMS of
F over the stages (as for every solver); ``state_residual`` and ``costate_residual`` are the
max-norms of R_x and R_λ of the same update.
"""

from __future__ import annotations

import abc
import math

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)
from zmpwalk.errors import SolverError
from zmpwalk.ocp import CompiledOcp
from zmpwalk.solvers._kernel_cache import cached_kernels, import_generated, kernel_source
from zmpwalk.solvers.base import (
    HorizonSchedule,
    ParameterTrack,
    ParamsFn,
    RecedingHorizonSolver,
    SolverStatus,
    check_grid,
    check_state,
)

__all__ = ["MultipleShootingCGMRES"]


def _build_kernels(ocp: CompiledOcp, substeps: int):
    """numba kernels of both multiple-shooting methods for one problem and sub-step count.

    Not called as it stands: its body below the preamble is the source of a generated module
    (:func:`_load_kernels`, as in ``cgmres.py``) that numba caches on disk. ``sweep_step`` is
    the update of ``mssweep.py``; it shares the stage maps Φ (``advance``) and (Ψ, F)
    (``stage``) with C/GMRES.
    """
    k = ocp.kernels
    f, hx, hu, phix = k.f, k.hx, k.hu, k.phix
    fx, fu, huu, hxx, phixx = k.fx, k.fu, k.huu, k.hxx, k.phixx
    stage_cost, terminal_cost = k.stage_cost, k.terminal_cost
    nx, nu = ocp.nx, ocp.nu
    M = substeps

    @numba.njit(cache=False)
    def advance(x, u, p, h, out):
        """out = Φ(x, u): M Euler sub-steps of h with u held. Returns Σ h L over them."""
        s = x.copy()
        d = np.empty(nx)
        J = 0.0
        for _ in range(M):
            J += h * stage_cost(s, u, p)
            f(s, u, p, d)
            s += h * d
        out[:] = s
        return J

    @numba.njit(cache=False)
    def stage(x, u, lam, p, h, mu_out, fu_out):
        """μ = Ψ(x, u, λ) (discrete adjoint over the sub-steps) and F = mean H_u."""
        S = np.empty((M + 1, nx))
        S[0] = x
        d = np.empty(nx)
        for m in range(M):
            f(S[m], u, p, d)
            S[m + 1] = S[m] + h * d
        mu = lam.copy()
        g = np.empty(nu)
        rho = np.empty(0)
        fu_out[:] = 0.0
        for m in range(M - 1, -1, -1):
            hu(S[m], u, mu, rho, p, g)
            fu_out += g / M
            hx(S[m], u, mu, rho, p, d)
            mu = mu + h * d
        mu_out[:] = mu

    @numba.njit(cache=False)
    def rollout(U, P, N, h, X):
        """X[1:] from X[0] under U (single shooting). Returns the cost J."""
        xn = np.empty(nx)
        J = 0.0
        for i in range(N):
            J += advance(X[i], U[i], P[i], h, xn)
            X[i + 1] = xn
        return J + terminal_cost(X[N], P[N])

    @numba.njit(cache=False)
    def residuals(U, X, Lm, P, N, h, Rx, Rl, Fu):
        """R_x, R_λ (row 0 unused) and F at the current unknowns; X[0] is the state."""
        xn = np.empty(nx)
        mu = np.empty(nx)
        g = np.empty(nu)
        for i in range(N):
            advance(X[i], U[i], P[i], h, xn)
            Rx[i] = X[i + 1] - xn
        phix(X[N], P[N], mu)
        Rl[N] = Lm[N] - mu
        Rl[0] = 0.0
        for i in range(N - 1, -1, -1):
            stage(X[i], U[i], Lm[i + 1], P[i], h, mu, g)
            Fu[i] = g
            if i > 0:
                Rl[i] = Lm[i] - mu

    @numba.njit(cache=False)
    def adjoint(U, X, Lm, P, N, h, Fu):
        """Λ consistent with (X, U) (R_λ = 0) and F."""
        mu = np.empty(nx)
        g = np.empty(nu)
        phix(X[N], P[N], mu)
        Lm[N] = mu
        for i in range(N - 1, -1, -1):
            stage(X[i], U[i], Lm[i + 1], P[i], h, mu, g)
            Fu[i] = g
            Lm[i] = mu

    @numba.njit(cache=False)
    def factor(U, X, P, N, h, dtau, A, B, Qi, Qux, K):
        """Gauss–Newton Riccati factors on the stage maps linearised at (X_i, U_i)."""
        Fx = np.empty((nx, nx))
        Fu_ = np.empty((nx, nu))
        eye = np.eye(nx)
        d = np.empty(nx)
        for i in range(N):
            s = X[i].copy()
            Ai = np.eye(nx)
            Bi = np.zeros((nx, nu))
            for _ in range(M):
                fx(s, U[i], P[i], Fx)
                fu(s, U[i], P[i], Fu_)
                stp = eye + h * Fx
                Ai = stp @ Ai
                Bi = stp @ Bi + h * Fu_
                f(s, U[i], P[i], d)
                s += h * d
            A[i] = Ai
            B[i] = Bi
        S = np.empty((nx, nx))
        phixx(X[N], P[N], S)
        zl = np.zeros(nx)
        rho = np.empty(0)
        Lxx = np.empty((nx, nx))
        Luu = np.empty((nu, nu))
        for i in range(N - 1, -1, -1):
            hxx(X[i], U[i], zl, rho, P[i], Lxx)  # H_xx at λ = 0 is L_xx
            huu(X[i], U[i], zl, rho, P[i], Luu)
            SA = S @ A[i]
            Quu = Luu * dtau + B[i].T @ (S @ B[i])
            Qux[i] = B[i].T @ SA
            Qi[i] = np.linalg.inv(Quu)
            K[i] = -(Qi[i] @ Qux[i])
            S = Lxx * dtau + A[i].T @ SA + Qux[i].T @ K[i]
            S = 0.5 * (S + S.T)

    @numba.njit(cache=False)
    def feedforward(v, N, dtau, A, B, Qi, Qux, out):
        """out_i = −k_i: the feed-forward of the LQ problem with linear term v Δτ (backward
        pass only): the Gauss–Newton inverse in the coordinates U̇ = V̇ + K Ẋ."""
        sv = np.zeros(nx)
        for i in range(N - 1, -1, -1):
            kff = -(Qi[i] @ (v[i] * dtau + B[i].T @ sv))
            sv = A[i].T @ sv + Qux[i].T @ kff
            out[i] = -kff

    @numba.njit(cache=False)
    def condensed(V, U, X, Lm, xdot, P, N, h, Rx, Rl, Fu, zeta, eps, K, Xd, Ld, Ud, S, out):
        """With V̇ = V: Ẋ (forward), U̇ = V̇ + K Ẋ, Λ̇ (backward) from dR/dt = −ζR by forward
        differences (step eps) of each stage's maps, and dF/dt into ``out``. The unperturbed
        maps are read off the residuals (Φ_i = X_{i+1} − R_x,i, Ψ_i = Λ_i − R_λ,i, F);
        S (N, M+1, nx) keeps the perturbed sub-step states for the backward pass."""
        d = np.empty(nx)
        mu = np.empty(nx)
        g = np.empty(nu)
        up = np.empty(nu)
        rho = np.empty(0)
        Xd[0] = xdot
        for i in range(N):
            for a in range(nu):
                acc = V[i, a]
                for j in range(nx):
                    acc += K[i, a, j] * Xd[i, j]
                Ud[i, a] = acc
                up[a] = U[i, a] + eps * acc
            for j in range(nx):
                S[i, 0, j] = X[i, j] + eps * Xd[i, j]
            for m in range(M):
                f(S[i, m], up, P[i], d)
                for j in range(nx):
                    S[i, m + 1, j] = S[i, m, j] + h * d[j]
            for j in range(nx):
                base = X[i + 1, j] - Rx[i, j]
                Xd[i + 1, j] = (S[i, M, j] - base) / eps - zeta * Rx[i, j]
        for j in range(nx):
            d[j] = X[N, j] + eps * Xd[N, j]
        phix(d, P[N], mu)
        for j in range(nx):
            Ld[N, j] = (mu[j] - (Lm[N, j] - Rl[N, j])) / eps - zeta * Rl[N, j]
        for i in range(N - 1, -1, -1):
            for a in range(nu):
                up[a] = U[i, a] + eps * Ud[i, a]
                out[i, a] = 0.0
            for j in range(nx):
                mu[j] = Lm[i + 1, j] + eps * Ld[i + 1, j]
            for m in range(M - 1, -1, -1):
                hu(S[i, m], up, mu, rho, P[i], g)
                for a in range(nu):
                    out[i, a] += g[a] / M
                hx(S[i, m], up, mu, rho, P[i], d)
                for j in range(nx):
                    mu[j] += h * d[j]
            for a in range(nu):
                out[i, a] = (out[i, a] - Fu[i, a]) / eps
            if i > 0:
                for j in range(nx):
                    Ld[i, j] = (mu[j] - (Lm[i, j] - Rl[i, j])) / eps - zeta * Rl[i, j]
        Ld[0] = 0.0

    @numba.njit(cache=False)
    def step(U, X, Lm, Vd, x, P, N, h, dtau, dt, zeta, eps, kmax, Rx, Rl, Fu, Xd, Ld, Ud,
             A, B, Qi, Qux, K, Vb, u_out):  # fmt: skip
        """One continuation update from (x, U, X, Λ). Returns (RMS F, max|R_x|, max|R_λ|,
        GMRES iterations); U, X, Λ are advanced by dt."""
        X[0] = x
        residuals(U, X, Lm, P, N, h, Rx, Rl, Fu)
        err = math.sqrt(np.sum(Fu * Fu) / N)
        ex = np.abs(Rx).max()
        el = np.abs(Rl).max()
        for j in range(nu):
            u_out[j] = U[0, j]
        if not (math.isfinite(err) and math.isfinite(ex) and math.isfinite(el)):
            return math.inf, ex, el, 0
        xdot = np.empty(nx)
        f(x, U[0], P[0], xdot)
        factor(U, X, P, N, h, dtau, A, B, Qi, Qux, K)
        zero = np.zeros((N, nu))
        S = np.empty((N, M + 1, nx))
        base = np.empty((N, nu))
        cur = np.empty((N, nu))
        z = np.empty((N, nu))
        condensed(zero, U, X, Lm, xdot, P, N, h, Rx, Rl, Fu, zeta, eps, K, Xd, Ld, Ud, S, base)
        # dF/dt = −ζF: GMRES(kmax) on the affine map V ↦ dF/dt − base, from the last V̇.
        condensed(Vd, U, X, Lm, xdot, P, N, h, Rx, Rl, Fu, zeta, eps, K, Xd, Ld, Ud, S, cur)
        r = -zeta * Fu - base - (cur - base)
        beta = math.sqrt(np.sum(r * r))
        iters = 0
        if beta > 0.0:
            hess = np.zeros((kmax + 1, kmax))
            g = np.zeros(kmax + 1)
            cs = np.zeros(kmax)
            sn = np.zeros(kmax)
            g[0] = beta
            Vb[0] = r / beta
            for kk in range(kmax):
                feedforward(Vb[kk], N, dtau, A, B, Qi, Qux, z)
                condensed(z, U, X, Lm, xdot, P, N, h, Rx, Rl, Fu, zeta, eps, K, Xd, Ld, Ud, S, cur)
                w = cur - base
                for i in range(kk + 1):  # modified Gram–Schmidt
                    hij = np.sum(w * Vb[i])
                    hess[i, kk] = hij
                    w -= hij * Vb[i]
                hn = math.sqrt(np.sum(w * w))
                hess[kk + 1, kk] = hn
                if hn > 0.0:
                    Vb[kk + 1] = w / hn
                for i in range(kk):  # Givens rotations
                    a = cs[i] * hess[i, kk] + sn[i] * hess[i + 1, kk]
                    b = -sn[i] * hess[i, kk] + cs[i] * hess[i + 1, kk]
                    hess[i, kk] = a
                    hess[i + 1, kk] = b
                rr = math.hypot(hess[kk, kk], hess[kk + 1, kk])
                cs[kk] = 1.0 if rr == 0.0 else hess[kk, kk] / rr
                sn[kk] = 0.0 if rr == 0.0 else hess[kk + 1, kk] / rr
                hess[kk, kk] = rr
                hess[kk + 1, kk] = 0.0
                g[kk + 1] = -sn[kk] * g[kk]
                g[kk] = cs[kk] * g[kk]
                iters = kk + 1
                if hn == 0.0 or abs(g[kk + 1]) < 1e-14 * beta:
                    break
            y = np.zeros(iters)
            for i in range(iters - 1, -1, -1):
                acc = g[i]
                for m in range(i + 1, iters):
                    acc -= hess[i, m] * y[m]
                y[i] = acc / hess[i, i] if hess[i, i] != 0.0 else 0.0
            corr = np.zeros((N, nu))
            for i in range(iters):
                corr += y[i] * Vb[i]
            feedforward(corr, N, dtau, A, B, Qi, Qux, z)
            Vd += z
        condensed(Vd, U, X, Lm, xdot, P, N, h, Rx, Rl, Fu, zeta, eps, K, Xd, Ld, Ud, S, cur)
        U += dt * Ud
        X += dt * Xd
        Lm += dt * Ld
        return err, ex, el, iters

    @numba.njit(cache=False)
    def gauss_newton(U, X, Lm, P, N, h, dtau, max_iter, tol, Fu, A, B, Qi, Qux, K):
        """Damped Gauss–Newton on the single-shooting cost from X[0] (Armijo on J, halving
        up to 40 times); leaves X, Λ consistent with U. Returns (RMS F, iterations)."""
        Xt = np.empty_like(X)
        Ut = np.empty_like(U)
        D = np.empty_like(U)
        J = rollout(U, P, N, h, X)
        it = 0
        while True:
            adjoint(U, X, Lm, P, N, h, Fu)
            err = math.sqrt(np.sum(Fu * Fu) / N)
            if err < tol or it >= max_iter or not math.isfinite(err):
                return err, it
            factor(U, X, P, N, h, dtau, A, B, Qi, Qux, K)
            sv = np.zeros(nx)
            kff = np.empty((N, nu))
            for i in range(N - 1, -1, -1):
                kff[i] = -(Qi[i] @ (Fu[i] * dtau + B[i].T @ sv))
                sv = A[i].T @ sv + Qux[i].T @ kff[i]
            dxi = np.zeros(nx)
            for i in range(N):
                D[i] = K[i] @ dxi + kff[i]
                dxi = A[i] @ dxi + B[i] @ D[i]
            slope = dtau * np.sum(Fu * D)
            if not slope < 0.0:
                return err, it
            a = 1.0
            Xt[0] = X[0]
            accepted = False
            for _ in range(40):
                Ut[:] = U + a * D
                Jt = rollout(Ut, P, N, h, Xt)
                if Jt <= J + 1e-4 * a * slope:
                    accepted = True
                    break
                a *= 0.5
            if not accepted:
                return err, it
            U[:] = Ut
            X[:] = Xt
            J = Jt
            it += 1

    @numba.njit(cache=False)
    def sweep_step(U, X, Lm, x, P, N, h, dt, zeta, eps, Rx, Rl, Fu, Sm, cm, E, e, Phx, Phu,
                   Xd, Ud, u_out):  # fmt: skip
        """One sweep update from (x, U, X, Λ). Returns (‖R_λ,N‖, RMS F, max|R_x|,
        max|R_λ,i<N|), all of the state before the update; U, X, Λ are advanced by dt."""
        X[0] = x
        residuals(U, X, Lm, P, N, h, Rx, Rl, Fu)
        tr = math.sqrt(np.sum(Rl[N] * Rl[N]))
        err = math.sqrt(np.sum(Fu * Fu) / N)
        ex = np.abs(Rx).max()
        el = np.abs(Rl[:N]).max()
        for j in range(nu):
            u_out[j] = U[0, j]
        if not (math.isfinite(tr) and math.isfinite(err) and math.isfinite(ex)):
            return tr, math.inf, ex, el
        xn0 = np.empty(nx)
        xn1 = np.empty(nx)
        mu0 = np.empty(nx)
        mu1 = np.empty(nx)
        g0 = np.empty(nu)
        g1 = np.empty(nu)
        Psx = np.empty((nx, nx))
        Psu = np.empty((nx, nu))
        Psl = np.empty((nx, nx))
        Fx = np.empty((nu, nx))
        Fuu = np.empty((nu, nu))
        Fl = np.empty((nu, nx))
        S = np.empty((nx, nx))
        phixx(X[N], P[N], S)
        c = -zeta * Rl[N]
        Sm[N] = S
        cm[N] = c
        for i in range(N - 1, -1, -1):
            # forward-difference Jacobians of this stage's maps Φ, Ψ and F
            advance(X[i], U[i], P[i], h, xn0)
            stage(X[i], U[i], Lm[i + 1], P[i], h, mu0, g0)
            for j in range(nx):
                xp = X[i].copy()
                xp[j] += eps
                advance(xp, U[i], P[i], h, xn1)
                stage(xp, U[i], Lm[i + 1], P[i], h, mu1, g1)
                Phx[i, :, j] = (xn1 - xn0) / eps
                Psx[:, j] = (mu1 - mu0) / eps
                Fx[:, j] = (g1 - g0) / eps
                lp = Lm[i + 1].copy()
                lp[j] += eps
                stage(X[i], U[i], lp, P[i], h, mu1, g1)
                Psl[:, j] = (mu1 - mu0) / eps
                Fl[:, j] = (g1 - g0) / eps
            for j in range(nu):
                up = U[i].copy()
                up[j] += eps
                advance(X[i], up, P[i], h, xn1)
                stage(X[i], up, Lm[i + 1], P[i], h, mu1, g1)
                Phu[i, :, j] = (xn1 - xn0) / eps
                Psu[:, j] = (mu1 - mu0) / eps
                Fuu[:, j] = (g1 - g0) / eps
            p = -zeta * Rx[i]
            FlS = Fl @ S
            W = Fuu + FlS @ Phu[i]
            Wi = np.linalg.inv(W)
            E[i] = -(Wi @ (Fx + FlS @ Phx[i]))
            e[i] = -(Wi @ (Fl @ (S @ p + c) + zeta * Fu[i]))
            Acl = Phx[i] + Phu[i] @ E[i]
            Snew = Psx + Psu @ E[i] + Psl @ (S @ Acl)
            c = Psu @ e[i] + Psl @ (S @ (Phu[i] @ e[i] + p) + c) - zeta * Rl[i]
            S = Snew
            Sm[i] = S
            cm[i] = c
        f(x, U[0], P[0], xn0)
        Xd[0] = xn0
        for i in range(N):
            Ud[i] = E[i] @ Xd[i] + e[i]
            Xd[i + 1] = Phx[i] @ Xd[i] + Phu[i] @ Ud[i] - zeta * Rx[i]
        U += dt * Ud
        for i in range(1, N + 1):
            Lm[i] += dt * (Sm[i] @ Xd[i] + cm[i])
        X += dt * Xd
        return tr, err, ex, el

    return step, gauss_newton, residuals, advance, stage, sweep_step


_KERNEL_HEADER = """\
# Generated by zmpwalk.solvers.mscgmres._load_kernels: the multiple-shooting C/GMRES and sweep
# kernels of problem {name} ({substeps} sub-steps per stage), from the body of
# mscgmres._build_kernels. Do not edit.
import math
import sys

import numba
import numpy as np

_gen = sys.modules[{module!r}]
_jit = numba.njit(cache=True, error_model="numpy")
f, hx, hu, phix = _jit(_gen.f), _jit(_gen.hx), _jit(_gen.hu), _jit(_gen.phix)
fx, fu, huu = _jit(_gen.fx), _jit(_gen.fu), _jit(_gen.huu)
hxx, phixx = _jit(_gen.hxx), _jit(_gen.phixx)
stage_cost, terminal_cost = _jit(_gen.stage_cost), _jit(_gen.terminal_cost)
nx, nu = {nx}, {nu}
M = {substeps}
"""


def _load_kernels(ocp: CompiledOcp, substeps: int):
    """The kernels' generated module for one problem and sub-step count, from the body of
    ``_build_kernels`` (see ``solvers/_kernel_cache.py``)."""
    module = ocp.kernels.f.py_func.__module__  # the problem's generated module (compile_ocp)
    source = _KERNEL_HEADER.format(
        name=ocp.name, substeps=substeps, module=module, nx=ocp.nx, nu=ocp.nu
    ) + "\n\n" + kernel_source(_build_kernels, "return step")  # fmt: skip
    return import_generated("mscgmres", ocp.name, source)


class _MultipleShooting(RecedingHorizonSolver):
    """What both multiple-shooting methods share (this module's and ``mssweep.py``'s).

    The refusals, the unknowns U, X, Λ with the work arrays of the residuals and of the
    Riccati factors, the kernels (one module for both methods), the Gauss–Newton
    initialisation and an update's bookkeeping. A subclass names itself in ``_label`` (the
    refusals' subject) and advances its unknowns in :meth:`_advance`.
    """

    _label = "a multiple-shooting method"

    def __init__(
        self,
        ocp: CompiledOcp,
        horizon: HorizonSchedule,
        *,
        n_div: int,
        dt: float,
        zeta: float | None,
        h: float,
        substeps: int,
        params: ParamsFn | None,
        tol: float,
        init_iterations: int,
        init_tol: float,
        **counts: int,
    ):
        """Arguments as the subclasses document them; ``counts``: the subclass's further
        counts that must be ≥ 1 (named between n_div and substeps in the refusal)."""
        if ocp.nc or not hasattr(ocp.kernels, "hxx"):
            raise SolverError(
                f"{ocp.name}: {self._label} needs an unconstrained problem with second-order "
                "kernels"
            )
        if horizon.growth != "fixed":
            raise SolverError(f"{self._label} takes a fixed horizon only")
        check_grid(dt, n_div=n_div, **counts, substeps=substeps)
        self.ocp = ocp
        self.horizon = horizon
        self.n_div = int(n_div)
        self.dt = float(dt)
        self.zeta = float(1.0 / dt if zeta is None else zeta)
        self.h = float(h)
        self.substeps = int(substeps)
        self.tol = float(tol)
        self.init_iterations = int(init_iterations)
        self.init_tol = float(init_tol)
        self._kernels = cached_kernels(
            ocp, ("mscgmres", self.substeps), lambda: _load_kernels(ocp, self.substeps)
        )
        self._gauss_newton = self._kernels.gauss_newton
        N, nx, nu = self.n_div, ocp.nx, ocp.nu
        self._params = ParameterTrack(ocp.np, ocp.default_params, params, N + 1)
        self.U = np.zeros((N, nu))
        self.X = np.zeros((N + 1, nx))
        self.Lmd = np.zeros((N + 1, nx))
        self._Rx = np.zeros((N, nx))
        self._Rl = np.zeros((N + 1, nx))
        self._Fu = np.zeros((N, nu))
        self._Xd = np.zeros((N + 1, nx))
        self._Ud = np.zeros((N, nu))
        # Riccati factors of the Gauss–Newton model: the initialisation's (both methods), and
        # the condensing's and preconditioner's of C/GMRES
        self._A = np.zeros((N, nx, nx))
        self._B = np.zeros((N, nx, nu))
        self._Qi = np.zeros((N, nu, nu))
        self._Qux = np.zeros((N, nu, nx))
        self._K = np.zeros((N, nu, nx))
        self._u = np.zeros(nu)
        self._initialised = False
        self.state_residual = math.nan
        self.costate_residual = math.nan
        self.init_residual = math.nan
        self.init_iterations_used = 0
        self._start_report(math.nan)

    def reset(self) -> None:
        """Forget the solution: the next update re-initialises."""
        self._initialised = False
        self.status = SolverStatus.NOT_STARTED

    def initialise(self, t: float, x) -> None:
        """Gauss–Newton on the full horizon at (t, x) from the current U; X, Λ consistent."""
        x = check_state(x, self.ocp.nx)
        T = self.horizon(t)
        P = self._params.at(t, T, self.n_div)
        self.X[0] = x
        err, its = self._gauss_newton(
            self.U, self.X, self.Lmd, P, self.n_div, T / (self.n_div * self.substeps),
            T / self.n_div, self.init_iterations, self.init_tol, self._Fu, self._A, self._B,
            self._Qi, self._Qux, self._K,
        )  # fmt: skip
        if not math.isfinite(err):
            raise SolverError(f"{self.ocp.name}: Gauss–Newton initialisation diverged")
        self.init_residual, self.init_iterations_used = float(err), int(its)
        self._initialised = True

    def update(self, t: float, x) -> np.ndarray:
        """Advance the solution over one sampling period from (t, x); return the first input."""
        x = check_state(x, self.ocp.nx)
        if not self._initialised:
            self.initialise(t, x)
        T = self.horizon(t)
        P = self._params.at(t, T, self.n_div)
        err, iterations = self._advance(x, T, P)
        self._report(t, T, err, iterations, self.tol)
        return self._u.copy()

    @abc.abstractmethod
    def _advance(self, x: np.ndarray, T: float, P: np.ndarray) -> tuple[float, int]:
        """Advance U, X, Λ over dt from the state x (horizon T, stage parameters P (N+1, np)),
        the first input into ``_u`` and the gaps into the residual attributes. Returns (the
        reported residual, inner iterations)."""

    def _first_input(self) -> np.ndarray:
        return self._u


class MultipleShootingCGMRES(_MultipleShooting):
    """Multiple-shooting C/GMRES with closed-loop condensing (see the module docstring).

    Args:
        ocp: The compiled problem (unconstrained, with second-order kernels).
        horizon: Horizon schedule; only ``"fixed"`` (the initialisation converges the full
            horizon at t0, and the sampled-data grid needs Δτ = T/N = dt).
        n_div: Stages N.
        dt: Sampling period [s]: U, X, Λ are integrated over it per update.
        zeta: Stabilisation ζ [1/s] of dR/dt = −ζR (default 1/dt).
        gmres_iterations: Krylov dimension per update (default 10).
        h: Forward-difference step of the condensing (default 1e-6: each difference spans one
            stage, so round-off, not truncation, limits it; on the 3-link 1e-8 left an RMS F
            of 0.17 against 2e-3).
        substeps: Euler sub-steps per stage with its input held (default 1).
        params: Provider of stage parameters at absolute times (None: the model's defaults).
        tol: Residual (RMS of F) below which the status is OK (default 1e-2).
        init_iterations / init_tol: Gauss–Newton iterations and target of the initialisation.

    Attributes:
        state_residual, costate_residual: max |R_x|, max |R_λ| of the last update.
        init_residual, init_iterations_used: the initialisation's outcome.
    """

    name = "cgmres"
    variant = "multiple-shooting, closed-loop condensing"
    _label = "multiple-shooting C/GMRES"

    def __init__(
        self,
        ocp: CompiledOcp,
        horizon: HorizonSchedule,
        *,
        n_div: int,
        dt: float,
        zeta: float | None = None,
        gmres_iterations: int = 10,
        h: float = 1e-6,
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
            gmres_iterations=gmres_iterations,
        )
        self.kmax = int(gmres_iterations)
        self._step = self._kernels.step
        self._residuals = self._kernels.residuals
        N, nx, nu = self.n_div, ocp.nx, ocp.nu
        self._Vd = np.zeros((N, nu))  # V̇ of the last update, GMRES's warm start
        self._Ld = np.zeros((N + 1, nx))
        self._Vb = np.zeros((self.kmax + 1, N, nu))

    def reset(self) -> None:
        """Forget the solution: the next update re-initialises."""
        super().reset()
        self._Vd[:] = 0.0

    def initialise(self, t: float, x) -> None:
        """Gauss–Newton on the full horizon at (t, x) from the current U; X, Λ consistent."""
        super().initialise(t, x)
        self._Vd[:] = 0.0

    def warm_start(self, U) -> None:
        """Inputs (N, nu) or (N*nu,) from which the next initialisation starts."""
        U = np.asarray(U, dtype=float).reshape(-1)
        if U.size != self.U.size:
            raise SolverError(f"warm start has {U.size} values, expected {self.U.size}")
        self.U[:] = U.reshape(self.U.shape)
        self._initialised = False

    def _advance(self, x: np.ndarray, T: float, P: np.ndarray) -> tuple[float, int]:
        try:
            err, ex, el, iters = self._step(
                self.U, self.X, self.Lmd, self._Vd, x, P, self.n_div,
                T / (self.n_div * self.substeps), T / self.n_div, self.dt, self.zeta, self.h,
                self.kmax, self._Rx, self._Rl, self._Fu, self._Xd, self._Ld, self._Ud,
                self._A, self._B, self._Qi, self._Qux, self._K, self._Vb, self._u,
            )  # fmt: skip
        except np.linalg.LinAlgError:  # a singular or non-finite Riccati factorisation
            err, ex, el, iters = math.inf, math.inf, math.inf, 0
        self.state_residual, self.costate_residual = float(ex), float(el)
        return err, iters

    def predicted(self) -> tuple[np.ndarray, np.ndarray]:
        """The current shooting states (N+1, nx) and inputs (N, nu), after the last update."""
        return self.X.copy(), self.U.copy()
