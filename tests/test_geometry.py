"""Convex hull and signed ZMP margin, against hand-computed answers and a naive reference."""

import numpy as np
import pytest

from zmpwalk.geometry import convex_hull, point_segment_distance, polygon_area, signed_margin

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def test_hull_of_square_with_interior_and_duplicate_points():
    pts = np.vstack([SQUARE, [[0.5, 0.5], [0.2, 0.7], [1.0, 1.0], [0.5, 0.0]]])
    hull = convex_hull(pts)
    assert len(hull) == 4
    assert polygon_area(hull) == pytest.approx(1.0)  # counter-clockwise: positive area
    assert {tuple(v) for v in hull} == {tuple(v) for v in SQUARE}


def test_hull_ignores_nan_padding():
    pts = np.vstack([SQUARE, np.full((3, 2), np.nan)])
    assert len(convex_hull(pts)) == 4


def test_degenerate_hulls():
    assert convex_hull(np.zeros((0, 2))).shape == (0, 2)
    assert convex_hull([[1.0, 2.0], [1.0, 2.0]]).shape == (1, 2)
    seg = convex_hull([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0], [0.25, 0.25]])
    assert seg.shape == (2, 2)
    np.testing.assert_allclose(seg, [[0.0, 0.0], [1.0, 1.0]])


def test_hull_contains_random_points():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 2))
    hull = convex_hull(pts)
    margins = np.array([signed_margin(p, hull) for p in pts])
    assert np.all(margins >= -1e-12)  # every input point is inside or on the hull (round-off)
    assert np.sum(np.isclose(margins, 0.0, atol=1e-12)) == len(hull)  # vertices lie on it


def test_margin_sign_inside_outside_on_boundary():
    assert signed_margin([0.5, 0.5], SQUARE) == pytest.approx(0.5)
    assert signed_margin([0.9, 0.5], SQUARE) == pytest.approx(0.1)
    assert signed_margin([1.5, 0.5], SQUARE) == pytest.approx(-0.5)
    assert signed_margin([2.0, 2.0], SQUARE) == pytest.approx(-np.sqrt(2.0))  # nearest: corner
    assert signed_margin([1.0, 0.3], SQUARE) == pytest.approx(0.0)
    assert signed_margin([0.5, 0.5], SQUARE[::-1]) == pytest.approx(0.5)  # clockwise input


def test_margin_on_segment_and_point_is_minus_distance():
    seg = np.array([[0.0, 0.0], [1.0, 0.0]])
    assert signed_margin([0.5, 0.0], seg) == pytest.approx(0.0)  # on the segment: zero, not > 0
    assert signed_margin([0.5, 0.2], seg) == pytest.approx(-0.2)
    assert signed_margin([-0.3, -0.4], seg) == pytest.approx(-0.5)  # beyond an end point
    assert signed_margin([3.0, 4.0], [[0.0, 0.0]]) == pytest.approx(-5.0)
    assert signed_margin([0.0, 0.0], [[0.0, 0.0]]) == 0.0
    assert signed_margin([0.0, 0.0], np.zeros((0, 2))) == -np.inf


def test_margin_matches_naive_reference_on_random_polygons():
    # naive reference: min over edges of the distance, sign from a ray-free half-plane test
    rng = np.random.default_rng(1)
    for _ in range(20):
        hull = convex_hull(rng.uniform(-1, 1, size=(12, 2)))
        for p in rng.uniform(-1.5, 1.5, size=(20, 2)):
            d = min(
                point_segment_distance(p, hull[i], hull[(i + 1) % len(hull)])
                for i in range(len(hull))
            )
            e = np.roll(hull, -1, axis=0) - hull
            r = p - hull
            inside = np.all(e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0] >= 0)
            assert signed_margin(p, hull) == pytest.approx(d if inside else -d, abs=1e-12)
