"""Hardening (issue 9): hostile model files, interrupted sweeps, injected faults, a long run
and determinism across processes. Each test tries to break the tool the way a user, a signal
or a numerical accident would."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from zmpwalk import resources
from zmpwalk import simulation as simulation_mod
from zmpwalk.errors import ModelError, SolverError
from zmpwalk.models.point_mass import point_mass_3d
from zmpwalk.ocp import compile_ocp
from zmpwalk.reproductions import rk4_hold
from zmpwalk.results import RunStatus
from zmpwalk.robot import load_robot
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario
from zmpwalk.solvers import CGMRES, HorizonSchedule, SolverStatus

BIPED = resources.bundled_robot("biped").read_text()
REPO = Path(__file__).resolve().parents[1]


def zmpwalk(*args: str, timeout: float = 120, **kwargs) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zmpwalk", *args],
        capture_output=True, text=True, timeout=timeout, check=False, **kwargs,
    )  # fmt: skip


def _edit(old: str, new: str) -> str:
    assert old in BIPED, old  # the bundled model changed: update the hostile edit
    return BIPED.replace(old, new, 1)


# --- 1. hostile and malformed model files ----------------------------------------------------

# name: (file text, a fragment the one-line error must contain)
HOSTILE = {
    "bad_xml": (BIPED[: len(BIPED) // 2], "not well-formed XML"),
    "two_floors": (
        _edit(
            '<body name="torso"',
            '<geom name="floor2" type="plane" size="1 1 0.1"/><body name="torso"',
        ),
        "several plane geoms in the worldbody",
    ),
    "no_feet": (
        _edit('<geom contype="2"', '<geom contype="4"'),
        "no robot geom collides with the floor",
    ),
    "huge_geom": (_edit('size="0.1 0.15 0.2"', 'size="1e30 0.15 0.2"'), "geom 'chest' has size"),
    "negative_mass": (_edit('mass="18"', 'mass="-18"'), "mass, inertia or density are negative"),
    "zero_mass": (_edit('size="0.04" mass="2.5"', 'size="0.04" mass="0"'), "mass and inertia"),
    "huge_mass": (_edit('mass="18"', 'mass="1e30"'), "body 'torso' has mass"),
    "huge_timestep": (_edit('timestep="0.0005"', 'timestep="1e6"'), "timestep 1e+06 s"),
    "nan_number": (_edit('pos="0 0 0.28"', 'pos="0 0 nan"'), "NaN and infinite numbers"),
    "huge_torque": (
        _edit('<motor ctrllimited="true"/>', '<motor ctrllimited="true" gear="1e300"/>'),
        "peak torque",
    ),
    "memory_bomb": (_edit("<option", '<size memory="100G"/>\n  <option'), "<size memory='100G'>"),
    "replicate_bomb": (
        _edit(
            "<worldbody>",
            '<worldbody><replicate count="1000000" offset="0 0 1">'
            '<geom type="sphere" size="0.1" pos="5 5 0"/></replicate>',
        ),
        "more than 100000 elements",
    ),
    "device_mesh": (
        _edit("<worldbody>", '<asset><mesh name="m" file="/dev/zero"/></asset><worldbody>'),
        "not a regular file",
    ),
    "device_include": (_edit("<worldbody>", '<include file="/dev/zero"/><worldbody>'), "/dev/zero"),
    "entities": (
        '<?xml version="1.0"?><!DOCTYPE m [<!ENTITY a "aaaa">]><mujoco>&a;</mujoco>',
        "DTDs and entities",
    ),
    "binary": (None, "a binary file"),
    "unreadable": (None, "cannot be read"),
}


def _write_hostile(directory: Path) -> dict[str, Path]:
    paths = {}
    for name, (text, _) in HOSTILE.items():
        path = directory / f"{name}.xml"
        if name == "binary":
            path.write_bytes(bytes(range(256)) * 16)
        elif name == "unreadable":  # opens, but reading fails (EIO) even for root
            path.symlink_to("/proc/self/mem")
        else:
            path.write_text(text)
        paths[name] = path
    return paths


@pytest.fixture(scope="module")
def hostile(tmp_path_factory) -> dict[str, Path]:
    return _write_hostile(tmp_path_factory.mktemp("hostile"))


@pytest.mark.parametrize("name", list(HOSTILE))
def test_hostile_model_is_a_model_error_naming_the_problem(hostile, name):
    with pytest.raises(ModelError) as info:
        load_robot(str(hostile[name]))
    assert HOSTILE[name][1] in str(info.value)
    assert len(str(info.value).splitlines()) <= 3  # one to a few lines, never a dump


def test_directory_and_missing_model_are_model_errors(tmp_path):
    with pytest.raises(ModelError, match="is a directory"):
        load_robot(str(tmp_path))
    with pytest.raises(ModelError, match="does not exist"):
        load_robot(str(tmp_path / "missing.xml"))


def _scenario_files(directory: Path, models: dict[str, Path]) -> dict[str, Path]:
    out = {}
    for name, model in models.items():
        path = directory / f"{name}.toml"
        path.write_text(f'robot = "{model}"\nduration = 0.5\n[gait]\nkind = "stand"\n')
        out[name] = path
    return out


def test_check_rejects_every_hostile_model_in_one_line_each(tmp_path, hostile):
    scenarios = _scenario_files(tmp_path, hostile)
    proc = zmpwalk("check", *map(str, scenarios.values()))
    assert proc.returncode == 2, proc.stderr  # a crash would be negative (a signal) or 1
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == len(HOSTILE), proc.stderr  # one line per file, nothing else
    for line, (name, (_, fragment)) in zip(lines, HOSTILE.items(), strict=True):
        assert line.startswith("zmpwalk: error: ") and fragment in line, (name, line)


def test_run_rejects_every_hostile_model_with_exit_2(tmp_path, hostile):
    """`zmpwalk run` on each model, in one interpreter (a segfault would end it)."""
    scenarios = _scenario_files(tmp_path, hostile)
    script = textwrap.dedent(
        """
        import contextlib, io, json, sys
        from zmpwalk import cli
        results = {}
        for name, path in json.loads(sys.argv[1]).items():
            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                code = cli.main(["run", path, "--out", sys.argv[2] + "/" + name, "--no-record"])
            results[name] = [code, err.getvalue()]
        print(json.dumps(results))
        """
    )
    arg = json.dumps({k: str(v) for k, v in scenarios.items()})
    proc = subprocess.run([sys.executable, "-c", script, arg, str(tmp_path / "runs")],
                          capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr  # the interpreter survived every model
    assert "Traceback" not in proc.stderr
    results = json.loads(proc.stdout.splitlines()[-1])
    for name, (code, err) in results.items():
        assert code == 2, (name, err)
        assert err.startswith("zmpwalk: error: ") and err.count("\n") == 1, (name, err)
        assert HOSTILE[name][1] in err, (name, err)
    # and the real console entry point, once: exit 2 and one line
    proc = zmpwalk("run", str(scenarios["bad_xml"]), "--out", str(tmp_path / "r"))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "not well-formed XML" in proc.stderr


def test_the_bundled_models_pass_the_new_checks():
    for name in ("biped", "quadruped"):
        assert load_robot(name).model.nu > 0


# --- 2. an interrupted sweep keeps what it computed and resumes -------------------------------

SWEEP = """
base = "biped_stand"
record = false

