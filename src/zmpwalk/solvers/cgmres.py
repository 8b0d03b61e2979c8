"""C/GMRES: continuation with forward-difference GMRES (Ohtsuka 2004).

The horizon [t, t + T(t)] is split into N stages of length Δτ = T/N. With the input sequence
and the constraint multipliers stacked as U = [u_0, ρ_0, …, u_{N−1}, ρ_{N−1}], the states follow
forward Euler and the co-states their discrete adjoint,

    x_{i+1} = x_i + f(x_i, u_i) Δτ,   λ_N = φ_x(x_N),
    λ_i = λ_{i+1} + H_x(x_i, u_i, λ_{i+1}, ρ_i) Δτ,

and the optimality conditions are F(U, x, t) = [H_u(x_i, u_i, λ_{i+1}, ρ_i); C(x_i, u_i)]_i = 0.
Instead of solving F = 0 at every instant, the continuation method makes F decay,

    dF/dt = −ζ F   ⇒   F_U U̇ = −ζ F − F_x ẋ − F_t,

solved for U̇ by GMRES with forward-difference products F_U v ≈ (F(U + h v, x + h ẋ, t + h) −
F(U, x + h ẋ, t + h)) / h, and U is integrated over one sampling period. GMRES sees only "apply
the operator" and "the right-hand side". ``update(t, x)`` applies the first input of U(t) and
reports ‖F(U(t), x(t), t)‖, both about the same instant, then advances U to t + dt. The first
solution comes from the zero-horizon problem
(Newton on [H_u; C] at λ = φ_x(x)), exact when T(t0) = 0; a horizon that starts at T(t0) > 0
(fixed) is then converged on by damped Newton–GMRES, optionally by continuation in T.

**Preconditioning (extension, ``preconditioner="gauss-newton"``).** With a dominant terminal
weight and fast modes (3-link, S_f × 50) F_U is conditioned ~1e6 and a few Krylov iterations
cannot track the solution. GMRES is then right-preconditioned by M ≈ F_U, the Gauss–Newton
Hessian of the cost (L_xx, L_uu, φ_xx on the stage maps linearised over the held sub-steps)
divided by Δτ, applied by a Riccati recursion in O(N) and factored once per update. The
continuation, the forward-difference products and the residual are unchanged.

With constraints (the ZMP's equality) ``preconditioner="block-jacobi"`` applies instead: M is
F_U's block diagonal without the terms through the dynamics, per stage the saddle point
[H_uu C_uᵀ; C_u 0] of its own inputs and multipliers (O(N nb³) to factor, O(N nb²) to apply).
It removes the spread of the input weights and the multipliers' scale (on the trot's line
problem F_U is conditioned ~3e6, F_U M⁻¹ ~2e5, and 30 plain iterations leave ~80 % of U̇'s
error where 15 preconditioned ones leave 0.3 %).

**Fallback (closed loop, ``fallback=True`` or :meth:`CGMRES.enable_fallback`).** An update whose
residual is non-finite, or above ``max_residual``, has no usable solution. The solver then
falls back, in this order, to (1) the last accepted solution shifted by the stages elapsed since
it (the last stage repeated), as long as the last update that solved (or re-initialised) is
less than one horizon T old (past that, the shifted plan would be all padding), (2) a
re-initialisation from the current state (zero horizon, then Newton–GMRES if T > 0), taking
the first whose residual is finite and within the bound; the
status is ``FALLBACK`` and :attr:`CGMRES.fallbacks` counts such updates. If neither is usable
the status is ``DIVERGED``. Off by default: the model-only reproductions show what the plain
method does, divergence included.
"""

from __future__ import annotations

import hashlib
import inspect
import math
import sys
from collections.abc import Callable

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)
from zmpwalk.errors import SolverError
from zmpwalk.ocp import CompiledOcp
from zmpwalk.solvers import base
from zmpwalk.solvers._kernel_cache import cached_kernels, import_generated, kernel_source
from zmpwalk.solvers.base import (
    CompiledParams,
    HorizonSchedule,
    ParameterTrack,
    ParamsFn,
    RecedingHorizonSolver,
    SolverStatus,
    all_finite,
    check_grid,
    check_state,
    horizon_at,
)

__all__ = ["CGMRES"]

# the preconditioners and their codes in the kernels (``use_pc``)
_PRECONDITIONERS = {"none": 0, "gauss-newton": 1, "block-jacobi": 2}


@numba.njit(cache=True)
def _gmres_givens(hess, g, k, cs, sn):
    """Apply the k previous Givens rotations to column k of the Hessenberg matrix, add one."""
    for i in range(k):
        a = cs[i] * hess[i, k] + sn[i] * hess[i + 1, k]
        b = -sn[i] * hess[i, k] + cs[i] * hess[i + 1, k]
        hess[i, k] = a
        hess[i + 1, k] = b
    r = math.hypot(hess[k, k], hess[k + 1, k])
    if r == 0.0:
        cs[k] = 1.0
        sn[k] = 0.0
    else:
        cs[k] = hess[k, k] / r
        sn[k] = hess[k + 1, k] / r
    hess[k, k] = r
    hess[k + 1, k] = 0.0
    g[k + 1] = -sn[k] * g[k]
    g[k] = cs[k] * g[k]


