"""Legged models: generated derivatives vs finite differences, ZMP and slack physics."""

import numpy as np
import pytest

from zmpwalk.models.appended import appended_model
from zmpwalk.models.elimination import eliminate_inputs
from zmpwalk.models.point_mass import (
    GRAVITY,
    LINE_PARAMS,
    point_mass_3d,
    point_mass_3d_line,
    point_mass_sagittal,
)
from zmpwalk.models.swing_leg import (
    TABLE_3,
    SwingLeg,
    consistent_slack,
    foot_heights,
    swing_leg_model,
)
from zmpwalk.ocp import compile_ocp
from zmpwalk.reproductions import rk4_hold

# Central differences with step 1e-6: truncation O(1e-12 f''') and rounding O(1e-10) relative;
# 1e-6 of the derivative's scale separates a correct derivative from a wrong one.
FD_STEP = 1e-6
FD_TOL = 1e-6

TROT = (SwingLeg("front", hip_offset=(0.3, 0.0)), SwingLeg("hind", hip_offset=(-0.3, 0.0)))
BUILDERS = {
    "sagittal": point_mass_sagittal,
    "spatial": point_mass_3d,
    "spatial_line": point_mass_3d_line,
    "leg_linear": lambda: swing_leg_model(nonlinear=False),
    "leg_nonlinear": lambda: swing_leg_model(nonlinear=True),
    "trot_nonlinear": lambda: swing_leg_model(TROT, nonlinear=True),
    "appended": lambda: appended_model(SwingLeg(lengths=(0.45, 0.5), masses=(2.0, 2.25))),
    "leg_reduced": lambda: (
        eliminate_inputs(
            swing_leg_model(nonlinear=True), ["u_zmp", "u_slack"], offsets={"u_z": GRAVITY}
        ).reduced
    ),
}


@pytest.fixture(scope="module", params=sorted(BUILDERS))
def problem(request):
    return compile_ocp(BUILDERS[request.param]())


def _num_jac(fun, z, h=FD_STEP):
    return np.array([(fun(z + h * e) - fun(z - h * e)) / (2 * h) for e in np.eye(len(z))]).T


def _close(a, b):
    scale = max(1.0, np.abs(b).max(initial=0.0))
    np.testing.assert_allclose(a, b, atol=FD_TOL * scale, rtol=0)