[grid]
duration = [0.5, 12.0, 0.5]
"""


def _wait_for(path: Path, timeout: float) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.05)


def test_sigterm_mid_sweep_keeps_finished_variants_and_resume_completes(tmp_path):
    sweep = tmp_path / "stand.toml"
    sweep.write_text(SWEEP)
    out = tmp_path / "out"
    args = [sys.executable, "-m", "zmpwalk", "sweep", str(sweep), "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # variant 0 (0.5 s) finishes, then variant 1 (12 s simulated, ~3 s of loop) starts in
        # the same warm worker: 1.5 s later it is surely in its control loop
        _wait_for(out / "variants" / "0000" / "variant.json", timeout=120)
        time.sleep(1.5)
        proc.send_signal(signal.SIGTERM)  # to the sweep alone: it must stop its workers
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert (summary["interrupted"], summary["not_run"], summary["errors"]) == (1, 1, 0)
    rows = (out / "results.csv").read_text().splitlines()
    status = [r.split(",")[2] for r in rows[1:]]  # variant, duration, status, ...
    assert status == ["ok", "interrupted", "not run"], rows
    run = json.loads((out / "variants" / "0001" / "summary.json").read_text())
    assert run["status"] == "interrupted"
    ticks = len(np.load(out / "variants" / "0001" / "timeseries.npz")["t"])
    assert 0 < ticks < round(12.0 / 0.002)  # the time series up to the stop
    assert not (out / "variants" / "0002" / "summary.json").exists()
    finished = (out / "variants" / "0000" / "variant.json").read_text()

    proc2 = zmpwalk("sweep", str(sweep), "--out", str(out), "--resume")
    assert proc2.returncode == 0, proc2.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["interrupted"] == summary["not_run"] == 0
    rows = (out / "results.csv").read_text().splitlines()
    assert [r.split(",")[2] for r in rows[1:]] == ["ok", "ok", "ok"], rows
    assert (out / "variants" / "0000" / "variant.json").read_text() == finished  # not rerun
    run = json.loads((out / "variants" / "0001" / "summary.json").read_text())
    assert run["status"] == "ok" and run["ticks"] == round(12.0 / 0.002)


# --- 3. injected faults: physics, torques, solver ---------------------------------------------


class _Faulty:
    """A controller that injects ``fault(data, k, out)`` after the real one's update."""

    def __init__(self, inner, fault):
        self._inner = inner
        self._fault = fault
        self._k = 0

    def __getattr__(self, name):
        return getattr(self._inner, name)

    def update(self, data, t):
        out = self._inner.update(data, t)
        out = self._fault(data, self._k, out) or out
        self._k += 1
        return out


