"""The solvers on the seed's vdp example, checked against independent solutions.

References (tests/reference_solutions.py) are computed without zmpwalk: a Newton-converged
trapezoidal collocation on a 1 ms grid for the full-horizon optimum, and indirect shooting /
solve_bvp of the continuous finite-horizon problem for first inputs.
"""

import math
import sys

import numpy as np
import pytest
import sympy as sp

import reference_solutions as ref
from zmpwalk.errors import SolverError
from zmpwalk.gait import plan_biped_walk
from zmpwalk.models.seed_examples import vdp
from zmpwalk.ocp import OcpDefinition, compile_ocp
from zmpwalk.planner import RhcPlanner, ZmpTrack
from zmpwalk.reproductions import VDP_SETTINGS, closed_loop, rk4_hold, vdp_solvers
from zmpwalk.solvers import CGMRES, HorizonSchedule, SolverStatus
from zmpwalk.solvers.base import CompiledParams, _node_times
from zmpwalk.solvers.rhgm import RHGM, fletcher_reeves
from zmpwalk.solvers.sweep import BackwardSweep

S = VDP_SETTINGS


@pytest.fixture(scope="module")
def ocp():
    return compile_ocp(vdp())


@pytest.fixture(scope="module")
def runs(ocp):
    return {
        sol.name: closed_loop(ocp, sol, S["x0"], dt=S["dt"], t_final=S["t_final"])
        for sol in vdp_solvers(ocp)
    }


@pytest.fixture(scope="module")
def optimum():
    return ref.vdp_full_horizon_optimum(S["x0"], S["t_final"])["cost"]


@pytest.mark.parametrize("method", ["rhgm", "cgmres", "sweep"])
def test_closed_loop_cost_is_near_the_full_horizon_optimum(runs, optimum, method):
    run = runs[method]
    assert run.diverged_at is None
    cost = ref.closed_loop_cost(run.t, run.x, run.u[:, 0])
    # The bound: a 0.5 s receding horizon gives up a few percent against 5 s.
    assert cost <= optimum * 1.04
    assert cost >= optimum * (1 - 1e-3)  # nothing beats the optimum (up to its 1 ms grid)


def test_gradient_method_is_within_two_percent_and_matches_rhgm(ocp, runs, optimum):
    grad = fletcher_reeves(
        ocp, S["x0"], t_final=S["t_final"], dt=S["gradient_dt"],
        iterations=S["gradient_iterations"], substeps=S["gradient_substeps"],
    )  # fmt: skip
    x = np.empty((len(grad.u) + 1, 2))
    x[0] = S["x0"]
    for k, u in enumerate(grad.u):
        x[k + 1] = rk4_hold(ocp, x[k], u, S["gradient_dt"])
    t = np.arange(len(x)) * S["gradient_dt"]
    cost = ref.closed_loop_cost(t, x, grad.u[:, 0])
    assert abs(cost / optimum - 1) <= 0.02
    # The seed's "matched": RHGM's states against the gradient method's, at its samples.
    rhgm = runs["rhgm"]
    stride = round(S["gradient_dt"] / S["dt"])
    assert np.abs(rhgm.x[::stride] - x).max() <= 0.2


@pytest.mark.parametrize("method", ["rhgm", "cgmres", "sweep"])
def test_first_input_matches_the_continuous_finite_horizon_optimum(runs, method):
    run = runs[method]
    instants = [k for k in range(len(run.t)) if run.t[k] >= 0.5][::37][:12]
    assert len(instants) >= 10
    for k in instants:
        expected = ref.vdp_finite_horizon_first_input(run.x[k], run.horizon[k])
        # The bound: 0.08 covers the Euler discretisation of 10-50 stages.
        assert abs(run.u[k, 0] - expected) <= 0.08, (method, run.t[k])


@pytest.mark.parametrize("method", ["rhgm", "cgmres", "sweep"])
def test_residual_stays_small_after_half_a_second(runs, method):
    run = runs[method]
    late = run.opt_error[run.t >= 0.5]
    assert np.all(np.isfinite(late))
    assert late.max() < 1e-2


def test_rhgm_horizon_grows_by_dt_to_t_max(runs):
    h = runs["rhgm"].horizon
    np.testing.assert_allclose(h[:5], [0.01, 0.02, 0.03, 0.04, 0.05])
    assert h.max() == pytest.approx(S["t_max"])


