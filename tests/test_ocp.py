"""Generated derivatives against central finite differences, and definition checks."""

import numpy as np
import pytest
import sympy as sp

from zmpwalk.errors import SolverError
from zmpwalk.models.seed_examples import three_link, vdp
from zmpwalk.ocp import OcpDefinition, compile_ocp

# Central differences with step 1e-6 have truncation O(1e-12·f''') and rounding O(1e-16/1e-6):
# 1e-6 relative to the derivative's scale separates a correct derivative from a wrong one.
FD_STEP = 1e-6
FD_TOL = 1e-6


def constrained_toy() -> OcpDefinition:
    """A small problem with a nonlinear equality constraint and parameters, to exercise C, ρ."""
    x1, x2, u1, u2, a, b = sp.symbols("x1 x2 u1 u2 a b")
    return OcpDefinition(
        name="toy",
        x=(x1, x2),
        u=(u1, u2),
        p=(a, b),
        f=(x2 + sp.sin(u1) * x1, -a * x1 + u1 * u2),
        stage_cost=x1**2 + b * x2**2 + u1**2 + u2**2 * x1,
        terminal_cost=a * x1**2 * x2 + x2**2,
        constraints=(u1 * (1 + x2**2) - x1 * u2,),
        default_params=(1.5, 0.7),
    )


def _num_jac(fun, z, h=FD_STEP):
    cols = [(fun(z + h * e) - fun(z - h * e)) / (2 * h) for e in np.eye(len(z))]
    return np.array(cols).T


@pytest.fixture(scope="module", params=["vdp", "three_link", "toy"])
def problem(request):
    return compile_ocp(
        {"vdp": vdp, "three_link": three_link, "toy": constrained_toy}[request.param]()
    )


def _point(ocp, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=ocp.nx) * 0.7
    u = rng.normal(size=ocp.nu)
    lmd = rng.normal(size=ocp.nx)
    rho = rng.normal(size=ocp.nc)
    p = ocp.default_params + 0.1 * rng.normal(size=ocp.np)
    return x, u, lmd, rho, p


def _hamiltonian(ocp, x, u, lmd, rho, p):
    return ocp.stage_cost(x, u, p) + lmd @ ocp.dynamics(x, u, p) + rho @ ocp.constraint(x, u, p)


def _close(a, b):
    scale = max(1.0, np.abs(b).max(initial=0.0))
    np.testing.assert_allclose(a, b, atol=FD_TOL * scale, rtol=0)


@pytest.mark.parametrize("seed", [0, 1])
def test_stage_kernel_stacks_hu_hx_and_c_against_finite_differences(problem, seed):
    # C/GMRES's backward sweep calls it instead of hu, hx and c: H_u and H_x of the
    # Hamiltonian by central differences, C itself
    ocp = problem
    x, u, lmd, rho, p = _point(ocp, seed)
    stage = ocp.evaluate("stage", x, u, lmd, rho, p)
    assert stage.shape == (ocp.nu + ocp.nx + ocp.nc,)
    h = lambda xx, uu: _hamiltonian(ocp, xx, uu, lmd, rho, p)  # noqa: E731
    _close(stage[: ocp.nu], _num_jac(lambda z: np.array([h(x, z)]), u)[0])
    _close(stage[ocp.nu : ocp.nu + ocp.nx], _num_jac(lambda z: np.array([h(z, u)]), x)[0])
    # the same expressions as c's, only their common terms shared: rounding apart
    np.testing.assert_allclose(stage[ocp.nu + ocp.nx :], ocp.constraint(x, u, p), rtol=1e-13,
                               atol=1e-13)  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1])
