"""Closed-loop biped walking: RHC every 2 ms, floating-base computed torque, MuJoCo (issue 5).

Every bundled biped scenario runs here and its own criteria must hold. The single-support
numbers are recomputed in this file from the logged arrays, independently of
``zmpwalk.metrics``, with the issue's rules (debounced contact, 20 ms around contact changes
excluded).
"""

from __future__ import annotations

import numpy as np
import pytest

from zmpwalk.gait import plan_biped_walk
from zmpwalk.planner import ZmpTrack
from zmpwalk.results import RunStatus
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

PERIOD = 0.002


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
def walk(biped_walk_run):
    return biped_walk_run  # the bundled walk as shipped, run once per session (conftest.py)


def _single_support(ts):
    """Single-support rows, 20 ms (10 ticks) around contact changes excluded."""
    phase = ts["foot_phase"]
    change = np.flatnonzero(np.any(phase[1:] != phase[:-1], axis=1)) + 1
    near = np.zeros(len(phase), dtype=bool)
    for i in change:
        near[max(0, i - 10) : i + 11] = True
    return (phase.sum(axis=1) == 1) & ~near


def _inside(point, polygon):
    """Point in a convex polygon (either orientation), NaN-padded vertices dropped."""
    poly = polygon[np.isfinite(polygon).all(axis=1)]
    edges = np.roll(poly, -1, axis=0) - poly
    rel = point - poly
    cross = edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]
    return bool(np.all(cross >= 0) or np.all(cross <= 0))


def test_biped_walk_meets_the_issue_in_single_support(walk):
    ts = walk.timeseries
    assert walk.status is RunStatus.OK, walk.summary.get("reason")
    single = _single_support(ts)
    assert single.sum() * PERIOD > 5.0  # 14 steps of 0.6 s single support, less the margins
    err = np.linalg.norm(ts["zmp_measured"][single] - ts["zmp_ref"][single], axis=1)
    assert np.sqrt(np.mean(err**2)) <= 0.025  # the issue's bound (measured 1.2 cm)
    assert np.mean(ts["zmp_margin"][single] >= 0.005) >= 0.99  # (measured p1 3.5 cm)
    inside = [
        _inside(r, p)
        for r, p in zip(ts["zmp_ref"][single], ts["support_polygon"][single], strict=True)
    ]
    assert np.mean(inside) >= 0.99
    # the metrics module agrees with this file's computation
    assert walk.summary["metrics"]["max_ss_zmp_tracking_rms"] == pytest.approx(
        float(np.sqrt(np.mean(err**2))), rel=1e-9
    )


def test_biped_walk_goes_forward_on_its_soles(walk):
    ts = walk.timeseries
    travel = ts["cog"][-1, :2] - ts["cog"][0, :2]
    assert travel[0] / ts["t"][-1] >= 0.3
    assert abs(travel[1]) <= 0.1
    assert np.nanmax(ts["trunk_tilt"]) <= 10.0
    touchdowns = np.sum(ts["foot_phase"][1:] & ~ts["foot_phase"][:-1])
    assert touchdowns >= 12
    assert np.mean(ts["saturation"] > 0) <= 0.02


def test_the_planner_is_solved_every_tick(walk):
    ts = walk.timeseries
    assert np.isfinite(ts["solver_time"]).all()
    assert np.isfinite(ts["opt_error"]).all()
    # the C/GMRES residual (RMS of F over the stages, in the cost's units: R(u_zmp) = 3000)
    # tracks the optimality condition: median 2.1e-2 measured; single-tick spikes every
    # 50 ms (p99 ~6) do not reach the applied first input (README)
    assert np.median(ts["opt_error"]) <= 0.05
    m = walk.summary["metrics"]
    assert m["solver_time_median"] > 0 and m["solver_time_p99"] >= m["solver_time_median"]