def test_runs_are_deterministic(ocp):
    a = closed_loop(ocp, vdp_solvers(ocp)[1], S["x0"], dt=S["dt"], t_final=0.5)
    b = closed_loop(ocp, vdp_solvers(ocp)[1], S["x0"], dt=S["dt"], t_final=0.5)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.x, b.x)


def test_horizon_schedules():
    lin = HorizonSchedule(0.5)
    assert lin(0.0) == 0.0 and lin(0.2) == pytest.approx(0.2) and lin(3.0) == 0.5
    assert lin.derivative(0.1) == 1.0 and lin.derivative(1.0) == 0.0
    exp = HorizonSchedule(1.0, "exponential", rate=2.0)
    assert exp(1.0) == pytest.approx(1 - math.exp(-2.0))
    assert HorizonSchedule(0.3, "fixed")(0.0) == 0.3
    with pytest.raises(SolverError, match="growth"):
        HorizonSchedule(0.5, "quadratic")
    with pytest.raises(SolverError, match="positive"):
        HorizonSchedule(-1.0)


def _constrained_lq() -> OcpDefinition:
    """ẋ = v + w with the constraint w = 0.5 v: C/GMRES and the sweep must honour it."""
    x, v, w = sp.symbols("x v w")
    return OcpDefinition(
        name="constrained_lq", x=(x,), u=(v, w), p=(), f=(v + w,),
        stage_cost=x**2 + v**2 + w**2, terminal_cost=x**2, constraints=(w - 0.5 * v,),
    )  # fmt: skip


@pytest.mark.parametrize("kind", ["cgmres", "sweep"])
def test_equality_constraints_hold_along_the_solution(kind):
    ocp = compile_ocp(_constrained_lq())
    hz = HorizonSchedule(0.5)
    solver = (
        CGMRES(ocp, hz, n_div=10, dt=0.01, gmres_iterations=5)
        if kind == "cgmres"
        else BackwardSweep(ocp, hz, n_div=20, dt=0.01)
    )
    run = closed_loop(ocp, solver, [1.0], dt=0.01, t_final=2.0)
    # w = 0.5 v exactly at the first input (C/GMRES: up to its ζ-decaying residual).
    np.testing.assert_allclose(run.u[20:, 1], 0.5 * run.u[20:, 0], atol=1e-3)
    assert abs(run.x[-1, 0]) < 0.2  # the regulator drives x towards 0
    assert solver.status in (SolverStatus.OK, SolverStatus.NOT_CONVERGED)


def test_rhgm_refuses_constrained_problems():
    with pytest.raises(SolverError, match="unconstrained"):
        RHGM(compile_ocp(_constrained_lq()), t_max=0.5, dt=0.01)


def test_bad_state_shape_is_refused(ocp):
    solver = CGMRES(ocp, HorizonSchedule(0.5), dt=0.01)
    with pytest.raises(SolverError, match=r"expected \(2,\)"):
        solver.update(0.0, [1.0, 2.0, 3.0])


def test_result_reports_the_last_update(ocp):
    solver = CGMRES(ocp, HorizonSchedule(0.5), dt=0.01)
    assert solver.status == SolverStatus.NOT_STARTED
    u = solver.update(0.0, [0.0, 2.0])
    r = solver.result()
    assert r.t == 0.0 and np.array_equal(r.u, u) and r.status == SolverStatus.OK


def test_non_finite_state_is_reported_as_diverged_not_raised(ocp):
    solver = CGMRES(ocp, HorizonSchedule(0.5), dt=0.01)
    solver.update(0.0, [0.0, 2.0])
    solver.update(0.01, [np.nan, 2.0])
    assert solver.status == SolverStatus.DIVERGED


def test_non_finite_state_with_the_preconditioner_is_reported_as_diverged(ocp):
    solver = CGMRES(ocp, HorizonSchedule(0.5), dt=0.01, preconditioner="gauss-newton")
    solver.update(0.0, [0.0, 2.0])
    solver.update(0.01, [np.nan, 2.0])
    assert solver.status == SolverStatus.DIVERGED