def test_first_derivatives_match_finite_differences(problem, seed):
    ocp = problem
    x, u, lmd, rho, p = _point(ocp, seed)
    _close(ocp.evaluate("fx", x, u, p), _num_jac(lambda z: ocp.dynamics(z, u, p), x))
    _close(ocp.evaluate("fu", x, u, p), _num_jac(lambda z: ocp.dynamics(x, z, p), u))
    h = lambda xx, uu: _hamiltonian(ocp, xx, uu, lmd, rho, p)  # noqa: E731
    _close(ocp.evaluate("hx", x, u, lmd, rho, p), _num_jac(lambda z: np.array([h(z, u)]), x)[0])
    _close(ocp.evaluate("hu", x, u, lmd, rho, p), _num_jac(lambda z: np.array([h(x, z)]), u)[0])
    phi = lambda z: np.array([ocp.terminal_cost(z, p)])  # noqa: E731
    _close(ocp.evaluate("phix", x, p), _num_jac(phi, x)[0])
    if ocp.nc:
        _close(ocp.evaluate("cx", x, u, p), _num_jac(lambda z: ocp.constraint(z, u, p), x))
        _close(ocp.evaluate("cu", x, u, p), _num_jac(lambda z: ocp.constraint(x, z, p), u))


@pytest.mark.parametrize("seed", [0, 1])
def test_second_derivatives_match_finite_differences(problem, seed):
    ocp = problem
    x, u, lmd, rho, p = _point(ocp, seed)

    def hx(xx, uu):
        return ocp.evaluate("hx", xx, uu, lmd, rho, p)

    def hu(xx, uu):
        return ocp.evaluate("hu", xx, uu, lmd, rho, p)

    _close(ocp.evaluate("hxx", x, u, lmd, rho, p), _num_jac(lambda z: hx(z, u), x))
    _close(ocp.evaluate("hxu", x, u, lmd, rho, p), _num_jac(lambda z: hx(x, z), u))
    _close(ocp.evaluate("huu", x, u, lmd, rho, p), _num_jac(lambda z: hu(x, z), u))
    _close(ocp.evaluate("phixx", x, p), _num_jac(lambda z: ocp.evaluate("phix", z, p), x))


def test_three_link_dynamics_match_an_independent_mujoco_model():
    import reference_solutions as ref

    ocp = compile_ocp(three_link())
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, u = rng.normal(size=6), rng.normal(size=3)
        # Both are exact rigid-body dynamics in double precision: only rounding separates them.
        np.testing.assert_allclose(ocp.dynamics(x, u), ref.three_link_dynamics(x, u), atol=1e-9)


def test_vdp_dynamics_are_eq_2_3():
    ocp = compile_ocp(vdp())
    x, u = np.array([0.3, -1.2]), np.array([0.4])
    expected = [(1 - 0.09 - 1.44) * 0.3 + 1.2 + 0.4, 0.3]
    np.testing.assert_allclose(ocp.dynamics(x, u), expected, rtol=1e-15)
    assert ocp.terminal_cost(x) == pytest.approx(2 * (0.09 + 1.44))


def test_undeclared_symbols_are_refused():
    x, u, k = sp.symbols("x u k")
    with pytest.raises(SolverError, match="free symbols not declared"):
        OcpDefinition(name="bad", x=(x,), u=(u,), p=(), f=(k * x + u,), stage_cost=u**2,
                      terminal_cost=x**2)  # fmt: skip


def test_terminal_cost_on_inputs_is_refused():
    x, u = sp.symbols("x u")
    with pytest.raises(SolverError, match="terminal cost depends on inputs"):
        OcpDefinition(name="bad", x=(x,), u=(u,), p=(), f=(u,), stage_cost=u**2,
                      terminal_cost=x**2 + u)  # fmt: skip


def test_wrong_shapes_are_refused():
    ocp = compile_ocp(vdp())
    with pytest.raises(SolverError, match=r"expected x \(2,\)"):
        ocp.dynamics([1.0, 2.0, 3.0], [0.0])


def test_generated_source_is_cached_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("ZMPWALK_CACHE_DIR", str(tmp_path))
    first = compile_ocp(constrained_toy())
    files = list((tmp_path / "ocp").glob("ocp_toy_*.py"))
    assert len(files) == 1
    second = compile_ocp(constrained_toy())
    assert second.source == first.source == files[0].read_text()
