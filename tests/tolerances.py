"""The comparison of a compiled kernel with the numpy or MuJoCo computation it replaces."""

from __future__ import annotations

import numpy as np


def assert_close(got, want, err_msg: str = "") -> None:
    """Equal up to rounding: rtol 1e-12 and an atol of 1e-12 of the largest entry (the same
    arithmetic in another order, or fused differently by another compiler or BLAS, differs by
    a few ulp of the terms it sums, which cancellation leaves in small entries); NaNs in the
    same places."""
    want = np.asarray(want, dtype=float)
    scale = float(np.nanmax(np.abs(want), initial=1.0))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale, err_msg=err_msg)