def _point(ocp, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=ocp.nx) * 0.5
    x[1] = 1.0 + 0.1 * rng.normal()  # a CoG height near the robot's (z appears in divisions)
    u = rng.normal(size=ocp.nu)
    names = ocp.definition.input_names
    if "u_z" in names:  # u_z ≈ g keeps the reduced model's u_zmp = x − z u_x / u_z regular
        u[names.index("u_z")] = (0.0 if "reduced" in ocp.name else GRAVITY) + rng.normal()
    for i, n in enumerate(names):  # ZMPs near the sole: the 8th-power support penalty is
        if n.startswith("u_zmp"):  # ~1e7 at 1 m, where FD rounding would dominate
            u[i] = 0.1 * rng.normal()
    if ocp.nx >= 10:  # slack states away from d = 0, where u_slack = …/(2d) is singular
        x[-2 * ((ocp.nx - 4) // 6) :: 2] = 0.3 + 0.05 * rng.random()
    p = ocp.default_params * (1 + 0.1 * rng.random(ocp.np)) + 0.01 * rng.random(ocp.np)
    return x, u, rng.normal(size=ocp.nx), rng.normal(size=ocp.nc), p


def _hamiltonian(ocp, x, u, lmd, rho, p):
    return ocp.stage_cost(x, u, p) + lmd @ ocp.dynamics(x, u, p) + rho @ ocp.constraint(x, u, p)


@pytest.mark.parametrize("seed", [0, 1])
def test_every_kernel_matches_finite_differences(problem, seed):
    ocp = problem
    x, u, lmd, rho, p = _point(ocp, seed)
    _close(ocp.evaluate("fx", x, u, p), _num_jac(lambda z: ocp.dynamics(z, u, p), x))
    _close(ocp.evaluate("fu", x, u, p), _num_jac(lambda z: ocp.dynamics(x, z, p), u))
    h = lambda xx, uu: np.array([_hamiltonian(ocp, xx, uu, lmd, rho, p)])  # noqa: E731
    _close(ocp.evaluate("hx", x, u, lmd, rho, p), _num_jac(lambda z: h(z, u), x)[0])
    _close(ocp.evaluate("hu", x, u, lmd, rho, p), _num_jac(lambda z: h(x, z), u)[0])
    phi = lambda z: np.array([ocp.terminal_cost(z, p)])  # noqa: E731
    _close(ocp.evaluate("phix", x, p), _num_jac(phi, x)[0])
    if ocp.nc:
        _close(ocp.evaluate("cx", x, u, p), _num_jac(lambda z: ocp.constraint(z, u, p), x))
        _close(ocp.evaluate("cu", x, u, p), _num_jac(lambda z: ocp.constraint(x, z, p), u))
    hx = lambda xx, uu: ocp.evaluate("hx", xx, uu, lmd, rho, p)  # noqa: E731
    hu = lambda xx, uu: ocp.evaluate("hu", xx, uu, lmd, rho, p)  # noqa: E731
    _close(ocp.evaluate("hxx", x, u, lmd, rho, p), _num_jac(lambda z: hx(z, u), x))
    _close(ocp.evaluate("hxu", x, u, lmd, rho, p), _num_jac(lambda z: hx(x, z), u))
    _close(ocp.evaluate("huu", x, u, lmd, rho, p), _num_jac(lambda z: hu(x, z), u))
    _close(ocp.evaluate("phixx", x, p), _num_jac(lambda z: ocp.evaluate("phix", z, p), x))


def _zmp_physics(x, z, ddx, ddz):
    return x - z * ddx / (ddz + GRAVITY)


def test_zmp_constraint_vanishes_at_the_physical_zmp():
    rng = np.random.default_rng(5)
    sag, spa = compile_ocp(point_mass_sagittal()), compile_ocp(point_mass_3d())
    for _ in range(20):
        xs = np.array([rng.normal(), 0.8 + 0.4 * rng.random(), *rng.normal(size=2)])
        ux, uz = rng.normal(), GRAVITY + 3 * rng.normal()
        acc = sag.dynamics(xs, [ux, uz, 0.0])[2:]  # ẍ, z̈ from the model itself
        zmp = _zmp_physics(xs[0], xs[1], acc[0], acc[1])
        # Exact algebra in double precision: only rounding remains.
        assert abs(sag.constraint(xs, [ux, uz, zmp])[0]) < 1e-12
        assert abs(sag.constraint(xs, [ux, uz, zmp + 0.01])[0]) > 1e-3  # and only there
        x3 = np.array([*rng.normal(size=2), 0.8 + 0.4 * rng.random(), *rng.normal(size=3)])
        u3 = np.array([rng.normal(), rng.normal(), GRAVITY + rng.normal(), 0.0, 0.0])
        a3 = spa.dynamics(x3, u3)[3:]
        u3[3] = _zmp_physics(x3[0], x3[2], a3[0], a3[2])
        u3[4] = _zmp_physics(x3[1], x3[2], a3[1], a3[2])
        np.testing.assert_allclose(spa.constraint(x3, u3), 0.0, atol=1e-12)


def test_line_model_zmp_is_on_its_line_at_the_physical_zmp():
    """With m = 0 the constraints vanish exactly where the physical ZMP lies on the line."""
    ocp = compile_ocp(point_mass_3d_line())
    idx = {n: i for i, n in enumerate(LINE_PARAMS)}
    rng = np.random.default_rng(11)
    for _ in range(5):
        x = np.r_[rng.normal(size=2) * 0.2, 0.8 + 0.1 * rng.random(), rng.normal(size=3)]
        u_xyz = np.r_[rng.normal(size=2), GRAVITY + rng.normal()]
        zmp = x[:2] - x[2] * u_xyz[:2] / u_xyz[2]  # the point mass's ZMP
        d = rng.normal(size=2)
        d /= np.linalg.norm(d)
        s0 = rng.normal() * 0.1
        p = np.asarray(ocp.default_params, dtype=float).copy()
        p[[idx["line_ax"], idx["line_ay"]]] = zmp - s0 * d
        p[[idx["line_dx"], idx["line_dy"]]] = d
        p[idx["line_m"]] = 0.0
        e = rng.normal()  # off the line's freedom: no effect with m = 0
        np.testing.assert_allclose(ocp.constraint(x, np.r_[u_xyz, s0, e], p), 0.0, atol=1e-12)
        # a ZMP off the line cannot satisfy them, whatever s
        p[idx["line_ax"]] += 0.01 * -d[1]
        p[idx["line_ay"]] += 0.01 * d[0]
        assert np.abs(ocp.constraint(x, np.r_[u_xyz, s0, e], p)).max() > 1e-3


def test_eliminated_inputs_satisfy_the_constraints():
    d = swing_leg_model(nonlinear=True)
    el = eliminate_inputs(d, ["u_zmp", "u_slack"], offsets={"u_z": GRAVITY})
    ocp = compile_ocp(d)
    rng = np.random.default_rng(2)
    x = consistent_slack(TABLE_3["x0"])
    for _ in range(5):
        u = el.full_input(x, rng.normal(size=4))
        np.testing.assert_allclose(ocp.constraint(x, u), 0.0, atol=1e-9)  # rounding only


@pytest.mark.parametrize("nonlinear", [False, True])
def test_slack_constraint_is_the_second_time_derivative_of_s(nonlinear):
    """Along a simulated trajectory, C_S(x, u) equals d²S/dt² by finite differences in time."""
    legs = (SwingLeg(),)
    ocp = compile_ocp(swing_leg_model(legs, nonlinear=nonlinear))
    x = consistent_slack(TABLE_3["x0"])
    rng = np.random.default_rng(1)
    u = np.array([0.3, GRAVITY + 0.5, 0.0, 0.4, -0.3, 0.2]) + 0.1 * rng.normal(size=6)
    h = 1e-4
    xs = [x]
    for _ in range(2):
        xs.append(rk4_hold(ocp, xs[-1], u, h, max_substep=h / 4))
    xm = rk4_hold(ocp, x, u, -h, max_substep=h / 4)  # one step back in time, same input
    s = [foot_heights(v, legs)[0, 0] - v[8] ** 2 for v in (xm, x, xs[1])]
    s_ddot = (s[0] - 2 * s[1] + s[2]) / h**2
    # Central second difference: error O(h² S'''') ~ 1e-6; rounding ~ 1e-16/h² ~ 1e-8.
    assert ocp.constraint(x, u)[1] == pytest.approx(s_ddot, abs=1e-5)
    assert abs(s_ddot) > 0.1  # the check is not vacuous: S̈ is far from zero for this input


def test_nonlinear_leg_hangs_still_under_gravity_without_hip_acceleration():
    """Straight down, zero torque and u = (0, g) (hip at rest): no joint acceleration."""
    ocp = compile_ocp(swing_leg_model(nonlinear=True))
    x = np.zeros(10)
    x[1], x[2], x[8] = 1.0, -np.pi / 2, 0.0
    f = ocp.dynamics(x, [0.0, GRAVITY, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(f[6:8], 0.0, atol=1e-12)
    # Horizontal leg, zero torque: falls with θ̈1 = −g / l per point mass at each end, both rigid.
    x[2] = 0.0
    f = ocp.dynamics(x, [0.0, GRAVITY, 0.0, 0.0, 0.0, 0.0])
    assert f[6] < 0.0
    # Free fall of the hip (u_z = 0): the leg feels no gravity, so no acceleration.
    f = ocp.dynamics(x, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(f[6:8], 0.0, atol=1e-12)
