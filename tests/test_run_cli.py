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


def _rerun() -> str:
    exe = Path(sys.executable).parent / "rerun"
    return str(exe) if exe.exists() else shutil.which("rerun")


@pytest.mark.parametrize("robot", ["biped", "quadruped"])
def test_stand_scenario_runs_and_writes_the_run_directory(robot, tmp_path):
    scenario = REPO / "scenarios" / f"{robot}_stand.toml"
    proc = subprocess.run(
        [sys.executable, "-m", "zmpwalk", "run", str(scenario), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PASSED" in proc.stdout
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
    verify = subprocess.run([_rerun(), "rrd", "verify", str(tmp_path / "recording.rrd")],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert verify.returncode == 0, verify.stdout + verify.stderr
