"""The CoG as a point mass with the ZMP as an input (seed §3.2-3.3), sagittal and 3D.

Conventions (docs/method.md §7, section 4 of the seed): u_z is the vertical specific contact force,
so z̈ = u_z − g with g = +9.81, and the ZMP of a point mass at height z above flat ground is

    x_zmp = x − z ẍ / (z̈ + g) = x − z u_x / u_z.

The seed's third input u_zmp is tied to it by the equality constraint (seed eq. 3.32 corrected)

    C = u_zmp · u_z − x · u_z + z · u_x = 0,

and the cost of eq. 3.33 penalises (u − u_f)ᵀ R (u − u_f) with u_f(u_z) = g, i.e. (u_z − g)².

Every reference and weight is a stage parameter, so a footstep plan can move the ZMP target
u_f(u_zmp) and the support box ahead of time along the horizon. Parameter layout of the
sagittal model (``SAGITTAL_PARAMS``)::

    x_f (4), u_f (3), Q (4), R (3), S_f (4), support centre c, half-length a, weight w

The support box enters as a penalty w ((u_zmp − c)/a)⁸: below 4e-3·w for |u_zmp − c| < a/2
and 1·w at the edge, so it leaves the ZMP free inside the sole and pushes back near its edge
(a documented alternative to a slack variable per edge; w = 0 switches it off).
"""

from __future__ import annotations

import sympy as sp

from zmpwalk.ocp import OcpDefinition

GRAVITY = 9.81  # [m/s²], along −z
SUPPORT_POWER = 8  # exponent of the support penalty (even; higher = sharper edge)

__all__ = [
    "GRAVITY",
    "LINE_PARAMS",
    "SAGITTAL_PARAMS",
    "SPATIAL_PARAMS",
    "param_index",
    "point_mass_3d",
    "point_mass_3d_line",
    "point_mass_sagittal",
    "zmp_constraint",
]


def zmp_constraint(position: sp.Expr, height: sp.Expr, u_acc: sp.Expr, u_z: sp.Expr, u_zmp):
    """C = u_zmp u_z − x u_z + z u_x (seed eq. 3.32 with z̈ = u_z − g), zero at the true ZMP."""
    return u_zmp * u_z - position * u_z + height * u_acc


def _names(prefix: str, labels) -> tuple[str, ...]:
    return tuple(f"{prefix}_{n}" for n in labels)


def _cost_layout(states, inputs) -> tuple[str, ...]:
    """The cost's parameters every point-mass model starts with: x_f, u_f, Q, R, S_f."""
    return (*_names("xf", states), *_names("uf", inputs), *_names("q", states),
            *_names("r", inputs), *_names("sf", states))  # fmt: skip


STATES_2D = ("x", "z", "dx", "dz")
INPUTS_2D = ("u_x", "u_z", "u_zmp")
SAGITTAL_PARAMS = (
    *_cost_layout(STATES_2D, INPUTS_2D),
    "support_c",
    "support_a",
    "support_w",
)
STATES_3D = ("x", "y", "z", "dx", "dy", "dz")
INPUTS_3D = ("u_x", "u_y", "u_z", "u_zmp_x", "u_zmp_y")
SPATIAL_PARAMS = (
    *_cost_layout(STATES_3D, INPUTS_3D),
    "support_cx",
    "support_cy",
    "support_ax",
    "support_ay",
    "support_w",
)


def param_index(names: tuple[str, ...], name: str) -> int:
    """Index of a named stage parameter in a layout tuple."""
    return names.index(name)


def _quadratic(weights, values, refs):
    return sum(w * (v - r) ** 2 for w, v, r in zip(weights, values, refs, strict=True))


def point_mass_sagittal(*, height: float = 1.0, support: bool = True) -> OcpDefinition:
    """Sagittal point mass: x = [x, z, ẋ, ż], u = [u_x, u_z, u_zmp], one ZMP constraint.

    J = Xᵀ S_f X + ∫ (Xᵀ Q X + (u − u_f)ᵀ R (u − u_f) + support penalty) dτ with X = x_f − x
    (seed eq. 3.33, no ½ factors as printed), diagonal weights.

    Args:
        height: Default CoG height target z_f [m].
        support: Include the support-box penalty term (its weight is a parameter either way).
    """
    x = sp.symbols("x z dx dz")
    u = sp.symbols("u_x u_z u_zmp")
    p = sp.symbols(" ".join(SAGITTAL_PARAMS))
    xf, uf, qw, rw, sf = p[0:4], p[4:7], p[7:11], p[11:14], p[14:18]
    c, a, w = p[18:21]
    penalty = w * ((u[2] - c) / a) ** SUPPORT_POWER if support else 0
    default = (
        (0.0, height, 0.0, 0.0)  # noqa: RUF005 (one row per block reads best)  x_f
        + (0.0, GRAVITY, 0.0)  # u_f: (u_z − g)² (docs/method.md §7)
        + (1.0, 1.0, 1.0, 1.0)  # Q
        + (1.0, 1.0, 1.0)  # R
        + (10.0, 10.0, 1.0, 1.0)  # S_f
        + (0.0, 0.11, 0.0)  # support: centre, half-length of a 0.22 m sole, weight off
    )
    return OcpDefinition(
        name="point_mass_2d" + ("" if support else "_nosupport"),
        x=x,
        u=u,
        p=p,
        f=(x[2], x[3], u[0], u[1] - GRAVITY),
        stage_cost=_quadratic(qw, x, xf) + _quadratic(rw, u, uf) + penalty,
        terminal_cost=_quadratic(sf, x, xf),
        constraints=(zmp_constraint(x[0], x[1], u[0], u[1], u[2]),),
        default_params=default,
        state_names=STATES_2D,
        input_names=INPUTS_2D,
    )


