"""The quadruped controller's compiled helpers (:mod:`zmpwalk._quadruped_kernels`) against
the numpy they replace."""

from __future__ import annotations

import numpy as np

from tolerances import assert_close
from zmpwalk._quadruped_kernels import contact_points, line_zmp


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
    assert_close(got, want)


def test_line_zmp_is_the_point_on_each_line_of_its_inputs():
    rng = np.random.default_rng(1)
    params = rng.normal(size=(21, 9))  # 21 nodes' parameters, the lines in 5 of 9 columns
    cols = np.array([6, 2, 0, 8, 4])
    inputs = rng.normal(size=(20, 5))  # the stages' inputs, s and e in columns 3 and 4
    s, e = inputs[:, 3], inputs[:, 4]
    got = line_zmp(params, cols, s, e)
    # the numpy version before the kernel, on the first 20 rows
    ax, ay, dx, dy, m = params[:20, cols].T
    want = np.stack([ax + s * dx - m * e * dy, ay + s * dy + m * e * dx], axis=-1)
    assert_close(got, want)
    # on a diagonal (m = 0) the ZMP is a + s d, on the line whatever e
    params[:, 4] = 0.0
    line = params[:20, cols]
    assert_close(
        line_zmp(params, cols, s, 7 * e), line[:, :2] + s[:, None] * line[:, 2:4]
    )
