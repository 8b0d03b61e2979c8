"""The walking controller in closed loop: RHC every 2 ms, floating-base computed torque, MuJoCo.

Forward walking does not hold yet (see the README); these tests pin what does: one step in
place and back, the RHC re-planning from the measured CoM every tick.
"""

from __future__ import annotations

import numpy as np
import pytest

from zmpwalk.gait import plan_biped_walk
from zmpwalk.planner import ZmpTrack
from zmpwalk.results import RunStatus
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

STEP_IN_PLACE = [
    "duration=2.8",
    'gait.kind="walk"',
    "gait.n_steps=1",
    "gait.step_length=0.0",
    "gait.single_support=0.6",
    "gait.double_support=0.1",
    "gait.swing_height=0.05",
    'planner.kind="rhc"',
    "planner.horizon=1.0",
    "planner.n_div=20",
    "planner.zeta=500.0",
    "planner.gmres_iterations=10",
]


def test_zmp_track_reproduces_the_gait_targets():
    gait = plan_biped_walk(
        n_steps=4, step_length=0.3, step_width=0.2, turn_deg=10.0, single_support=0.6,
        double_support=0.1, start_delay=0.5,
    )  # fmt: skip
    track = ZmpTrack(gait)
    times = np.random.default_rng(0).uniform(0.0, gait.duration, 500)
    # the target is linear between the table's knots: only rounding separates the two
    np.testing.assert_allclose(track(times), gait.zmp_target(times), atol=1e-9)


@pytest.fixture(scope="module")
def step_in_place():
    return run_scenario(load_scenario("biped_stand", overrides=STEP_IN_PLACE))


def test_one_step_in_place_and_back(step_in_place):
    r = step_in_place
    ts = r.timeseries
    assert r.status is RunStatus.OK, r.summary.get("reason")
    period = 0.002
    phase = ts["foot_phase"]
    # each foot was off the ground for most of a single support (0.6 s)
    for k in range(2):
        assert (~phase[:, k]).sum() * period > 0.5
    # single support, 20 ms around contact changes excluded (the rule)
    change = np.flatnonzero(np.any(np.diff(phase, axis=0), axis=1))
    near = np.zeros(len(phase), dtype=bool)
    for i in change:
        near[max(0, i - 10) : i + 11] = True
    single = (phase.sum(axis=1) == 1) & ~near
    assert single.sum() * period > 1.0
    err = np.linalg.norm(ts["zmp_measured"][single] - ts["zmp_ref"][single], axis=1)
    # the bound for single support: RMS(measured − reference) ≤ 2.5 cm (now ~2.0 cm)
    assert np.sqrt(np.mean(err**2)) <= 0.025
    # measured-ZMP margin ≥ 5 mm on ≥ 99 % of single-support ticks (now ≥ 3.5 cm)
    assert np.mean(ts["zmp_margin"][single] >= 0.005) >= 0.99
    assert np.nanmax(ts["trunk_tilt"]) < 5.0
    assert not np.any(ts["saturation"])


def test_the_planner_is_solved_every_tick(step_in_place):
    ts = step_in_place.timeseries
    assert np.isfinite(ts["solver_time"]).all()
    assert np.isfinite(ts["opt_error"]).all()
    # C/GMRES tracks the optimality condition; its residual bound is 1e-2 (DESIGN.md)
    assert np.median(ts["opt_error"]) <= 1e-2
