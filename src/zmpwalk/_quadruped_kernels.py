"""Compiled per-tick helpers of :class:`zmpwalk.quadruped.QuadrupedController` and its
:class:`~zmpwalk.quadruped.LinePlanner` (numba).

The quadruped's tick calls its big kernel (:func:`zmpwalk._walking_kernels.control_point_feet`)
once; what it gathers before that is a few small array steps, each of which as numpy costs
a call's overhead (a temporary, a dispatch) for a handful of numbers. Here they are one
compiled call each. They call nothing compiled in another module (numba's cache of a
function follows only its own file).

No MuJoCo in here: only arrays.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def contact_points(geom_xpos, contact_geoms, radius, out):
    """The point feet's contact points, the lowest points of their spheres, into ``out``
    (nfeet, 3), returned: geom_xpos (ngeom, 3) the geoms' centres (world), contact_geoms
    (nfeet,) each foot's sphere, radius (nfeet,) [m] (one call instead of numpy's gather and
    subtraction, each a temporary)."""
    for k in range(contact_geoms.shape[0]):
        g = contact_geoms[k]
        out[k, 0] = geom_xpos[g, 0]
        out[k, 1] = geom_xpos[g, 1]
        out[k, 2] = geom_xpos[g, 2] - radius[k]
    return out


@numba.njit(cache=True)
def line_zmp(params, cols, s, e):
    """(K, 2) the ZMP a + s d + m e n (n = d rotated +90°) of the line RHC's inputs s, e (K,)
    on the lines of the first K rows of its stage parameters params (≥ K, np), whose columns
    cols (5,) are a_x, a_y, d_x, d_y, m (:meth:`zmpwalk.quadruped.LinePlanner.predict`: one
    call instead of a dozen numpy operations on strided columns, each a temporary)."""
    out = np.empty((s.shape[0], 2))
    for k in range(s.shape[0]):
        ax, ay = params[k, cols[0]], params[k, cols[1]]
        dx, dy, m = params[k, cols[2]], params[k, cols[3]], params[k, cols[4]]
        out[k, 0] = ax + s[k] * dx - m * e[k] * dy
        out[k, 1] = ay + s[k] * dy + m * e[k] * dx
    return out