def _build_kernels(ocp: CompiledOcp, substeps: int, use_pc: int):
    """numba kernels specialised to one problem (its generated functions are constants) and
    one preconditioner (``use_pc``: 0 none, 1 Gauss–Newton, 2 stage blocks; the others'
    code is left out, not compiled).

    Not called as it stands: its body below the preamble is the source of a generated module
    (:func:`_load_kernels`), one per problem and sub-step count, where these closures become
    module-level functions numba can cache on disk (closures it compiles anew in every
    process: some 15 s before a run's first update).
    """
    M = substeps  # Euler sub-steps per stage, inputs held
    k = ocp.kernels
    f, hu, c, phix, huu, cu = k.f, k.hu, k.c, k.phix, k.huu, k.cu
    fx, fu, stage = k.fx, k.fu, k.stage
    hxx, phixx = getattr(k, "hxx", None), getattr(k, "phixx", None)
    nx, nu, nc = ocp.nx, ocp.nu, ocp.nc
    preconditionable = nc == 0 and hxx is not None
    pc_kind = use_pc  # the preconditioner whose code is compiled
    nb = nu + nc  # unknowns per stage

    @numba.njit(cache=False)
    def rollout(U, x0, T, P, N, X, dx):
        """The states into X (N*M+1, nx): forward Euler from x0, each stage's input held over
        its M sub-steps (``residual``'s forward pass; alone, the predictions' states without
        the co-states and the conditions). dx (nx,) is a work array."""
        h = T / (N * M)
        X[0, :] = x0
        for i in range(N):
            ui = U[i * nb : i * nb + nu]
            for m in range(M):
                s = i * M + m
                f(X[s], ui, P[i], dx)
                for j in range(nx):
                    X[s + 1, j] = X[s, j] + h * dx[j]

    @numba.njit(cache=False)
    def residual(U, x0, T, P, N, X, L, dx, out):
        """F(U, x0, T) into out (N*nb,); X, L (N*M+1, nx) are work arrays.

        Each stage holds u_i over M Euler sub-steps; F_i = [mean over sub-steps of H_u; C].
        """
        h = T / (N * M)
        rollout(U, x0, T, P, N, X, dx)
        phix(X[N * M], P[N], L[N * M])
        g = np.empty(nu + nx + nc)  # [H_u; H_x; C] of a sub-step (the problem's "stage")
        for i in range(N - 1, -1, -1):
            ui = U[i * nb : i * nb + nu]
            rhoi = U[i * nb + nu : (i + 1) * nb]
            Fi = out[i * nb : i * nb + nu]
            Fi[:] = 0.0
            for m in range(M - 1, -1, -1):
                s = i * M + m
                stage(X[s], ui, L[s + 1], rhoi, P[i], g)
                for j in range(nu):
                    Fi[j] += g[j] / M
                for j in range(nx):
                    L[s, j] = L[s + 1, j] + h * g[nu + j]
            for j in range(nc):  # C at the stage's start: the last sub-step computed (m = 0)
                out[i * nb + nu + j] = g[nu + nx + j]

    @numba.njit(cache=False)
    def dot(a, b):
        # four interleaved partial sums, added in a fixed order: one running sum waits on
        # every add's latency, and GMRES's Gram–Schmidt (k(k+1)/2 dots of N·nb) is much of an
        # update's time (2.5x faster at 140-280 values; the result rounds differently)
        n = a.size
        m = n - n % 4
        s0 = s1 = s2 = s3 = 0.0
        for j in range(0, m, 4):
            s0 += a[j] * b[j]
            s1 += a[j + 1] * b[j + 1]
            s2 += a[j + 2] * b[j + 2]
            s3 += a[j + 3] * b[j + 3]
        for j in range(m, n):
            s0 += a[j] * b[j]
        return (s0 + s1) + (s2 + s3)

    @numba.njit(cache=False)
    def rms(v, N):
        s = 0.0
        for j in range(v.size):
            s += v[j] * v[j]
        return math.sqrt(s / N)

    @numba.njit(cache=False)
    def gn_factor_stub(U, x0, T, P, N, pc):
        pass

    @numba.njit(cache=False)
    def gn_factor(U, x0, T, P, N, pc):
        """Factor the Gauss–Newton preconditioner M ≈ F_U at (U, x0, T) into ``pc``.

        M = P/Δτ with P the Hessian of the cost's quadratic terms (L_xx, L_uu at the stage
        starts, φ_xx) on the stage maps δx_{i+1} = A_i δx_i + B_i δu_i linearised over the held
        sub-steps; M⁻¹ is applied by a Riccati recursion (``gn_apply``). Unconstrained
        problems only. ``pc`` rows: A (nx²), B (nx nu), Quu⁻¹ (nu²), Qux (nu nx), K (nu nx).
        """
        h = T / (N * M)
        dtau = T / N
        X = np.empty((N * M + 1, nx))
        X[0] = x0
        dxv = np.empty(nx)
        Fx = np.empty((nx, nx))
        Fu = np.empty((nx, nu))
        eye = np.eye(nx)
        A = np.empty((N, nx, nx))
        B = np.empty((N, nx, nu))
        for i in range(N):
            ui = U[i * nb : i * nb + nu]
            Ai = np.eye(nx)
            Bi = np.zeros((nx, nu))
            for m in range(M):
                s = i * M + m
                fx(X[s], ui, P[i], Fx)
                fu(X[s], ui, P[i], Fu)
                stp = eye + h * Fx
                Ai = stp @ Ai
                Bi = stp @ Bi + h * Fu
                f(X[s], ui, P[i], dxv)
                X[s + 1] = X[s] + h * dxv
            A[i] = Ai
            B[i] = Bi
        Sv = np.empty((nx, nx))
        phixx(X[N * M], P[N], Sv)
        zl = np.zeros(nx)
        rho = np.empty(0)
        Lxx = np.empty((nx, nx))
        Luu = np.empty((nu, nu))
        for i in range(N - 1, -1, -1):
            ui = U[i * nb : i * nb + nu]
            hxx(X[i * M], ui, zl, rho, P[i], Lxx)  # H_xx at λ = 0 is L_xx
            huu(X[i * M], ui, zl, rho, P[i], Luu)
            SA = Sv @ A[i]
            Quu = Luu * dtau + B[i].T @ (Sv @ B[i])
            Qux = B[i].T @ SA
            Qi = np.linalg.inv(Quu)
            K = -(Qi @ Qux)
            Sv = Lxx * dtau + A[i].T @ SA + Qux.T @ K
            Sv = 0.5 * (Sv + Sv.T)
            row = pc[i]
            o = 0
            row[o : o + nx * nx] = A[i].ravel()
            o += nx * nx
            row[o : o + nx * nu] = B[i].ravel()
            o += nx * nu
            row[o : o + nu * nu] = Qi.ravel()
            o += nu * nu
            row[o : o + nu * nx] = Qux.ravel()
            o += nu * nx
            row[o : o + nu * nx] = K.ravel()

    if not preconditionable or pc_kind != 1:
        gn_factor = gn_factor_stub  # (not preconditionable: refused in CGMRES.__init__)

    @numba.njit(cache=False)
    def gn_apply(v, dtau, N, pc, out):
        """out = M⁻¹ v = P⁻¹ (v Δτ): the LQ problem with linear term v Δτ, by Riccati."""
        sv = np.zeros(nx)
        kff = np.empty((N, nu))
        o1 = nx * nx
        o2 = o1 + nx * nu
        o3 = o2 + nu * nu
        o4 = o3 + nu * nx
        for i in range(N - 1, -1, -1):
            row = pc[i]
            A = row[:o1].reshape((nx, nx))
            B = row[o1:o2].reshape((nx, nu))
            Qi = row[o2:o3].reshape((nu, nu))
            Qux = row[o3:o4].reshape((nu, nx))
            qu = v[i * nb : i * nb + nu] * dtau + B.T @ sv
            kff[i] = -(Qi @ qu)
            sv = A.T @ sv + Qux.T @ kff[i]
        dxi = np.zeros(nx)
        for i in range(N):
            row = pc[i]
            A = row[:o1].reshape((nx, nx))
            B = row[o1:o2].reshape((nx, nu))
            K = row[o4 : o4 + nu * nx].reshape((nu, nx))
            d = K @ dxi + kff[i]
            for j in range(nu):
                out[i * nb + j] = -d[j]
            dxi = A @ dxi + B @ d

    @numba.njit(cache=False)
    def block_factor(U, P, N, X, L, pc):
        """Factor the stage-block preconditioner into ``pc`` (N, nb²): per stage the inverse of

            B_i = [H_uu  C_uᵀ]
                  [C_u   0  ]   at (x_i, u_i, λ_{i+1}, ρ_i) (H_uu averaged over the sub-steps),

        the part of F_U's diagonal block that does not pass through the dynamics (the rest is
        O(Δτ)); X, L are those of the last ``residual`` at U (the same x0, T, P). Gauss–Jordan
        in place with partial pivoting (the row swaps undone as column swaps at the end). A
        singular block is replaced by the identity (a preconditioner only needs to be
        invertible: the solution GMRES converges to is F_U's)."""
        hb = np.empty((nu, nu))
        cb = np.empty((nc, nu))
        swaps = np.empty(nb, dtype=np.int64)
        for i in range(N):
            ui = U[i * nb : i * nb + nu]
            rhoi = U[i * nb + nu : (i + 1) * nb]
            a = pc[i].reshape((nb, nb))
            a[:, :] = 0.0
            for m in range(M):
                s = i * M + m
                huu(X[s], ui, L[s + 1], rhoi, P[i], hb)
                for r in range(nu):
                    for q in range(nu):
                        a[r, q] += hb[r, q] / M
            cu(X[i * M], ui, P[i], cb)
            for r in range(nc):
                for q in range(nu):
                    a[nu + r, q] = cb[r, q]
                    a[q, nu + r] = cb[r, q]
            for col in range(nb):
                p = col
                big = abs(a[col, col])
                for r in range(col + 1, nb):
                    if abs(a[r, col]) > big:
                        big = abs(a[r, col])
                        p = r
                if not big > 0.0:  # zero or NaN: this stage unpreconditioned
                    a[:, :] = 0.0
                    for r in range(nb):
                        a[r, r] = 1.0
                        swaps[r] = r
                    break
                swaps[col] = p
                if p != col:
                    for q in range(nb):
                        tmp = a[col, q]
                        a[col, q] = a[p, q]
                        a[p, q] = tmp
                inv = 1.0 / a[col, col]
                a[col, col] = 1.0
                for q in range(nb):
                    a[col, q] *= inv
                for r in range(nb):
                    w = a[r, col]
                    if r != col and w != 0.0:
                        a[r, col] = 0.0
                        for q in range(nb):
                            a[r, q] -= w * a[col, q]
            for col in range(nb - 1, -1, -1):
                p = swaps[col]
                if p != col:
                    for r in range(nb):
                        tmp = a[r, col]
                        a[r, col] = a[r, p]
                        a[r, p] = tmp

    @numba.njit(cache=False)
    def block_apply(v, N, pc, out):
        """out = M⁻¹ v with M the stage blocks of ``block_factor``."""
        for i in range(N):
            row = pc[i]
            o = i * nb
            for r in range(nb):
                acc = 0.0
                for q in range(nb):
                    acc += row[r * nb + q] * v[o + q]
                out[o + r] = acc

    @numba.njit(cache=False)
    def apply_stub(v, dtau, N, pc, out):
        pass

    @numba.njit(cache=False)
    def block_factor_stub(U, P, N, X, L, pc):
        pass

    @numba.njit(cache=False)
    def block_apply_stub(v, N, pc, out):
        pass

    if pc_kind != 1:
        gn_apply = apply_stub
    if pc_kind != 2:
        block_factor, block_apply = block_factor_stub, block_apply_stub

    @numba.njit(cache=False)
    def precondition(v, dtau, N, pc, use_pc, out):
        """out = M⁻¹ v by the preconditioner ``use_pc`` (1 Gauss–Newton, 2 stage blocks)."""
        if use_pc == 1:
            gn_apply(v, dtau, N, pc, out)
        else:
            block_apply(v, N, pc, out)

    @numba.njit(cache=False)
    def factor(U, x0, T, P, N, X, L, pc, use_pc):
        """Factor the preconditioner ``use_pc`` at (U, x0, T, P); X, L those of the last
        ``residual`` there (the stage blocks' inputs)."""
        if use_pc == 1:
            gn_factor(U, x0, T, P, N, pc)
        elif use_pc == 2:
            block_factor(U, P, N, X, L, pc)

    @numba.njit(cache=False)
    def fdgmres(U, x, T, P, N, Fbase, b, kmax, h, X, L, dx, work, delta, pc, use_pc):
        """delta += v ≈ A⁻¹ (b − A delta) by GMRES(kmax) with A v = (F(U + h v) − Fbase) / h,
        right-preconditioned by M⁻¹ (``pc``, see ``factor``) when ``use_pc``.

        ``delta`` is the initial guess on entry (its product is taken into the right-hand
        side). Returns the Krylov iterations used.
        """
        zv = np.empty(N * nb)
        n = N * nb
        Fw, r, Uh = work[2, :n], work[3, :n], work[4, :n]
        V = work[5 : 5 + kmax + 1]  # whole rows (n long): C-contiguous, its loops vectorise
        inv_h = 1.0 / h  # products instead of divisions over n values, every iteration
        for j in range(n):
            Uh[j] = U[j] + h * delta[j]
        residual(Uh, x, T, P, N, X, L, dx, Fw)
        for j in range(n):
            r[j] = b[j] - (Fw[j] - Fbase[j]) * inv_h
        beta = math.sqrt(dot(r, r))
        if beta == 0.0:
            return 0
        hess = np.zeros((kmax + 1, kmax))
        g = np.zeros(kmax + 1)
        cs = np.zeros(kmax)
        sn = np.zeros(kmax)
        g[0] = beta
        inv = 1.0 / beta
        for j in range(n):
            V[0, j] = r[j] * inv
        iters = 0
        for kk in range(kmax):
            v = V[kk]
            if use_pc:
                precondition(V[kk], T / N, N, pc, use_pc, zv)
                v = zv
            for j in range(n):
                Uh[j] = U[j] + h * v[j]
            residual(Uh, x, T, P, N, X, L, dx, Fw)
            w = V[kk + 1]
            for j in range(n):
                w[j] = (Fw[j] - Fbase[j]) * inv_h
            for i in range(kk + 1):  # modified Gram–Schmidt
                hij = dot(w, V[i])
                hess[i, kk] = hij
                for j in range(n):
                    w[j] -= hij * V[i, j]
            hnorm = math.sqrt(dot(w, w))
            hess[kk + 1, kk] = hnorm
            if hnorm > 0.0:
                inv = 1.0 / hnorm
                for j in range(n):
                    w[j] *= inv
            _gmres_givens(hess, g, kk, cs, sn)
            iters = kk + 1
            if hnorm == 0.0 or abs(g[kk + 1]) < 1e-14 * beta:
                break
        y = np.zeros(iters)
        for i in range(iters - 1, -1, -1):
            acc = g[i]
            for m in range(i + 1, iters):
                acc -= hess[i, m] * y[m]
            y[i] = acc / hess[i, i] if hess[i, i] != 0.0 else 0.0
        corr = np.zeros(n)
        for i in range(iters):
            for j in range(n):
                corr[j] += y[i] * V[i, j]
        if use_pc:
            precondition(corr, T / N, N, pc, use_pc, zv)
            corr[:] = zv
        for j in range(n):
            delta[j] += corr[j]
        return iters

    @numba.njit(cache=False)
    def step(
        U, Udot, x, t, dt, zeta, h, kmax, hcode, tmax, hrate, ht0, P0, P1, N, X, L, dx, work, u_out,
        pc, use_pc, refactor,
    ):  # fmt: skip
        """One continuation step from U(t): u_out ← first input of U(t), U̇ by FD-GMRES,
        U ← U + U̇ dt; the preconditioner factored anew if ``refactor`` (else the one in pc).
        Returns (‖F(U(t), x, t)‖ as RMS over stages, GMRES iterations)."""
        n = N * nb
        F0, F1 = work[0, :n], work[1, :n]
        T0 = horizon_at(hcode, tmax, hrate, ht0, t)
        T1 = horizon_at(hcode, tmax, hrate, ht0, t + h)
        # ẋ from the model at the current first input.
        xdot = np.empty(nx)
        f(x, U[:nu], P0[0], xdot)
        x1 = x + h * xdot
        residual(U, x, T0, P0, N, X, L, dx, F0)
        residual(U, x1, T1, P1, N, X, L, dx, F1)
        rhs = np.empty(n)
        inv_h = 1.0 / h
        for j in range(n):
            rhs[j] = -zeta * F0[j] - (F1[j] - F0[j]) * inv_h
        # F_U U̇ = −ζF − F_x ẋ − F_t, warm-started from the previous U̇.
        if use_pc and refactor:  # (X, L are residual's at U, x1: F1's)
            factor(U, x1, T1, P1, N, X, L, pc, use_pc)
        iters = fdgmres(U, x1, T1, P1, N, F1, rhs, kmax, h, X, L, dx, work, Udot, pc, use_pc)
        err = rms(F0, N)
        for j in range(nu):
            u_out[j] = U[j]
        for j in range(n):
            U[j] += dt * Udot[j]
        return err, iters

    @numba.njit(cache=False)
    def newton(U, x, T, P, N, kmax, h, max_iter, tol, X, L, dx, work, pc, use_pc):
        """Damped Newton–GMRES on F(U, x, T) = 0 (fixed x, T): a step is halved until ‖F‖
        decreases (at most 20 times; then the iteration stops). Returns (‖F‖ RMS, steps)."""
        n = N * nb
        F0 = work[0, :n]
        trial = work[1, :n]
        delta = np.zeros(n)
        rhs = np.empty(n)
        Ut = np.empty(n)
        residual(U, x, T, P, N, X, L, dx, F0)
        err = rms(F0, N)
        for it in range(max_iter):
            if err < tol or not math.isfinite(err):
                return err, it
            for j in range(n):
                rhs[j] = -F0[j]
                delta[j] = 0.0
            if use_pc:  # (X, L are residual's at U: F0's)
                factor(U, x, T, P, N, X, L, pc, use_pc)
            fdgmres(U, x, T, P, N, F0, rhs, kmax, h, X, L, dx, work, delta, pc, use_pc)
            a = 1.0
            improved = False
            for _ in range(20):
                for j in range(n):
                    Ut[j] = U[j] + a * delta[j]
                residual(Ut, x, T, P, N, X, L, dx, trial)
                e_new = rms(trial, N)
                if e_new < err:
                    improved = True
                    break
                a *= 0.5
            if not improved:
                return err, it
            U[:] = Ut
            err = e_new
            residual(U, x, T, P, N, X, L, dx, F0)
        return err, max_iter

    @numba.njit(cache=False)
    def zero_horizon(x, p, z, tol, max_iter):
        """Newton on [H_u(x, u, φ_x(x), ρ); C(x, u)] = 0 for z = [u, ρ]. Returns (‖res‖, iters)."""
        lmd = np.empty(nx)
        phix(x, p, lmd)
        res = np.empty(nb)
        jac = np.zeros((nb, nb))
        hblock = np.empty((nu, nu))
        cblock = np.empty((nc, nu))
        err = math.inf
        for it in range(max_iter):
            u = z[:nu]
            rho = z[nu:]
            hu(x, u, lmd, rho, p, res[:nu])
            c(x, u, p, res[nu:])
            err = math.sqrt(np.dot(res, res))
            if err < tol:
                return err, it
            huu(x, u, lmd, rho, p, hblock)
            cu(x, u, p, cblock)
            jac[:nu, :nu] = hblock
            jac[:nu, nu:] = cblock.T
            jac[nu:, :nu] = cblock
            jac[nu:, nu:] = 0.0
            z -= np.linalg.solve(jac, res)
        return err, max_iter

    return residual, step, zero_horizon, newton, rollout


