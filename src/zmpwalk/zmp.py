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

import math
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
    "ZmpMeter",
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


class ZmpMeter:
    """:func:`measure` for the control loop: the logged quantities, written into arrays.

    The control loop logs, per tick, the ZMP, its margin, the total and per-foot ground forces,
    the contact flags and the support polygon. This computes exactly those, with the same
    numbers as :func:`measure` bit for bit (a run's log must not depend on which path computed
    it), but without a FootContact, SupportPolygon or ZmpMeasurement per tick nor a Python
    call per contact beyond ``mj_contactForce``. Every value goes through the same
    floating-point operations in the same order as in :func:`measure`:

    * ``frame.T @ f`` batched over the contacts (numpy's matmul calls the same BLAS gemv for
      each item of a stack as for one matrix);
    * the moments, sums (contact by contact, from 0) and ZMP on Python floats, which are the
      same IEEE operations as numpy's float64 scalars;
    * ``n · v`` with the plane normal ``n = e_z`` read as ``v_z`` (the other BLAS terms are
      ±0, so the dot is ``v_z`` exactly); any other normal calls the same numpy dot;
    * the hull by the same monotone chain, on Python floats, and the inside margin by the same
      edge distances.

    Whatever is off that common path (a non-finite wrench, a degenerate or borderline support,
    a ZMP outside its polygon) is handed to :func:`measure` or :mod:`zmpwalk.geometry`.

    Args:
        robot: The robot.
        data: The MjData the loop measures (read in place at each call).
        plane: Ground plane for the ZMP.
        threshold: Contact threshold as a fraction of the robot's weight.
    """

    def __init__(
        self,
        robot: Robot,
        data: mujoco.MjData,
        plane: GroundPlane,
        threshold: float = CONTACT_THRESHOLD,
    ):
        model = robot.model
        idx = robot.index
        self._robot = robot
        self._model = model
        self._data = data
        self._plane = plane
        self._threshold = threshold
        self._limit = threshold * robot.weight()  # as measure() computes it
        self._nfeet = idx.nfeet
        ground = set(idx.ground_geoms)
        self._ground = [g in ground for g in range(model.ngeom)]
        self._foot_of_geom = idx.foot_of_body[model.geom_bodyid].tolist()  # (ngeom,)
        self._p0 = np.asarray(plane.point, dtype=float)
        self._p0_list = self._p0.tolist()
        self._normal = np.asarray(plane.normal, dtype=float)
        self._normal_list = self._normal.tolist()
        self._flat = self._normal_list == [0.0, 0.0, 1.0]
        # condim ≤ 3 everywhere and no explicit pairs: every contact has dim ≤ 3, no torque
        self._torque_free = model.npair == 0 and int(model.geom_condim.max(initial=1)) <= 3
        self._f6 = np.zeros((0, 6))  # (capacity, 6) mj_contactForce results, grown on demand
        self._f6_rows: list[NDArray[np.float64]] = []

    def plane_height(self, point: NDArray[np.float64]) -> float:
        """n·(point − p0) [m]: the value of ``float(normal @ (point - p0))``, bit for bit."""
        if self._flat:
            h = float(point[2]) - self._p0_list[2]  # (point − p0)_z
            if h != 0.0 and math.isfinite(h):  # else the sign of the BLAS dot's zero, or NaN
                return h
        return float(self._normal @ (point - self._p0))

    def __call__(
        self,
        zmp: NDArray[np.float64],
        force: NDArray[np.float64],
        foot_force: NDArray[np.float64],
        in_contact: NDArray[np.bool_],
        polygon: NDArray[np.float64],
    ) -> tuple[float, bool]:
        """Measure the current contacts (after ``mj_forward``) into the given arrays.

        Args:
            zmp: (2,) out: ZMP xy [m], NaN without ground contact.
            force: (3,) out: total ground force on the robot [N].
            foot_force: (nfeet, 3) out: ground force per foot [N].
            in_contact: (nfeet,) out: contact flag per foot.
            polygon: (P, 2) out: support polygon vertices, NaN-padded (or truncated) to P.

        Returns:
            The ZMP's margin [m] in the support polygon (NaN without a ZMP), and whether a robot
            geom that is not part of a foot touches the ground (a fall).
        """
        model, data = self._model, self._data
        nfeet = self._nfeet
        tfx = tfy = tfz = tmx = tmy = tmz = 0.0
        ff = [[0.0, 0.0, 0.0] for _ in range(nfeet)]
        points: list[list[tuple[float, float]]] = [[] for _ in range(nfeet)]
        other = False
        ncon = data.ncon
        rows: list[int] = []
        if ncon:
            con = data.contact
            ground = self._ground
            feet: list[int] = []
            flip: list[bool] = []
            for i, (g0, g1) in enumerate(con.geom.tolist()):
                if ground[g0] and not ground[g1]:
                    rows.append(i)
                    feet.append(self._foot_of_geom[g1])
                    flip.append(False)
                elif ground[g1] and not ground[g0]:
                    rows.append(i)
                    feet.append(self._foot_of_geom[g0])
                    flip.append(True)  # the robot's geom is geom 0: it gets −f
        n = len(rows)
        if n:
            if len(self._f6) < n:
                self._f6 = np.zeros((max(n, 2 * len(self._f6)), 6))
                self._f6_rows = list(self._f6)
            f6_rows = self._f6_rows
            for j, i in enumerate(rows):
                mujoco.mj_contactForce(model, data, i, f6_rows[j])
            f6 = self._f6[:n]
            frame, pos = (con.frame, con.pos) if n == ncon else (con.frame[rows], con.pos[rows])
            frame_t = frame.reshape(n, 3, 3).transpose(0, 2, 1)  # (n, 3, 3)
            f = np.matmul(frame_t, f6[:, :3, None])[:, :, 0].tolist()  # (n, 3) force on geom 1
            if self._torque_free:  # mj_contactForce left f6[:, 3:] = 0: frame.T @ 0 is +0
                tau = [(0.0, 0.0, 0.0)] * n
            else:
                tau = np.matmul(frame_t, f6[:, 3:, None])[:, :, 0].tolist()
            p0x, p0y, p0z = self._p0_list
            for (fx, fy, fz), (ux, uy, uz), (px, py, pz), k, neg in zip(
                f, tau, pos.tolist(), feet, flip, strict=True
            ):
                if neg:
                    fx, fy, fz, ux, uy, uz = -fx, -fy, -fz, -ux, -uy, -uz
                rx = px - p0x
                ry = py - p0y
                rz = pz - p0z
                tfx += fx
                tfy += fy
                tfz += fz
                tmx += (ry * fz - rz * fy) + ux  # (c.pos − p0) × f + τ
                tmy += (rz * fx - rx * fz) + uy
                tmz += (rx * fy - ry * fx) + uz
                if k < 0:
                    other = True
                    continue
                fk = ff[k]
                fk[0] += fx
                fk[1] += fy
                fk[2] += fz
                points[k].append((px, py))
            if not all(map(math.isfinite, (tfx, tfy, tfz, tmx, tmy, tmz))):
                return self._general(zmp, force, foot_force, in_contact, polygon)
        flat = self._flat
        support: list[tuple[float, float]] = []
        for k in range(nfeet):
            fk = ff[k]
            fn = fk[2] if flat else float(self._normal @ np.array(fk))
            on = fn > self._limit
            in_contact[k] = on
            if on:
                support.extend(points[k])
        foot_force[:] = ff
        force[:] = (tfx, tfy, tfz)
        # zmp_on_plane: p = p0 + n × M_0 / (n·F), kept only for n·F > 0
        fn = tfz if flat else float(self._normal @ np.array([tfx, tfy, tfz]))
        finite = False
        zx = zy = math.nan
        if fn > 0.0 and math.isfinite(fn):
            n0, n1, n2 = self._normal_list
            p0x, p0y, p0z = self._p0_list
            zx = p0x + (n1 * tmz - n2 * tmy) / fn
            zy = p0y + (n2 * tmx - n0 * tmz) / fn
            zz = p0z + (n0 * tmy - n1 * tmx) / fn
            finite = math.isfinite(zx) and math.isfinite(zy) and math.isfinite(zz)
        zmp[0] = zx
        zmp[1] = zy
        hull, is_polygon = _hull(support)
        if hull is None:  # a borderline degenerate hull: decide it as convex_hull does
            vertices = geometry.convex_hull(np.array(support).reshape(-1, 2))
            hull, is_polygon = vertices.tolist(), False
        m = min(len(hull), len(polygon))
        if m:
            polygon[:m] = hull[:m]
        polygon[m:] = np.nan
        if not finite:
            return math.nan, other
        margin = _inside_margin(zx, zy, hull) if is_polygon else None
        if margin is None:
            margin = geometry.signed_margin(
                np.array([zx, zy]), np.array(hull, dtype=float).reshape(-1, 2)
            )
        return float(margin), other

    def _general(self, zmp, force, foot_force, in_contact, polygon) -> tuple[float, bool]:
        meas = measure(self._robot, self._data, self._plane, self._threshold)
        zmp[:] = meas.zmp[:2]
        force[:] = meas.force
        foot_force[:] = [f.force for f in meas.feet]
        in_contact[:] = meas.in_contact
        polygon[:] = meas.support.padded(len(polygon))
        return meas.margin, meas.other_contact


