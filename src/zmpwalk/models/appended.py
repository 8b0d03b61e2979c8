"""The 3D point mass with a swing leg appended: the seed's eq. 4.11 in the walking loop.

State and input order (the 3D point mass of :func:`~zmpwalk.models.point_mass.point_mass_3d`
first, then the leg as in eq. 4.11)::

    x = [x, y, z, θ1, θ2, ẋ, ẏ, ż, θ̇1, θ̇2, d, ḋ]                    (12)
    u = [u_x, u_y, u_z, u_zmp_x, u_zmp_y, u_θ1, u_θ2, u_slack]        (8)

The leg is the seed's planar 2-link leg (θ1 from the horizontal, θ2 relative to link 1) in the
vertical plane of the heading (c, s) (stage parameters). Its hip sits o_z above the CoG (a
stage parameter too: the loop sets it from the measured hip) and
receives the CoG's acceleration, forward c u_x + s u_y and vertical u_z − g (seed §4.1, the
first step of Newton–Euler). The joint inputs are torques and Θ̈ = M(Θ)⁻¹(u_θ − V − G − A a_hip)
(eq. 4.14-4.15) with the links' masses lumped at their ends (from the robot description's
bodies: :func:`zmpwalk.walking.lumped_leg`). As in the seed the leg's mass does not enter the
CoG's equations.

**Constraints**: the two ZMP constraints of the point mass (u_zmp u_z = x u_z − z u_x per axis)
and the clearance of the leg's end point above the floor with its slack (eq. 4.5-4.10),

    S = z + o_z + l1 sin θ1 + l2 sin(θ1 + θ2) − floor − d² = 0,
    C_S = σ (S̈ + k1 Ṡ + k0 S) = 0   (S̈ with the term −2 d u_slack, docs/method.md §7),

z being the CoG's height above the ground and ``floor`` the end point's lowest height (the
sole's depth under the ankle less a margin). So nc = 3. The scale σ (``c_scale``, a stage
parameter; 1/k0 puts C_S in metres, as the ZMP constraints' per unit u_z) changes the
multiplier, not the solution: it balances the constraint's rows of the optimality residual
against the others.

**Cost** (eq. 4.4 without its ½, as the point mass's; diagonal weights): the point mass's of
``point_mass_3d`` (x_f, u_f, Q, R, S_f of its 6 states and 5 inputs, (u_z − g)² included)
plus, for the leg, the end point's position and velocity relative to the hip in the plane,
(f, e_z) = (l1 cos θ1 + l2 cos(θ1+θ2), l1 sin θ1 + l2 sin(θ1+θ2)) and v = J Θ̇, towards the
references (p_f, p_z, v_f, v_z): the swing path less the hip's planned motion (the planner's
business),

    q_end (f − p_f)² + q_end_z (e_z − p_z)² + q_end_vel |v − v_ref|² + q_rate |Θ̇|²
    + q_slack_rate ḋ² + r_torque |u_θ − G(Θ) − A a_hip|² + r_slack u_slack²,

the torque penalised beyond what holds the leg against gravity and the hip's acceleration (so
a still leg costs nothing); the terminal cost has the end point's terms with ``sf_end`` and
``sf_end_vel``. The leg and the CoG are coupled as in the seed: through the hip's
acceleration in the leg's dynamics and the CoG height in the clearance (a cost on the end
point's world position would let a lagging foot pull the CoG off its ZMP plan). Layout:
``APPENDED_PARAMS`` (the point mass's ``SPATIAL_PARAMS`` first).
"""

from __future__ import annotations

import sympy as sp

from zmpwalk.models.point_mass import GRAVITY, SPATIAL_PARAMS, zmp_constraint
from zmpwalk.models.swing_leg import SwingLeg, _leg_dynamics
from zmpwalk.ocp import OcpDefinition

__all__ = ["APPENDED_INPUTS", "APPENDED_PARAMS", "APPENDED_STATES", "appended_model"]

APPENDED_STATES = ("x", "y", "z", "theta1", "theta2", "dx", "dy", "dz", "dtheta1", "dtheta2",
                   "d", "dd")  # fmt: skip
APPENDED_INPUTS = ("u_x", "u_y", "u_z", "u_zmp_x", "u_zmp_y", "u_theta1", "u_theta2",
                   "u_slack")  # fmt: skip
LEG_PARAMS = (
    "heading_c", "heading_s", "hip_z", "floor",
    "end_f", "end_z", "end_vf", "end_vz",
    "q_end", "q_end_z", "q_end_vel", "q_rate", "q_slack_rate", "r_torque", "r_slack",
    "sf_end", "sf_end_vel", "k0", "k1", "c_scale",
)  # fmt: skip
APPENDED_PARAMS = (*SPATIAL_PARAMS, *LEG_PARAMS)


def _quadratic(weights, values, refs):
    return sum(w * (v - r) ** 2 for w, v, r in zip(weights, values, refs, strict=True))


