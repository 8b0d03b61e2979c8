"""The 3-link reproductions (issue 2): the tuned case reaches the upright with the methods that
claim it (RHGM and the multiple-shooting C/GMRES and sweep must), and every logged step agrees
with an independent MuJoCo model of the arm."""

from __future__ import annotations

import json

import numpy as np
import pytest

import reference_solutions as ref
from zmpwalk.reproductions import THREE_LINK_SETTINGS, run_case

METHODS = ("rhgm", "cgmres", "sweep")


@pytest.fixture(scope="module", params=["three-link-tuned", "three-link"])
def case(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(request.param)
    run_case(request.param, out)  # with its recording, which a test verifies
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "timeseries.npz") as data:
        series = {k: data[k] for k in data.files}
    return request.param, summary, series, out


def test_recording_verifies(case):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    out = case[3]
    local = Path(sys.executable).parent / "rerun"
    rerun = str(local) if local.is_file() else shutil.which("rerun")
    proc = subprocess.run([rerun, "rrd", "verify", str(out / "recording.rrd")],
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_tuned_case_reaches_the_upright_where_claimed(case):
    name, summary, series, _ = case
    if name == "three-link":  # as printed, the arm falls: check that no method claims otherwise
        assert not any(summary["methods"][m]["reached_upright"] for m in METHODS)
        assert summary["methods"]["rhgm"]["final_state"][0] < -2.0  # fell past horizontal
        return
    claimed = [m for m in METHODS if summary["methods"][m]["reached_upright"]]
    assert "rhgm" in claimed  # RHGM must get there (Gauss–Newton metric, sampled-data grid)
    assert "cgmres" in claimed  # multiple-shooting C/GMRES, closed-loop condensing
    cg = summary["methods"]["cgmres"]
    assert "multiple-shooting" in cg["settings"]["cgmres_variant"]
    assert "deviation" in cg["settings"]["cgmres_horizon"]  # fixed T, stated with why
    assert cg["init_residual"] <= cg["settings"]["cgmres_init_tol"]
    assert "sweep" in claimed  # the sweep in multiple-shooting (Riccati) form
    assert "multiple-shooting" in summary["methods"]["sweep"]["settings"]["sweep_variant"]
    assert summary["passed"]
    for m in claimed:
        x = series[f"{m}/x"]
        assert np.all(np.isfinite(x)), m
        xf = x[-1]
        assert series[f"{m}/t"][-1] == pytest.approx(THREE_LINK_SETTINGS["t_final"])
        assert np.abs(xf[:3]).max() <= 0.02, (m, xf)
        assert np.abs(xf[3:]).max() <= 0.05, (m, xf)
    for m in set(METHODS) - set(claimed):  # an unreached upright is explained or visible
        info = summary["methods"][m]
        assert info["diverged_at"] is not None or not info["reached_upright"]


@pytest.mark.parametrize("method", METHODS)
def test_logged_torques_replay_through_mujoco(case, method):
    name, summary, series, _ = case
    x, u = series[f"{method}/x"], series[f"{method}/u"]
    dt = THREE_LINK_SETTINGS["dt"]
    # Rows before any divergence: finite, |u| < 1e3 and |θ̇| < 50 rad/s (beyond that, a run
    # blowing up, the plant's 1 ms RK4 is itself no longer accurate to 2e-2 rad/s).
    ok = np.isfinite(x).all(axis=1) & np.isfinite(u).all(axis=1) & (np.abs(u).max(axis=1) < 1e3)
    ok &= np.abs(x[:, 3:]).max(axis=1) < 50.0
    n_ok = int(np.argmin(ok)) if not ok.all() else len(ok)  # rows before any divergence
    diverged = summary["methods"][method]["diverged_at"] is not None
    if not diverged:
        assert n_ok >= 100, (name, method, n_ok)
    if n_ok < 2:  # nothing to replay: the run must then say it diverged at once
        assert diverged and summary["methods"][method]["diverged_at"] <= 2 * dt, (name, method)
        return
    xs, us = x[:n_ok], u[:n_ok]
    pred = ref.three_link_replay(xs, us, dt)
    assert np.abs(pred[:, :3] - xs[1:, :3]).max() <= 2e-3, (name, method)
    assert np.abs(pred[:, 3:] - xs[1:, 3:]).max() <= 2e-2, (name, method)
