"""The multiple-shooting C/GMRES (solvers/mscgmres.py) and sweep (solvers/mssweep.py) on the
seed's vdp example, against the independent references of tests/reference_solutions.py and the
single-shooting C/GMRES's own residual; their 3-link results are in tests/test_three_link.py."""

import numpy as np
import pytest

import reference_solutions as ref
from zmpwalk.errors import SolverError
from zmpwalk.models.seed_examples import vdp
from zmpwalk.ocp import compile_ocp
from zmpwalk.reproductions import VDP_SETTINGS, closed_loop
from zmpwalk.solvers import (
    CGMRES,
    HorizonSchedule,
    MultipleShootingCGMRES,
    MultipleShootingSweep,
    SolverStatus,
)

S = VDP_SETTINGS
FIXED = HorizonSchedule(S["t_max"], "fixed")


@pytest.fixture(scope="module")
def ocp():
    return compile_ocp(vdp())


@pytest.fixture(scope="module", params=["cgmres", "sweep"])
def run(ocp, request):
    # 50 stages of dt: the sampled-data grid the 3-link needs, here on the 2-state system.
    solver = (
        MultipleShootingCGMRES(ocp, FIXED, n_div=50, dt=S["dt"], gmres_iterations=5)
        if request.param == "cgmres"
        else MultipleShootingSweep(ocp, FIXED, n_div=50, dt=S["dt"])
    )
    return solver, closed_loop(ocp, solver, S["x0"], dt=S["dt"], t_final=S["t_final"])


def test_first_input_matches_the_continuous_finite_horizon_optimum(run):
    _, r = run
    instants = [k for k in range(len(r.t)) if r.t[k] >= 0.5][::37][:12]
    assert len(instants) >= 10
    for k in instants:
        expected = ref.vdp_finite_horizon_first_input(r.x[k], S["t_max"])
        # The bound for every RHC method: 0.08 covers the Euler discretisation.
        assert abs(r.u[k, 0] - expected) <= 0.08, r.t[k]


def test_residuals_stay_small_and_the_shooting_gaps_close(run):
    solver, r = run
    assert r.diverged_at is None
    assert np.all(np.isfinite(r.opt_error))
    assert r.opt_error[r.t >= 0.5].max() < 1e-2  # the bound on the residual
    # The gaps X_{i+1} − Φ(X_i, U_i) and Λ_i − Ψ(...) decay with ζ: far below a state of ~1.
    assert solver.state_residual < 1e-4 and solver.costate_residual < 1e-4
    assert solver.status == SolverStatus.OK


def test_optimality_residual_is_the_single_shooting_one(ocp):
    """At the initialisation (X, Λ consistent) F must equal C/GMRES's F for the same inputs:
    the same sub-stepped stages and discrete adjoint, written twice."""
    x0 = np.array(S["x0"])
    ms = MultipleShootingCGMRES(ocp, FIXED, n_div=20, dt=0.025, substeps=3, init_iterations=0)
    ms.initialise(0.0, x0)  # no Gauss–Newton step: U = 0, X and Λ its rollout and adjoint
    P = np.tile(ocp.default_params, (21, 1))
    ss = CGMRES(ocp, FIXED, n_div=20, dt=0.025, substeps=3)
    out = np.zeros(20)
    ss._residual(ms.U.reshape(-1).copy(), x0, 0.5, P, 20, ss._X, ss._L, ss._dx, out)
    Rx, Rl, Fu = np.zeros((20, 2)), np.zeros((21, 2)), np.zeros((20, 1))
    X = ms.X.copy()
    X[0] = x0
    ms._residuals(ms.U, X, ms.Lmd, P, 20, 0.5 / 60, Rx, Rl, Fu)
    assert np.abs(out).max() > 1e-3  # a meaningful comparison
    np.testing.assert_allclose(Fu[:, 0], out, rtol=1e-12, atol=1e-12)
    assert np.abs(Rx).max() < 1e-12 and np.abs(Rl).max() < 1e-12


