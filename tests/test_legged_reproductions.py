"""Acceptance checks of the legged reproductions, recomputed from the stored run directories.

Each case runs once per module (its solvers' JIT compilation dominates the runtime), the swing
leg's two in another process meanwhile, and the checks read timeseries.npz, not the summary, so
they do not trust the code that wrote it.
"""

import json

import numpy as np
import pytest

from zmpwalk.models.point_mass import GRAVITY
from zmpwalk.models.swing_leg import TABLE_3, foot_heights
from zmpwalk.reproductions import run_case

METHODS = ("cgmres", "sweep", "rhgm")


# the cases run here first, those in another process meanwhile last (each list ~1 min on CI)
CASES = ("point-mass", "biped-zmp", "trot-zmp", "swing-leg", "swing-leg-tuned")
POINT_MASS_CASES = ("point-mass", "biped-zmp", "trot-zmp")  # point_mass_3d: u_zmp in u[:, 3:5]
LEG_CASES = ("swing-leg", "swing-leg-tuned")
BACKGROUND = LEG_CASES  # in one other process: they share the leg models' compiled solvers


@pytest.fixture(scope="module")
def cases(tmp_path_factory, background_cases):
    """Run each case at most once per module, on first use (BACKGROUND's in one other process,
    started with the module); returns (name, out, data, summary)."""
    outs = {name: tmp_path_factory.mktemp(name) for name in (*CASES, "pseudo-zmp")}
    # each with its recording, which a test verifies
    background = background_cases({n: outs[n] for n in BACKGROUND}, tmp_path_factory.mktemp("log"))
    done = {}

    def get(name):
        if name not in done:
            out = outs[name]
            if name in BACKGROUND:
                background.wait()
            else:
                run_case(name, out)
            data = dict(np.load(out / "timeseries.npz"))
            summary = json.loads((out / "summary.json").read_text())
            done[name] = (name, out, data, summary)
        return done[name]

    yield get
    background.stop()


def _runs(name, method):
    prefixes = ["", "linear_"] if name == "swing-leg" else [""]
    return [p + method for p in prefixes]


@pytest.mark.parametrize("name", CASES)
def test_run_directory_has_every_method_and_a_figure(cases, name):
    name, out, data, _ = cases(name)
    assert (out / f"{name}.png").stat().st_size > 10_000
    for method in METHODS:
        for run in _runs(name, method):
            for key in ("t", "x", "u", "horizon", "opt_error", "solver_time"):
                assert f"{run}/{key}" in data


def zmp_hold_error(t, x, u, axis, difference="forward"):
    """|x − z ẍ/(z̈ + g) − u_zmp| per row k, ẍ and z̈ differenced from the logged velocities.

    The plant holds u_k over [t_k, t_{k+1}] (ZOH), so the CoG's acceleration over that interval
    is constant and equals the forward difference (v_{k+1} − v_k)/Δt exactly; it is compared with
    row k (x_k, z_k, u_zmp,k: where the constraint is imposed). A central difference
    (v_{k+1} − v_{k−1})/(2Δt) averages the inputs of two intervals, u_{k−1} and u_k, so it does not
    compare like with like under a held input.
    """
    ix, iz, ivx, ivz, iu = axis
    if difference == "forward":
        dt = np.diff(t)
        ddx, ddz = np.diff(x[:, ivx]) / dt, np.diff(x[:, ivz]) / dt
        rows = slice(0, -1)
    else:
        dt2 = t[2:] - t[:-2]
        ddx, ddz = (x[2:, ivx] - x[:-2, ivx]) / dt2, (x[2:, ivz] - x[:-2, ivz]) / dt2
        rows = slice(1, -1)
    zmp = x[rows, ix] - x[rows, iz] * ddx / (ddz + GRAVITY)
    return np.abs(zmp - u[rows, iu])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", CASES)
def test_zmp_from_logged_velocities_matches_u_zmp(cases, name, method):
    name, _, data, _ = cases(name)
    axes = [(0, 2, 3, 5, 3), (1, 2, 4, 5, 4)] if name in POINT_MASS_CASES else [(0, 1, 4, 5, 2)]
    for run in _runs(name, method):
        t, x, u = data[f"{run}/t"], data[f"{run}/x"], data[f"{run}/u"]
        for axis in axes:
            err = np.nanmax(zmp_hold_error(t, x, u, axis))
            assert err <= 1e-3, f"{run}: ZMP from velocities differs from u_zmp by {err:.2e} m"


