"""Planar geometry of support polygons: convex hull and signed margin (pure numpy).

Conventions (docs/method.md §6): polygons are in the ground plane, vertices counter-clockwise,
without repetition of the first vertex. The *margin* of a point is its signed distance
to the polygon boundary, positive inside. A degenerate polygon (a segment or a single point,
e.g. the diagonal support of a trotting quadruped with point feet) has no interior, so its
margin is ≤ 0: minus the distance to the segment or point.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "convex_hull",
    "point_segment_distance",
    "polygon_area",
    "signed_margin",
]

# Points closer than this [m] are one point; a hull thinner than this is a segment. Far below
# any sole or foot spacing (cm) and far above float round-off of world coordinates (1e-15 m).
_EPS = 1e-9


def _as_points(points: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"expected points of shape (N, 2), got {p.shape}")
    return p[np.all(np.isfinite(p), axis=1)]


def convex_hull(points: ArrayLike) -> NDArray[np.float64]:
    """Convex hull of planar points (Andrew's monotone chain).

    Args:
        points: (N, 2) points [m]; non-finite rows (NaN padding) are ignored.

    Returns:
        (M, 2) hull vertices, counter-clockwise, collinear points removed. M = 0 for no points,
        1 for coincident points, 2 for collinear points (a segment: its two end points).
    """
    p = _as_points(points)
    if len(p) == 0:
        return np.zeros((0, 2))
    p = p[np.lexsort((p[:, 1], p[:, 0]))]
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    p = p[np.concatenate([[True], step > _EPS])]  # merge (near-)duplicates, keep exact values
    if len(p) <= 2:
        return p

    def cross(o: NDArray, a: NDArray, b: NDArray) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq: NDArray) -> list[NDArray]:
        chain: list[NDArray] = []
        for q in seq:
            # cross <= eps² drops collinear points, so a straight line collapses to its ends
            while len(chain) >= 2 and cross(chain[-2], chain[-1], q) <= _EPS * _EPS:
                chain.pop()
            chain.append(q)
        return chain

    lower = half(p)
    upper = half(p[::-1])
    hull = np.array(lower[:-1] + upper[:-1])
    if len(hull) < 2:  # every point on one line: lower and upper chains are the same segment
        return np.array([p[0], p[-1]])
    if len(hull) == 2 or abs(polygon_area(hull)) <= _EPS * np.ptp(p, axis=0).max():
        ends = np.array([p[0], p[-1]])
        return ends
    return hull


def polygon_area(vertices: ArrayLike) -> float:
    """Signed area [m²] of a polygon (positive for counter-clockwise vertices)."""
    v = np.asarray(vertices, dtype=float)
    if len(v) < 3:
        return 0.0
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def point_segment_distance(point: ArrayLike, a: ArrayLike, b: ArrayLike) -> float:
    """Euclidean distance [m] from ``point`` to the segment from ``a`` to ``b`` (all (2,))."""
    p, a, b = (np.asarray(v, dtype=float) for v in (point, a, b))
    ab = b - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def signed_margin(point: ArrayLike, polygon: ArrayLike) -> float:
    """Signed distance [m] from a point to a convex polygon's boundary, positive inside.

    Args:
        point: (2,) the point, e.g. the ZMP on the ground plane.
        polygon: (M, 2) convex polygon, counter-clockwise (as :func:`convex_hull` returns it);
            NaN rows are ignored. M = 1 (point) or 2 (segment) give minus the distance to it
            (≤ 0, zero only on it); M = 0 gives -inf (no support at all).

    Returns:
        The margin [m].
    """
    p = np.asarray(point, dtype=float).reshape(2)
    v = _as_points(polygon)
    if len(v) == 0 or not np.all(np.isfinite(p)):
        return -np.inf if len(v) == 0 else np.nan
    if len(v) == 1:
        return -float(np.linalg.norm(p - v[0]))
    if len(v) == 2:
        return -point_segment_distance(p, v[0], v[1])
    if polygon_area(v) < 0.0:
        v = v[::-1]
    a = v
    b = np.roll(v, -1, axis=0)
    edge = b - a  # (M, 2)
    length = np.linalg.norm(edge, axis=1)
    keep = length > 0.0
    a, edge, length = a[keep], edge[keep], length[keep]
    # signed distance to each edge's supporting line, positive on the inner (left) side
    rel = p - a
    side = (edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0]) / length
    if np.all(side >= 0.0):
        return float(side.min())
    dist = min(point_segment_distance(p, a[i], a[i] + edge[i]) for i in range(len(a)))
    return -dist