_KERNEL_HEADER = """\
# Generated by zmpwalk.solvers.cgmres._load_kernels: the C/GMRES kernels of problem {name}
# ({substeps} sub-steps per stage), from the body of cgmres._build_kernels. Do not edit.
import math
import sys

import numba
import numpy as np

from zmpwalk.solvers.base import horizon_at
from zmpwalk.solvers.cgmres import _gmres_givens

_gen = sys.modules[{module!r}]
_jit = numba.njit(cache=True, error_model="numpy")
f, hu, c, phix, huu, cu = (_jit(_gen.f), _jit(_gen.hu), _jit(_gen.c), _jit(_gen.phix),
                           _jit(_gen.huu), _jit(_gen.cu))
fx, fu = _jit(_gen.fx), _jit(_gen.fu)
# inlined where residual calls it (numba's IR; LLVM leaves a function this long out of line):
# a call passes each array as its fields, one call per stage
stage = numba.njit(cache=True, error_model="numpy", inline="always")(_gen.stage)
hxx = _jit(_gen.hxx) if hasattr(_gen, "hxx") else None
phixx = _jit(_gen.phixx) if hasattr(_gen, "phixx") else None
M = {substeps}
nx, nu, nc = {nx}, {nu}, {nc}
preconditionable = {preconditionable}
pc_kind = {pc_kind}
nb = nu + nc
"""