@pytest.mark.parametrize("cls", [MultipleShootingCGMRES, MultipleShootingSweep])
def test_only_a_fixed_horizon_is_accepted(ocp, cls):
    with pytest.raises(SolverError, match="fixed horizon"):
        cls(ocp, HorizonSchedule(0.5, "linear"), n_div=10, dt=0.05)


@pytest.mark.parametrize("cls", [MultipleShootingCGMRES, MultipleShootingSweep])
def test_non_finite_state_is_reported_as_diverged_not_raised(ocp, cls):
    solver = cls(ocp, FIXED, n_div=10, dt=0.05)
    solver.update(0.0, [0.0, 2.0])
    assert solver.status == SolverStatus.OK
    solver.update(0.05, [np.nan, 2.0])
    assert solver.status == SolverStatus.DIVERGED


def test_sweep_and_cgmres_follow_the_same_solution(ocp):
    """Two different continuations (Riccati elimination vs FD-GMRES) of the same discretised
    problem from the same initialisation: their closed loops must coincide."""
    kw = {"n_div": 50, "dt": S["dt"]}
    a = closed_loop(ocp, MultipleShootingCGMRES(ocp, FIXED, **kw), S["x0"], dt=S["dt"], t_final=2.0)
    b = closed_loop(ocp, MultipleShootingSweep(ocp, FIXED, **kw), S["x0"], dt=S["dt"], t_final=2.0)
    # Measured 2e-9: both sit on the same stationary point to within their own residuals.
    assert np.abs(a.u - b.u).max() <= 1e-6


@pytest.mark.parametrize(
    ("cls", "label", "counts"),
    [
        (MultipleShootingCGMRES, "multiple-shooting C/GMRES", "n_div, gmres_iterations and "),
        (MultipleShootingSweep, "the multiple-shooting sweep", "n_div and "),
    ],
)
def test_refusals_name_the_method_and_its_counts(ocp, cls, label, counts):
    first_order = compile_ocp(vdp(), second_order=False)
    with pytest.raises(SolverError) as exc:
        cls(first_order, FIXED, n_div=10, dt=0.05)
    assert str(exc.value) == (
        f"vdp: {label} needs an unconstrained problem with second-order kernels"
    )
    with pytest.raises(SolverError) as exc:
        cls(ocp, HorizonSchedule(0.5, "exponential"), n_div=10, dt=0.05)
    assert str(exc.value) == f"{label} takes a fixed horizon only"
    for bad in ({"n_div": 0}, {"substeps": 0}):
        with pytest.raises(SolverError) as exc:
            cls(ocp, FIXED, **{"n_div": 10, "dt": 0.05, **bad})
        assert str(exc.value) == counts + "substeps must be ≥ 1"
    with pytest.raises(SolverError) as exc:
        cls(ocp, FIXED, n_div=10, dt=0.0)
    assert str(exc.value) == "dt must be positive, got 0.0"


def test_both_methods_share_one_kernel_module_per_substep_count(ocp):
    a = MultipleShootingCGMRES(ocp, FIXED, n_div=10, dt=0.05, substeps=2)
    b = MultipleShootingSweep(ocp, FIXED, n_div=10, dt=0.05, substeps=2)
    c = MultipleShootingSweep(ocp, FIXED, n_div=10, dt=0.05, substeps=3)
    assert a._gauss_newton is b._gauss_newton
    assert c._gauss_newton is not b._gauss_newton


@pytest.mark.parametrize("cls", [MultipleShootingCGMRES, MultipleShootingSweep])
def test_reset_makes_the_next_update_initialise_again(ocp, cls):
    solver = cls(ocp, FIXED, n_div=10, dt=0.05)
    x0 = np.array(S["x0"])
    u_first = solver.update(0.0, x0)
    solver.update(0.05, x0)
    solver.reset()
    assert solver.status == SolverStatus.NOT_STARTED
    solver.U[:] = 0.0  # the same start as the first initialisation
    # Gauss–Newton from the same U at the same (t, x): the first update again, to the bit.
    np.testing.assert_array_equal(solver.update(0.0, x0), u_first)
    assert solver.status == SolverStatus.OK