def _no_warm_up(monkeypatch) -> None:
    """The loop's warm-up runs a copy of the controller before the clock; the faults here
    count this run's updates, in closures the copy shares: it must not consume them."""
    monkeypatch.setattr(simulation_mod, "_warm_up", lambda *args: None)


def _inject(monkeypatch, fault, tmp_path) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo's warnings append to ./MUJOCO_LOG.TXT
    _no_warm_up(monkeypatch)
    real = simulation_mod._controller
    monkeypatch.setattr(
        simulation_mod, "_controller", lambda *a, **kw: _Faulty(real(*a, **kw), fault)
    )


def _stand(duration: float = 0.4):
    return load_scenario("biped_stand", [f"duration={duration}"])


K = 60  # the tick of the injected fault


def test_nan_velocity_ends_the_run_as_diverged_at_its_tick(monkeypatch, tmp_path):
    def fault(data, k, out):
        if k == K:
            data.qvel[3] = math.nan

    _inject(monkeypatch, fault, tmp_path)
    result = run_scenario(_stand())
    assert result.status is RunStatus.DIVERGED
    s = result.summary
    assert s["stopped_at_tick"] == K and s["status"] == "diverged" and not s["passed"]
    assert "physics diverged" in s["reason"] and "BADQVEL" in s["reason"]
    assert len(result.timeseries["t"]) == K + 1  # the row of the faulty tick is kept


def test_huge_acceleration_ends_the_run_as_diverged(monkeypatch, tmp_path):
    def fault(data, k, out):
        if k == K:
            data.qfrc_applied[:] = 1e15  # [N] far beyond MuJoCo's bound on accelerations

    _inject(monkeypatch, fault, tmp_path)
    result = run_scenario(_stand())
    assert result.status is RunStatus.DIVERGED
    assert result.summary["stopped_at_tick"] == K
    assert "BADQACC" in result.summary["reason"] or "qacc" in result.summary["reason"]