def test_sweep_update_cancels_the_transversality_drift(ocp):
    """With ζ = 0 and a fixed horizon, λ̇ = S(0) ẋ + c(0) must keep F = λ(T) − φ_x(x(T))
    constant to first order: checked with an independent forward Euler–Lagrange pass."""
    n_div, horizon, dt = 200, 0.5, 1e-3

    def transversality(x, lmd):  # vdp: u = −λ1/2, H_x by hand, φ_x = 4x
        dtau = horizon / n_div
        for _ in range(n_div):
            u = -lmd[0] / 2
            f = np.array([(1 - x[0] ** 2 - x[1] ** 2) * x[0] - x[1] + u, x[0]])
            hx = np.array(
                [
                    2 * x[0] + lmd[0] * (1 - 3 * x[0] ** 2 - x[1] ** 2) + lmd[1],
                    2 * x[1] + lmd[0] * (-2 * x[0] * x[1] - 1),
                ]
            )
            x, lmd = x + dtau * f, lmd - dtau * hx
        return lmd - 4 * x

    x0, lmd0 = np.array([0.3, 1.5]), np.array([0.4, -0.2])
    solver = BackwardSweep(ocp, HorizonSchedule(horizon, "fixed"), n_div=n_div, dt=dt, zeta=0.0)
    solver.warm_start(lmd0)
    u0 = solver.update(0.0, x0)
    assert u0[0] == pytest.approx(-lmd0[0] / 2)  # H_u = 2u + λ1 = 0 at τ = 0
    x1 = x0 + dt * np.array([(1 - x0 @ x0) * x0[0] - x0[1] + u0[0], x0[0]])
    f0 = transversality(x0, lmd0)
    drift_without = np.linalg.norm(transversality(x1, lmd0) - f0)
    drift_with = np.linalg.norm(transversality(x1, solver.lmd) - f0)
    # First order cancelled: what is left is O(dt²) plus the O(Δτ) gap between the discrete
    # and the continuous sensitivities (≈ 0.5 % of S here).
    assert drift_with < 0.02 * drift_without


@pytest.mark.parametrize("in_f", [True, False])
def test_predicted_states_use_the_stage_parameters_only_through_f(in_f):
    # ẋ = u − a x (a a stage parameter in f) or ẋ = u with a in the cost alone: the
    # prediction asks the provider for parameters only in the first case, and its states
    # are the explicit Euler integration of f along the stages either way
    x, u, a = sp.symbols("x u a")
    definition = OcpDefinition(
        name=f"predict_{'pf' if in_f else 'pc'}", x=(x,), u=(u,), p=(a,),
        f=(u - a * x,) if in_f else (u,), stage_cost=x**2 + (1 + a) * u**2,
        terminal_cost=x**2, default_params=(0.0,),
    )  # fmt: skip
    ocp = compile_ocp(definition)
    assert ocp.dynamics_use_params is in_f
    calls = []

    def provider(times):
        calls.append(len(times))
        return (1.0 + times)[:, None]

    solver = CGMRES(ocp, HorizonSchedule(0.5), n_div=10, dt=0.01, params=provider)
    for k in range(5):
        solver.update(0.01 * k, np.array([1.0]))
    calls.clear()
    t, x0 = 0.05, 0.8
    states, inputs = solver.predicted(t, np.array([x0]))
    assert calls == ([11] if in_f else [])
    dtau = solver.horizon(t) / 10  # the horizon grows from 0 (the default schedule)
    want = [x0]
    for i in range(10):
        rate = 1.0 + (t + i * dtau) if in_f else 0.0  # the provider's a at stage i
        want.append(want[-1] + dtau * (inputs[i, 0] - rate * want[-1]))
    np.testing.assert_allclose(states[:, 0], want, rtol=0, atol=1e-14)  # rounding only


