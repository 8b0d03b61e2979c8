"""Swing legs appended to the sagittal CoG model, with the slack-variable clearance (seed §4).

State and input order (seed eq. 4.11, Table 3; docs/method.md §7) for one leg::

    x = [x, z, θ1, θ2, ẋ, ż, θ̇1, θ̇2, d, ḋ],   u = [u_x, u_z, u_zmp, u_θ1, u_θ2, u_slack]

and for several legs [x, z, θ…, ẋ, ż, θ̇…, (d, ḋ)…] and [u_x, u_z, u_zmp, u_θ…, u_slack…].
θ1 is measured from the horizontal (negative below it), θ2 relative to link 1. The hip of leg
k sits at the CoG plus a fixed offset (o_x, o_z) and receives the CoG acceleration
(u_x, u_z − g): the first step of Newton–Euler (seed §4.1).

**Clearance** (seed eq. 4.5, with "height" the CoG state z): the foot height

    h = z + o_z + l1 sin θ1 + l2 sin(θ1 + θ2) ≥ 0   becomes   S = h − d² = 0,

with the slack d a state, ḋ its rate and d̈ = u_slack (eq. 4.9-4.10). S is differentiated twice
along f until u_slack appears (eq. 4.7-4.8, with the term −2 d u_slack the seed omits,
docs/method.md §7); the equality constraint is

    C_S = S̈ + k1 Ṡ + k0 S = 0,   S̈ = z̈ + ḧ_leg − 2 ḋ² − 2 d u_slack,

with k0 = k1 = 0 (stage parameters) the seed's form: S = Ṡ = 0 then hold only through the
initial values (d0 = √h0, ḋ0 = ḣ0/(2 d0)). Positive k0, k1 (Baumgarte) pull a drifted S back.

**Joint inputs.** Linear case: u_θ = Θ̈ (joint accelerations). Nonlinear case (eq. 4.14-4.15):
u_θ are joint torques and Θ̈ = M(Θ)⁻¹(u_θ − V(Θ, Θ̇) − G(Θ) − A(Θ) a_hip) for links with point
masses at their ends (Fig. 13: l_c = l). With link-end positions p_j(Θ) relative to the hip and
J_j = ∂p_j/∂Θ: M = Σ m_j J_jᵀ J_j, V the Christoffel terms of M, G = Σ m_j J_jᵀ (0, g) and
A a_hip = Σ m_j J_jᵀ (u_x, u_z − g) (the hip's inertial force); so G + A a_hip = Σ m_j J_jᵀ
(u_x, u_z). The legs' masses do not enter the CoG equations (the seed's approximation).

**Cost** (seed eq. 4.4): J = (x(T) − x_f)ᵀ S_f (x(T) − x_f) + ½ ∫ (x − x_f)ᵀ Q (x − x_f) +
(u − u_f)ᵀ R (u − u_f) dτ with diagonal weights and u_f(u_z) = g. Parameter layout
(``params_layout``): x_f (nx), u_f (nu), Q (nx), R (nu), S_f (nx), then k0, k1 per leg.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from zmpwalk.models.point_mass import GRAVITY, zmp_constraint
from zmpwalk.ocp import OcpDefinition

__all__ = [
    "TABLE_3",
    "SwingLeg",
    "consistent_slack",
    "foot_heights",
    "params_layout",
    "swing_leg_model",
]


@dataclass(frozen=True)
class SwingLeg:
    """One 2-link swing leg (Fig. 13 defaults) [m, kg].

    Attributes:
        name: Label used in state and input names.
        hip_offset: (o_x, o_z) of the hip from the CoG [m].
        lengths: (l1, l2); masses: (m1, m2), point masses at the link ends (l_c = l).
    """

    name: str = "leg"
    hip_offset: tuple[float, float] = (0.0, 0.0)
    lengths: tuple[float, float] = (0.5, 0.5)
    masses: tuple[float, float] = (0.5, 0.5)


def _leg_dynamics(leg: SwingLeg, th, thd, u_theta, ux, uz):
    """Θ̈ of the nonlinear leg (module docstring), (2,) sympy expressions."""
    l1, l2 = leg.lengths
    m = leg.masses
    p1 = sp.Matrix([l1 * sp.cos(th[0]), l1 * sp.sin(th[0])])
    p2 = p1 + sp.Matrix([l2 * sp.cos(th[0] + th[1]), l2 * sp.sin(th[0] + th[1])])
    q = sp.Matrix(th)
    jac = [p1.jacobian(q), p2.jacobian(q)]
    mass = sp.simplify(sum((m[j] * jac[j].T * jac[j] for j in range(2)), sp.zeros(2, 2)))
    coriolis = sp.Matrix(
        [
            sum(
                (sp.diff(mass[i, j], th[k]) - sp.Rational(1, 2) * sp.diff(mass[j, k], th[i]))
                * thd[j]
                * thd[k]
                for j in range(2)
                for k in range(2)
            )
            for i in range(2)
        ]
    )
    # G + A a_hip: gravity (0, g) plus the hip's acceleration (u_x, u_z − g).
    support = sum((m[j] * jac[j].T * sp.Matrix([ux, uz]) for j in range(2)), sp.zeros(2, 1))
    return mass.inv(method="ADJ") * (sp.Matrix(u_theta) - coriolis - support)


def params_layout(legs: Sequence[SwingLeg] = (SwingLeg(),)) -> dict[str, slice]:
    """Slices of the parameter vector: ``xf``, ``uf``, ``q``, ``r``, ``sf``, ``baumgarte``."""
    nl = len(legs)
    nx, nu = 4 + 6 * nl, 3 + 3 * nl
    edges = np.cumsum([0, nx, nu, nx, nu, nx, 2 * nl])
    keys = ("xf", "uf", "q", "r", "sf", "baumgarte")
    return {k: slice(int(a), int(b)) for k, a, b in zip(keys, edges[:-1], edges[1:], strict=True)}


def swing_leg_model(
    legs: Sequence[SwingLeg] = (SwingLeg(),), *, nonlinear: bool = True
) -> OcpDefinition:
    """The CoG model of seed eq. 4.2 with swing legs and slack variables appended (module doc).

    Args:
        legs: The legs to append (one: the seed's Table 3 model; a diagonal pair: a trot).
        nonlinear: Joint torques as inputs (eq. 4.15); False: joint accelerations.
    """
    nl = len(legs)
    x, z, dx, dz = sp.symbols("x z dx dz")
    th = [sp.symbols(f"th1_{k} th2_{k}") for k in range(nl)]
    thd = [sp.symbols(f"dth1_{k} dth2_{k}") for k in range(nl)]
    dd = [sp.symbols(f"d_{k} dd_{k}") for k in range(nl)]
    ux, uz, uzmp = sp.symbols("u_x u_z u_zmp")
    uth = [sp.symbols(f"u_th1_{k} u_th2_{k}") for k in range(nl)]
    usl = [sp.Symbol(f"u_slack_{k}") for k in range(nl)]
    states = (x, z, *[s for t in th for s in t], dx, dz, *[s for t in thd for s in t])
    states = (*states, *[s for pair in dd for s in pair])
    inputs = (ux, uz, uzmp, *[s for t in uth for s in t], *usl)
    nx, nu = len(states), len(inputs)
    layout = params_layout(legs)
    p = sp.symbols(f"p0:{layout['baumgarte'].stop}")
    xf, uf = p[layout["xf"]], p[layout["uf"]]
    qw, rw, sf = p[layout["q"]], p[layout["r"]], p[layout["sf"]]
    kb = p[layout["baumgarte"]]

    accel = []
    for k, leg in enumerate(legs):
        if nonlinear:
            accel.append(tuple(_leg_dynamics(leg, th[k], thd[k], uth[k], ux, uz)))
        else:
            accel.append(tuple(uth[k]))
    rates = {x: dx, z: dz, dx: ux, dz: uz - GRAVITY}
    for k in range(nl):
        rates |= {th[k][0]: thd[k][0], th[k][1]: thd[k][1]}
        rates |= {thd[k][0]: accel[k][0], thd[k][1]: accel[k][1]}
        rates |= {dd[k][0]: dd[k][1], dd[k][1]: usl[k]}
    f = tuple(rates[s] for s in states)

    def time_derivative(expr):
        return sum(sp.diff(expr, s) * rates[s] for s in states if expr.has(s))

    constraints = [zmp_constraint(x, z, ux, uz, uzmp)]
    for k, leg in enumerate(legs):
        l1, l2 = leg.lengths
        height = z + leg.hip_offset[1] + l1 * sp.sin(th[k][0]) + l2 * sp.sin(th[k][0] + th[k][1])
        s = height - dd[k][0] ** 2  # eq. 4.5
        s_dot = time_derivative(s)  # eq. 4.7
        s_ddot = time_derivative(s_dot)  # eq. 4.8 with −2 d u_slack
        constraints.append(s_ddot + kb[2 * k + 1] * s_dot + kb[2 * k] * s)

    err_x = [states[i] - xf[i] for i in range(nx)]
    err_u = [inputs[i] - uf[i] for i in range(nu)]
    default = _default_params(legs, nonlinear)
    suffix = "nl" if nonlinear else "lin"
    labels = [leg.name for leg in legs] if nl > 1 else [""]

    def tag(base: str, k: int) -> str:
        return f"{base}_{labels[k]}" if labels[k] else base

    state_names = ("x", "z", *[tag(n, k) for k in range(nl) for n in ("theta1", "theta2")])
    state_names += ("dx", "dz", *[tag(n, k) for k in range(nl) for n in ("dtheta1", "dtheta2")])
    state_names += tuple(tag(n, k) for k in range(nl) for n in ("d", "dd"))
    input_names = (
        "u_x",
        "u_z",
        "u_zmp",
        *[tag(n, k) for k in range(nl) for n in ("u_theta1", "u_theta2")],
    )
    input_names += tuple(tag("u_slack", k) for k in range(nl))
    return OcpDefinition(
        name=f"swing_leg_{nl}_{suffix}",
        x=states,
        u=inputs,
        p=p,
        f=f,
        stage_cost=sp.Rational(1, 2)
        * (
            sum(qw[i] * err_x[i] ** 2 for i in range(nx))
            + sum(rw[i] * err_u[i] ** 2 for i in range(nu))
        ),
        terminal_cost=sum(sf[i] * err_x[i] ** 2 for i in range(nx)),
        constraints=tuple(constraints),
        default_params=default,
        state_names=state_names,
        input_names=input_names,
    )


# Table 3 as printed, with docs/method.md §7's reading: 10 states (the joint rates are the omitted
# entries of x0, x_f), Q padded with 1.0, d0 = √h0 (0.36² misses h0 = 0.1311 by 1.7 mm).
TABLE_3 = {
    "sf": (10.0, 200.0, 20.0, 10.0, 1e-4, 1e-4, 1e-4, 1e-4, 1.0, 1.0),
    "q": (1.0, 4.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
    "r": (1.0, 1.0, 1.0, 1.0, 10.0, 1.0),
    "x0": (0.0, 1.0, -1.7, -0.6, 0.27, 0.0, 0.0, 0.0, 0.36, 0.0),
    "xf": (0.2, 1.0, -1.2, -1.0, 0.27, 0.0, 0.0, 0.0, 0.0, 0.0),
    "uf": (0.0, 9.8, 0.0, 0.0, 0.1, 0.0),
    "t_f": 0.1,
    "dt": 0.002,
    "n_div": 5,
    "zeta": 450.0,
    "height": 1.0,
    "t_final": 1.0,
}


def _default_params(legs: Sequence[SwingLeg], nonlinear: bool) -> tuple[float, ...]:
    """Table 3 for one leg, its per-leg blocks repeated for several; Baumgarte gains 0."""
    nl = len(legs)
    t3 = TABLE_3

    def expand_x(v):
        return (*v[0:2], *v[2:4] * nl, *v[4:6], *v[6:8] * nl, *v[8:10] * nl)

    def expand_u(v):
        return (*v[0:3], *v[3:5] * nl, *v[5:6] * nl)

    return (
        *expand_x(t3["xf"]),
        *expand_u(t3["uf"]),
        *expand_x(t3["q"]),
        *expand_u(t3["r"]),
        *expand_x(t3["sf"]),
        *(0.0,) * (2 * nl),
    )


def foot_heights(x: np.ndarray, legs: Sequence[SwingLeg] = (SwingLeg(),)) -> np.ndarray:
    """Foot height z + o_z + l1 sin θ1 + l2 sin(θ1+θ2) of every leg [m], (K, n_legs)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    nl = len(legs)
    out = np.empty((x.shape[0], nl))
    for k, leg in enumerate(legs):
        t1, t2 = x[:, 2 + 2 * k], x[:, 3 + 2 * k]
        l1, l2 = leg.lengths
        out[:, k] = x[:, 1] + leg.hip_offset[1] + l1 * np.sin(t1) + l2 * np.sin(t1 + t2)
    return out


def consistent_slack(x, legs: Sequence[SwingLeg] = (SwingLeg(),)) -> np.ndarray:
    """x with every (d, ḋ) set so that S = 0 and Ṡ = 0: d = √h, ḋ = ḣ / (2 d)."""
    x = np.array(x, dtype=float)
    nl = len(legs)
    base_v = 4 + 2 * nl
    for k, leg in enumerate(legs):
        l1, l2 = leg.lengths
        t1, t2 = x[2 + 2 * k], x[3 + 2 * k]
        w1, w2 = x[base_v + 2 * k], x[base_v + 2 * k + 1]
        h = foot_heights(x, legs)[0, k]
        hdot = x[3 + 2 * nl] + l1 * math.cos(t1) * w1 + l2 * math.cos(t1 + t2) * (w1 + w2)
        d = math.sqrt(max(h, 0.0))
        x[4 + 4 * nl + 2 * k] = d
        x[4 + 4 * nl + 2 * k + 1] = hdot / (2 * d) if d > 0 else 0.0
    return x