def test_a_few_non_finite_torques_are_held_and_counted_not_sent(monkeypatch, tmp_path):
    bad = range(K, K + 3)  # 6 ms: less than the 10 ms that end a run

    def fault(data, k, out):
        if k in bad:
            out.ctrl[:] = math.nan
            out.ctrl[0] = math.inf

    _inject(monkeypatch, fault, tmp_path)
    result = run_scenario(_stand())
    ctrl = result.timeseries["ctrl"]
    assert result.status is RunStatus.OK
    assert np.isfinite(ctrl).all()  # what the robot got
    for k in bad:  # the torques of the tick before were held
        np.testing.assert_array_equal(ctrl[k], ctrl[K - 1])
    assert result.summary["ctrl_rejected"] == 3
    assert result.summary["metrics"]["ctrl_rejected"] == 3  # also a column of results.csv


def test_persistent_non_finite_torques_end_the_run_as_diverged(monkeypatch, tmp_path):
    def fault(data, k, out):
        if k >= K:
            out.ctrl[:] = math.nan

    _inject(monkeypatch, fault, tmp_path)
    result = run_scenario(_stand())
    limit = round(0.01 / 0.002)  # 10 ms of ticks
    assert result.status is RunStatus.DIVERGED
    assert result.summary["stopped_at_tick"] == K + limit - 1
    assert result.summary["ctrl_rejected"] == limit
    assert "non-finite" in result.summary["reason"]
    assert np.isfinite(result.timeseries["ctrl"]).all()


# The solver's fallback, on the walking RHC's problem (the 3D point mass with its ZMP
# constraint; its kernels are the ones the walks below compile anyway), fixed horizon 0.5 s
# in 10 stages: Δτ = 0.05 s.

X0 = np.array([0.02, -0.01, 0.95, 0.0, 0.0, 0.0])  # CoM 5 cm below its 1 m target


@pytest.fixture(scope="module")
def pm_ocp():
    return compile_ocp(point_mass_3d())


def _pm_solver(ocp, dt: float = 0.05, **kwargs) -> CGMRES:
    return CGMRES(ocp, HorizonSchedule(0.5, "fixed"), n_div=10, dt=dt, **kwargs)


def _break_step(solver: CGMRES, calls, *, residual: float = math.nan, poison: bool = True):
    """From now on, the updates numbered in ``calls`` (0 = the next) produce garbage (the step
    the solver's updates call: with its parameters computed inside when its provider is
    compiled, which returns the horizon too)."""
    provided = solver._param_args is not None
    name = "_provided_step" if provided else "_step"
    step = getattr(solver, name)
    count = [0]

    def faulty(U, Udot, *args):
        err, iters, *horizon = step(U, Udot, *args)
        n = count[0]
        count[0] += 1
        if n in calls:
            if poison:
                U[:] = math.nan
            err = residual
        return (err, iters, *horizon)

    setattr(solver, name, faulty)


def _drive(solver, ocp, x, t0: float, n: int, dt: float):
    us = []
    for k in range(n):
        u = solver.update(t0 + k * dt, x)
        us.append(u)
        x = rk4_hold(ocp, x, u, dt)
    return x, us


def test_non_finite_update_falls_back_to_the_previous_solution_shifted(pm_ocp):
    dt = 0.05  # one stage per update: the fallback shifts by exactly one stage
    nu, nb = pm_ocp.nu, pm_ocp.nu + pm_ocp.nc
    solver = _pm_solver(pm_ocp, dt, fallback=True)
    x, _ = _drive(solver, pm_ocp, X0, 0.0, 4, dt)
    accepted = solver.U.copy()  # U(t) of the next update, which is accepted
    solver.update(4 * dt, x)
    assert solver.status in (SolverStatus.OK, SolverStatus.NOT_CONVERGED)
    _break_step(solver, {0})
    u = solver.update(5 * dt, x)
    assert solver.status is SolverStatus.FALLBACK
    assert (solver.fallbacks, solver.reinitialisations) == (1, 0)
    np.testing.assert_array_equal(u, accepted[nb : nb + nu])  # stage 1 of the accepted U
    assert np.isfinite(solver.opt_error) and np.isfinite(solver.U).all()
    _drive(solver, pm_ocp, x, 6 * dt, 5, dt)  # and it goes on from there
    assert solver.status in (SolverStatus.OK, SolverStatus.NOT_CONVERGED)
    assert solver.fallbacks == 1