_EPS = geometry._EPS
_ULP = 2.3e-16  # a little more than the float64 unit round-off 2^-53 ≈ 1.1e-16, doubled


def _chain(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """One half of the monotone chain (geometry.convex_hull's ``half``), cross inlined."""
    tol = _EPS * _EPS
    chain: list[tuple[float, float]] = []
    for r in seq:
        bx, by = r
        while len(chain) >= 2:
            ox, oy = chain[-2]
            ax, ay = chain[-1]
            if (ax - ox) * (by - oy) - (ay - oy) * (bx - ox) > tol:
                break
            chain.pop()
        chain.append(r)
    return chain


def _hull(points: list[tuple[float, float]]) -> tuple[list | None, bool]:
    """geometry.convex_hull on Python floats, for the loop's few contact points.

    Returns:
        The hull's vertices (the same, in the same order) and whether it is a polygon (≥ 3
        vertices); (None, False) when the area test that tells a polygon from a segment is too
        close to its threshold to be decided without numpy's own summation.
    """
    if not points:
        return [], False
    p = sorted(points)  # = lexsort by x then y; stable like it, so ties keep their order
    q = [p[0]]
    ax, ay = p[0]
    for b in p[1:]:
        bx, by = b
        dx = bx - ax
        dy = by - ay
        if math.sqrt(dx * dx + dy * dy) > _EPS:
            q.append(b)
        ax, ay = bx, by
    if len(q) <= 2:
        return q, False
    hull = _chain(q)[:-1] + _chain(q[::-1])[:-1]
    ends = [q[0], q[-1]]
    if len(hull) <= 2:
        return ends, False
    ys = [v[1] for v in q]
    y_low, y_high = min(ys), max(ys)
    threshold = _EPS * max(q[-1][0] - q[0][0], y_high - y_low)
    # The shoelace sum here and numpy's dot products round differently, each by at most
    # (m + 2) units of round-off of Σ|x_i y_j| ≤ 2 m max|x| max|y|: decide outside that band.
    plus = minus = 0.0
    x0, y0 = hull[-1]
    for x1, y1 in hull:
        plus += x0 * y1
        minus += x1 * y0
        x0, y0 = x1, y1
    area = abs(0.5 * (plus - minus))
    m = len(hull)
    extent = max(-q[0][0], q[-1][0]) * max(-y_low, y_high)
    band = 4.0 * (m + 2) * m * _ULP * extent
    if area > threshold + band:
        return hull, True
    if area < threshold - band:
        return ends, False
    return None, False


def _inside_margin(x: float, y: float, hull: list[tuple[float, float]]) -> float | None:
    """geometry.signed_margin of a point inside a counter-clockwise polygon, None outside."""
    margin = math.inf
    ax, ay = hull[-1]
    for b in hull:
        bx, by = b
        ex = bx - ax  # the edge from the previous vertex to this one
        ey = by - ay
        length = math.sqrt(ex * ex + ey * ey)
        if length > 0.0:
            side = (ex * (y - ay) - ey * (x - ax)) / length
            if not side >= 0.0:
                return None
            if side < margin:
                margin = side
        ax, ay = bx, by
    return margin if margin != 0.0 and margin != math.inf else None  # numpy decides those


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