def appended_model(leg: SwingLeg, *, height: float = 1.0) -> OcpDefinition:
    """The 3D point mass with ``leg`` appended (module docstring).

    Args:
        leg: Its link lengths and lumped masses (``hip_offset`` unused: a stage parameter).
        height: Default CoG height target [m].
    """
    cog = sp.symbols("x y z dx dy dz")
    th = sp.symbols("th1 th2")
    thd = sp.symbols("dth1 dth2")
    d, dd = sp.symbols("d dd")
    uc = sp.symbols("u_x u_y u_z u_zmp_x u_zmp_y")
    uth = sp.symbols("u_th1 u_th2")
    usl = sp.Symbol("u_slack")
    p = sp.symbols(" ".join(APPENDED_PARAMS))
    pm = dict(zip(APPENDED_PARAMS, p, strict=True))
    xf, uf, qw, rw, sf = p[0:6], p[6:11], p[11:17], p[17:22], p[22:28]
    c, s = pm["heading_c"], pm["heading_s"]
    ux, uy, uz = uc[0], uc[1], uc[2]
    a_fwd = c * ux + s * uy  # the hip's forward acceleration in the leg's plane
    # the leg's own dynamics with the hip's acceleration (a_fwd, u_z − g): eq. 4.15
    acc = tuple(_leg_dynamics(leg, th, thd, uth, a_fwd, uz))
    l1, l2 = leg.lengths
    m = leg.masses
    # G + A a_hip, the torque that holds the leg still: Σ m_j J_jᵀ (a_fwd, u_z)
    p1 = sp.Matrix([l1 * sp.cos(th[0]), l1 * sp.sin(th[0])])
    p2 = p1 + sp.Matrix([l2 * sp.cos(th[0] + th[1]), l2 * sp.sin(th[0] + th[1])])
    q = sp.Matrix(th)
    jacs = (p1.jacobian(q), p2.jacobian(q))
    hold = sum((m[j] * jacs[j].T * sp.Matrix([a_fwd, uz]) for j in range(2)), sp.zeros(2, 1))

    states = (*cog[:3], *th, *cog[3:], *thd, d, dd)
    inputs = (*uc, *uth, usl)
    rates = dict(zip(cog, (cog[3], cog[4], cog[5], ux, uy, uz - GRAVITY), strict=True))
    rates |= {th[0]: thd[0], th[1]: thd[1], thd[0]: acc[0], thd[1]: acc[1], d: dd, dd: usl}
    f = tuple(rates[v] for v in states)

    def time_derivative(expr):
        return sum(sp.diff(expr, v) * rates[v] for v in states if expr.has(v))

    # the end point relative to the hip (position and velocity in the plane), its height
    rel_vel = jacs[1] * sp.Matrix(thd)
    end_f, end_z = p2[0], p2[1]
    end_vf, end_vz = rel_vel[0], rel_vel[1]
    clearance = cog[2] + pm["hip_z"] + p2[1] - pm["floor"] - d**2  # eq. 4.5
    s_dot = time_derivative(clearance)  # eq. 4.7
    s_ddot = time_derivative(s_dot)  # eq. 4.8 with −2 d u_slack
    constraints = (
        zmp_constraint(cog[0], cog[2], ux, uz, uc[3]),
        zmp_constraint(cog[1], cog[2], uy, uz, uc[4]),
        pm["c_scale"] * (s_ddot + pm["k1"] * s_dot + pm["k0"] * clearance),
    )

    end_cost = pm["q_end"] * (end_f - pm["end_f"]) ** 2 + pm["q_end_z"] * (end_z - pm["end_z"]) ** 2
    end_vel_cost = (end_vf - pm["end_vf"]) ** 2 + (end_vz - pm["end_vz"]) ** 2
    torque = sum((uth[i] - hold[i]) ** 2 for i in range(2))
    stage = (
        _quadratic(qw, cog, xf)
        + _quadratic(rw, uc, uf)
        + end_cost
        + pm["q_end_vel"] * end_vel_cost
        + pm["q_rate"] * (thd[0] ** 2 + thd[1] ** 2)
        + pm["q_slack_rate"] * dd**2
        + pm["r_torque"] * torque
        + pm["r_slack"] * usl**2
    )
    terminal = (
        _quadratic(sf, cog, xf)
        + pm["sf_end"] * ((end_f - pm["end_f"]) ** 2 + (end_z - pm["end_z"]) ** 2)
        + pm["sf_end_vel"] * end_vel_cost
    )
    defaults = dict.fromkeys(APPENDED_PARAMS, 0.0)
    defaults |= {"xf_z": height, "uf_u_z": GRAVITY, "heading_c": 1.0, "support_ax": 0.11,
                 "support_ay": 0.06}  # fmt: skip
    defaults |= {f"q_{v}": 1.0 for v in ("x", "y", "z", "dx", "dy", "dz")}
    defaults |= {f"r_{v}": 1.0 for v in ("u_x", "u_y", "u_z", "u_zmp_x", "u_zmp_y")}
    defaults |= {"q_end": 1.0, "q_end_z": 1.0, "r_torque": 1.0, "r_slack": 1.0, "c_scale": 1.0}
    return OcpDefinition(
        name="appended_3d_nl",
        x=states,
        u=inputs,
        p=p,
        f=f,
        stage_cost=stage,
        terminal_cost=terminal,
        constraints=constraints,
        default_params=tuple(defaults[n] for n in APPENDED_PARAMS),
        state_names=APPENDED_STATES,
        input_names=APPENDED_INPUTS,
    )
