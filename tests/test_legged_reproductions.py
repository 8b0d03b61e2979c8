"""Acceptance checks of the legged reproductions, recomputed from the stored run directories.

Each case runs once per module (its solvers' JIT compilation dominates the runtime) and the
checks read timeseries.npz, not the summary, so they do not trust the code that wrote it.
"""

import json

import numpy as np
import pytest

from zmpwalk.models.point_mass import GRAVITY
from zmpwalk.models.swing_leg import TABLE_3, foot_heights
from zmpwalk.reproductions import run_case

METHODS = ("cgmres", "sweep", "rhgm")


@pytest.fixture(scope="module", params=["point-mass", "swing-leg", "swing-leg-tuned"])
def case(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    run_case(request.param, out, record=False)
    data = dict(np.load(out / "timeseries.npz"))
    summary = json.loads((out / "summary.json").read_text())
    return request.param, out, data, summary


def _runs(name, data):
    prefixes = ["", "linear_"] if name == "swing-leg" else [""]
    return [p + m for p in prefixes for m in METHODS]


def test_run_directory_has_every_method_and_a_figure(case):
    name, out, data, _ = case
    assert (out / f"{name}.png").stat().st_size > 10_000
    for run in _runs(name, data):
        for key in ("t", "x", "u", "horizon", "opt_error", "solver_time"):
            assert f"{run}/{key}" in data


def test_zmp_from_logged_velocities_matches_u_zmp(case):
    name, _, data, _ = case
    axes = [(0, 2, 3, 5, 3), (1, 2, 4, 5, 4)] if name == "point-mass" else [(0, 1, 4, 5, 2)]
    for run in _runs(name, data):
        t, x, u = data[f"{run}/t"], data[f"{run}/x"], data[f"{run}/u"]
        dt = np.diff(t)
        for ix, iz, ivx, ivz, iu in axes:
            ddx = np.diff(x[:, ivx]) / dt
            ddz = np.diff(x[:, ivz]) / dt
            zmp = x[:-1, ix] - x[:-1, iz] * ddx / (ddz + GRAVITY)
            err = np.abs(zmp - u[:-1, iu]).max()
            assert err <= 1e-3, f"{run}: ZMP from velocities differs from u_zmp by {err:.2e} m"


def test_swing_foot_clearance_slack_and_residual(case):
    name, _, data, _ = case
    if name == "point-mass":
        pytest.skip("no swing leg")
    failures = []
    for run in _runs(name, data):
        x, err = data[f"{run}/x"], data[f"{run}/opt_error"]
        h = foot_heights(x)[:, 0]
        if h.min() < -1e-3:
            failures.append(f"{run}: foot height {h.min():.4f} m < −1 mm")
        gap = np.abs(h - x[:, 8] ** 2).max()
        if gap > 1e-3:
            failures.append(f"{run}: |h − d²| = {gap:.2e} > 1e-3")
        if np.nanmax(err) > 1e-2:
            failures.append(f"{run}: residual {np.nanmax(err):.2e} > 1e-2")
    assert not failures, "; ".join(failures)


def test_tuned_swing_leg_reaches_the_target_pose(case):
    name, _, data, _ = case
    if name != "swing-leg-tuned":
        pytest.skip("tuned case only")
    xf = np.array(TABLE_3["xf"][:4])
    for run in _runs(name, data):
        err = np.abs(data[f"{run}/x"][-1, :4] - xf).max()
        assert err <= 0.1, f"{run}: final [x, z, θ1, θ2] is {err:.3f} from x_f"


def test_point_mass_zmp_stays_in_the_sole(case):
    name, _, data, _ = case
    if name != "point-mass":
        pytest.skip("point-mass only")
    for run in _runs(name, data):
        zmp = data[f"{run}/u"][:, 3:5]
        margin = np.min(np.array([0.11, 0.06]) - np.abs(zmp), axis=1)
        assert margin.min() > 0.0, f"{run}: ZMP leaves the sole by {-margin.min():.4f} m"
