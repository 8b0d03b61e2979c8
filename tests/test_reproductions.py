"""`zmpwalk reproduce vdp` end to end: exit code, run directory contract, recording."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import reference_solutions as ref

METHODS = ("rhgm", "cgmres", "sweep", "gradient")


def _rerun() -> str:
    exe = Path(sys.executable).parent / "rerun"
    return str(exe) if exe.exists() else shutil.which("rerun")


@pytest.fixture(scope="module")
def vdp_run(tmp_path_factory):
    """The command's own entry point, cli.main, in this process: the solvers' kernels it
    compiles (numba compiles the sweep's and RHGM's anew in every process, ~50 s) then serve
    tests/test_solvers.py's runs of the same problem too. (`python -m zmpwalk` itself is
    tests/test_cli.py's.)"""
    import contextlib
    import io
    import types

    from zmpwalk import cli

    out = tmp_path_factory.mktemp("vdp")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = cli.main(["reproduce", "vdp", "--out", str(out)])
    proc = types.SimpleNamespace(returncode=code, stdout=stdout.getvalue(),
                                 stderr=stderr.getvalue())  # fmt: skip
    return out, proc


def test_exit_code_and_files(vdp_run):
    out, proc = vdp_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout.startswith("vdp: PASSED\n"), proc.stdout
    for name in ("summary.json", "timeseries.npz", "recording.rrd", "vdp.png"):
        assert (out / name).is_file(), name


def test_timeseries_keys_and_shapes(vdp_run):
    out, _ = vdp_run
    data = np.load(out / "timeseries.npz")
    for m in METHODS:
        t = data[f"{m}/t"]
        k = len(t)
        assert data[f"{m}/x"].shape == (k, 2)
        assert data[f"{m}/u"].shape == (k, 1)
        for key in ("horizon", "opt_error", "solver_time"):
            assert data[f"{m}/{key}"].shape == (k,)
        assert t[0] == 0.0 and t[-1] == pytest.approx(5.0)
    assert len(data["rhgm/t"]) == 501  # dt = 10 ms over 5 s, both ends included


def test_summary_costs_agree_with_an_independent_recomputation(vdp_run):
    out, _ = vdp_run
    summary = json.loads((out / "summary.json").read_text())
    data = np.load(out / "timeseries.npz")
    assert summary["passed"] is True
    for m in METHODS:
        # The inputs as the plant held them: the last row's update is not applied.
        cost = ref.closed_loop_cost(data[f"{m}/t"], data[f"{m}/x"], data[f"{m}/u"][:-1, 0])
        # The reference integrates x² by the trapezoid over the logged samples (O(h²): 6e-5
        # relative on the gradient method's 50 ms holds), the summary along the RK4 sub-steps.
        assert summary["methods"][m]["closed_loop_cost"] == pytest.approx(cost, rel=2e-4)
        timing = "solver_time_total" if m == "gradient" else "solver_time_median"
        assert summary["methods"][m][timing] > 0


def test_no_method_beats_the_full_horizon_optimum(vdp_run):
    out, _ = vdp_run
    summary = json.loads((out / "summary.json").read_text())
    optimum = ref.vdp_full_horizon_optimum()["cost"]
    for m in METHODS:
        # The optimum's 1 ms trapezoidal grid is within 1.3e-7 relative of the continuous one.
        assert summary["methods"][m]["closed_loop_cost"] >= optimum * (1 - 1e-6), m
    # The offline gradient method optimises the whole 5 s: within 0.1 % of the optimum.
    assert summary["methods"]["gradient"]["closed_loop_cost"] <= optimum * 1.001


def test_recording_verifies(vdp_run):
    out, _ = vdp_run
    proc = subprocess.run(
        [_rerun(), "rrd", "verify", str(out / "recording.rrd")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_docs_vdp_table_is_this_runs(vdp_run):
    """docs/reproductions.md's vdp table is what scripts/gen_reproduction_docs.py writes from
    this very run (it rounds to 4 digits, far above run-to-run differences of the scalar
    kernels)."""
    out, _ = vdp_run
    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo / "scripts"))
    import docgen
    import gen_reproduction_docs as gen

    summary = json.loads((out / "summary.json").read_text())
    doc = (repo / "docs" / "reproductions.md").read_text()
    table = docgen.section(doc, "reproduce:vdp").split("\n\n", 1)[1]
    assert table == gen.render_vdp(summary), (
        "docs/reproductions.md is out of date: run python scripts/gen_reproduction_docs.py vdp"
    )