def test_a_compiled_parameter_provider_updates_as_the_same_provider_called_from_python():
    # C/GMRES calls a CompiledParams kernel inside its compiled update (node times,
    # parameters, step in one call); the same kernel as a plain callable goes through the
    # parameter track: the updates must be the same to the bit, the ZMP table changing
    # between updates (as a footstep adjustment changes it) included
    gait = plan_biped_walk(n_steps=4, step_length=0.25, step_width=0.2, single_support=0.6,
                           double_support=0.1)  # fmt: skip
    track = ZmpTrack(gait)
    planners = [RhcPlanner(track, height=0.8, dt=0.002, horizon=1.0, n_div=40)
                for _ in range(2)]  # fmt: skip
    compiled = planners[0].solver
    assert isinstance(compiled._params.provider, CompiledParams)
    plain = planners[1].solver = CGMRES(
        planners[1].ocp, HorizonSchedule(1.0, "fixed"), n_div=40, dt=0.002, zeta=compiled.zeta,
        gmres_iterations=compiled.kmax, params=lambda times: planners[1]._params(times),
    )  # fmt: skip
    rng = np.random.default_rng(3)
    com, vel = np.array([0.0, 0.0, 0.8]), np.zeros(3)
    for k in range(60):
        if k == 30:
            track.xy[:, 0] += 0.01  # the table's arrays replaced, as by a retarget
            track._x, track._y = (np.ascontiguousarray(c) for c in track.xy.T)
        t = 0.4 + 0.002 * k
        com = com + 0.002 * vel
        vel = vel + rng.normal(0.0, 0.01, 3)
        u = [p.update(t, com, vel) for p in planners]
        # rtol 1e-9: the parameters from compiled code or numpy may round differently by an
        # ulp, which 60 continuation updates carry on (a wrong parameter is off by far more)
        for a, b in ((u[0].com_acc, u[1].com_acc), (u[0].zmp, u[1].zmp),
                     (compiled.U, plain.U), (compiled.Udot, plain.Udot)):  # fmt: skip
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(u[0].opt_error, u[1].opt_error, rtol=1e-6, atol=1e-12)
    # the parameters the update used are the track's at t's nodes (rtol 1e-12: a few ulp)
    np.testing.assert_allclose(compiled._P[:41], planners[0]._params(_node_times(t, 1.0, 40)),
                               rtol=1e-12, atol=1e-12)


def _biped_line_solver(preconditioner: str, kmax: int, substeps: int = 1,
                      refactor_every: int = 1):  # fmt: skip
    """A biped walk's CoG RHC (3D point mass, the ZMP's equality constraints) and a C/GMRES on
    its problem with the given preconditioner, its parameters from the planner."""
    gait = plan_biped_walk(n_steps=4, step_length=0.25, step_width=0.2, single_support=0.6,
                           double_support=0.1)  # fmt: skip
    planner = RhcPlanner(ZmpTrack(gait), height=0.8, dt=0.002, horizon=1.0, n_div=20)
    solver = CGMRES(
        planner.ocp, HorizonSchedule(1.0, "fixed"), n_div=20, dt=0.002, zeta=500.0,
        gmres_iterations=kmax, params=lambda times: planner._params(times),
        preconditioner=preconditioner, substeps=substeps, refactor_every=refactor_every,
    )  # fmt: skip
    return planner, solver


def test_block_jacobi_factors_the_stages_saddle_points():
    # the factor kernel against numpy's inverse of the blocks assembled from the problem's
    # own second-derivative kernels: H_uu averaged over the stage's two sub-steps, C_u at the
    # stage's start, the multipliers' block zero
    _, solver = _biped_line_solver("block-jacobi", 10, substeps=2)
    x = np.array([0.01, -0.02, 0.8, 0.1, 0.05, 0.0])
    solver.update(0.5, x)  # a solution to factor at
    n_div, nu, nc = solver.n_div, solver.ocp.nu, solver.ocp.nc
    nb, k = nu + nc, solver.ocp.kernels
    T = solver.horizon(0.5)
    P = solver._params.at(0.5, T, n_div)
    out = np.empty(solver.U.size)
    solver._residual(solver.U, x, T, P, n_div, solver._X, solver._L, solver._dx, out)
    generated = sys.modules[solver._step.py_func.__module__]
    pc = np.zeros((n_div, nb * nb))
    generated.block_factor(solver.U, P, n_div, solver._X, solver._L, pc)
    applied = np.empty((n_div * nb, n_div * nb))  # M⁻¹ column by column
    out = np.empty(n_div * nb)
    for j, e in enumerate(np.eye(n_div * nb)):
        generated.block_apply(e, n_div, pc, out)
        applied[:, j] = out
    for i in range(n_div):
        u, rho = solver.U[i * nb : i * nb + nu], solver.U[i * nb + nu : (i + 1) * nb]
        block = np.zeros((nb, nb))
        for m in range(2):
            huu = np.empty((nu, nu))
            k.huu(solver._X[2 * i + m], u, solver._L[2 * i + m + 1], rho, P[i], huu)
            block[:nu, :nu] += huu / 2
        cu = np.empty((nc, nu))
        k.cu(solver._X[2 * i], u, P[i], cu)
        block[nu:, :nu], block[:nu, nu:] = cu, cu.T
        sl = slice(i * nb, (i + 1) * nb)
        want = np.linalg.inv(block)
        # Gauss–Jordan against LAPACK's LU: rounding only (the blocks are conditioned ~1e4)
        np.testing.assert_allclose(applied[sl, sl], want, rtol=1e-9,
                                   atol=1e-12 * np.abs(want).max())  # fmt: skip
        applied[sl, sl] = 0.0
    assert not applied.any()  # nothing across stages


