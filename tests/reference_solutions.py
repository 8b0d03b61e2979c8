"""Independent reference solutions for checking the project's optimal-control solvers.

Nothing here imports ``zmpwalk``: this module uses numpy, scipy and mujoco only, so the
tests can compare the project's solvers against numbers computed a different way.

Problem 1, the "vdp" system (seed paper eqs. 2.3-2.5)::

    dx1/dt = (1 - x1^2 - x2^2) x1 - x2 + u,     dx2/dt = x1,
    J = 2 (x1(T)^2 + x2(T)^2) + int_0^T (x1^2 + x2^2 + u^2) dt     (no 1/2 factors).

Its Hamiltonian is H = x1^2 + x2^2 + u^2 + lam . f(x, u), so the optimality conditions
(Euler-Lagrange TPBVP) are

    dlam/dt = -H_x,   H_u = 2u + lam1 = 0  ->  u = -lam1 / 2,   lam(T) = 4 x(T).

Three independent ways of solving it are here:

* ``vdp_full_horizon_optimum``: direct method. Trapezoidal direct collocation on a fine
  grid (1 ms by default), whose KKT system is solved by Newton's method with the exact
  Hessian of the Lagrangian (sparse LU). Second-order accurate in the step.
* ``vdp_finite_horizon_solution`` / ``vdp_finite_horizon_first_input``: indirect single
  shooting on lam(0) of the state-costate system, integrated by DOP853 at rtol 1e-12 with
  the variational equations for an exact Newton Jacobian (accurate to ~1e-10).
* ``vdp_bvp_solution``: ``scipy.integrate.solve_bvp`` on the same TPBVP (4th-order
  collocation), used by the tests as the cross-check of both.

Problem 2: the vertical 3-link arm (seed Table 2) as a MuJoCo model, for replaying logged
closed-loop data (``three_link_replay``) and for the continuous dynamics
(``three_link_dynamics``). ``three_link_lagrangian_qacc`` is a hand-derived Lagrangian of
the same arm, independent of MuJoCo, used to cross-check the model.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import scipy.integrate
import scipy.sparse
import scipy.sparse.linalg

__all__ = [
    "VDP_TERMINAL_WEIGHT",
    "VDP_X0",
    "closed_loop_cost",
    "three_link_dynamics",
    "three_link_lagrangian_qacc",
    "three_link_mjcf",
    "three_link_model",
    "three_link_replay",
    "vdp_bvp_solution",
    "vdp_collocation",
    "vdp_f",
    "vdp_finite_horizon_cost",
    "vdp_finite_horizon_first_input",
    "vdp_finite_horizon_solution",
    "vdp_full_horizon_optimum",
]

VDP_X0 = (0.0, 2.0)
VDP_TERMINAL_WEIGHT = 2.0  # phi(x) = 2 |x|^2  ->  lam(T) = 4 x(T)


# ---------------------------------------------------------------------------------------
# Problem 1: vdp
# ---------------------------------------------------------------------------------------


def vdp_f(x, u):
    """Right-hand side f(x, u); works on (2,) or (2, ...) arrays (x1 = x[0], x2 = x[1])."""
    x1, x2 = x[0], x[1]
    return np.array([(1.0 - x1 * x1 - x2 * x2) * x1 - x2 + u, x1])


def _vdp_collocation_kkt(z, nu, x0, h, n, qT):
    """Residual and sparse KKT matrix of the trapezoidal transcription.

    Decision variables: z = (x1_k, x2_k, u_k) for k = 0..n, stored as (n+1, 3).
    Constraints: x_0 = x0 (2 rows, multiplier nu[0:2]) and the defects
    d_k = x_{k+1} - x_k - h/2 (f_k + f_{k+1}), k = 0..n-1 (multipliers nu[2:]).
    """
    x1, x2, u = z[:, 0], z[:, 1], z[:, 2]
    m = n + 1
    w = np.full(m, h)
    w[0] = w[-1] = 0.5 * h  # trapezoid weights of the running cost
    f = vdp_f(np.array([x1, x2]), u).T  # (m, 2)
    a = 1.0 - 3.0 * x1**2 - x2**2  # d f1 / d x1
    b = -2.0 * x1 * x2 - 1.0  # d f1 / d x2

    # Gradient of the cost.
    g = np.zeros((m, 3))
    g[:, 0] = 2.0 * w * x1
    g[:, 1] = 2.0 * w * x2
    g[:, 2] = 2.0 * w * u
    g[-1, 0] += 2.0 * qT * x1[-1]
    g[-1, 1] += 2.0 * qT * x2[-1]

    mu = nu[2:].reshape(n, 2)
    defects = z[1:, :2] - z[:-1, :2] - 0.5 * h * (f[:-1] + f[1:])
    c = np.concatenate([z[0, :2] - x0, defects.ravel()])

    # Jacobian rows. Per node k: J_k = d f / d (x1, x2, u) = [[a, b, 1], [1, 0, 0]].
    # Defect k wrt node k:   -[I 0] - h/2 J_k;  wrt node k+1: [I 0] - h/2 J_{k+1}.
    rows, cols, vals = [0, 1], [0, 1], [1.0, 1.0]
    kk = np.arange(n)
    r1 = 2 + 2 * kk  # row of component 1 of defect k
    r2 = r1 + 1
    for node, sgn in ((kk, -1.0), (kk + 1, 1.0)):
        base = 3 * node
        entries = [
            (r1, base + 0, sgn - 0.5 * h * a[node]),
            (r1, base + 1, -0.5 * h * b[node]),
            (r1, base + 2, np.full(n, -0.5 * h)),
            (r2, base + 0, np.full(n, -0.5 * h)),
            (r2, base + 1, np.full(n, sgn)),
        ]
        for rr, cc, vv in entries:
            rows.append(rr)
            cols.append(cc)
            vals.append(vv)
    rows = np.concatenate([np.atleast_1d(r) for r in rows])
    cols = np.concatenate([np.atleast_1d(c_) for c_ in cols])
    vals = np.concatenate([np.atleast_1d(v) for v in vals]).astype(float)
    nz = 3 * m
    nc = 2 + 2 * n
    A = scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(nc, nz))

    # Gradient of the Lagrangian.
    grad = g + (A.T @ nu).reshape(m, 3)

    # Hessian of the Lagrangian: cost part + constraint curvature. Only f1 is nonlinear:
    # d2 f1 / dx^2 = [[-6 x1, -2 x2], [-2 x2, -2 x1]]. Node k appears (with factor -h/2)
    # in defects k-1 and k, so its multiplier weight is s_k = mu1_{k-1} + mu1_k.
    s = np.zeros(m)
    s[:-1] += mu[:, 0]
    s[1:] += mu[:, 0]
    s *= -0.5 * h
    h11 = 2.0 * w + s * (-6.0 * x1)
    h22 = 2.0 * w + s * (-2.0 * x1)
    h12 = s * (-2.0 * x2)
    h11[-1] += 2.0 * qT
    h22[-1] += 2.0 * qT
    base = 3 * np.arange(m)
    hr = np.concatenate([base, base + 1, base + 2, base, base + 1])
    hc = np.concatenate([base, base + 1, base + 2, base + 1, base])
    hv = np.concatenate([h11, h22, 2.0 * w, h12, h12])
    H = scipy.sparse.csr_matrix((hv, (hr, hc)), shape=(nz, nz))

    K = scipy.sparse.bmat([[H, A.T], [A, None]], format="csc")
    res = np.concatenate([grad.ravel(), c])
    return res, K


def vdp_collocation(x0=VDP_X0, t_final=5.0, n=5000, qT=VDP_TERMINAL_WEIGHT, tol=1e-11, max_iter=50):
    """Trapezoidal direct collocation of the vdp problem, solved by exact Newton on the KKT.

    Returns dict(cost, t (n+1,), x (n+1, 2), u (n+1,) node values, lam (n, 2) costate
    estimates at the interval midpoints (from the defect multipliers), kkt_norm, iterations).
    """
    x0 = np.asarray(x0, dtype=float)
    h = t_final / n
    m = n + 1
    t = np.linspace(0.0, t_final, m)
    # Initial guess: LQ feedback of the linearization, simulated with explicit RK4.
    z = np.zeros((m, 3))
    xk = x0.copy()
    for k in range(m):
        z[k, :2] = xk
        z[k, 2] = -xk[0]
        if k < n:
            fun = lambda x: vdp_f(x, -x[0])  # noqa: E731
            k1 = fun(xk)
            k2 = fun(xk + 0.5 * h * k1)
            k3 = fun(xk + 0.5 * h * k2)
            k4 = fun(xk + h * k3)
            xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    nu = np.zeros(2 + 2 * n)
    nz = 3 * m
    norm = np.inf
    it = 0
    for _ in range(max_iter):
        it += 1
        res, K = _vdp_collocation_kkt(z, nu, x0, h, n, qT)
        norm = np.linalg.norm(res, np.inf)
        if norm < tol:
            break
        step = scipy.sparse.linalg.splu(K).solve(-res)
        # Damped Newton on the KKT residual norm (full steps near the solution).
        alpha = 1.0
        for _ in range(30):
            z_try = z + alpha * step[:nz].reshape(m, 3)
            nu_try = nu + alpha * step[nz:]
            r_try, _ = _vdp_collocation_kkt(z_try, nu_try, x0, h, n, qT)
            if np.linalg.norm(r_try, np.inf) < (1.0 - 1e-4 * alpha) * norm or alpha < 1e-6:
                break
            alpha *= 0.5
        z, nu = z_try, nu_try
    else:
        res, _ = _vdp_collocation_kkt(z, nu, x0, h, n, qT)
        norm = np.linalg.norm(res, np.inf)
        if norm > 1e-8:
            raise RuntimeError(f"vdp collocation did not converge (|KKT| = {norm:.3e})")
    x = z[:, :2].copy()
    u = z[:, 2].copy()
    L = x[:, 0] ** 2 + x[:, 1] ** 2 + u**2
    cost = float(np.sum(0.5 * h * (L[:-1] + L[1:])) + qT * (x[-1] @ x[-1]))
    # d(Lagrangian)/dx_{k+1} etc. give nu_k ~ -lam(t_{k+1/2}) for defects written as
    # x_{k+1} - x_k - h/2(...): lam ~ -nu.
    lam = -nu[2:].reshape(n, 2)
    # The discrete stationarity conditions give u_k = -(lam1_{k-1/2} + lam1_{k+1/2}) / 4 at
    # interior nodes (O(h^2)) but u_0 = -lam1_{1/2} / 2 at the end points (only O(h)), so for
    # the continuous u(t) replace the end values by u = -lam1 / 2 with lam(0) extrapolated
    # linearly from the first two midpoints and lam(T) = 2 qT x(T) exactly.
    u_cont = u.copy()
    if n >= 2:
        u_cont[0] = -0.25 * (3.0 * lam[0, 0] - lam[1, 0])
    u_cont[-1] = -qT * x[-1, 0]
    return dict(
        cost=cost, t=t, x=x, u=u_cont, u_discrete=u, lam=lam, kkt_norm=float(norm), iterations=it
    )


@functools.lru_cache(maxsize=8)
def _full_horizon_cached(x0, t_final, n):
    return vdp_collocation(x0=x0, t_final=t_final, n=n)


def vdp_full_horizon_optimum(x0=VDP_X0, t_final=5.0, n=5000):
    """Optimal open-loop vdp solution over [0, t_final] (direct method, step t_final/n).

    Returns dict(cost=float, t=(n+1,), x=(n+1, 2), u=(n+1,), u_discrete=(n+1,),
    lam=(n, 2) (costate at interval midpoints), kkt_norm, iterations, cost_richardson).
    ``u`` approximates the continuous optimal u(t_k) to O(h^2) (end values corrected, see
    ``vdp_collocation``); ``u_discrete`` are the raw node values of the discrete optimum.
    ``cost`` is the trapezoid-rule cost of the discrete optimum; its discretization error is
    O(h^2) (1.3e-7 relative at the default 1 ms step: 7.4684330 vs the continuous
    7.46843205063). ``cost_richardson`` = (4 J_h - J_2h) / 3 removes the h^2 term.
    Cached; copies are returned.
    """
    key = (tuple(float(v) for v in np.asarray(x0, dtype=float)), float(t_final), int(n))
    sol = dict(_full_horizon_cached(*key))
    if n % 2 == 0 and n >= 4:
        coarse = _full_horizon_cached(key[0], key[1], n // 2)
        sol["cost_richardson"] = (4.0 * sol["cost"] - coarse["cost"]) / 3.0
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in sol.items()}


# --- indirect shooting -------------------------------------------------------------------


def _vdp_ham_rhs(t, y):
    """State-costate-cost system (y = x1, x2, lam1, lam2, running cost) + variational Phi."""
    x1, x2, l1, l2 = y[0], y[1], y[2], y[3]
    u = -0.5 * l1
    a = 1.0 - 3.0 * x1 * x1 - x2 * x2
    b = -2.0 * x1 * x2 - 1.0
    dy = np.empty_like(y)
    dy[0] = (1.0 - x1 * x1 - x2 * x2) * x1 - x2 + u
    dy[1] = x1
    dy[2] = -(2.0 * x1 + l1 * a + l2)
    dy[3] = -(2.0 * x2 + l1 * b)
    dy[4] = x1 * x1 + x2 * x2 + u * u
    if y.shape[0] > 5:
        J = np.array(
            [
                [a, b, -0.5, 0.0],
                [1.0, 0.0, 0.0, 0.0],
                [-2.0 + 6.0 * x1 * l1, 2.0 * x2 * l1, -a, -1.0],
                [2.0 * x2 * l1, -2.0 + 2.0 * x1 * l1, -b, 0.0],
            ]
        )
        Phi = y[5:].reshape(4, 4)
        dy[5:] = (J @ Phi).ravel()
    return dy


_SHOOT_TOL = dict(method="DOP853", rtol=1e-12, atol=1e-12)


def _shoot(x, lam0, horizon, with_phi=True, dense=False):
    y0 = np.concatenate([x, lam0, [0.0]])
    if with_phi:
        y0 = np.concatenate([y0, np.eye(4).ravel()])
    return scipy.integrate.solve_ivp(
        _vdp_ham_rhs, (0.0, horizon), y0, dense_output=dense, **_SHOOT_TOL
    )


def _blowup(_t, y):
    return 1e6 - np.max(np.abs(y[:4]))


_blowup.terminal = True


def _collocation_costate_guess(x, horizon, qT):
    """lam(0) from a coarse collocation solve (midpoint multipliers extrapolated to t=0)."""
    n = int(min(2000, max(50, np.ceil(horizon / 0.005))))
    sol = vdp_collocation(x0=x, t_final=horizon, n=n, qT=qT, tol=1e-10)
    lam = sol["lam"]
    return 1.5 * lam[0] - 0.5 * lam[1], sol


def _shoot_costate(x, horizon, qT=VDP_TERMINAL_WEIGHT, tol=1e-11, max_iter=30):
    """Newton on lam(0) so that lam(T) = 2 qT x(T). Starts from a coarse collocation solve;
    falls back to solve_bvp seeded by that solve if shooting fails (long horizons)."""
    x = np.asarray(x, dtype=float)
    lam0, coarse = _collocation_costate_guess(x, horizon, qT)

    def residual(l0):
        y0 = np.concatenate([x, l0, [0.0], np.eye(4).ravel()])
        s = scipy.integrate.solve_ivp(
            _vdp_ham_rhs, (0.0, horizon), y0, events=_blowup, **_SHOOT_TOL
        )
        if s.status != 0:
            return None, None
        yT = s.y[:, -1]
        r = yT[2:4] - 2.0 * qT * yT[0:2]
        Phi = yT[5:].reshape(4, 4)
        return r, Phi[2:4, 2:4] - 2.0 * qT * Phi[0:2, 2:4]

    r, dr = residual(lam0)
    ok = r is not None
    it = 0
    while ok and np.linalg.norm(r) >= tol and it < max_iter:
        it += 1
        nr = np.linalg.norm(r)
        try:
            step = np.linalg.solve(dr, -r)
        except np.linalg.LinAlgError:
            ok = False
            break
        alpha = 1.0
        while True:
            l_try = lam0 + alpha * step
            r_try, dr_try = residual(l_try)
            if r_try is not None and np.linalg.norm(r_try) < (1.0 - 1e-4 * alpha) * nr:
                break
            alpha *= 0.5
            if alpha < 1e-6:
                ok = False
                break
        if not ok:
            break
        lam0, r, dr = l_try, r_try, dr_try
    if ok and np.linalg.norm(r) < 1e-9:
        return lam0
    # Fallback: solve_bvp on the TPBVP seeded with the coarse collocation solution.
    bvp = _solve_tpbvp(x, horizon, qT, coarse["t"], coarse["x"], coarse["u"], tol=1e-10)
    return bvp.y[2:4, 0].copy()


@functools.lru_cache(maxsize=4096)
def _costate_cached(x1, x2, horizon, qT):
    return _shoot_costate(np.array([x1, x2]), horizon, qT)


def vdp_finite_horizon_solution(x, horizon, n=200, qT=VDP_TERMINAL_WEIGHT):
    """Optimal solution of the continuous finite-horizon vdp problem from state ``x``.

    Solved by indirect shooting on lam(0) (DOP853, rtol 1e-12, exact Newton Jacobian), so
    the values are accurate to ~1e-10. Returns (t (n+1,), x (n+1, 2), u (n+1,),
    lam (n+1, 2)) sampled uniformly over [0, horizon]; u = -lam1 / 2.
    """
    x = np.asarray(x, dtype=float)
    lam0 = _costate_cached(float(x[0]), float(x[1]), float(horizon), float(qT))
    sol = _shoot(x, lam0, horizon, with_phi=False, dense=True)
    t = np.linspace(0.0, horizon, n + 1)
    y = sol.sol(t)
    return t, y[0:2].T.copy(), -0.5 * y[2].copy(), y[2:4].T.copy()


def vdp_finite_horizon_cost(x, horizon, qT=VDP_TERMINAL_WEIGHT):
    """Optimal cost (running + 2|x(T)|^2) of the continuous finite-horizon problem."""
    x = np.asarray(x, dtype=float)
    lam0 = _costate_cached(float(x[0]), float(x[1]), float(horizon), float(qT))
    yT = _shoot(x, lam0, horizon, with_phi=False).y[:, -1]
    return float(yT[4] + qT * (yT[0] ** 2 + yT[1] ** 2))


def vdp_finite_horizon_first_input(x, horizon, qT=VDP_TERMINAL_WEIGHT):
    """Optimal u(tau = 0) of the continuous finite-horizon problem from state ``x``.

    This is what an exact receding-horizon (NMPC) controller applies at state ``x``.
    """
    x = np.asarray(x, dtype=float)
    lam0 = _costate_cached(float(x[0]), float(x[1]), float(horizon), float(qT))
    return float(-0.5 * lam0[0])


# --- solve_bvp cross-check -------------------------------------------------------------


def _solve_tpbvp(x0, horizon, qT, t_guess, x_guess, u_guess, tol=1e-9, max_nodes=200000):
    x0 = np.asarray(x0, dtype=float)

    def bc(ya, yb):
        return np.array(
            [
                ya[0] - x0[0],
                ya[1] - x0[1],
                yb[2] - 2.0 * qT * yb[0],
                yb[3] - 2.0 * qT * yb[1],
                ya[4],
            ]
        )

    y = np.zeros((5, len(t_guess)))
    y[0:2] = np.asarray(x_guess).T
    y[2] = -2.0 * np.asarray(u_guess)
    sol = scipy.integrate.solve_bvp(_vdp_ham_rhs, bc, t_guess, y, tol=tol, max_nodes=max_nodes)
    if not sol.success:
        raise RuntimeError(f"solve_bvp failed: {sol.message}")
    return sol


def vdp_bvp_solution(x0, horizon, qT=VDP_TERMINAL_WEIGHT, tol=1e-9, n_guess=101):
    """``scipy.integrate.solve_bvp`` on the Euler-Lagrange TPBVP (with the cost as a 5th
    state). The initial guess is deliberately naive (x from the u = -x1 closed loop by
    forward Euler, lam = 0) so the result does not lean on the other solvers.

    Returns dict(cost, first_input, sol (the scipy result), t, x, u, lam) on the mesh.
    """
    x0 = np.asarray(x0, dtype=float)
    t = np.linspace(0.0, horizon, n_guess)
    xg = np.zeros((n_guess, 2))
    xk = x0.copy()
    dt = t[1] - t[0]
    for k in range(n_guess):
        xg[k] = xk
        xk = xk + dt * vdp_f(xk, -xk[0])
    sol = _solve_tpbvp(x0, horizon, qT, t, xg, np.zeros(n_guess), tol=tol)
    yb = sol.y[:, -1]
    cost = float(yb[4] + qT * (yb[0] ** 2 + yb[1] ** 2))
    return dict(
        cost=cost,
        first_input=float(-0.5 * sol.y[2, 0]),
        sol=sol,
        t=sol.x,
        x=sol.y[0:2].T,
        u=-0.5 * sol.y[2],
        lam=sol.y[2:4].T,
    )


# --- closed-loop cost --------------------------------------------------------------------


def closed_loop_cost(t, x, u, terminal_weight=VDP_TERMINAL_WEIGHT):
    """Cost of a logged closed-loop run: int (x1^2 + x2^2 + u^2) dt + w |x(t_end)|^2.

    t: (K,), x: (K, 2). u: (K,) samples (trapezoid rule, like x) or (K-1,) zero-order-hold
    inputs (u_k held on [t_k, t_{k+1}): exact rectangle rule for the u^2 part).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    u = np.asarray(u, dtype=float).reshape(-1)
    xx = np.sum(x**2, axis=1)
    dt = np.diff(t)
    running = float(np.sum(0.5 * dt * (xx[:-1] + xx[1:])))
    if u.shape[0] == t.shape[0]:
        uu = u**2
        running += float(np.sum(0.5 * dt * (uu[:-1] + uu[1:])))
    elif u.shape[0] == t.shape[0] - 1:
        running += float(np.sum(dt * u**2))
    else:
        raise ValueError(f"u has {u.shape[0]} samples for {t.shape[0]} times")
    return running + terminal_weight * float(xx[-1])


