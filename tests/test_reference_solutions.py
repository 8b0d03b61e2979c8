"""Self-checks of tests/reference_solutions.py: every reference value is reproduced by a
second, independent method (direct collocation vs. indirect shooting vs. solve_bvp for the
vdp problem; MuJoCo vs. a hand-derived Lagrangian for the 3-link arm)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import scipy.integrate

import reference_solutions as ref

# Finite-horizon cases: (state, horizon).
CASES = [((1.0, 0.5), 0.5), ((0.3, -0.2), 0.3), ((1.0, 0.5), 0.3), ((0.3, -0.2), 0.5)]


@pytest.fixture(scope="module")
def full():
    return ref.vdp_full_horizon_optimum()


@pytest.fixture(scope="module")
def full_bvp():
    return ref.vdp_bvp_solution(ref.VDP_X0, 5.0, tol=1e-10)


# --- Problem 1(a) ------------------------------------------------------------------------


def test_full_horizon_direct_vs_bvp(full, full_bvp):
    assert full["kkt_norm"] < 1e-9
    assert full["t"].shape == (5001,) and full["x"].shape == (5001, 2)
    assert full["u"].shape == (5001,)
    assert np.allclose(full["x"][0], ref.VDP_X0)
    # Direct (trapezoidal collocation, 1 ms) vs. indirect (solve_bvp, 4th order).
    assert full["cost"] == pytest.approx(full_bvp["cost"], rel=1e-6)
    assert full["cost_richardson"] == pytest.approx(full_bvp["cost"], rel=1e-8)
    assert full_bvp["cost"] == pytest.approx(7.46843205, abs=1e-8)
    y = full_bvp["sol"].sol(full["t"])
    assert np.max(np.abs(full["x"] - y[0:2].T)) < 1e-5
    assert np.max(np.abs(full["u"] - (-0.5 * y[2]))) < 1e-5


def test_full_horizon_third_method_shooting(full_bvp):
    # Indirect shooting (DOP853) over the full 5 s agrees with solve_bvp.
    assert ref.vdp_finite_horizon_cost(ref.VDP_X0, 5.0) == pytest.approx(full_bvp["cost"], rel=1e-9)
    assert ref.vdp_finite_horizon_first_input(ref.VDP_X0, 5.0) == pytest.approx(
        full_bvp["first_input"], abs=1e-7
    )


def test_full_horizon_is_a_minimum(full):
    """Simulating the optimal u (fine RK4, linear interpolation) reproduces the cost, and
    perturbing u only increases it (a minimum, not just a stationary point)."""
    t, u = full["t"], full["u"]

    def cost_of(uu):
        ui = lambda s: np.interp(s, t, uu)  # noqa: E731
        sol = scipy.integrate.solve_ivp(
            lambda s, y: np.r_[ref.vdp_f(y[:2], ui(s)), y[0] ** 2 + y[1] ** 2 + ui(s) ** 2],
            (0.0, 5.0),
            [*ref.VDP_X0, 0.0],
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        xT = sol.y[:2, -1]
        return sol.y[2, -1] + 2.0 * xT @ xT

    j0 = cost_of(u)
    assert j0 == pytest.approx(full["cost_richardson"], rel=1e-6)
    for bump in (np.sin(np.pi * t / 5.0), np.exp(-((t - 1.0) ** 2) / 0.1)):
        for eps in (0.05, -0.05):
            assert cost_of(u + eps * bump) > j0


# --- Problem 1(b) ------------------------------------------------------------------------


@pytest.mark.parametrize(("x", "horizon"), CASES)
def test_finite_horizon_shooting_vs_bvp_vs_collocation(x, horizon):
    u_shoot = ref.vdp_finite_horizon_first_input(x, horizon)
    c_shoot = ref.vdp_finite_horizon_cost(x, horizon)
    bvp = ref.vdp_bvp_solution(x, horizon, tol=1e-10)
    col = ref.vdp_collocation(x0=x, t_final=horizon, n=2000)
    assert u_shoot == pytest.approx(bvp["first_input"], abs=1e-9)
    assert c_shoot == pytest.approx(bvp["cost"], rel=1e-9)
    assert u_shoot == pytest.approx(col["u"][0], abs=1e-6)
    assert c_shoot == pytest.approx(col["cost"], rel=1e-6)


def test_finite_horizon_solution_consistency():
    x, horizon = (1.0, 0.5), 0.5
    t, xs, u, lam = ref.vdp_finite_horizon_solution(x, horizon, n=100)
    assert t.shape == (101,) and xs.shape == (101, 2) and u.shape == (101,)
    assert lam.shape == (101, 2)
    assert np.allclose(xs[0], x)
    assert np.allclose(u, -0.5 * lam[:, 0])
    assert np.allclose(lam[-1], 4.0 * xs[-1], atol=1e-9)  # transversality
    assert u[0] == pytest.approx(ref.vdp_finite_horizon_first_input(x, horizon), abs=1e-12)
    # Known values (shooting = solve_bvp to 1e-12).
    assert ref.vdp_finite_horizon_first_input((1.0, 0.5), 0.5) == pytest.approx(
        -1.1255177039, abs=1e-9
    )
    assert ref.vdp_finite_horizon_first_input((0.3, -0.2), 0.3) == pytest.approx(
        -0.6144742453, abs=1e-9
    )


# --- Problem 1(c) ------------------------------------------------------------------------


def test_closed_loop_cost_helper(full, full_bvp):
    t, x, u = full["t"], full["x"], full["u"]
    # Samples of the optimum: trapezoid cost equals the (discrete) optimal cost.
    assert ref.closed_loop_cost(t, x, full["u_discrete"]) == pytest.approx(full["cost"], rel=1e-12)
    assert ref.closed_loop_cost(t, x, u) == pytest.approx(full_bvp["cost"], rel=1e-5)
    # Zero-order-hold inputs (K-1 of them): rectangle rule for u^2.
    tt = np.array([0.0, 1.0, 3.0])
    xx = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    uu = np.array([2.0, -1.0])
    expected = 0.5 * 1 * (1 + 1) + 0.5 * 2 * (1 + 2) + (4 * 1 + 1 * 2) + 2.0 * 2
    assert ref.closed_loop_cost(tt, xx, uu) == pytest.approx(expected)
    with pytest.raises(ValueError):
        ref.closed_loop_cost(tt, xx, np.zeros(5))


# --- Problem 2 ---------------------------------------------------------------------------


def test_three_link_model_parameters():
    m = ref.three_link_model()
    assert (m.nq, m.nv, m.nu) == (3, 3, 3)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.opt.timestep == pytest.approx(1e-4)
    assert np.allclose(m.opt.gravity, [0, 0, -9.81])
    assert np.allclose(m.body_mass[1:], 0.5)
    assert np.allclose(m.body_inertia[1:, 1], 0.5 * 0.09 / 12)
    assert np.allclose(m.body_ipos[1:], [0, 0, 0.2])
    assert np.allclose(m.dof_damping, 0) and np.allclose(m.dof_armature, 0)
    assert not m.actuator_ctrllimited.any() and np.allclose(m.actuator_gear[:, 0], 1)
    # Joint geometry: theta1 = 0.3 tilts link 1 towards +x: tip at l (sin, 0, cos).
    d = mujoco.MjData(m)
    d.qpos[:] = [0.3, 0.4, -0.2]
    mujoco.mj_kinematics(m, d)
    assert np.allclose(d.xpos[2], 0.3 * np.array([np.sin(0.3), 0, np.cos(0.3)]))
    assert np.allclose(d.xpos[3], d.xpos[2] + 0.3 * np.array([np.sin(0.7), 0, np.cos(0.7)]))


def test_three_link_mujoco_vs_hand_lagrangian():
    rng = np.random.default_rng(1)
    for _ in range(8):
        x = rng.uniform(-np.pi, np.pi, 6)
        x[3:] *= 2.0
        u = rng.uniform(-3.0, 3.0, 3)
        xdot = ref.three_link_dynamics(x, u)
        assert np.allclose(xdot[:3], x[3:])
        assert np.max(np.abs(xdot[3:] - ref.three_link_lagrangian_qacc(x, u))) < 1e-9


def test_three_link_falls_and_upright_is_equilibrium():
    # theta1 = -1.57: link 1 horizontal pointing -x. Gravity -m g z at the CoMs (x < 0)
    # gives torque about +y of r_z F_x - r_x F_z = -(|r_x|) m g < 0: theta1 accelerates
    # further negative (the arm falls down towards theta1 = -pi).
    xdot = ref.three_link_dynamics([-1.57, 0, 0, 0, 0, 0], [0, 0, 0])
    assert xdot[3] < 0.0
    assert np.allclose(xdot[3:], ref.three_link_lagrangian_qacc([-1.57, 0, 0, 0, 0, 0], [0, 0, 0]))
    # Upright: zero gravity torque, zero acceleration.
    m = ref.three_link_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.allclose(d.qfrc_bias, 0.0, atol=1e-12)
    assert np.allclose(ref.three_link_dynamics(np.zeros(6), np.zeros(3)), 0.0, atol=1e-12)


def test_three_link_replay_vs_lagrangian_integration():
    rng = np.random.default_rng(2)
    K, dt = 6, 0.01
    X = rng.uniform(-1.0, 1.0, (K, 6))
    U = rng.uniform(-1.0, 1.0, (K - 1, 3))
    pred = ref.three_link_replay(X, U, dt)
    assert pred.shape == (K - 1, 6)
    for k in range(K - 1):
        sol = scipy.integrate.solve_ivp(
            lambda _t, y, k=k: np.r_[y[3:], ref.three_link_lagrangian_qacc(y, U[k])],
            (0.0, dt),
            X[k],
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        assert np.max(np.abs(sol.y[:, -1] - pred[k])) < 1e-9
    # (K, 3) inputs: the last row is ignored.
    pred2 = ref.three_link_replay(X, np.vstack([U, [9.0, 9.0, 9.0]]), dt)
    assert np.array_equal(pred, pred2)
