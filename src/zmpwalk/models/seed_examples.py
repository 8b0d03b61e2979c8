"""The seed's Section 2 examples: the 2-state system (eq. 2.3-2.5) and the vertical 3-link arm.

Both are returned as :class:`~zmpwalk.ocp.OcpDefinition` objects; compile them with
:func:`zmpwalk.ocp.compile_ocp`.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from zmpwalk.ocp import OcpDefinition

GRAVITY = 9.81  # [m/s²], along −z


def vdp() -> OcpDefinition:
    """The seed's eq. 2.3 system with the cost of eq. 2.4/2.5.

    ẋ1 = (1 − x1² − x2²) x1 − x2 + u,  ẋ2 = x1,
    J = 2 (x1(T)² + x2(T)²) + ∫ (x1² + x2² + u²) dτ   (no ½ factors, as printed).
    """
    x1, x2, u = sp.symbols("x1 x2 u")
    return OcpDefinition(
        name="vdp",
        x=(x1, x2),
        u=(u,),
        p=(),
        f=((1 - x1**2 - x2**2) * x1 - x2 + u, x1),
        stage_cost=x1**2 + x2**2 + u**2,
        terminal_cost=2 * (x1**2 + x2**2),
        state_names=("x1", "x2"),
        input_names=("u",),
    )


@dataclass(frozen=True)
class ThreeLinkParameters:
    """Physical parameters of the seed's Table 2 arm [kg, m].

    The seed gives no inertia: each link is taken as a slender rod, I = m l² / 12 about its CoM
    (docs/method.md §7).
    """

    masses: tuple[float, float, float] = (0.5, 0.5, 0.5)
    lengths: tuple[float, float, float] = (0.3, 0.3, 0.3)
    com_distances: tuple[float, float, float] = (0.2, 0.2, 0.2)
    gravity: float = GRAVITY

    @property
    def inertias(self) -> tuple[float, float, float]:
        return tuple(m * ln**2 / 12.0 for m, ln in zip(self.masses, self.lengths, strict=True))


def three_link_dynamics(params: ThreeLinkParameters = ThreeLinkParameters()):
    """Symbolic M(q), V(q, q̇), G(q) of the vertical 3-link arm (seed eq. 2.7).

    θ1 is measured from the upward vertical (positive towards +x), θ2 and θ3 relative to the
    previous link; gravity acts along −z; u_i is the torque of joint i. With absolute link angles
    φ_n = θ1 + … + θn and CoM_k = Σ_n a_kn (sin φ_n, cos φ_n) (a_kn = l_n for n < k, l_ck for
    n = k), the mass matrix is written directly in its compact form

        M_ij = Σ_k m_k Σ_{n ≥ i, n' ≥ j} a_kn a_kn' cos(φ_n − φ_n') + Σ_{k ≥ max(i, j)} I_k,

    V_i = Σ_jk (∂M_ij/∂q_k − ½ ∂M_jk/∂q_i) q̇_j q̇_k (Christoffel form) and G = ∂P/∂q with
    P = g Σ_k m_k Σ_n a_kn cos φ_n, so no simplification pass is needed.

    Returns:
        (q, qd, M, V, G) with q, qd the angle and rate symbols and M q̈ + V + G = u.
    """
    q = sp.symbols("theta1:4")
    qd = sp.symbols("dtheta1:4")
    n_links = 3
    phi = [sum(q[: n + 1]) for n in range(n_links)]

    def lever(k: int, n: int) -> float:
        if n < k:
            return params.lengths[n]
        return params.com_distances[k] if n == k else 0.0

    mass = sp.zeros(n_links, n_links)
    for i in range(n_links):
        for j in range(n_links):
            entry = sp.Integer(0)
            for k in range(max(i, j), n_links):
                entry += params.inertias[k]
                for n in range(i, k + 1):
                    for n2 in range(j, k + 1):
                        rel = sum(q[min(n, n2) + 1 : max(n, n2) + 1])
                        entry += params.masses[k] * lever(k, n) * lever(k, n2) * sp.cos(rel)
            mass[i, j] = entry
    potential = params.gravity * sum(
        params.masses[k] * lever(k, n) * sp.cos(phi[n])
        for k in range(n_links)
        for n in range(k + 1)
    )
    coriolis = sp.Matrix(
        [
            sum(
                (sp.diff(mass[i, j], q[k]) - sp.Rational(1, 2) * sp.diff(mass[j, k], q[i]))
                * qd[j]
                * qd[k]
                for j in range(n_links)
                for k in range(n_links)
            )
            for i in range(n_links)
        ]
    )
    gravity = sp.Matrix([sp.diff(potential, s) for s in q])
    return q, qd, mass, coriolis, gravity


def three_link(params: ThreeLinkParameters = ThreeLinkParameters()) -> OcpDefinition:
    """The seed's 3-link swing-up problem (eq. 2.7-2.8, Table 2).

    J = (x_f − x(T))ᵀ S_f (x_f − x(T)) + ∫ (uᵀ R u + xᵀ Q x) dτ with diagonal weights; x_f, the
    diagonals of S_f, Q and R are stage parameters p = [x_f (6), S_f (6), Q (6), R (3)], so the
    printed and the tuned tables share one compiled model. The defaults are Table 2 as printed.
    """
    q, qd, mass, coriolis, gravity = three_link_dynamics(params)
    u = sp.symbols("u1:4")
    xf = sp.symbols("xf1:7")
    sf = sp.symbols("sf1:7")
    qw = sp.symbols("q1:7")
    rw = sp.symbols("r1:4")
    # q̈ = M⁻¹ (u − V − G): the 3×3 solve done symbolically, so every derivative is exact.
    qdd = mass.inv(method="ADJ") * (sp.Matrix(u) - coriolis - gravity)
    x = (*q, *qd)
    err = [xf[i] - x[i] for i in range(6)]
    return OcpDefinition(
        name="three_link",
        x=x,
        u=u,
        p=(*xf, *sf, *qw, *rw),
        f=(*qd, *qdd),
        stage_cost=sum(rw[i] * u[i] ** 2 for i in range(3))
        + sum(qw[i] * x[i] ** 2 for i in range(6)),
        terminal_cost=sum(sf[i] * err[i] ** 2 for i in range(6)),
        default_params=(0.0,) * 6 + (1.0, 1.0, 1.0, 0.1, 0.1, 0.1) + (1.0,) * 6 + (1.0,) * 3,
        state_names=("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3"),
        input_names=("u1", "u2", "u3"),
    )