@pytest.mark.parametrize("check", ["clearance", "slack", "residual"])
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", LEG_CASES)
def test_swing_foot_clearance_slack_and_residual(cases, name, method, check):
    name, _, data, _ = cases(name)
    failures = []
    for run in _runs(name, method):
        x, err = data[f"{run}/x"], data[f"{run}/opt_error"]
        h = foot_heights(x)[:, 0]
        gap = np.abs(h - x[:, 8] ** 2).max()
        if check == "clearance" and h.min() < -1e-3:
            failures.append(f"{run}: foot height {h.min():.4f} m < −1 mm")
        if check == "slack" and gap > 1e-3:
            failures.append(f"{run}: |h − d²| = {gap:.2e} > 1e-3")
        if check == "residual" and np.nanmax(err) > 1e-2:
            failures.append(f"{run}: residual {np.nanmax(err):.2e} > 1e-2")
    assert not failures, "; ".join(failures)


@pytest.mark.parametrize("method", METHODS)
def test_tuned_swing_leg_reaches_the_target_pose(cases, method):
    name, _, data, _ = cases("swing-leg-tuned")
    xf = np.array(TABLE_3["xf"][:4])
    for run in _runs(name, method):
        err = np.abs(data[f"{run}/x"][-1, :4] - xf).max()
        assert err <= 0.1, f"{run}: final [x, z, θ1, θ2] is {err:.3f} from x_f"


def test_point_mass_zmp_stays_in_the_sole(cases):
    _, _, data, _ = cases("point-mass")
    for run in METHODS:
        zmp = data[f"{run}/u"][:, 3:5]
        margin = np.min(np.array([0.11, 0.06]) - np.abs(zmp), axis=1)
        assert margin.min() > 0.0, f"{run}: ZMP leaves the sole by {-margin.min():.4f} m"


def test_pseudo_zmp_compares_the_conventional_method_on_the_same_motion(cases):
    from zmpwalk.legged_reproductions import POINT_MASS_SETTINGS, PSEUDO_ZMP_SETTINGS

    _, out, data, summary = cases("pseudo-zmp")
    assert (out / "pseudo-zmp.png").stat().st_size > 10_000
    mass = PSEUDO_ZMP_SETTINGS["mass"]
    for method in (*METHODS, "preview"):
        u, x = data[f"{method}/u"], data[f"{method}/x"]
        # Ankle at the sole centre: the reaction m (z̈ + g) at the ZMP p gives τ = p × F.
        force = mass * u[:, 2]
        tau = np.column_stack([force * u[:, 4], -force * u[:, 3]])
        reported = summary["methods"][method]["ankle_torque_peak"]
        np.testing.assert_allclose(np.abs(tau).max(axis=0), reported, rtol=1e-12)
        assert np.all(np.abs(u[:, 3:5]) < [0.11, 0.06]), method  # ZMP inside the sole
    x, u, t = data["preview/x"], data["preview/u"], data["preview/t"]
    assert np.ptp(x[:, 2]) == 0.0 and np.all(u[:, 2] == GRAVITY)  # eq. 3.3: constant height
    # The cart-table ZMP p = c − (h/g) c̈ (eq. 3.4's model) holds row by row.
    np.testing.assert_allclose(u[:, 3], x[:, 0] - x[:, 2] / GRAVITY * u[:, 0], atol=1e-12)
    s = POINT_MASS_SETTINGS
    a, b = np.asarray(s["zmp_start"]), np.asarray(s["zmp_end"])
    ramp = np.clip((t - s["ramp"][0]) / (s["ramp"][1] - s["ramp"][0]), 0.0, 1.0)[:, None]
    error = np.linalg.norm(u[:, 3:5] - (a + ramp * (b - a)), axis=1)
    # Measured 9.3 mm RMS: the preview anticipates the ramp (the ZMP steps back first).
    assert np.sqrt(np.mean(error**2)) < 0.015


def _halfplane_margin(point, polygon):
    """min over the edges of a counter-clockwise convex polygon of the signed distance to the
    edge's line, positive inside: the exact distance to the boundary for an inside point."""
    p = np.asarray(polygon, dtype=float)
    a, b = p, np.roll(p, -1, axis=0)
    edge = b - a
    normal = np.column_stack([-edge[:, 1], edge[:, 0]]) / np.linalg.norm(edge, axis=1)[:, None]
    return float(np.min(np.sum((np.asarray(point) - a) * normal, axis=1)))


def _segment_distance(point, a, b):
    a, b, q = (np.asarray(v, dtype=float) for v in (a, b, point))
    s = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(q - (a + s * (b - a))))


