"""Run directories and summaries: atomic files, JSON without NaN, resolved scenario round trip."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from zmpwalk import rundir
from zmpwalk.results import HEADLINE_KEYS, RunResult, RunStatus, make_summary
from zmpwalk.rundir import write_reproduction_dir, write_run_dir
from zmpwalk.scenario import load_scenario

FULL = Path(__file__).parent / "data" / "full_scenario.toml"


@pytest.fixture
def scenario():
    return load_scenario(FULL, ["gait.step_length=0.25"])


def timeseries(k: int = 5) -> dict[str, np.ndarray]:
    t = np.arange(k) * 0.002
    return {
        "t": t,
        "qpos": np.ones((k, 7)),
        "zmp_measured": np.full((k, 2), np.nan),
        "support_polygon": np.zeros((k, 4, 2)),
    }


# --- summary --------------------------------------------------------------------------------


def test_summary_passes_only_when_ok_and_every_criterion_holds(scenario):
    good = {"min_zmp_margin": 0.01, "max_tilt_deg": 2.0, "min_touchdowns": 6}
    s = make_summary(RunStatus.OK, scenario, good, {})
    assert s["passed"] is True and s["status"] == "ok"
    assert s["criteria"]["min_zmp_margin"] == {"value": 0.01, "threshold": 0.005, "passed": True}
    assert make_summary(RunStatus.FELL, scenario, good, {})["passed"] is False
    bad = {**good, "max_tilt_deg": 12.0}
    assert make_summary(RunStatus.OK, scenario, bad, {})["passed"] is False
    missing = {k: v for k, v in good.items() if k != "min_touchdowns"}
    s = make_summary(RunStatus.OK, scenario, missing, {})
    assert s["passed"] is False and s["criteria"]["min_touchdowns"]["value"] is None


def test_summary_keys_and_json_without_nan(scenario):
    metrics = {
        "min_zmp_margin": np.float64(0.01),
        "max_tilt_deg": math.nan,
        "distance": 1.2,
        "zmp_tracking_rms": math.inf,
    }
    extra = {"realtime_factor": 2.0, "ticks": np.int64(100), "per_foot": np.array([1.0, np.nan])}
    s = make_summary(RunStatus.DIVERGED, scenario, metrics, extra)
    for key in ("passed", "status", "criteria", "versions", *HEADLINE_KEYS):
        assert key in s
    assert s["status"] == "diverged"
    assert s["distance"] == 1.2
    assert s["realtime_factor"] == 2.0  # headline scalar taken from extra
    assert s["zmp_tracking_rms"] is None  # inf -> null
    assert s["solver_time_median"] is None and s["solver_time_p99"] is None  # absent -> null
    assert s["criteria"]["max_tilt_deg"]["value"] is None
    assert s["ticks"] == 100 and s["per_foot"] == [1.0, None]
    assert s["versions"]["numpy"] == np.__version__ and s["versions"]["python"]
    json.dumps(s, allow_nan=False)  # raises on NaN/inf
    with pytest.raises(ValueError, match="redefine"):
        make_summary(RunStatus.OK, scenario, {}, {"passed": True})


def test_run_result_passed_property(scenario):
    summary = make_summary(RunStatus.OK, scenario, {}, {})
    assert RunResult(RunStatus.OK, summary).passed is False  # thresholds set, nothing measured
    assert RunResult(RunStatus.OK, {"passed": True}).passed is True
    assert RunResult(RunStatus.OK, {}).passed is False


# --- run directory --------------------------------------------------------------------------


def test_write_run_dir(tmp_path, scenario):
    import mujoco

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body name='b'><freejoint/><geom size='0.1'/></body>"
        "</worldbody></mujoco>"
    )
    summary = make_summary(RunStatus.OK, scenario, {"max_tilt_deg": math.nan}, {})
    result = RunResult(RunStatus.OK, summary, timeseries(), model)
    out = write_run_dir(tmp_path / "runs" / "x", result, scenario)
    assert out == tmp_path / "runs" / "x"
    names = sorted(p.name for p in out.iterdir())
    assert names == ["model.mjb", "scenario.toml", "summary.json", "timeseries.npz"]  # no temps
    text = (out / "summary.json").read_text()
    assert "NaN" not in text and json.loads(text) == summary
    assert text.startswith('{\n  "passed"')  # indent 2
    with np.load(out / "timeseries.npz") as npz:
        assert sorted(npz.files) == sorted(timeseries())
        np.testing.assert_array_equal(npz["zmp_measured"], timeseries()["zmp_measured"])
    loaded = mujoco.MjModel.from_binary_path(str(out / "model.mjb"))
    assert (loaded.nq, loaded.nbody) == (model.nq, model.nbody)
    assert load_scenario(out / "scenario.toml") == scenario


def test_write_run_dir_without_model(tmp_path, scenario):
    result = RunResult(RunStatus.INTERRUPTED, {"passed": False}, timeseries())
    out = write_run_dir(tmp_path, result, scenario)
    assert not (out / "model.mjb").exists()
    assert json.loads((out / "summary.json").read_text()) == {"passed": False}


def test_failed_write_leaves_no_file(tmp_path, monkeypatch, scenario):
    (tmp_path / "summary.json").write_text('{"old": true}')

    def explode(*_args, **_kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(rundir.np, "savez_compressed", explode)
    with pytest.raises(OSError, match="disk full"):
        write_run_dir(tmp_path, RunResult(RunStatus.OK, {"passed": True}, timeseries()), scenario)
    assert not (tmp_path / "timeseries.npz").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]  # no temp left
    assert json.loads((tmp_path / "summary.json").read_text()) == {"passed": True}


def test_write_reproduction_dir(tmp_path):
    series = {"rhgm/t": np.arange(3.0), "rhgm/x": np.zeros((3, 2)), "cgmres/t": np.arange(4.0)}
    out = write_reproduction_dir(tmp_path / "vdp", {"passed": True, "err": np.nan}, series)
    assert json.loads((out / "summary.json").read_text()) == {"passed": True, "err": None}
    with np.load(out / "timeseries.npz") as npz:
        assert sorted(npz.files) == sorted(series)
        assert npz["rhgm/x"].shape == (3, 2)


def test_a_run_replaces_an_earlier_runs_files_and_keeps_the_users(tmp_path, scenario):
    """A directory holds one run: run files this run does not write go, other files stay."""
    for name in rundir.RUN_FILES:
        (tmp_path / name).write_text("from an earlier run\n")
    (tmp_path / "notes.txt").write_text("mine\n")
    (tmp_path / ".summary.json.abc123.part").write_text("a killed write's temporary\n")
    staged = rundir.staged_recording(tmp_path)
    staged.write_bytes(b"a finished recording")
    write_run_dir(tmp_path, RunResult(RunStatus.OK, {"passed": True}, timeseries()), scenario,
                  recording=staged)  # fmt: skip
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["notes.txt", "recording.rrd", "scenario.toml", "summary.json",
                     "timeseries.npz"]  # fmt: skip
    assert (tmp_path / "recording.rrd").read_bytes() == b"a finished recording"
    assert json.loads((tmp_path / "summary.json").read_text()) == {"passed": True}
    # a run without a recording leaves none of an earlier run's
    write_run_dir(tmp_path, RunResult(RunStatus.OK, {"passed": True}, timeseries()), scenario)
    assert not (tmp_path / "recording.rrd").exists() and (tmp_path / "notes.txt").is_file()


def test_run_files_are_readable_by_others_as_the_umask_says(tmp_path, scenario):
    import os
    import stat

    previous = os.umask(0o022)
    try:
        write_run_dir(tmp_path, RunResult(RunStatus.OK, {"passed": True}, timeseries()), scenario)
    finally:
        os.umask(previous)
    for name in ("summary.json", "timeseries.npz", "scenario.toml"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name


def test_prepare_out_dir(tmp_path):
    from zmpwalk.errors import UsageError

    assert rundir.prepare_out_dir(tmp_path / "a" / "b") is True  # created, parents too
    assert rundir.prepare_out_dir(tmp_path / "a" / "b") is False  # already there
    (tmp_path / "f").write_text("")
    with pytest.raises(UsageError, match=r"^--out .*/f: an existing file, not a directory$"):
        rundir.prepare_out_dir(tmp_path / "f")
    with pytest.raises(UsageError, match=r"^--out .*/f/x: cannot create the directory: "):
        rundir.prepare_out_dir(tmp_path / "f" / "x")