# A compiled parameter provider's update (appended to the generated module when the solver
# has one, see CompiledParams): the node times, the parameters and the step in one call.
_PROVIDED_STEP = """

# the provider; numba's cache of a caller does not see its callees' changes, so the source of
# their modules (the provider's, solvers.base's) is hashed in here: sha256 {digest}
from {module} import {name} as provider
from zmpwalk.solvers.base import _node_time_pair


@numba.njit(cache=True)
def provided_step(
    U, Udot, x, t, dt, zeta, h, kmax, hcode, tmax, hrate, ht0, N, X, L, dx, work, u_out, pc,
    use_pc, refactor, P, pargs,
):  # fmt: skip
    \"\"\"``step`` with the stage parameters at t's and t + h's nodes from the provider,
    ``provider(times, *pargs)``, into P (2 (N + 1), np). Returns (error, iterations, T(t)).\"\"\"
    T0 = horizon_at(hcode, tmax, hrate, ht0, t)
    T1 = horizon_at(hcode, tmax, hrate, ht0, t + h)
    P[:, :] = provider(_node_time_pair(t, T0, t + h, T1, N), *pargs)
    err, iters = step(
        U, Udot, x, t, dt, zeta, h, kmax, hcode, tmax, hrate, ht0, P[: N + 1], P[N + 1 :], N,
        X, L, dx, work, u_out, pc, use_pc, refactor,
    )  # fmt: skip
    return err, iters, T0
"""


