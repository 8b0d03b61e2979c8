"""ZMP measured from MuJoCo's contact forces, support polygon, margin, whole-body-dynamics ZMP.

Frames and signs (DESIGN.md §4): ``mj_contactForce`` gives contact ``i``'s force in its contact
frame, whose axes are the rows of ``data.contact[i].frame`` (first row: the normal, pointing
from geom 0 to geom 1 of the pair). That force acts on geom 1; geom 0 receives its opposite. So
the force on the robot is ``frame.T @ f`` when the robot's geom is geom 1, and minus that when it
is geom 0 (MuJoCo orders a pair by geom type, e.g. a plane is always geom 0, a sphere foot on a
box step is geom 0 itself).

The ZMP of a ground wrench (force F, moment M_0 about a point p0 of the ground plane with unit
normal n) is the point of the plane about which the wrench's moment is along n:

    p = p0 + n × M_0 / (n·F)                                                   (general form)

which on flat ground (n = e_z, p0 = 0, forces at points p_i on the ground) reduces to the centre
of pressure p = Σ p_i f_zi / Σ f_zi.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from zmpwalk import geometry
from zmpwalk.robot import Robot

__all__ = [
    "CONTACT_THRESHOLD",
    "FootContact",
    "GroundPlane",
    "SupportPolygon",
    "ZmpMeasurement",
    "contact_wrench_on_robot",
    "cop_flat",
    "ground_plane",
    "measure",
    "zmp_from_dynamics",
    "zmp_on_plane",
]

CONTACT_THRESHOLD = 0.02
"""A foot is in contact when its normal force exceeds this fraction of the robot's weight."""


@dataclass(frozen=True)
class GroundPlane:
    """The support plane: a point on it and its upward unit normal (world frame)."""

    point: NDArray[np.float64]  # (3,) [m]
    normal: NDArray[np.float64]  # (3,) unit


@dataclass(frozen=True)
class FootContact:
    """The ground's wrench on one foot.

    Attributes:
        name: Foot body name.
        force: (3,) [N] total contact force on the foot, world frame.
        moment: (3,) [N·m] its moment about the ground plane's reference point p0.
        normal_force: [N] force component along the ground normal.
        points: (n, 3) [m] world positions of the foot's contact points (n may be 0).
        in_contact: normal_force > 2 % of the robot weight.
        cop: (3,) [m] the foot's own centre of pressure on the plane (NaN without contact).
    """

    name: str
    force: NDArray[np.float64]
    moment: NDArray[np.float64]
    normal_force: float
    points: NDArray[np.float64]
    in_contact: bool
    cop: NDArray[np.float64]


@dataclass(frozen=True)
class SupportPolygon:
    """Convex hull of the contact points of the feet in contact, in the world xy plane.

    Attributes:
        vertices: (M, 2) [m] counter-clockwise; M = 1 or 2 for a point or segment support,
            0 without support.
    """

    vertices: NDArray[np.float64]

    def margin(self, point: ArrayLike) -> float:
        """Signed distance [m] of an xy point to the boundary: > 0 inside, ≤ 0 if degenerate."""
        return geometry.signed_margin(point, self.vertices)

    def padded(self, size: int) -> NDArray[np.float64]:
        """(size, 2) vertices, NaN-padded (or truncated, which a hull of ≤ size points never is)."""
        out = np.full((size, 2), np.nan)
        n = min(size, len(self.vertices))
        out[:n] = self.vertices[:n]
        return out


@dataclass(frozen=True)
class ZmpMeasurement:
    """Everything measured from the contacts at one instant.

    Attributes:
        feet: Per-foot contact wrenches, in the robot's foot order.
        force: (3,) [N] total ground force on the robot (feet and any other robot geom).
        moment: (3,) [N·m] its moment about the ground plane's p0.
        zmp: (3,) [m] ZMP on the ground plane (NaN without ground contact).
        support: Support polygon of the feet in contact.
        margin: [m] signed margin of the ZMP's xy in the support polygon (NaN without contact).
        other_contact: A robot geom that is not part of a foot touches the ground (a fall).
    """

    feet: tuple[FootContact, ...]
    force: NDArray[np.float64]
    moment: NDArray[np.float64]
    zmp: NDArray[np.float64]
    support: SupportPolygon
    margin: float
    other_contact: bool

    @property
    def in_contact(self) -> NDArray[np.bool_]:
        """(nfeet,) contact phase per foot (2 % weight threshold)."""
        return np.array([f.in_contact for f in self.feet], dtype=bool)