def test_residual_above_the_bound_falls_back_and_is_counted(pm_ocp):
    solver = _pm_solver(pm_ocp, 0.01, fallback=True, max_residual=1e3)
    x, _ = _drive(solver, pm_ocp, X0, 0.0, 5, 0.01)
    _break_step(solver, {0, 1}, residual=1e6, poison=False)  # finite, but far above
    _drive(solver, pm_ocp, x, 0.05, 4, 0.01)
    assert solver.fallbacks == 2 and solver.reinitialisations == 0
    assert solver.opt_error <= 1e3


def test_persistent_faults_shift_for_one_horizon_then_reinitialise(pm_ocp):
    solver = _pm_solver(pm_ocp, 0.05, fallback=True)
    x, _ = _drive(solver, pm_ocp, X0, 0.0, 3, 0.05)
    _break_step(solver, set(range(100)))
    _drive(solver, pm_ocp, x, 0.15, 12, 0.05)  # 12 × 0.05 s: past one 0.5 s horizon
    assert solver.status is SolverStatus.FALLBACK
    assert (solver.fallbacks, solver.reinitialisations) == (12, 1)


def test_without_a_usable_previous_solution_the_solver_reinitialises(pm_ocp):
    fresh = _pm_solver(pm_ocp, fallback=True)
    fresh.initialise(0.0, X0)
    solver = _pm_solver(pm_ocp, fallback=True)
    _break_step(solver, {0})  # the very first update is garbage: nothing to shift
    u = solver.update(0.0, X0)
    assert solver.status is SolverStatus.FALLBACK
    assert (solver.fallbacks, solver.reinitialisations) == (1, 1)
    np.testing.assert_array_equal(u, fresh.U[: pm_ocp.nu])


def test_when_every_fallback_fails_the_status_is_diverged(pm_ocp):
    solver = _pm_solver(pm_ocp, fallback=True)
    x, _ = _drive(solver, pm_ocp, X0, 0.0, 3, 0.05)
    x[0] = math.nan  # neither the shifted solution nor a re-initialisation can help
    solver.update(0.15, x)
    assert solver.status is SolverStatus.DIVERGED
    assert (solver.fallbacks, solver.reinitialisations) == (1, 1)


def test_fallback_is_off_by_default_so_reproductions_show_the_plain_method(pm_ocp):
    solver = _pm_solver(pm_ocp)
    x, _ = _drive(solver, pm_ocp, X0, 0.0, 3, 0.05)
    _break_step(solver, {0})
    solver.update(0.15, x)
    assert solver.status is SolverStatus.DIVERGED and solver.fallbacks == 0
    with pytest.raises(SolverError, match="max_residual"):
        solver.enable_fallback(0.0)


def _break_walk_solver(monkeypatch, calls, *, initialise_fails_after: float = math.inf):
    """The closed loop enables the RHC's fallback: break that solver's updates ``calls``
    (and its re-initialisations from ``initialise_fails_after`` [s] on)."""
    enable = CGMRES.enable_fallback
    _no_warm_up(monkeypatch)

    def patched(self, *args, **kwargs):
        enable(self, *args, **kwargs)
        _break_step(self, calls)
        initialise = self.initialise

        def failing(t, x):
            if t >= initialise_fails_after:
                raise SolverError("injected")
            initialise(t, x)

        self.initialise = failing

    monkeypatch.setattr(CGMRES, "enable_fallback", patched)


def test_walk_solver_faults_fall_back_are_counted_and_the_walk_goes_on(monkeypatch):
    faults = {100, 101, 300}  # [ticks]
    _break_walk_solver(monkeypatch, faults)
    result = run_scenario(load_scenario("biped_walk", ["duration=1.0"]))
    ts, s = result.timeseries, result.summary
    assert result.status is RunStatus.OK
    assert s["solver_fallbacks"] == 3 and s["metrics"]["solver_fallbacks"] == 3
    fell_back = np.flatnonzero(ts["solver_status"] == SolverStatus.FALLBACK)
    assert set(fell_back) == faults
    assert np.isfinite(ts["ctrl"]).all() and np.isfinite(ts["zmp_ref"]).all()