def _krylov_error(preconditioner: str, kmax: int, refactor_every: int = 1) -> float:
    """Relative error of one update's U̇ against F_U U̇ = −ζF − F_x ẋ − F_t solved directly
    (F_U by central differences of the residual, numpy's solve), from U̇ = 0: the 200th
    update (with ``refactor_every`` 4 its preconditioner is the 197th's)."""
    _, solver = _biped_line_solver(preconditioner, kmax, refactor_every=refactor_every)
    x = np.array([0.0, 0.0, 0.8, 0.0, 0.0, 0.0])
    for k in range(199):  # into the walk's first steps
        x[:3] += 0.002 * x[3:]
        x[3:] += 0.002 * np.array([0.2 * math.sin(3 * k * 0.002), 0.1, 0.0])
        solver.update(0.4 + 0.002 * k, x)
    t = 0.4 + 0.002 * 199
    U = solver.U.copy()
    solver.Udot[:] = 0.0
    solver.update(t, x)
    n, n_div, h = U.size, solver.n_div, solver.h
    T0, T1 = solver.horizon(t), solver.horizon(t + h)
    P0, P1 = solver._params.at_pair(t, T0, t + h, T1, n_div)

    def residual(Uv, xv, T, P):
        out = np.empty(n)
        solver._residual(Uv, xv, T, P, n_div, solver._X, solver._L, solver._dx, out)
        return out

    xdot = np.empty(solver.ocp.nx)
    solver.ocp.kernels.f(x, U[: solver.ocp.nu], P0[0], xdot)
    x1 = x + h * xdot
    F0, F1 = residual(U, x, T0, P0), residual(U, x1, T1, P1)
    rhs = -solver.zeta * F0 - (F1 - F0) / h
    eps, eye = 1e-6, np.eye(n)
    jac = np.column_stack([
        (residual(U + eps * e, x1, T1, P1) - residual(U - eps * e, x1, T1, P1)) / (2 * eps)
        for e in eye
    ])  # fmt: skip
    want = np.linalg.solve(jac, rhs)
    return float(np.linalg.norm(solver.Udot - want) / np.linalg.norm(want))


def test_block_jacobi_solves_the_zmp_constrained_newton_system_in_fewer_iterations():
    # the ZMP's equality constraints make F_U a saddle point with multipliers and inputs of
    # different scales: plain GMRES leaves much of U̇'s error after 10 iterations, the
    # stage-block preconditioned one little (measured 0.99 against 0.05)
    plain, blocks = _krylov_error("none", 10), _krylov_error("block-jacobi", 10)
    assert blocks < 0.25 * plain
    assert blocks < 0.2
    # a factorisation kept over updates (refactor_every) preconditions nearly as well: here
    # three updates (6 ms) old
    kept = _krylov_error("block-jacobi", 10, refactor_every=4)
    assert kept < 0.2 and kept < 2 * blocks + 0.01


def test_refactor_every_keeps_the_factorisation_between_updates():
    # the kept factor is the last update's that factored: pc changes at updates 0, 4, 8 only
    _, solver = _biped_line_solver("block-jacobi", 10, refactor_every=4)
    x = np.array([0.0, 0.0, 0.8, 0.1, 0.0, 0.0])
    changed = []
    for k in range(10):
        before = solver._pc.copy()
        solver.update(0.4 + 0.002 * k, x)
        changed.append(not np.array_equal(before, solver._pc))
    assert changed == [k % 4 == 0 for k in range(10)]
    with pytest.raises(SolverError, match="refactor_every"):
        _biped_line_solver("block-jacobi", 10, refactor_every=0)