@pytest.mark.parametrize(
    "name",
    [
        "biped_walk",
        "biped_step_in_place",
        "biped_turn",
        "biped_lateral",
        "biped_sway",
        "biped_push",
    ],
)
def test_biped_scenario_meets_its_criteria(name, walk, background_run):
    # biped_walk run here, the others in another process (conftest.py)
    result = walk if name == "biped_walk" else background_run(name)
    failed = {k: v for k, v in result.summary["criteria"].items() if not v["passed"]}
    assert result.status is RunStatus.OK, result.summary.get("reason")
    assert not failed
    assert result.summary["passed"]
    if name == "biped_push":  # each push's impulse [N·s] and the response after it
        pushes = result.summary["pushes"]
        assert [p["impulse"] for p in pushes] == pytest.approx([10.0, 5.0])
        assert all(p["max_com_velocity_change"] > 0.05 for p in pushes)  # measured ~0.26 m/s


@pytest.mark.parametrize(("step", "seed"), [(0.2, 1), (0.25, 2)])
def test_other_step_lengths_and_seeds(step, seed, background_run):
    result = background_run("biped_walk", [f"gait.step_length={step}", f"seed={seed}"])
    assert result.status is RunStatus.OK, result.summary.get("reason")
    # every criterion but the speed, which a shorter step at the same 0.7 s cadence cannot
    # reach (0.2 m / 0.7 s = 0.29 m/s while walking)
    failed = {
        k: v
        for k, v in result.summary["criteria"].items()
        if not v["passed"] and k != "min_forward_speed"
    }
    assert not failed


def test_runs_are_deterministic_and_seeds_differ():
    def run(seed):
        s = load_scenario("biped_walk", overrides=["duration=1.5", f"seed={seed}"])
        return run_scenario(s).timeseries

    a, b, c = run(0), run(0), run(1)
    for key in ("qpos", "qvel", "ctrl", "zmp_ref", "zmp_measured", "opt_error"):
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["qpos"], c["qpos"])


def test_a_solver_the_loop_does_not_run_is_a_scenario_error():
    from zmpwalk.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"planner\.solver.*'sweep'"):
        run_scenario(load_scenario("biped_walk", overrides=['planner.solver="sweep"']))


def test_held_feet_follow_every_ticks_contacts(monkeypatch):
    # the controller detects collisions only while a planned stance foot is not held yet;
    # on every tick its held feet must be those the rule with every tick's contacts gives
    from zmpwalk.walking import WalkingController

    support = WalkingController._support
    landings = []

    def checked(self, t):
        before = self._held
        out = support(self, t)
        planned, _ = self._phase_plans[self._phase_index]
        contact = self._in_contact()  # the same kinematics: this tick's contacts
        want = tuple(k for k in planned if k in before or contact[k]) or planned
        assert self._held == want, t
        if not set(planned) <= set(before):
            landings.append(t)
        return out

    monkeypatch.setattr(WalkingController, "_support", checked)
    result = run_scenario(load_scenario("biped_walk", overrides=["duration=1.6"]))
    assert result.status is RunStatus.OK, result.summary.get("reason")
    assert landings  # a foot landed: the contact test itself ran


def test_the_sole_sway_index_counts_only_ticks_on_one_measured_foot():
    # single support by the debounced phases, the stance sole at the origin, the ZMP 1 cm off
    # it; then 30 ms after a touchdown the phases still say single support while both feet
    # carry the robot and the ZMP is between them (0.1 m to the side): not the stance sole's
    from zmpwalk.metrics import _single_support_metrics

    n = 600
    t = np.arange(n) * 0.002
    contact = np.zeros((n, 2), dtype=bool)
    contact[:, 0] = True
    contact[300:, 1] = True  # the second foot lands at 0.6 s
    feet = np.zeros((n, 2, 3))
    feet[:, 1, 1] = 0.2
    zmp = np.tile([0.01, -0.01], (n, 1))
    zmp[300:] = [0.0, 0.1]  # between the feet once both carry the robot
    ts = {"t": t, "foot_contact": contact, "foot_position": feet, "zmp_measured": zmp,
          "zmp_ref": zmp.copy(), "zmp_margin": np.full(n, 0.02)}  # fmt: skip
    m = _single_support_metrics(ts, 0.002)
    # 2 × the 1 cm offset: the 10 double-contact ticks within the debounce (40 ms, less the
    # 20 ms excluded around the debounced touchdown) would make it 0.2 m wide at p99
    assert m["zmp_sway_sole_length"] == pytest.approx(0.02)
    assert m["zmp_sway_sole_width"] == pytest.approx(0.02)
