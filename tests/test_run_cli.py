"""`zmpwalk run` end to end on the bundled standing scenarios: exit code and run directory."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from zmpwalk.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
ROBOTS = ("biped", "quadruped")


def _rerun() -> str:
    exe = Path(sys.executable).parent / "rerun"
    return str(exe) if exe.exists() else shutil.which("rerun")


def _run_all(commands: dict) -> dict:
    """Start every command at once, then wait for each: key -> (process, stdout, stderr)."""
    procs = {
        key: subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for key, cmd in commands.items()
    }
    return {key: (p, *p.communicate(timeout=300)) for key, p in procs.items()}


@pytest.fixture(scope="module")
def stand_runs(tmp_path_factory):
    """Both robots' `zmpwalk run` at once, then both `rerun rrd verify` at once (CI has two
    cores): robot -> (run dir, the run's (process, stdout, stderr), the verification's)."""
    outs = {robot: tmp_path_factory.mktemp(robot) for robot in ROBOTS}
    runs = _run_all({
        robot: [sys.executable, "-m", "zmpwalk", "run",
                str(REPO / "scenarios" / f"{robot}_stand.toml"), "--out", str(out)]
        for robot, out in outs.items()
    })  # fmt: skip
    verifies = _run_all({
        robot: [_rerun(), "rrd", "verify", str(out / "recording.rrd")]
        for robot, out in outs.items()
        if (out / "recording.rrd").is_file()
    })  # fmt: skip
    return {robot: (outs[robot], runs[robot], verifies.get(robot)) for robot in ROBOTS}


@pytest.mark.parametrize("robot", ROBOTS)
def test_stand_scenario_runs_and_writes_the_run_directory(robot, stand_runs):
    scenario = REPO / "scenarios" / f"{robot}_stand.toml"
    tmp_path, (proc, stdout, stderr), verify = stand_runs[robot]
    assert proc.returncode == 0, stdout + stderr
    assert "PASSED" in stdout
    for name in ("summary.json", "timeseries.npz", "recording.rrd", "model.mjb", "scenario.toml"):
        assert (tmp_path / name).is_file(), name
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["passed"] is True and summary["status"] == "ok"
    assert all(c["passed"] for c in summary["criteria"].values())
    model = mujoco.MjModel.from_binary_path(str(tmp_path / "model.mjb"))
    with np.load(tmp_path / "timeseries.npz") as ts:
        assert ts["qpos"].shape[1] == model.nq and ts["ctrl"].shape[1] == model.nu
        assert len(ts["t"]) == 2500  # 5 s at 2 ms
    assert load_scenario(tmp_path / "scenario.toml") == load_scenario(scenario)
    assert verify is not None, "no recording to verify"
    proc, stdout, stderr = verify
    assert proc.returncode == 0, stdout + stderr
