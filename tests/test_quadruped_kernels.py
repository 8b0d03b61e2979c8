"""The quadruped controller's compiled helpers (:mod:`zmpwalk._quadruped_kernels`) against
the numpy they replace."""

from __future__ import annotations

import numpy as np

from zmpwalk._quadruped_kernels import contact_points


def test_contact_points_are_the_spheres_lowest_points():
    rng = np.random.default_rng(0)
    geom_xpos = rng.normal(size=(12, 3))
    geoms = np.array([7, 2, 11, 4])
    radius = rng.uniform(0.01, 0.03, size=4)
    out = np.full((4, 3), np.nan)
    got = contact_points(geom_xpos, geoms, radius, out)
    want = geom_xpos[geoms]  # the numpy version before the kernel
    want[:, 2] -= radius
    assert got is out
    # the same one subtraction per point: the same bits
    np.testing.assert_array_equal(got, want)