def _load_kernels(ocp: CompiledOcp, substeps: int, use_pc: int,
                  provider: Callable | None = None):  # fmt: skip
    """(residual, step, zero_horizon, newton, rollout, provided_step) of one problem,
    sub-step count and preconditioner, from the generated module of ``_build_kernels``'s body (see
    ``solvers/_kernel_cache.py``); ``provided_step`` with a compiled parameter ``provider``
    (a :class:`~zmpwalk.solvers.base.CompiledParams` kernel), else None."""
    module = ocp.kernels.f.py_func.__module__  # the problem's generated module (compile_ocp)
    preconditionable = ocp.nc == 0 and hasattr(ocp.kernels, "hxx")
    source = _KERNEL_HEADER.format(
        name=ocp.name, substeps=substeps, module=module, nx=ocp.nx, nu=ocp.nu, nc=ocp.nc,
        preconditionable=preconditionable, pc_kind=use_pc,
    ) + "\n\n" + kernel_source(_build_kernels, "return residual")  # fmt: skip
    if provider is not None:
        py = provider.py_func
        digest = hashlib.sha256()
        for callee in (sys.modules[py.__module__], base):
            digest.update(inspect.getsource(callee).encode())
        source += _PROVIDED_STEP.format(
            module=py.__module__, name=py.__name__, digest=digest.hexdigest()[:20]
        )
    generated = import_generated("cgmres", ocp.name, source)
    return (generated.residual, generated.step, generated.zero_horizon, generated.newton,
            generated.rollout, getattr(generated, "provided_step", None))  # fmt: skip


