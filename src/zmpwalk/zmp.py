"""ZMP measured from MuJoCo's contact forces, support polygon, margin, whole-body-dynamics ZMP.

Frames and signs (docs/method.md §6): ``mj_contactForce`` gives contact ``i``'s force in its contact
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
import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from zmpwalk import (
    geometry,
    jit_cache,  # noqa: F401 (numba's disk cache, locked for concurrent processes)
)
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
    contact point ``data.contact[i].pos``. Both are ``frame.T @ f`` as :func:`_frame_t_dot`
    computes it (the control loop's :class:`ZmpMeter` rotates with the same function).
    """
    f6 = np.zeros(6)
    mujoco.mj_contactForce(model, data, i, f6)
    frame = data.contact[i].frame  # (9,) rows: normal, tangent 1, tangent 2
    force = np.array(_frame_t_dot(frame, f6[0], f6[1], f6[2]))  # frame.T @ f: on geom 1
    torque = np.array(_frame_t_dot(frame, f6[3], f6[4], f6[5]))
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
    the contact flags and the support polygon. This computes exactly those, the numbers of
    :func:`measure` up to rounding (the same formulas; sums and dots in another order round
    differently by a few ulp), in one compiled call a tick (on a flat floor) instead of a
    FootContact, SupportPolygon and ZmpMeasurement and a Python call per contact:

    * ``mj_contactForce`` as MuJoCo computes it (:func:`_contact_forces`: the pyramid's rows
      summed, or the elliptic cone's copied), and ``frame.T @ f`` by the same compiled
      :func:`_frame_t_dot` that :func:`contact_wrench_on_robot` calls;
    * the moments, sums (contact by contact, from 0), ZMP, hull (the same monotone chain) and
      inside margin (the same edge distances) in :func:`_flat_measurement`;
    * ``n · v`` with the plane normal ``n = e_z`` read as ``v_z``; any other normal calls
      numpy's dot between :func:`_wrench_sums` and :func:`_support`, the two halves of the
      flat kernel.

    The margin to a point or segment support (the trot's diagonal) is compiled too
    (:func:`_point_or_segment_margin`); whatever else is off the common path (a non-finite
    wrench, a hull whose area test is borderline, a ZMP not strictly inside its polygon) is
    handed to :func:`measure` or :mod:`zmpwalk.geometry`.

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
        ground = set(idx.ground_geoms)
        # (ngeom,) each geom's foot, _GROUND for the ground's, −1 for any other (a robot's
        # touching the ground: a fall)
        foot_of_geom = idx.foot_of_body[model.geom_bodyid].astype(np.int64)
        self._geom_role = np.where([g in ground for g in range(model.ngeom)], _GROUND, foot_of_geom)
        self._p0 = np.asarray(plane.point, dtype=float).copy()
        self._normal = np.asarray(plane.normal, dtype=float).copy()
        self._flat = self._normal.tolist() == [0.0, 0.0, 1.0]
        self._p0_z = float(self._p0[2])
        self._pyramidal = model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
        # condim ≤ 3 everywhere and no explicit pairs: every contact has dim ≤ 3, no torque
        self._torque_free = model.npair == 0 and int(model.geom_condim.max(initial=1)) <= 3
        self._nfeet = idx.nfeet
        # MuJoCo's contact list, bound once: a live view (its fields read the current ncon
        # and contacts at each access), and making it costs a few µs a tick in the loop
        self._contact = data.contact
        # and its fields' views per contact count: all are the contact array's (ncon of
        # them), so a tick fetches one (geom) and the kernel compares its address with the
        # kept one's (each fetch costs some 0.4 µs in the loop)
        self._fields: dict[int, tuple[np.ndarray, ...]] = {}
        self._totals = np.zeros(6)  # total force (3,) and moment about p0 (3,)
        self._fn = np.zeros(idx.nfeet + 1)  # non-flat plane: n·F per foot, then the total's
        self._grow(8)

    def _grow(self, n: int) -> None:
        """Scratch arrays for n contacts (grown on demand, so a tick allocates nothing)."""
        self._capacity = n
        # per contact: mj_contactForce (contact frame), then the world force and torque
        self._wrench = np.zeros((2, n, 6))
        self._points = np.zeros((n, 2))  # the feet's contact points, in contact order
        self._point_foot = np.zeros(n, dtype=np.int64)
        self._scratch = np.zeros((4, n, 2))  # support points, sorted, hull, upper chain
        # the flat kernel's arguments after the contacts' (bound once: a tick's attribute
        # loads cost as much as the kernel's work)
        self._flat_args = (self._pyramidal, self._torque_free, self._geom_role, self._p0,
                           self._normal, self._limit, self._wrench, self._points,
                           self._point_foot, self._scratch, self._totals)  # fmt: skip

    @property
    def level_height(self) -> float:
        """p0_z [m] if the plane is level (n = e_z), else NaN: on a level plane,
        :meth:`plane_height` of a point p is ``p_z − p0_z`` wherever that is non-zero and
        finite (the control loop's logging kernel computes it there)."""
        return self._p0_z if self._flat else math.nan

    def plane_height(self, point: NDArray[np.float64]) -> float:
        """n·(point − p0) [m], ``float(normal @ (point - p0))``."""
        if self._flat:
            h = float(point[2]) - self._p0_z  # (point − p0)_z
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
        margin = np.empty(1)
        rows = (zmp[None], force[None], foot_force[None], in_contact[None], polygon[None])
        other = self.log(0, *rows, margin)
        return float(margin[0]), other

    def log(
        self,
        k: int,
        zmp: NDArray[np.float64],
        force: NDArray[np.float64],
        foot_force: NDArray[np.float64],
        in_contact: NDArray[np.bool_],
        polygon: NDArray[np.float64],
        margin: NDArray[np.float64],
    ) -> bool:
        """:meth:`__call__` into row k of the control loop's logs: the loop passes its whole
        logs, so that a tick makes no row view in Python (some 0.2 µs each, in the loop).

        Args:
            k: The row.
            zmp: (K, 2) out: row k, the ZMP xy [m].
            force: (K, 3) out: row k, the total ground force [N].
            foot_force: (K, nfeet, 3) out: row k, the ground force per foot [N].
            in_contact: (K, nfeet) out: row k, the contact flags.
            polygon: (K, P, 2) out: row k, the support polygon, NaN-padded.
            margin: (K,) out: row k, the ZMP's margin [m] (NaN without a ZMP).

        Returns:
            Whether a robot geom that is not part of a foot touches the ground (a fall).
        """
        data, con = self._data, self._contact
        if self._flat:  # (its kernel checks the scratch's size: data.ncon costs 1 µs a tick)
            geom, efc_force = con.geom, data.efc_force
            fields = self._fields.get(len(geom)) or self._fetch_fields(geom)
            rows = (k, force, foot_force, in_contact, zmp, polygon, margin)
            other, code, n_support, n_hull = _flat_measurement(
                efc_force, geom, *fields, *self._flat_args, *rows
            )
            if code == _MOVED:  # the contacts are elsewhere: their views made again
                self._fields.clear()
                fields = self._fetch_fields(geom)
                other, code, n_support, n_hull = _flat_measurement(
                    efc_force, geom, *fields, *self._flat_args, *rows
                )
        else:
            other, code, n_support, n_hull = self._tilted(k, force, foot_force, in_contact, zmp,
                                                          polygon, margin)  # fmt: skip
        if code == _OK:
            return other
        if code == _SMALL:
            self._grow(max(data.ncon, 2 * self._capacity))
            return self.log(k, zmp, force, foot_force, in_contact, polygon, margin)
        scratch = self._scratch
        if code == _NON_FINITE:
            margin[k], other = self._general(zmp[k], force[k], foot_force[k], in_contact[k],
                                             polygon[k])  # fmt: skip
            return other
        if code == _MARGIN:  # the ZMP not strictly inside the polygon
            hull = scratch[2, :n_hull].copy()
        else:  # a degenerate hull's area near its threshold: convex_hull decides
            hull = geometry.convex_hull(scratch[0, :n_support].copy())
            m = min(len(hull), polygon.shape[1])
            polygon[k, :m] = hull[:m]
            polygon[k, m:] = np.nan
            if code == _BORDERLINE_NO_ZMP:
                margin[k] = math.nan
                return other
        margin[k] = float(geometry.signed_margin(zmp[k].copy(), hull))
        return other

    def _fetch_fields(self, geom: np.ndarray) -> tuple[np.ndarray, ...]:
        """The contact fields the flat kernel reads after the geoms (views of the current
        contacts, whose geoms are ``geom``), kept for their count."""
        con = self._contact
        fields = (geom, con.efc_address, con.dim, con.friction, con.frame, con.pos)
        self._fields[len(geom)] = fields
        return fields

    def _tilted(self, k, force, foot_force, in_contact, zmp, polygon, margin):
        """:meth:`log`'s kernels on a plane of another normal than e_z, with numpy's dots in
        between; returns what the flat kernel returns."""
        data, con, ncon = self._data, self._contact, self._data.ncon
        if ncon > self._capacity:
            return False, _SMALL, 0, 0
        totals, wrench = self._totals, self._wrench
        _contact_wrenches(data.efc_force, con.efc_address, con.dim, con.friction, con.frame,
                          self._pyramidal, self._torque_free, wrench)  # fmt: skip
        world = wrench[1, :ncon]
        n_points, other, code = _wrench_sums(
            con.geom,
            con.pos,
            world[:, :3],
            world[:, 3:],
            self._geom_role,
            self._p0,
            self._points,
            self._point_foot,
            totals,
            force[k],
            foot_force[k],
        )
        if code != _OK:
            return other, code, 0, 0
        fn, normal = self._fn, self._normal
        for j in range(self._nfeet):
            fn[j] = float(normal @ foot_force[k, j])
        fn[-1] = float(normal @ totals[:3])
        margin[k], code, n_support, n_hull = _support(
            self._points[:n_points],
            self._point_foot[:n_points],
            foot_force[k],
            totals,
            fn,
            False,
            normal,
            self._p0,
            self._limit,
            self._scratch,
            in_contact[k],
            zmp[k],
            polygon[k],
        )
        return other, code, n_support, n_hull

    def _general(self, zmp, force, foot_force, in_contact, polygon) -> tuple[float, bool]:
        meas = measure(self._robot, self._data, self._plane, self._threshold)
        zmp[:] = meas.zmp[:2]
        force[:] = meas.force
        foot_force[:] = [f.force for f in meas.feet]
        in_contact[:] = meas.in_contact
        polygon[:] = meas.support.padded(len(polygon))
        return meas.margin, meas.other_contact


# the compiled meter's outcome: done; a non-finite wrench (measure() decides all); the hull's
# area test too close to call (geometry.convex_hull decides), with or without a ZMP; the
# margin left to geometry.signed_margin (the ZMP not strictly inside a polygon); more contacts
# than the scratch arrays hold (grown, then measured); the contacts' views kept for their
# count no longer theirs (made again, then measured)
_OK, _NON_FINITE, _BORDERLINE, _BORDERLINE_NO_ZMP, _MARGIN, _SMALL, _MOVED = range(7)
_GROUND = -2  # the meter's role of a ground geom (others: their foot, or −1)
_EPS = geometry._EPS
_ULP = 2.3e-16  # a little more than the float64 unit round-off 2^-53 ≈ 1.1e-16, doubled


@numba.njit(cache=True)
def _frame_t_dot(frame, x, y, z):
    """``frame.T @ (x, y, z)`` of a contact frame (9,) (rows: normal, tangent 1, tangent 2),
    compiled: :func:`contact_wrench_on_robot` and the loop's meter rotate their contacts with
    this one function, so both paths give the same world wrenches.

    Returns:
        The world components (3 floats).
    """
    wx = frame[0] * x + frame[3] * y + frame[6] * z
    wy = frame[1] * x + frame[4] * y + frame[7] * z
    wz = frame[2] * x + frame[5] * y + frame[8] * z
    return wx, wy, wz


@numba.njit(cache=True)
def _point_or_segment_margin(p, v):
    """geometry.signed_margin of a finite point p (2,) to M ≤ 2 finite vertices v (M, 2),
    compiled (the trot's diagonal support, every tick: numpy's calls cost more than the
    arithmetic); equal to it up to rounding."""
    px, py = p[0], p[1]
    if v.shape[0] == 0:
        return -math.inf
    if v.shape[0] == 1:
        dx, dy = px - v[0, 0], py - v[0, 1]
        return -math.sqrt(dx * dx + dy * dy)  # −np.linalg.norm(p − v[0])
    # −geometry.point_segment_distance(p, a, b); clipping to [0, 1] rounds nothing
    ax, ay = v[0, 0], v[0, 1]
    abx, aby = v[1, 0] - ax, v[1, 1] - ay
    denom = abx * abx + aby * aby
    s = 0.0
    if denom != 0.0:
        s = ((px - ax) * abx + (py - ay) * aby) / denom
        if 0.0 > s:  # Python's max(s, 0.0) and min(…, 1.0): a −0 stays −0
            s = 0.0
        if 1.0 < s:
            s = 1.0
    dx, dy = px - (ax + s * abx), py - (ay + s * aby)
    return -math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True)
def _contact_wrenches(efc_force, efc_address, dim, friction, frame, pyramidal, torque_free, out):
    """:func:`contact_wrench_on_robot` of every contact, before its sign, into out (2, ≥ ncon, 6).

    out[0]: ``mj_contactForce`` (:func:`_contact_forces`); out[1]: the world force and torque
    on geom 1 (:func:`_frame_t_dot`). frame (ncon, 9); the rest as in :func:`_contact_forces`.
    A torque-free model's torques are +0, what the rotation of mj_contactForce's zeros gives.
    """
    n = efc_address.shape[0]
    f6, world = out[0, :n], out[1, :n]
    _contact_forces(efc_force, efc_address, dim, friction, pyramidal, f6)
    for i in range(n):
        world[i, 0], world[i, 1], world[i, 2] = _frame_t_dot(frame[i], f6[i, 0], f6[i, 1], f6[i, 2])
        if torque_free:
            world[i, 3] = world[i, 4] = world[i, 5] = 0.0
        else:
            world[i, 3], world[i, 4], world[i, 5] = _frame_t_dot(
                frame[i], f6[i, 3], f6[i, 4], f6[i, 5]
            )


@numba.njit(cache=True)
def _contact_forces(efc_force, efc_address, dim, friction, pyramidal, out):
    """``mj_contactForce`` of every contact into out (ncon, 6), the same operations.

    efc_force (nefc,), efc_address (ncon,), dim (ncon,), friction (ncon, 5): MuJoCo's; a
    pyramidal cone's force is decoded as ``mju_decodePyramid`` does (normal: the pyramid's
    2(dim − 1) rows summed from 0; tangent i: (row 2i − row 2i+1) μ_i), an elliptic one copied.
    """
    for i in range(out.shape[0]):
        for j in range(6):
            out[i, j] = 0.0
        a = efc_address[i]
        d = dim[i]
        if a < 0:
            continue
        if not pyramidal:
            for j in range(d):
                out[i, j] = efc_force[a + j]
        elif d == 1:
            out[i, 0] = efc_force[a]
        else:
            s = 0.0
            for j in range(2 * (d - 1)):
                s += efc_force[a + j]
            out[i, 0] = s
            for j in range(d - 1):
                out[i, j + 1] = (efc_force[a + 2 * j] - efc_force[a + 2 * j + 1]) * friction[i, j]


@numba.njit(cache=True)
def _wrench_sums(geom, pos, f, tau, role, p0, points, point_foot, totals, force, foot_force):
    """The robot's ground contacts summed: total force and moment about p0, per-foot forces.

    geom (ncon, 2), pos (ncon, 3): the contacts; f, tau (ncon, 3): their world force and torque
    on geom 1; role (ngeom,): each geom's foot, −1 if not a foot, _GROUND. Writes totals (6,)
    (force, moment), force (3,), foot_force (nfeet, 3), and the feet's contact points xy into
    points with their foot in point_foot.

    Returns:
        The number of points, whether a robot geom other than a foot touches the ground, and
        _OK or _NON_FINITE (the totals).
    """
    nfeet = foot_force.shape[0]
    for k in range(nfeet):
        foot_force[k, 0] = 0.0
        foot_force[k, 1] = 0.0
        foot_force[k, 2] = 0.0
    tfx = tfy = tfz = tmx = tmy = tmz = 0.0
    p0x, p0y, p0z = p0[0], p0[1], p0[2]
    other = False
    n = 0
    for i in range(geom.shape[0]):
        g0, g1 = geom[i, 0], geom[i, 1]
        r0, r1 = role[g0], role[g1]
        if r0 == _GROUND and r1 != _GROUND:
            k, neg = r1, False
        elif r1 == _GROUND and r0 != _GROUND:
            k, neg = r0, True  # the robot's geom is geom 0: it gets −f
        else:
            continue
        fx, fy, fz = f[i, 0], f[i, 1], f[i, 2]
        ux, uy, uz = tau[i, 0], tau[i, 1], tau[i, 2]
        if neg:
            fx, fy, fz, ux, uy, uz = -fx, -fy, -fz, -ux, -uy, -uz
        px, py = pos[i, 0], pos[i, 1]
        rx = px - p0x
        ry = py - p0y
        rz = pos[i, 2] - p0z
        tfx += fx
        tfy += fy
        tfz += fz
        tmx += (ry * fz - rz * fy) + ux  # (c.pos − p0) × f + τ
        tmy += (rz * fx - rx * fz) + uy
        tmz += (rx * fy - ry * fx) + uz
        if k < 0:
            other = True
            continue
        foot_force[k, 0] += fx
        foot_force[k, 1] += fy
        foot_force[k, 2] += fz
        points[n, 0] = px
        points[n, 1] = py
        point_foot[n] = k
        n += 1
    totals[0], totals[1], totals[2] = tfx, tfy, tfz
    totals[3], totals[4], totals[5] = tmx, tmy, tmz
    force[0], force[1], force[2] = tfx, tfy, tfz
    finite = True
    for j in range(6):
        finite = finite and math.isfinite(totals[j])
    return n, other, _OK if finite else _NON_FINITE


@numba.njit(cache=True)
def _support(
    points,
    point_foot,
    foot_force,
    totals,
    fn,
    flat,
    normal,
    p0,
    limit,
    scratch,
    in_contact,
    zmp,
    polygon,
):
    """Contact flags, support hull, ZMP and its inside margin, from :func:`_wrench_sums`.

    fn (nfeet + 1,): n·F of each foot and of the total, read only if not flat (else the z
    components are those dots); scratch (4, n, 2): support points, sorted points, hull, the
    hull's upper chain.

    Returns:
        The margin (NaN without a ZMP), the outcome (_OK, _BORDERLINE, _MARGIN: the ZMP not
        strictly inside a polygon), the numbers
        of support points and hull vertices (in scratch[0] and scratch[2]).
    """
    nfeet = foot_force.shape[0]
    support = scratch[0]
    ns = 0
    for k in range(nfeet):
        on = (foot_force[k, 2] if flat else fn[k]) > limit
        in_contact[k] = on
        if on:
            for j in range(points.shape[0]):
                if point_foot[j] == k:
                    support[ns, 0] = points[j, 0]
                    support[ns, 1] = points[j, 1]
                    ns += 1
    # zmp_on_plane: p = p0 + n × M_0 / (n·F), kept only for n·F > 0
    f_n = totals[2] if flat else fn[nfeet]
    tmx, tmy, tmz = totals[3], totals[4], totals[5]
    finite = False
    zx = zy = math.nan
    if f_n > 0.0 and math.isfinite(f_n):
        n0, n1, n2 = normal[0], normal[1], normal[2]
        zx = p0[0] + (n1 * tmz - n2 * tmy) / f_n
        zy = p0[1] + (n2 * tmx - n0 * tmz) / f_n
        zz = p0[2] + (n0 * tmy - n1 * tmx) / f_n
        finite = math.isfinite(zx) and math.isfinite(zy) and math.isfinite(zz)
    zmp[0] = zx
    zmp[1] = zy
    hull = scratch[2]
    nh, is_polygon = _hull(support[:ns], scratch[1], hull, scratch[3])
    if nh < 0:
        return math.nan, _BORDERLINE if finite else _BORDERLINE_NO_ZMP, ns, 0
    m = min(nh, polygon.shape[0])
    for j in range(m):
        polygon[j, 0] = hull[j, 0]
        polygon[j, 1] = hull[j, 1]
    for j in range(m, polygon.shape[0]):
        polygon[j, 0] = math.nan
        polygon[j, 1] = math.nan
    if not finite:
        return math.nan, _OK, ns, nh
    if not is_polygon:  # a point or segment support (the trot's diagonal), or none
        return _point_or_segment_margin(zmp, hull[:nh]), _OK, ns, nh
    margin = _inside_margin(zx, zy, hull[:nh])
    return margin, _OK if margin == margin else _MARGIN, ns, nh


@numba.njit(cache=True)
def _flat_measurement(
    efc_force,
    geom,
    kept_geom,
    efc_address,
    dim,
    friction,
    frame,
    pos,
    pyramidal,
    torque_free,
    role,
    p0,
    normal,
    limit,
    wrench,
    points,
    point_foot,
    scratch,
    totals,
    k,
    force,
    foot_force,
    in_contact,
    zmp,
    polygon,
    margin,
):
    """:func:`_contact_wrenches`, :func:`_wrench_sums` then :func:`_support` on a plane of
    normal e_z (``normal``, as the plane gives it: its zeros' signs kept), in one call, into
    row k of the logs force (K, 3), foot_force (K, nfeet, 3), in_contact (K, nfeet), zmp
    (K, 2), polygon (K, P, 2) and, when done (_OK), margin (K,).

    Returns:
        other contact, outcome (with _NON_FINITE, and, nothing written, _SMALL: scratch for
        fewer contacts, _MOVED: the other fields not the geoms' array's), support points, hull
        vertices.
    """
    if kept_geom.ctypes.data != geom.ctypes.data or kept_geom.shape[0] != geom.shape[0]:
        return False, _MOVED, 0, 0
    if geom.shape[0] > points.shape[0]:
        return False, _SMALL, 0, 0
    _contact_wrenches(efc_force, efc_address, dim, friction, frame, pyramidal, torque_free, wrench)
    world = wrench[1, : geom.shape[0]]
    n, other, code = _wrench_sums(
        geom,
        pos,
        world[:, :3],
        world[:, 3:],
        role,
        p0,
        points,
        point_foot,
        totals,
        force[k],
        foot_force[k],
    )
    if code != _OK:
        return other, code, 0, 0
    margin[k], code, ns, nh = _support(
        points[:n],
        point_foot[:n],
        foot_force[k],
        totals,
        totals,
        True,
        normal,
        p0,
        limit,
        scratch,
        in_contact[k],
        zmp[k],
        polygon[k],
    )
    return other, code, ns, nh


@numba.njit(cache=True)
def _chain(q, n, reverse, out):
    """One half of the monotone chain (geometry.convex_hull's ``half``) of q[:n] (forwards
    or reversed) into out; returns its length."""
    tol = _EPS * _EPS
    m = 0
    for i in range(n):
        r = n - 1 - i if reverse else i
        bx, by = q[r, 0], q[r, 1]
        while m >= 2:
            ox, oy = out[m - 2, 0], out[m - 2, 1]
            ax, ay = out[m - 1, 0], out[m - 1, 1]
            if (ax - ox) * (by - oy) - (ay - oy) * (bx - ox) > tol:
                break
            m -= 1
        out[m, 0] = bx
        out[m, 1] = by
        m += 1
    return m


@numba.njit(cache=True)
def _hull(points, q, hull, upper):
    """geometry.convex_hull for the loop's few contact points.

    points (n, 2); q, hull: (≥ n + 1, 2) scratch and output; upper (≥ n, 2) scratch (the
    upper chain: no allocation a tick).

    Returns:
        The number of hull vertices (the same, in the same order, in hull) and whether it is
        a polygon (≥ 3 vertices); (−1, False) when the area test that tells a polygon from a
        segment is too close to its threshold to be decided without numpy's own summation.
    """
    n = points.shape[0]
    if n == 0:
        return 0, False
    # sorted by x then y (np.lexsort's order; an insertion sort is stable like it)
    for i in range(n):
        x, y = points[i, 0], points[i, 1]
        j = i
        while j > 0 and (q[j - 1, 0] > x or (q[j - 1, 0] == x and q[j - 1, 1] > y)):
            q[j, 0] = q[j - 1, 0]
            q[j, 1] = q[j - 1, 1]
            j -= 1
        q[j, 0] = x
        q[j, 1] = y
    # near-duplicates (closer than _EPS to the previous point) dropped, in place
    nq = 1
    ax, ay = q[0, 0], q[0, 1]
    for i in range(1, n):
        bx, by = q[i, 0], q[i, 1]
        dx = bx - ax
        dy = by - ay
        if math.sqrt(dx * dx + dy * dy) > _EPS:
            q[nq, 0] = bx
            q[nq, 1] = by
            nq += 1
        ax, ay = bx, by
    if nq <= 2:
        for i in range(nq):
            hull[i, 0] = q[i, 0]
            hull[i, 1] = q[i, 1]
        return nq, False
    lower = _chain(q, nq, False, hull) - 1
    n_upper = _chain(q, nq, True, upper) - 1
    for i in range(n_upper):
        hull[lower + i, 0] = upper[i, 0]
        hull[lower + i, 1] = upper[i, 1]
    m = lower + n_upper
    if m <= 2:  # the ends
        hull[1, 0] = q[nq - 1, 0]
        hull[1, 1] = q[nq - 1, 1]
        hull[0, 0] = q[0, 0]
        hull[0, 1] = q[0, 1]
        return 2, False
    y_low = y_high = q[0, 1]
    for i in range(1, nq):
        y_low = min(y_low, q[i, 1])
        y_high = max(y_high, q[i, 1])
    threshold = _EPS * max(q[nq - 1, 0] - q[0, 0], y_high - y_low)
    # The shoelace sum here and numpy's dot products round differently, each by at most
    # (m + 2) units of round-off of Σ|x_i y_j| ≤ 2 m max|x| max|y|: decide outside that band.
    plus = minus = 0.0
    x0, y0 = hull[m - 1, 0], hull[m - 1, 1]
    for i in range(m):
        x1, y1 = hull[i, 0], hull[i, 1]
        plus += x0 * y1
        minus += x1 * y0
        x0, y0 = x1, y1
    area = abs(0.5 * (plus - minus))
    extent = max(-q[0, 0], q[nq - 1, 0]) * max(-y_low, y_high)
    band = 4.0 * (m + 2) * m * _ULP * extent
    if area > threshold + band:
        return m, True
    if area < threshold - band:
        hull[1, 0] = q[nq - 1, 0]
        hull[1, 1] = q[nq - 1, 1]
        hull[0, 0] = q[0, 0]
        hull[0, 1] = q[0, 1]
        return 2, False
    return -1, False


@numba.njit(cache=True)
def _inside_margin(x, y, hull):
    """geometry.signed_margin of a point inside a counter-clockwise polygon (m, 2); NaN when
    it is not strictly inside (numpy decides those)."""
    margin = math.inf
    m = hull.shape[0]
    ax, ay = hull[m - 1, 0], hull[m - 1, 1]
    for i in range(m):
        bx, by = hull[i, 0], hull[i, 1]
        ex = bx - ax  # the edge from the previous vertex to this one
        ey = by - ay
        length = math.sqrt(ex * ex + ey * ey)
        if length > 0.0:
            side = (ex * (y - ay) - ey * (x - ax)) / length
            if not side >= 0.0:
                return math.nan
            if side < margin:
                margin = side
        ax, ay = bx, by
    return margin if margin != 0.0 and margin != math.inf else math.nan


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
