"""A small, fully known `zmpwalk run` directory, written without simulating: the bundled biped's
compiled model and hand-made time series (README keys) with known ranges, a push and a
fall. The figure and video tests read it as they would read a real run's."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np

PERIOD = 0.002  # [s] control period
DURATION = 1.5  # [s] simulated
PUSH = (0.5, 0.6, np.array([0.0, 80.0, 0.0]))  # start [s], end [s], force [N] on the trunk
STOP = 1.4  # [s] the run's stopped_at_time
SPEED = 0.2  # [m/s] forward speed of the trunk and the ZMP
USAGE = 0.5  # peak |ctrl| of actuator 3 as a fraction of its ctrlrange


def write_synthetic_run(out: Path) -> dict[str, np.ndarray]:
    """Write summary.json, timeseries.npz, model.mjb and scenario.toml into ``out``.

    Returns:
        The time series written.
    """
    from zmpwalk.robot import load_robot

    model = load_robot("biped").model
    out.mkdir(parents=True, exist_ok=True)
    mujoco.mj_saveModel(model, str(out / "model.mjb"), None)
    t = np.arange(round(DURATION / PERIOD)) * PERIOD
    k = len(t)
    qpos = np.tile(model.qpos0, (k, 1))
    qpos[:, 0] += SPEED * t  # the free joint's x: the robot glides forward
    sway = 0.05 * np.sin(2 * np.pi * t)
    zmp_ref = np.column_stack([SPEED * t, sway])
    zmp = zmp_ref + 0.004 * np.cos(7 * t)[:, None]
    cog = np.column_stack([SPEED * t, 0.5 * sway, np.full(k, 1.0)])
    polygon = np.full((k, 16, 2), np.nan)
    corners = np.array([[0.11, 0.15], [-0.11, 0.15], [-0.11, -0.15], [0.11, -0.15]])
    polygon[:, :4] = corners + zmp_ref[:, None, :] * [1.0, 0.0]
    ctrl = np.zeros((k, model.nu))
    ctrl[:, 3] = USAGE * model.actuator_ctrlrange[3, 1] * np.sin(3 * t)
    xfrc = np.zeros((k, model.nbody, 6))
    pushed = (t >= PUSH[0] - 1e-9) & (t < PUSH[1] - 1e-9)
    xfrc[pushed, 1, :3] = PUSH[2]
    phase = np.zeros((k, 2), dtype=bool)
    phase[:, 0] = np.sin(2 * np.pi * t) >= -0.2
    phase[:, 1] = np.sin(2 * np.pi * t) <= 0.2
    ts = {
        "t": t, "qpos": qpos, "qvel": np.zeros((k, model.nv)), "ctrl": ctrl,
        "xfrc_applied": xfrc, "zmp_ref": zmp_ref, "zmp_measured": zmp,
        "zmp_margin": np.full(k, 0.05), "support_polygon": polygon, "cog_ref": cog + 0.001,
        "cog": cog, "solver_time": 1e-4 * (1 + 0.5 * np.sin(t)), "opt_error": np.full(k, 1e-3),
        "foot_phase": phase,
    }  # fmt: skip
    np.savez_compressed(out / "timeseries.npz", **ts)
    summary = {
        "passed": False, "status": "fell", "scenario": "synthetic_walk",
        "criteria": {"max_tilt_deg": {"value": 50.0, "threshold": 10.0, "passed": False}},
        "distance": SPEED * DURATION, "min_zmp_margin": 0.05, "zmp_tracking_rms": 0.004,
        "realtime_factor": 1.0, "solver_time_median": 1e-4, "solver_time_p99": 1.5e-4,
        "robot": "biped", "simulated_time": DURATION, "reason": "trunk tilted 50° (> 45°)",
        "stopped_at_tick": round(STOP / PERIOD), "stopped_at_time": STOP,
    }  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary))
    (out / "scenario.toml").write_text('name = "synthetic_walk"\n\n[planner]\nhorizon = 1.0\n')
    return ts
