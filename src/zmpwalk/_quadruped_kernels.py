"""Compiled per-tick helpers of :class:`zmpwalk.quadruped.QuadrupedController` (numba).

The quadruped's tick calls its big kernel (:func:`zmpwalk._walking_kernels.control_point_feet`)
once; what it gathers before that is a few small array steps, each of which as numpy costs
a call's overhead (a temporary, a dispatch) for a handful of numbers. Here they are one
compiled call each. They call nothing compiled in another module (numba's cache of a
function follows only its own file).

No MuJoCo in here: only arrays.
"""

from __future__ import annotations

import numba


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
