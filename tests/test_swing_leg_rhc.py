"""The seed's swing-leg RHC in the walking loop (issue 5, build item 2; zmpwalk.leg_planner).

The leg's kinematics are checked against forward kinematics written here, the ankle's path
against the tracker's own swing path, the RHC on its own model against the path it follows, and
the closed loop on the MuJoCo biped: the swing foot's sagittal motion comes from the RHC's plan
on every single-support tick, and the walk's criteria hold.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zmpwalk.gait import Footstep, Phase, Side, SupportPhase, plan_biped_walk
from zmpwalk.leg_planner import (
    LegGeometry,
    SwingLegRhc,
    ankle_path,
    ankle_path_spec,
    leg_angles,
)
from zmpwalk.results import RunStatus
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario
from zmpwalk.walking import swing_path

LENGTHS = (0.5, 0.5)


def forward(th1, th2, lengths=LENGTHS):
    l1, l2 = lengths
    return np.array([l1 * math.cos(th1) + l2 * math.cos(th1 + th2),
                     l1 * math.sin(th1) + l2 * math.sin(th1 + th2)])  # fmt: skip


@pytest.mark.parametrize("rel", [(0.0, -0.95), (0.2, -0.85), (-0.25, -0.8), (0.3, -0.6)])
def test_leg_angles_invert_the_forward_kinematics_with_the_knee_forward(rel):
    rng = np.random.default_rng(0)
    vel = rng.normal(size=2)
    th1, th2, w1, w2 = leg_angles(rel, vel, LENGTHS)
    np.testing.assert_allclose(forward(th1, th2), rel, atol=1e-12)  # exact IK: rounding only
    assert th2 < 0.0  # knee forward (the robot's bent knee)
    # the rates reproduce the ankle's velocity through the forward kinematics
    eps = 1e-6
    moved = forward(th1 + eps * w1, th2 + eps * w2)
    np.testing.assert_allclose((moved - np.asarray(rel)) / eps, vel, atol=1e-5)  # O(eps)


def test_ankle_path_is_the_trackers_swing_path_above_the_ankle():
    step_from = Footstep(Side.RIGHT, (0.02, -0.1), 0.0)
    step_to = Footstep(Side.RIGHT, (0.34, -0.08), 0.2)
    phase = Phase(SupportPhase.LEFT, 0.6, 1.2, Footstep(Side.LEFT, (0.17, 0.1), 0.1), step_from,
                  swing_from=step_from, swing_to=step_to)  # fmt: skip
    times = np.linspace(0.55, 1.25, 71)
    sole = (0.02, 0.06)
    got = ankle_path(phase, times, 0.01, 0.05, sole)
    for t, ankle in zip(times, got, strict=True):
        pos, _, _, yaw = swing_path(phase, t, (0.02, -0.1, 0.01), 0.0, 0.01, 0.05)
        expected = pos + np.array([-sole[0] * math.cos(yaw), -sole[0] * math.sin(yaw), sole[1]])
        np.testing.assert_allclose(ankle, expected, atol=1e-12)  # the same formulas


def test_the_rhc_refuses_paths_that_are_not_one_leg_path_row_per_leg():
    rhc = SwingLegRhc([LegGeometry()], [(-0.015, 0.0)], dt=0.002)  # the test's below: cached
    plan = (np.linspace(0.0, 0.1, 6), np.zeros((6, 6)), np.zeros((5, 5)))
    for bad in (np.zeros((2, 14)), np.zeros((1, 13)), np.zeros((1, 14), dtype=np.float32)):
        with pytest.raises(ValueError, match=r"paths must be \(1, 14\) floats"):
            rhc.update(0.0, 0.0, bad, plan)


def test_the_rhc_on_its_own_model_follows_the_swing_and_clears_the_floor():
    """The swing-leg RHC closed on its own model (Euler, the control period) along one swing:
    the ankle stays near the path, above the floor, and the residual small."""
    geometry = LegGeometry()
    # the hip level with the CoG: the model (its hip height is in its equations) is then the
    # one the swing-leg reproduction compiles, not one more to compile (~20 s on a new cache)
    rhc = SwingLegRhc([geometry], [(-0.015, 0.0)], dt=0.002)
    gait = plan_biped_walk(n_steps=2, step_length=0.3, step_width=0.2, single_support=0.6,
                           double_support=0.1, start_delay=0.5)  # fmt: skip
    phase = next(p for p in gait.phases if p.swing_to is not None)
    speed = 0.3 / 0.7

    def plan(t):
        times = np.linspace(t, t + 1.0, 41)
        states = np.zeros((41, 6))
        states[:, 0] = 0.02 + speed * (times - phase.start)
        states[:, 1] = 0.05
        states[:, 2] = 0.92
        states[:, 3] = speed
        inputs = np.zeros((40, 5))
        inputs[:, 2] = 9.81
        inputs[:, 3] = states[:-1, 0]
        return times, states, inputs

    path = ankle_path_spec(phase, 0.0, gait.swing_height, geometry.sole)[None]

    t = phase.start
    com = np.array([0.02, 0.05, 0.92])  # the plan's CoG at lift-off
    hip = com + np.array([-0.015, -0.15, 0.0])  # the offset the RHC was built with
    ankle = np.array([phase.swing_from.position[0] - 0.02, phase.swing_from.position[1], 0.06])
    rhc.measure(0.0, com, hip, ankle, np.array([speed, 0.0, 0.0]), np.zeros(3), 0.0)
    x = rhc.x.copy()
    errors, heights, deviation = [], [], []
    while t < phase.end - 1e-9:
        rhc.x[:] = x
        rhc.update(t, phase.start, path, plan(t))
        assert rhc.active
        errors.append(rhc.opt_error)
        fwd = x[0] + rhc.hip_offsets[0, 0] + forward(x[2], x[3])[0]
        up = x[1] + rhc.hip_offsets[0, 1] + forward(x[2], x[3])[1]  # above the floor
        heights.append(up)
        ref = ankle_path(phase, [t], 0.0, gait.swing_height, geometry.sole)[0]
        deviation.append((fwd - ref[0], up + rhc.floor - ref[2]))
        x = x + 0.002 * rhc.ocp.dynamics(x, rhc.u)
        t += 0.002
    deviation = np.abs(np.array(deviation))
    # the first ticks: the horizon grows from 0 at lift-off and the residual settles at ζ
    assert max(errors[10:]) <= 0.5  # measured 0.27 (at touchdown)
    assert min(heights) >= -1e-3  # the ankle over its floor: the slack's inequality
    assert deviation.max() <= 0.006  # measured 2.4 mm: the RHC trades path for effort


def test_every_swing_tick_is_planned_by_the_swing_leg_rhc(biped_walk_run):
    """On the bundled walk as shipped (the run tests/test_walking.py checks too)."""
    walk = biped_walk_run
    assert load_scenario("biped_walk").planner.swing_leg  # it plans its swings by the RHC
    assert walk.status is RunStatus.OK, walk.summary.get("reason")
    ts = walk.timeseries
    stats = walk.summary["swing_leg_rhc"]
    assert stats["fallbacks"] == 0
    planned = np.isfinite(ts["swing_opt_error"])
    g = load_scenario("biped_walk").gait  # the schedule's timing (not its footholds)
    gait = plan_biped_walk(n_steps=g.n_steps, step_length=g.step_length, step_width=g.step_width,
                           single_support=g.single_support, double_support=g.double_support,
                           start_delay=g.start_delay)  # fmt: skip
    t = ts["t"]
    scheduled = np.zeros(len(planned), dtype=bool)
    on_edge = np.zeros(len(planned), dtype=bool)  # a tick on a phase boundary: rounding decides
    for phase in gait.phases:
        if phase.swing_to is not None:
            scheduled |= (t >= phase.start) & (t < phase.end)
        on_edge |= np.isclose(t, phase.start, rtol=0.0, atol=1e-9)
    # exactly the scheduled swing ticks are planned (every one of them, and no other)
    np.testing.assert_array_equal(planned[~on_edge], scheduled[~on_edge])
    # every step's 0.6 s swing (and the closing one's)
    assert planned.sum() == stats["ticks"] >= g.n_steps * 300
    assert stats["opt_error_p99"] <= 5.0  # measured ~1; the fallback bound is 1e4
    # and the walk's criteria hold, every one of them
    assert not [k for k, v in walk.summary["criteria"].items() if not v["passed"]]


def test_swing_leg_rhc_refuses_terrain_with_a_clear_error():
    from zmpwalk.errors import ScenarioError

    scenario = load_scenario("biped_walk", overrides=["terrain.slope=4.0"])
    with pytest.raises(ScenarioError, match=r"planner\.swing_leg"):
        run_scenario(scenario)


def test_quadruped_trot_with_the_swinging_pair_in_the_rhc(background_run):
    """planner.swing_leg on the trot: the diagonal pair (front, rear) appended to one swing-leg
    RHC, every swing planned, the trot's criteria held: on the bundled quadruped_trot, which
    plans its swings so (the run tests/test_quadruped.py checks too, computed in another
    process: conftest.py)."""
    assert load_scenario("quadruped_trot").planner.swing_leg
    result = background_run("quadruped_trot")
    assert result.status is RunStatus.OK, result.summary.get("reason")
    stats = result.summary["swing_leg_rhc"]
    assert stats["fallbacks"] == 0
    assert stats["ticks"] >= 32 * 145  # 33 diagonal phases of 150 ticks
    criteria = result.summary["criteria"]
    assert not [k for k, v in criteria.items() if not v["passed"]]
    assert criteria["max_diagonal_zmp_tracking_rms"]["value"] <= 0.01  # measured 4.4 mm


def test_the_crawl_refuses_the_swing_leg_rhc():
    from zmpwalk.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"planner\.swing_leg"):
        run_scenario(load_scenario("quadruped_crawl", overrides=["planner.swing_leg=true"]))