def test_walk_solver_that_cannot_recover_ends_the_run_as_diverged(monkeypatch):
    _break_walk_solver(monkeypatch, set(range(200, 10_000)), initialise_fails_after=0.1)
    result = run_scenario(load_scenario("biped_walk", ["duration=2.0"]))
    assert result.status is RunStatus.DIVERGED
    # the last solved update is tick 199 (t = 0.398 s); its plan, shifted, serves until its
    # residual leaves the bound or it is one horizon (1 s) old, then the re-initialisation
    # fails: the run stops there, every update since having fallen back
    stopped = result.summary["stopped_at_tick"]
    assert 200 < stopped <= 700
    assert result.summary["solver_fallbacks"] == stopped - 199
    assert "RHC solver diverged" in result.summary["reason"]
    assert np.isfinite(result.timeseries["ctrl"]).all()


# --- 4. a long run stays flat -------------------------------------------------------------------


@pytest.fixture(scope="module")
def long_walks(tmp_path_factory):
    """Two processes at once, with different PYTHONHASHSEED: scripts/bench_long_run.py on a
    20 s walk (the issue's 120 s take ~2 min here: run the script for those) and `zmpwalk run`
    of the same scenario and seed. Returns (the benchmark's JSON, its run dir, the other's)."""
    base = tmp_path_factory.mktemp("long")
    bench, other = base / "bench", base / "run"
    overrides = ["--set", "duration=20", "--set", "gait.n_steps=25"]  # the script's choice
    commands = [
        ([sys.executable, str(REPO / "scripts" / "bench_long_run.py"), "--duration", "20",
          "--out", str(bench)], "0"),
        ([sys.executable, "-m", "zmpwalk", "run", "biped_walk", *overrides, "--out", str(other),
          "--no-record"], "4242"),
    ]  # fmt: skip
    pipe = subprocess.PIPE
    procs = [
        subprocess.Popen(
            cmd, env={**os.environ, "PYTHONHASHSEED": h}, text=True, stdout=pipe, stderr=pipe
        )
        for cmd, h in commands
    ]
    outputs = [proc.communicate(timeout=600) for proc in procs]
    assert procs[1].returncode in (0, 1), outputs[1][1]  # a 20 s walk misses some criteria
    return json.loads(outputs[0][0]), procs[0].returncode, bench, other


@pytest.mark.slow
def test_a_long_walk_stays_flat_in_memory_recording_and_residual(long_walks):
    """Memory (RSS, via the progress callback) grows ≤ 20 MB after the first 10 s: the logs
    are preallocated and committed before the loop, so whatever grows is a leak; the recording
    grows by the same bytes per simulated second (±10 %) over 2-10 s as over 10-20 s; the
    residual stays below 100 without drifting (scripts/bench_long_run.py's checks)."""
    r, code, _, _ = long_walks
    assert code == 0 and r["failed"] == [], r
    assert r["status"] == "ok" and r["ticks"] == round(20.0 / 0.002)
    assert r["rss_max_after_10s"] - r["rss_at_10s"] <= 20e6
    sizes = r["recording_prefix_bytes"]
    assert sizes["20.0"] > 9 * sizes["2.0"]  # recorded in full, not truncated


# --- 5. determinism across processes ----------------------------------------------------------


def test_same_scenario_and_seed_give_identical_arrays_in_two_processes(long_walks):
    _, _, bench, other = long_walks
    a = np.load(bench / "timeseries.npz")
    b = np.load(other / "timeseries.npz")
    assert sorted(a.files) == sorted(b.files)
    # the solvers' times are the wall time of each update, a measurement of the machine, not a
    # result
    clocks = {"solver_time", "swing_solve_time"}
    compared = [k for k in a.files if k not in clocks]
    assert len(compared) == len(a.files) - len(clocks) and "qpos" in compared
    for key in compared:
        x, y = a[key], b[key]
        assert x.dtype == y.dtype and x.shape == y.shape, key
        assert x.tobytes() == y.tobytes(), key  # bit for bit, NaNs included