def _cross(a: NDArray, b: NDArray) -> NDArray:
    """Cross product of two 3-vectors (np.cross costs ~15 µs per call in the loop)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def ground_plane(model: mujoco.MjModel, data: mujoco.MjData, floor_geom: int) -> GroundPlane:
    """The floor plane's point and upward normal (the z axis of the plane geom)."""
    rot = data.geom_xmat[floor_geom].reshape(3, 3)
    return GroundPlane(point=data.geom_xpos[floor_geom].copy(), normal=rot[:, 2].copy())


def zmp_on_plane(
    force: ArrayLike, moment: ArrayLike, point: ArrayLike, normal: ArrayLike
) -> NDArray[np.float64]:
    """ZMP of a wrench on a plane: p = p0 + n × M_0 / (n·F).

    Args:
        force: (3,) [N] the force F.
        moment: (3,) [N·m] its moment M_0 about ``point``.
        point: (3,) [m] p0, a point of the plane.
        normal: (3,) unit normal n of the plane.

    Returns:
        (3,) [m] the point of the plane about which the moment is parallel to n; NaN when the
        force has no normal component (n·F = 0).
    """
    f, m, p0, n = (np.asarray(v, dtype=float) for v in (force, moment, point, normal))
    fn = float(n @ f)
    if fn == 0.0 or not np.isfinite(fn):
        return np.full(3, np.nan)
    return p0 + _cross(n, m) / fn


def cop_flat(points: ArrayLike, normal_forces: ArrayLike) -> NDArray[np.float64]:
    """Centre of pressure on flat ground: p = Σ p_i f_zi / Σ f_zi.

    Args:
        points: (n, 3) or (n, 2) contact points [m].
        normal_forces: (n,) normal forces f_zi [N].
    """
    p = np.asarray(points, dtype=float)
    fz = np.asarray(normal_forces, dtype=float)
    total = fz.sum()
    if total == 0.0:
        return np.full(p.shape[1], np.nan)
    return (fz[:, None] * p).sum(axis=0) / total