@pytest.mark.parametrize("method", METHODS)
def test_biped_zmp_stays_a_centimetre_inside_the_planned_support(cases, method):
    from zmpwalk.legged_reproductions import BIPED_ZMP_SETTINGS, biped_zmp_gait

    _, _, data, _ = cases("biped-zmp")
    gait = biped_zmp_gait(BIPED_ZMP_SETTINGS)
    t, u = data[f"{method}/t"], data[f"{method}/u"]
    assert np.isfinite(u).all(), f"{method} diverged"
    assert t[-1] >= gait.duration - 1e-9 and len(gait.footsteps) >= 6
    margin = np.array(
        [
            _halfplane_margin(z, gait.support_polygon(tk, 0.22, 0.12))
            for tk, z in zip(t, u[:, 3:5], strict=True)
        ]
    )
    # 1 cm: the acceptance margin of the planned ZMP inside the planned sole(s).
    assert margin.min() >= 0.01, (
        f"{method}: margin {margin.min():.4f} m at t = {t[margin.argmin()]}"
    )
    # The ZMP really transfers: it visits every stance sole (the closing step's foot never
    # stands alone: the ZMP ends between the feet).
    for step in gait.footsteps[:-1]:
        inside = np.abs(u[:, 3:5] - step.position) <= np.array([0.11, 0.06]) - 0.01
        assert inside.all(axis=1).any(), f"{method}: ZMP never on the sole at {step.position}"


def test_biped_zmp_reports_the_sway_per_step(cases):
    from zmpwalk.gait import SupportPhase
    from zmpwalk.legged_reproductions import BIPED_ZMP_SETTINGS, biped_zmp_gait

    _, _, data, summary = cases("biped-zmp")
    gait = biped_zmp_gait(BIPED_ZMP_SETTINGS)
    single = [p for p in gait.phases if p.kind is not SupportPhase.DOUBLE]
    for method in METHODS:
        t, u = data[f"{method}/t"], data[f"{method}/u"]
        sway = summary["methods"][method]["sway"]
        assert len(sway) == len(single) >= 6
        for entry, phase in zip(sway, single, strict=True):
            stance = phase.left if phase.kind is SupportPhase.LEFT else phase.right
            rel = u[(t >= phase.start) & (t < phase.end), 3:5] - stance.position  # yaw 0
            # Same samples, same arithmetic up to round-off.
            np.testing.assert_allclose(entry["x_range"], [rel[:, 0].min(), rel[:, 0].max()],
                                       atol=1e-12)  # fmt: skip
            np.testing.assert_allclose(entry["y_range"], [rel[:, 1].min(), rel[:, 1].max()],
                                       atol=1e-12)  # fmt: skip
            np.testing.assert_allclose(entry["smallest_sole"], 2 * np.abs(rel).max(axis=0),
                                       atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("method", METHODS)
def test_trot_zmp_runs_along_the_diagonal_support_segments(cases, method):
    from zmpwalk.legged_reproductions import TROT_ZMP_SETTINGS, trot_zmp_gait

    _, _, data, _ = cases("trot-zmp")
    gait = trot_zmp_gait(TROT_ZMP_SETTINGS)
    assert sum(len(p.stance) == 2 for p in gait.phases) >= 6
    t, u = data[f"{method}/t"], data[f"{method}/u"]
    assert np.isfinite(u).all(), f"{method} diverged"
    worst = 0.0
    for tk, z in zip(t, u[:, 3:5], strict=True):
        feet = gait.support_points(tk)
        if len(feet) == 2:
            worst = max(worst, _segment_distance(z, *feet))
        else:  # four-foot stance: the rectangle of the feet (FL, FR, RR, RL counter-clockwise)
            rect = feet[[0, 2, 3, 1]]
            assert _halfplane_margin(z, rect) >= 0.0, f"{method}: outside the 4 feet at {tk}"
    # 1.5 cm: the acceptance distance of the planned ZMP to the diagonal segment.
    assert worst <= 0.015, f"{method}: ZMP {worst:.4f} m from the support segment"


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["biped-zmp", "trot-zmp"])
def test_walk_cog_keeps_its_height_and_stays_over_the_plan(cases, name, method):
    from zmpwalk import legged_reproductions as lr

    _, _, data, _ = cases(name)
    s = lr.BIPED_ZMP_SETTINGS if name == "biped-zmp" else lr.TROT_ZMP_SETTINGS
    gait = lr.biped_zmp_gait(s) if name == "biped-zmp" else lr.trot_zmp_gait(s)
    t, x = data[f"{method}/t"], data[f"{method}/x"]
    # 10 cm / 30 cm: sanity bounds of a walk (measured ≤ 6 cm / 18 cm for C/GMRES and sweep).
    assert np.abs(x[:, 2] - s["cog_height"]).max() <= 0.1, f"{method}: CoG height"
    assert np.linalg.norm(x[:, :2] - gait.zmp_target(t), axis=1).max() <= 0.3, f"{method}: CoG"


@pytest.mark.parametrize("name", (*CASES, "pseudo-zmp"))
def test_reproduction_recording_verifies(cases, name):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    _, out, _, _ = cases(name)
    local = Path(sys.executable).parent / "rerun"
    rerun = str(local) if local.is_file() else shutil.which("rerun")
    proc = subprocess.run([rerun, "rrd", "verify", str(out / "recording.rrd")],
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