# ---------------------------------------------------------------------------------------
# Problem 2: vertical 3-link arm
# ---------------------------------------------------------------------------------------

ARM_LENGTH = 0.3  # l1 = l2 = l3 [m]
ARM_COM = 0.2  # CoM distance from its joint along the link [m]
ARM_MASS = 0.5  # [kg]
ARM_INERTIA = ARM_MASS * ARM_LENGTH**2 / 12.0  # about the CoM, y axis [kg m^2]
ARM_GRAVITY = 9.81


def three_link_mjcf(timestep=1e-4):
    """MJCF of the vertical 3-link arm.

    Hinges about world +y. A rotation by theta about +y maps the body z axis (0, 0, 1) to
    (sin theta, 0, cos theta): theta1 = 0 is link 1 pointing straight up, positive theta1
    tilts it towards +x; theta2, theta3 are relative angles with the same sense. Each link
    lies along its body z axis; joint i+1 sits at the tip of link i.
    """
    ln, lc, m, inertia = ARM_LENGTH, ARM_COM, ARM_MASS, ARM_INERTIA

    def link(i, inner):
        pos = "0 0 0" if i == 1 else f"0 0 {ln!r}"
        return f"""
      <body name="link{i}" pos="{pos}">
        <joint name="joint{i}" type="hinge" axis="0 1 0" damping="0" armature="0"
               limited="false"/>
        <inertial pos="0 0 {lc!r}" mass="{m!r}" diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>
        <geom type="capsule" fromto="0 0 0 0 0 {ln!r}" size="0.02" mass="0"
              contype="0" conaffinity="0"/>{inner}
      </body>"""

    body = link(1, link(2, link(3, "")))
    return f"""<mujoco model="vertical_three_link_arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>
  <option timestep="{timestep!r}" gravity="0 0 {-ARM_GRAVITY!r}" integrator="RK4">
    <flag contact="disable"/>
  </option>
  <worldbody>{body}
  </worldbody>
  <actuator>
    <motor name="u1" joint="joint1" gear="1" ctrllimited="false"/>
    <motor name="u2" joint="joint2" gear="1" ctrllimited="false"/>
    <motor name="u3" joint="joint3" gear="1" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def three_link_model(timestep=1e-4):
    """The compiled MuJoCo model (RK4, given fine timestep)."""
    return mujoco.MjModel.from_xml_string(three_link_mjcf(timestep))


@functools.lru_cache(maxsize=8)
def _cached_model(timestep):
    model = three_link_model(timestep)
    return model, mujoco.MjData(model)


def three_link_dynamics(x, u):
    """xdot = (qvel, qacc) from MuJoCo mj_forward at state x = (q, qdot) (6,), torques u (3,)."""
    model, data = _cached_model(1e-4)
    x = np.asarray(x, dtype=float)
    data.qpos[:] = x[:3]
    data.qvel[:] = x[3:6]
    data.ctrl[:] = np.asarray(u, dtype=float)
    data.qacc_warmstart[:] = 0.0
    mujoco.mj_forward(model, data)
    return np.concatenate([data.qvel, data.qacc])


def three_link_replay(x_logged, u_logged, dt, timestep=1e-4):
    """One-interval predictions for logged data: out[k] = state after integrating dt from
    x_logged[k] with ctrl = u_logged[k] held constant (zero-order hold), k = 0..K-2.

    x_logged: (K, 6) = (q1, q2, q3, qd1, qd2, qd3); u_logged: (K-1, 3) or (K, 3) (the last
    row is then unused). Integration: MuJoCo RK4 with step dt / ceil(dt / timestep).
    Returns (K-1, 6).
    """
    x_logged = np.asarray(x_logged, dtype=float)
    u_logged = np.asarray(u_logged, dtype=float)
    K = x_logged.shape[0]
    if u_logged.shape[0] not in (K, K - 1):
        raise ValueError(f"u_logged has {u_logged.shape[0]} rows for {K} states")
    nsub = max(1, round(dt / timestep))
    if abs(nsub * timestep - dt) > 1e-12 * max(dt, 1.0):
        nsub = int(np.ceil(dt / timestep))
    model = three_link_model(dt / nsub)
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(model, spec)
    init = np.empty((K - 1, nstate))
    for k in range(K - 1):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = x_logged[k, :3]
        data.qvel[:] = x_logged[k, 3:6]
        mujoco.mj_getState(model, data, init[k], spec)
    ctrl = np.repeat(u_logged[: K - 1, None, :], nsub, axis=1)  # (K-1, nsub, 3)
    out = np.empty((K - 1, 6))
    try:
        from mujoco import rollout

        states, _ = rollout.rollout(model, data, init, ctrl, nstep=nsub)
        final = states[:, -1, :]
        for k in range(K - 1):
            mujoco.mj_setState(model, data, final[k], spec)
            out[k, :3] = data.qpos
            out[k, 3:] = data.qvel
    except ImportError:  # pragma: no cover - rollout ships with mujoco >= 3.1
        for k in range(K - 1):
            mujoco.mj_resetData(model, data)
            data.qpos[:] = x_logged[k, :3]
            data.qvel[:] = x_logged[k, 3:6]
            data.ctrl[:] = u_logged[k]
            for _ in range(nsub):
                mujoco.mj_step(model, data)
            out[k, :3] = data.qpos
            out[k, 3:] = data.qvel
    return out


def three_link_lagrangian_qacc(x, u):
    """Hand-derived Lagrangian dynamics of the same arm (no MuJoCo): qacc (3,).

    Absolute link angles phi_i = theta1 + ... + theta_i (phi = S q, S lower-triangular ones);
    link i's unit vector is e_i = (sin phi_i, cos phi_i) in (x, z). CoM positions:
    p1 = lc e1, p2 = l e1 + lc e2, p3 = l e1 + l e2 + lc e3. In phi coordinates
    T = 1/2 sum_ij a_ij cos(phi_i - phi_j) phid_i phid_j with
    a11 = I + m lc^2 + 2 m l^2, a22 = I + m lc^2 + m l^2, a33 = I + m lc^2,
    a12 = m l (lc + l), a13 = m l lc, a23 = m l lc,
    V = g [(m lc + 2 m l) cos phi1 + (m lc + m l) cos phi2 + m lc cos phi3], and
    Euler-Lagrange gives sum_j a_ij cos(phi_i - phi_j) phidd_j
    + sum_j a_ij sin(phi_i - phi_j) phid_j^2 + dV/dphi_i = tau_phi_i, where the relative
    joint torques map as tau_phi = S^{-T} u (power u . qd = tau_phi . phid).
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    ln, lc, m, inertia, g = ARM_LENGTH, ARM_COM, ARM_MASS, ARM_INERTIA, ARM_GRAVITY
    S = np.tril(np.ones((3, 3)))
    phi = S @ x[:3]
    phid = S @ x[3:6]
    a = np.array(
        [
            [inertia + m * lc**2 + 2 * m * ln**2, m * ln * (lc + ln), m * ln * lc],
            [m * ln * (lc + ln), inertia + m * lc**2 + m * ln**2, m * ln * lc],
            [m * ln * lc, m * ln * lc, inertia + m * lc**2],
        ]
    )
    dphi = phi[:, None] - phi[None, :]
    Mphi = a * np.cos(dphi)
    cor = (a * np.sin(dphi)) @ (phid**2)
    dV = -g * np.array([m * lc + 2 * m * ln, m * lc + m * ln, m * lc]) * np.sin(phi)
    tau_phi = np.linalg.solve(S.T, u)
    phidd = np.linalg.solve(Mphi, tau_phi - cor - dV)
    return np.linalg.solve(S, phidd)