def point_mass_3d(*, height: float = 1.0) -> OcpDefinition:
    """3D point mass: x = [x, y, z, ẋ, ẏ, ż], u = [u_x, u_y, u_z, u_zmp_x, u_zmp_y].

    Two ZMP constraints, u_zmp_x u_z = x u_z − z u_x and u_zmp_y u_z = y u_z − z u_y, the cost
    of :func:`point_mass_sagittal` in both horizontal axes, and a support-box penalty
    w (((u_zmp_x − c_x)/a_x)⁸ + ((u_zmp_y − c_y)/a_y)⁸) (see the module docstring).
    """
    x = sp.symbols("x y z dx dy dz")
    u = sp.symbols("u_x u_y u_z u_zmp_x u_zmp_y")
    p = sp.symbols(" ".join(SPATIAL_PARAMS))
    xf, uf, qw, rw, sf = p[0:6], p[6:11], p[11:17], p[17:22], p[22:28]
    cx, cy, ax, ay, w = p[28:33]
    penalty = w * (((u[3] - cx) / ax) ** SUPPORT_POWER + ((u[4] - cy) / ay) ** SUPPORT_POWER)
    default = (
        (0.0, 0.0, height, 0.0, 0.0, 0.0)
        + (0.0, 0.0, GRAVITY, 0.0, 0.0)
        + (1.0,) * 6
        + (1.0,) * 5
        + (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
        + (0.0, 0.0, 0.11, 0.06, 0.0)  # a 0.22 × 0.12 m sole at the origin, penalty off
    )
    return OcpDefinition(
        name="point_mass_3d",
        x=x,
        u=u,
        p=p,
        f=(x[3], x[4], x[5], u[0], u[1], u[2] - GRAVITY),
        stage_cost=_quadratic(qw, x, xf) + _quadratic(rw, u, uf) + penalty,
        terminal_cost=_quadratic(sf, x, xf),
        constraints=(
            zmp_constraint(x[0], x[2], u[0], u[2], u[3]),
            zmp_constraint(x[1], x[2], u[1], u[2], u[4]),
        ),
        default_params=default,
        state_names=STATES_3D,
        input_names=INPUTS_3D,
    )


INPUTS_LINE = ("u_x", "u_y", "u_z", "s", "e")
LINE_PARAMS = (
    *_cost_layout(STATES_3D, INPUTS_LINE),
    "line_ax",
    "line_ay",
    "line_dx",
    "line_dy",
    "line_m",
)


def point_mass_3d_line(*, height: float = 1.0) -> OcpDefinition:
    """3D point mass whose ZMP is held to a line: u = [u_x, u_y, u_z, s, e].

    The ZMP is p = a + s d + m e n, with a the line's point (the ZMP target), d its unit
    direction, n = (−d_y, d_x) and m ∈ [0, 1]: with m = 0 the ZMP can only move along the
    line (a trot's diagonal support segment: point feet make their ZMP nowhere else), with
    m = 1 it is free in the plane (s and e its coordinates about a). The two ZMP constraints
    of :func:`point_mass_3d` hold with p in place of u_zmp; the cost is that of
    :func:`point_mass_3d` with r_s (s − u_f,s)² + r_e (e − u_f,e)² for the ZMP (no support box:
    the line is the support). Parameter layout ``LINE_PARAMS``.
    """
    x = sp.symbols("x y z dx dy dz")
    u = sp.symbols("u_x u_y u_z s e")
    p = sp.symbols(" ".join(LINE_PARAMS))
    xf, uf, qw, rw, sf = p[0:6], p[6:11], p[11:17], p[17:22], p[22:28]
    ax, ay, dx, dy, m = p[28:33]
    zmp_x = ax + u[3] * dx - m * u[4] * dy
    zmp_y = ay + u[3] * dy + m * u[4] * dx
    default = (
        (0.0, 0.0, height, 0.0, 0.0, 0.0)
        + (0.0, 0.0, GRAVITY, 0.0, 0.0)
        + (1.0,) * 6
        + (1.0,) * 5
        + (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
        + (0.0, 0.0, 1.0, 0.0, 1.0)  # the line through the origin along x, ZMP free
    )
    return OcpDefinition(
        name="point_mass_3d_line",
        x=x,
        u=u,
        p=p,
        f=(x[3], x[4], x[5], u[0], u[1], u[2] - GRAVITY),
        stage_cost=_quadratic(qw, x, xf) + _quadratic(rw, u, uf),
        terminal_cost=_quadratic(sf, x, xf),
        constraints=(
            zmp_constraint(x[0], x[2], u[0], u[2], zmp_x),
            zmp_constraint(x[1], x[2], u[1], u[2], zmp_y),
        ),
        default_params=default,
        state_names=STATES_3D,
        input_names=INPUTS_LINE,
    )