def contact_wrench_on_robot(
    model: mujoco.MjModel, data: mujoco.MjData, i: int, robot_geom_is_first: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Force (3,) [N] and torque (3,) [N·m] of contact ``i`` on the robot, world frame.

    The torque is the contact's own torsional/rolling torque (zero for condim 3) about the
    contact point ``data.contact[i].pos``.
    """
    f6 = np.zeros(6)
    mujoco.mj_contactForce(model, data, i, f6)
    frame = data.contact[i].frame.reshape(3, 3)  # rows: normal, tangent 1, tangent 2
    force = frame.T @ f6[:3]  # force on geom 1
    torque = frame.T @ f6[3:]
    if robot_geom_is_first:
        force, torque = -force, -torque
    return force, torque


def measure(
    robot: Robot,
    data: mujoco.MjData,
    plane: GroundPlane | None = None,
    threshold: float = CONTACT_THRESHOLD,
) -> ZmpMeasurement:
    """Contact wrenches per foot, ZMP, support polygon and margin at the current state.

    Requires the contact forces of ``data`` to be current (after ``mj_forward``).

    Args:
        robot: The robot (index of feet, ground geoms).
        data: MuJoCo data after ``mj_forward``.
        plane: Ground plane for the ZMP (default: the ``floor`` geom's plane).
        threshold: Contact threshold as a fraction of the robot's weight.
    """
    model = robot.model
    idx = robot.index
    if plane is None:
        plane = ground_plane(model, data, idx.floor_geom)
    ground = set(idx.ground_geoms)
    nfeet = idx.nfeet
    forces = np.zeros((nfeet, 3))
    moments = np.zeros((nfeet, 3))
    points: list[list[NDArray]] = [[] for _ in range(nfeet)]
    normals: list[list[float]] = [[] for _ in range(nfeet)]
    total_f = np.zeros(3)
    total_m = np.zeros(3)
    other = False
    for i in range(data.ncon):
        c = data.contact[i]
        g0, g1 = int(c.geom[0]), int(c.geom[1])
        if g0 in ground and g1 not in ground:
            robot_geom, first = g1, False
        elif g1 in ground and g0 not in ground:
            robot_geom, first = g0, True
        else:
            continue
        f, tau = contact_wrench_on_robot(model, data, i, first)
        m = _cross(c.pos - plane.point, f) + tau
        total_f += f
        total_m += m
        foot = idx.foot_of_body[model.geom_bodyid[robot_geom]]
        if foot < 0:
            other = True
            continue
        forces[foot] += f
        moments[foot] += m
        points[foot].append(c.pos.copy())
        normals[foot].append(float(plane.normal @ f))
    weight = robot.weight()
    feet = []
    support_points = []
    for k in range(nfeet):
        fn = float(plane.normal @ forces[k])
        on = fn > threshold * weight
        pts = np.array(points[k]).reshape(-1, 3)
        if on:
            support_points.append(pts)
        feet.append(
            FootContact(
                name=idx.foot_names[k],
                force=forces[k],
                moment=moments[k],
                normal_force=fn,
                points=pts,
                in_contact=bool(on),
                cop=zmp_on_plane(forces[k], moments[k], plane.point, plane.normal)
                if on
                else np.full(3, np.nan),
            )
        )
    hull_input = np.vstack(support_points)[:, :2] if support_points else np.zeros((0, 2))
    support = SupportPolygon(geometry.convex_hull(hull_input))
    zmp = zmp_on_plane(total_f, total_m, plane.point, plane.normal)
    if not float(plane.normal @ total_f) > 0.0:
        zmp = np.full(3, np.nan)
    margin = support.margin(zmp[:2]) if np.all(np.isfinite(zmp)) else np.nan
    return ZmpMeasurement(
        feet=tuple(feet),
        force=total_f,
        moment=total_m,
        zmp=zmp,
        support=support,
        margin=float(margin),
        other_contact=other,
    )


def zmp_from_dynamics(
    mass: float,
    com: ArrayLike,
    com_acc: ArrayLike,
    angmom_rate: ArrayLike,
    gravity: ArrayLike,
    plane: GroundPlane,
    external_force: ArrayLike = (0.0, 0.0, 0.0),
    external_moment: ArrayLike = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """ZMP from whole-body dynamics (Newton-Euler of the whole robot), no contact forces used.

    The ground wrench is what the motion needs beyond gravity and known external pushes:

        F = m (c̈ − g) − F_ext,     M_c = L̇_c − M_ext,c,     M_0 = M_c + (c − p0) × F

    with c the CoM, L_c the centroidal angular momentum, and then p = p0 + n × M_0 / (n·F).

    Args:
        mass: Robot mass [kg].
        com: (3,) CoM c [m].
        com_acc: (3,) CoM acceleration c̈ [m/s²].
        angmom_rate: (3,) rate of the angular momentum about the CoM [N·m].
        gravity: (3,) g [m/s²], e.g. (0, 0, −9.81).
        plane: Ground plane.
        external_force: (3,) [N] known non-contact external force (disturbance).
        external_moment: (3,) [N·m] its moment about the CoM.

    Returns:
        (3,) [m] the ZMP on the plane.
    """
    c = np.asarray(com, dtype=float)
    force = mass * (np.asarray(com_acc, dtype=float) - np.asarray(gravity, dtype=float))
    force = force - np.asarray(external_force, dtype=float)
    m_c = np.asarray(angmom_rate, dtype=float) - np.asarray(external_moment, dtype=float)
    m_0 = m_c + _cross(c - plane.point, force)
    return zmp_on_plane(force, m_0, plane.point, plane.normal)