class CGMRES(RecedingHorizonSolver):
    """C/GMRES receding-horizon solver (see the module docstring).

    Args:
        ocp: The compiled problem.
        horizon: Horizon schedule T(t).
        n_div: Number of horizon stages N (default 10; cost and accuracy grow with N).
        dt: Sampling period [s]: U is integrated over this interval per update.
        zeta: Stabilisation ζ [1/s] of dF/dt = −ζF (default 1/dt; stable for ζ·dt ≤ ~1).
        gmres_iterations: Krylov dimension k_max per update (default 5).
        h: Forward-difference step (default 1e-8; too small loses digits, too large biases).
        params: Provider of stage parameters at absolute times (None: the model's defaults);
            a :class:`~zmpwalk.solvers.base.CompiledParams` is called inside the update.
        tol: Residual below which the status is OK (default 1e-2).
        substeps: Euler sub-steps per stage with the stage's input held (default 1: Ohtsuka's
            grid). With Δτ = dt and sub-steps, the optimised problem is the sampled-data one the
            plant sees, which fast closed-loop modes need (the 3-link).
        init_newton_iterations / init_gmres_iterations: Newton–GMRES steps and Krylov size of
            the initialisation when T(t0) > 0 (a fixed horizon), after the zero-horizon guess.
        preconditioner: ``"none"`` (default: Ohtsuka's plain GMRES), ``"gauss-newton"``:
            right preconditioning of GMRES by the Gauss–Newton approximation of F_U
            (unconstrained problems with second-order kernels only), or ``"block-jacobi"``:
            by the stages' own blocks [H_uu C_uᵀ; C_u 0] (any problem); see the module
            docstring.
        refactor_every: Updates a preconditioner's factorisation serves (default 1: factored
            at every update); a (re)initialisation always factors anew. A preconditioner
            only shapes GMRES's convergence: one factored a few updates earlier, at a nearby
            U, preconditions nearly as well.
        init_continuation_steps: Horizon continuation of the initialisation: Newton–GMRES on
            T(t0)·k/n for k = 1..n (same N), each from the previous solution (default 1).
        fallback: Fall back when an update's solution is unusable (see the module docstring;
            default False: report ``DIVERGED`` / ``NOT_CONVERGED`` and go on, as published).
        max_residual: Residual above which an update's solution is unusable when ``fallback``
            is on (default inf: only non-finite values are).

    Attributes:
        fallbacks: Updates that fell back (shifted previous solution or re-initialisation).
        reinitialisations: Those of them that needed a re-initialisation.
    """

    name = "cgmres"

    def __init__(
        self,
        ocp: CompiledOcp,
        horizon: HorizonSchedule,
        *,
        n_div: int = 10,
        dt: float,
        zeta: float | None = None,
        gmres_iterations: int = 5,
        h: float = 1e-8,
        params: ParamsFn | CompiledParams | None = None,
        tol: float = 1e-2,
        substeps: int = 1,
        init_newton_iterations: int = 50,
        init_gmres_iterations: int | None = None,
        preconditioner: str = "none",
        refactor_every: int = 1,
        init_continuation_steps: int = 1,
        fallback: bool = False,
        max_residual: float = math.inf,
    ):
        check_grid(dt, n_div=n_div, gmres_iterations=gmres_iterations)
        self.ocp = ocp
        self.horizon = horizon
        self.n_div = int(n_div)
        self.dt = float(dt)
        self.zeta = float(1.0 / dt if zeta is None else zeta)
        self.kmax = int(gmres_iterations)
        self.h = float(h)
        self.tol = float(tol)
        self.init_newton_iterations = int(init_newton_iterations)
        self.init_gmres_iterations = int(init_gmres_iterations or 4 * gmres_iterations)
        if substeps < 1:
            raise SolverError(f"substeps must be ≥ 1, got {substeps}")
        self.substeps = int(substeps)
        # a compiled provider's kernel is called from inside the update (CompiledParams)
        kernel = params.kernel if isinstance(params, CompiledParams) else None
        name = None if kernel is None else (kernel.py_func.__module__, kernel.py_func.__name__)
        if preconditioner not in _PRECONDITIONERS:
            expected = ", ".join(repr(k) for k in _PRECONDITIONERS)
            raise SolverError(f"preconditioner {preconditioner!r}: expected one of {expected}")
        use_pc = _PRECONDITIONERS[preconditioner]
        (self._residual, self._step, self._zero_horizon, self._newton, self._rollout,
         self._provided_step) = cached_kernels(
            ocp, ("cgmres", self.substeps, name, use_pc),
            lambda: _load_kernels(ocp, self.substeps, use_pc, kernel),
        )  # fmt: skip
        if preconditioner == "gauss-newton" and (ocp.nc or not hasattr(ocp.kernels, "hxx")):
            raise SolverError(
                f"{ocp.name}: the Gauss–Newton preconditioner needs an unconstrained problem "
                "with second-order kernels"
            )
        if init_continuation_steps < 1:
            raise SolverError("init_continuation_steps must be ≥ 1")
        if refactor_every < 1:
            raise SolverError(f"refactor_every must be ≥ 1, got {refactor_every}")
        self.refactor_every = int(refactor_every)
        self._factor_age = 0  # updates since the factorisation; 0: factor at the next
        self.preconditioner = preconditioner
        self.init_continuation_steps = int(init_continuation_steps)
        self._use_pc = _PRECONDITIONERS[preconditioner]  # the kernels' code of it
        nxx, nuu = ocp.nx, ocp.nu
        nb = ocp.nu + ocp.nc
        width = {
            "none": 1,
            "gauss-newton": nxx * nxx + 2 * nxx * nuu + nuu * nuu + nuu * nxx,
            "block-jacobi": nb * nb,
        }[preconditioner]
        self._pc = np.zeros((self.n_div if self._use_pc else 1, width))
        n = self.n_div * nb
        self._params = ParameterTrack(ocp.np, ocp.default_params, params, self.n_div + 1)
        # the parameters at t's and t + h's nodes, when the update computes them (rows 0..N
        # and N+1..2N+1)
        self._P = np.zeros((2 * (self.n_div + 1), ocp.np))
        self._param_args = params.args if kernel is not None else None
        self._predict_params = ocp.dynamics_use_params  # whether predicted needs them
        self.U = np.zeros(n)  # (N*(nu+nc),) inputs and multipliers per stage
        self.Udot = np.zeros(n)
        self._X = np.zeros((self.n_div * self.substeps + 1, ocp.nx))
        self._L = np.zeros((self.n_div * self.substeps + 1, ocp.nx))
        self._dx = np.zeros(ocp.nx)
        self._work = np.zeros((5 + max(self.kmax, self.init_gmres_iterations) + 1, n))
        self._u = np.zeros(ocp.nu)  # first input of U(t) of the last update
        self._initialised = False
        # fallback: U(t) before this update's step, and the last accepted U with its time
        self._before = np.zeros(n)
        self._good = np.zeros(n)
        self._good_t = math.nan
        self._solved_t = math.nan  # the last update that solved, or re-initialised
        self.fallback = False
        self.max_residual = math.inf
        self.fallbacks = 0
        self.reinitialisations = 0
        if fallback:
            self.enable_fallback(max_residual)
        self._start_report(math.nan)

    def enable_fallback(self, max_residual: float = math.inf) -> None:
        """Fall back when an update is unusable (module docstring), from the next update on.

        Args:
            max_residual: Residual (RMS of F over the stages) above which a solution is
                unusable (> 0; inf: only non-finite values are). A bound far above the
                residuals of normal operation: it catches a solution that has left the problem,
                not one that is merely not converged.
        """
        if not max_residual > 0:
            raise SolverError(f"max_residual must be positive, got {max_residual!r}")
        self.fallback = True
        self.max_residual = float(max_residual)

    def reset(self) -> None:
        """Forget the solution: the next update re-initialises from the zero horizon."""
        self._initialised = False
        self.Udot[:] = 0.0
        self._good_t = self._solved_t = math.nan
        self.status = SolverStatus.NOT_STARTED

    def initialise(self, t: float, x) -> None:
        """Zero-horizon solution, copied to every stage (exact when T(t) = 0)."""
        x = check_state(x, self.ocp.nx)
        self._factor_age = 0  # the next update factors the preconditioner at the new U
        nb = self.ocp.nu + self.ocp.nc
        p = self._params.at(t, 0.0, 0)[0]
        z = np.zeros(nb)
        z[: self.ocp.nu] = self.U[: self.ocp.nu] if self._initialised else 0.0
        err, _ = self._zero_horizon(x, p, z, 1e-12, 50)
        if not math.isfinite(err):
            raise SolverError(f"{self.ocp.name}: zero-horizon initialisation did not converge")
        self.U[:] = np.tile(z, self.n_div)
        self.Udot[:] = 0.0
        T = self.horizon(t)
        if T > 0.0:  # a horizon that does not start at zero: converge on it by Newton–GMRES
            n_steps = self.init_continuation_steps
            for k in range(1, n_steps + 1):  # horizon continuation T·k/n, k = 1..n
                Tk = T * k / n_steps
                P = self._params.at(t, Tk, self.n_div)
                err, _ = self._newton(
                    self.U, x, Tk, P, self.n_div, self.init_gmres_iterations, self.h,
                    self.init_newton_iterations, self.tol * 1e-3, self._X, self._L, self._dx,
                    self._work, self._pc, self._use_pc,
                )  # fmt: skip
                if not math.isfinite(err):
                    raise SolverError(f"{self.ocp.name}: Newton–GMRES initialisation diverged")
        self._initialised = True

    def warm_start(self, U) -> None:
        """Set the stacked inputs/multipliers, (N*(nu+nc),) or (N, nu+nc)."""
        U = np.asarray(U, dtype=float).reshape(-1)
        if U.shape != self.U.shape:
            raise SolverError(f"warm start has {U.size} values, expected {self.U.size}")
        self.U[:] = U
        self._initialised = True

    def refine(self, t: float, x, *, iterations: int, gmres_iterations: int | None = None) -> float:
        """Damped Newton–GMRES on the current U at the horizon T(t) from (t, x): the short solve
        after a :meth:`warm_start` from a neighbouring problem (a solution carried over where
        the model changes, at a contact switch); the continuation's U̇ restarts from 0.

        Args:
            iterations: At most this many Newton steps.
            gmres_iterations: Krylov size of each (default and at most: the
                initialisation's).

        Returns:
            The residual (RMS of F over the stages) after the steps.
        """
        x = check_state(x, self.ocp.nx)
        T = self.horizon(t)
        P = self._params.at(t, T, self.n_div)
        # (the Krylov work array holds the initialisation's size at most)
        kmax = min(int(gmres_iterations or self.init_gmres_iterations), self._work.shape[0] - 6)
        err, _ = self._newton(
            self.U, x, T, P, self.n_div, kmax, self.h, int(iterations), self.tol * 1e-3,
            self._X, self._L, self._dx, self._work, self._pc, self._use_pc,
        )  # fmt: skip
        self.Udot[:] = 0.0
        self._factor_age = 0  # the next update factors the preconditioner at the new U
        self._initialised = True
        return float(err)

    def update(self, t: float, x) -> np.ndarray:
        """Advance the solution over one sampling period from (t, x); return the first input."""
        x = check_state(x, self.ocp.nx)
        if not self._initialised:
            self.initialise(t, x)
        hz = self.horizon
        if self.fallback:
            self._before[:] = self.U
        N = self.n_div
        refactor = self._factor_age == 0
        self._factor_age = (self._factor_age + 1) % self.refactor_every
        try:
            if self._param_args is not None:  # the parameters computed inside the update
                P0 = self._P[: N + 1]
                err, iters, T0 = self._provided_step(
                    self.U, self.Udot, x, t, self.dt, self.zeta, self.h, self.kmax,
                    hz.code, hz.t_max, hz.rate, hz.t0, N, self._X, self._L, self._dx,
                    self._work, self._u, self._pc, self._use_pc, refactor, self._P,
                    self._param_args(),
                )  # fmt: skip
            else:
                T0 = hz(t)
                P0, P1 = self._params.at_pair(t, T0, t + self.h, hz(t + self.h), N)
                err, iters = self._step(
                    self.U, self.Udot, x, t, self.dt, self.zeta, self.h, self.kmax,
                    hz.code, hz.t_max, hz.rate, hz.t0, P0, P1, N,
                    self._X, self._L, self._dx, self._work, self._u, self._pc, self._use_pc,
                    refactor,
                )  # fmt: skip
        except np.linalg.LinAlgError:  # a non-finite or singular preconditioner factorisation
            err, iters, T0 = math.inf, 0, hz(t)
        if not self.fallback:
            self._report(t, T0, err, iters, self.tol)
        elif self._usable(err, self._u):
            self._report(t, T0, err, iters, self.tol)
            self._before, self._good = self._good, self._before  # U(t) is the last accepted
            self._good_t = self._solved_t = t
        else:
            self._fall_back(t, x, T0, P0)
        return self._u.copy()

    def _usable(self, err: float, u: np.ndarray) -> bool:
        return math.isfinite(err) and err <= self.max_residual and all_finite(u)

    def _rms_residual(self, U: np.ndarray, x: np.ndarray, T: float, P: np.ndarray) -> float:
        out = self._work[0, : U.size]
        self._residual(U, x, T, P, self.n_div, self._X, self._L, self._dx, out)
        return math.sqrt(float(out @ out) / self.n_div)

    def _fall_back(self, t: float, x: np.ndarray, T: float, P: np.ndarray) -> None:
        """This update's U(t) is unusable: the last accepted U shifted, else re-initialise."""
        self.fallbacks += 1
        self._factor_age = 0  # (the preconditioner was factored at the unusable U)
        N, nb, nu = self.n_div, self.ocp.nu + self.ocp.nc, self.ocp.nu
        self.Udot[:] = 0.0  # the continuation restarts from the fallback solution
        if math.isfinite(self._good_t) and t - self._solved_t < T:
            stages = self._good.reshape(N, nb)
            dtau = T / N
            shift = min(N, max(0, round((t - self._good_t) / dtau))) if dtau > 0 else 0
            shifted = np.concatenate([stages[shift:], np.repeat(stages[-1:], shift, axis=0)])
            candidate = shifted.reshape(-1)
            err = self._rms_residual(candidate, x, T, P)
            if self._usable(err, candidate[:nu]):  # aligned with t up to half a stage
                self._accept_fallback(t, T, err, candidate, self._good_t + shift * dtau)
                return
        self.reinitialisations += 1
        self._initialised = False
        try:
            self.initialise(t, x)
            err = self._rms_residual(self.U, x, T, P)
        except (SolverError, np.linalg.LinAlgError):  # no zero-horizon solution (NaN state)
            err = math.inf
        if self._usable(err, self.U[:nu]):
            self._accept_fallback(t, T, err, self.U.copy(), t)
            self._solved_t = t
            return
        self._u[:] = self.U[:nu]
        self._initialised = True  # the next update tries again (and falls back again)
        self._report(t, T, err, 0, self.tol)
        self.status = SolverStatus.DIVERGED  # also when finite: above the bound

    def _accept_fallback(
        self, t: float, T: float, err: float, U: np.ndarray, aligned: float
    ) -> None:
        """Use U from now on; ``aligned``: the time its first stage starts at (for shifts)."""
        self.U[:] = U
        self._u[:] = U[: self.ocp.nu]
        self._good[:] = U
        self._good_t = aligned
        self._initialised = True
        self._report(t, T, err, 0, self.tol)
        self.status = SolverStatus.FALLBACK

    def predicted(self, t: float, x) -> tuple[np.ndarray, np.ndarray]:
        """States (N+1, nx) and inputs (N, nu) predicted over the horizon by the current U."""
        X, _ = self.rollout(t, check_state(x, self.ocp.nx))
        nb = self.ocp.nu + self.ocp.nc
        states = X[:: self.substeps].copy()  # (N+1, nx) at the stage boundaries
        return states, self.U.reshape(self.n_div, nb)[:, : self.ocp.nu].copy()

    def rollout(self, t: float, x: np.ndarray) -> tuple[np.ndarray, float]:
        """The states over the horizon by the current U from (t, x) ((nx,) float64, not
        checked), every sub-step: (N * substeps + 1, nx), the solver's work array (valid until
        its next call), and T(t)."""
        T = self.horizon(t)
        # the states need the stage parameters only through f (the residual's rest is not kept)
        track, N = self._params, self.n_div
        P = track.at(t, T, N) if self._predict_params else track.constant[: N + 1]
        self._rollout(self.U, x, T, P, N, self._X, self._dx)
        return self._X, T

    def _first_input(self) -> np.ndarray:
        return self._u
