"""The preview-control baseline: gains against an independent Riccati iteration, tracking."""

import numpy as np
import pytest

from zmpwalk.errors import SolverError
from zmpwalk.gait import plan_biped_walk
from zmpwalk.geometry import signed_margin
from zmpwalk.preview import PreviewController, preview_gains

DT, HEIGHT = 0.01, 0.8


def _gains_by_iteration(dt, height, n_preview, q=1.0, r=1e-6, iters=20000):
    """The same servo from the Riccati difference equation iterated to convergence."""
    g = 9.81
    a = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1.0]])
    b = np.array([[dt**3 / 6], [dt * dt / 2], [dt]])
    c = np.array([[1, 0, -height / g]])
    aa = np.block([[np.eye(1), c @ a], [np.zeros((3, 1)), a]])
    bb = np.vstack([c @ b, b])
    qq = np.diag([q, 0, 0, 0])
    p = np.eye(4)
    for _ in range(iters):
        k = np.linalg.solve(r + bb.T @ p @ bb, bb.T @ p @ aa)
        p = qq + aa.T @ p @ (aa - bb @ k)
    k = np.linalg.solve(r + bb.T @ p @ bb, bb.T @ p @ aa)[0]
    ac = aa - bb @ k[None, :]
    gd = [-k[0]]
    x = -ac.T @ p @ np.array([1.0, 0, 0, 0])
    for _ in range(n_preview - 1):
        gd.append((np.linalg.solve(r + bb.T @ p @ bb, bb.T @ x[:, None]))[0, 0])
        x = ac.T @ x
    return k[0], k[1:], np.array(gd)


def test_gains_match_an_independent_riccati_iteration():
    gains = preview_gains(DT, HEIGHT, preview_time=1.6)
    gi, gx, gd = _gains_by_iteration(DT, HEIGHT, gains.n_preview)
    # The iteration converges geometrically; 1e-6 relative is far below any effect on tracking.
    np.testing.assert_allclose(gains.gi, gi, rtol=1e-6)
    np.testing.assert_allclose(gains.gx, gx, rtol=1e-6)
    np.testing.assert_allclose(gains.gd, gd, rtol=1e-5, atol=1e-6 * abs(gd).max())
    assert abs(gains.gd[-1]) < 1e-2 * abs(gains.gd).max()  # preview long enough: gains decayed


def test_walk_keeps_the_model_zmp_inside_the_planned_soles():
    gait = plan_biped_walk(n_steps=8, step_length=0.3, step_width=0.2,
                           single_support=0.6, double_support=0.1)  # fmt: skip
    gains = preview_gains(DT, HEIGHT)
    ctrl = PreviewController(gains, com_xy=(0.0, 0.0))
    t = np.arange(0.0, gait.duration + 2.0, DT)
    ref = gait.zmp_target(t)
    n = gains.n_preview
    margins, errors, com = [], [], []
    for k in range(len(t) - n - 1):
        state, zmp = ctrl.step(ref[k : k + n + 1])
        tk = t[k + 1]
        if tk <= gait.duration:
            margins.append(signed_margin(zmp, gait.support_polygon(tk, 0.22, 0.12)))
            errors.append(np.linalg.norm(zmp - ref[k + 1]))
        com.append(state[:, 0])
    # Measured 5.2 cm and 4.5 mm RMS: bounds with room for solver settings, not for a bug.
    assert min(margins) > 0.04  # the model ZMP stays ≥ 4 cm inside the planned support
    assert np.sqrt(np.mean(np.square(errors))) < 0.01  # and follows its reference
    end = gait.phases[-1]
    mid = 0.5 * (np.array(end.left.position) + np.array(end.right.position))
    assert np.linalg.norm(com[-1] - mid) < 0.01  # the CoG comes to rest between the feet


def test_start_with_steps_in_view_does_not_jolt_the_cog():
    gait = plan_biped_walk(n_steps=2, step_length=0.3, step_width=0.2, single_support=0.6,
                           double_support=0.1, start_delay=0.0)  # fmt: skip
    gains = preview_gains(DT, HEIGHT)
    ctrl = PreviewController(gains, com_xy=(0.0, 0.0))
    ref = gait.zmp_target(np.arange(gains.n_preview + 1) * DT)
    _, zmp = ctrl.step(ref)
    # The summed (absolute) law jumps the model ZMP by ~1 m here; the incremental one stays put.
    assert np.linalg.norm(zmp - ref[0]) < 0.02


def test_reference_of_the_wrong_length_is_refused():
    ctrl = PreviewController(preview_gains(DT, HEIGHT), com_xy=(0, 0))
    with pytest.raises(SolverError, match="N_L"):
        ctrl.step(np.zeros((3, 2)))
