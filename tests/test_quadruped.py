"""Quadruped trot and crawl in closed loop: the RHC holding the ZMP to the stance diagonal, point-
foot computed torque, MuJoCo (issue 6).

Every bundled quadruped walking scenario runs here and its own criteria must hold. The
diagonal-support and touchdown numbers are recomputed in this file from the logged arrays,
independently of ``zmpwalk.quadruped.gait_metrics``: contact changes are found as runs of raw
contact states lasting ≥ 40 ms, dated at their first tick, and the ZMP's distance to the
segment is computed by projecting onto it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from zmpwalk.gait import QUADRUPED_FEET, plan_crawl, plan_trot
from zmpwalk.planner import ZmpTrack
from zmpwalk.quadruped import quadruped_controller
from zmpwalk.results import RunStatus
from zmpwalk.robot import load_robot
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

PERIOD = 0.002
FEET = {n: i for i, n in enumerate(QUADRUPED_FEET)}


# ----------------------------------------------------------------------------- the plans


def _intersection(a, b, c, d):
    """Lines ab and cd meet at a + s (b − a) = c + r (d − c): a 2 × 2 solve."""
    a, b, c, d = (np.asarray(v, dtype=float) for v in (a, b, c, d))
    s, _ = np.linalg.solve(np.column_stack([b - a, c - d]), c - a)
    return a + s * (b - a)


def test_trot_alternates_diagonals_and_runs_the_zmp_from_crossing_to_crossing():
    gait = plan_trot(n_steps=6, step_length=0.1, step_duration=0.3, start_delay=0.5)
    diagonal = [p for p in gait.phases if len(p.stance) == 2]
    assert [set(p.stance) for p in diagonal] == [{"FL", "RR"}, {"FR", "RL"}] * 3
    for before, phase, after in zip(
        gait.phases[:-2], gait.phases[1:-1], gait.phases[2:], strict=False
    ):
        if len(phase.stance) != 2:
            continue
        f0, f1 = dict(phase.feet), dict(after.feet)
        # the target starts where the two diagonals of the phase's feet cross and ends where
        # the stance diagonal crosses the swing pair's landed diagonal
        start = _intersection(f0["FL"], f0["RR"], f0["FR"], f0["RL"])
        end = _intersection(f1["FL"], f1["RR"], f1["FR"], f1["RL"])
        np.testing.assert_allclose(gait.zmp_target(phase.start + 1e-12), start, atol=1e-9)
        np.testing.assert_allclose(gait.zmp_target(phase.end - 1e-12), end, atol=1e-9)
        a, b = (np.array(f0[n]) for n in phase.stance)  # both on the stance segment
        for point in (start, end):
            cross = (b - a)[0] * (point - a)[1] - (b - a)[1] * (point - a)[0]
            assert abs(cross) < 1e-12
            assert 0.0 <= (point - a) @ (b - a) <= (b - a) @ (b - a)
        assert before.end == phase.start
    # a pair moves 2 step lengths per swing, the first and the last swing one
    moves = []
    for phase, after in zip(gait.phases[:-1], gait.phases[1:], strict=False):
        for name in phase.swing:
            moves.append(after.foot(name)[0] - phase.foot(name)[0])
    np.testing.assert_allclose(moves, [0.1] * 2 + [0.2] * 8 + [0.1] * 2, atol=1e-12)
    final = gait.phases[-1]
    front = [final.foot(n)[0] for n in ("FL", "FR")]
    assert front[0] == pytest.approx(front[1]) == pytest.approx(0.25 + 0.5)  # square again


def test_trot_turns_the_footholds_with_the_heading():
    turn = 8.0
    gait = plan_trot(n_steps=5, step_length=0.0, step_duration=0.3, turn_deg=turn,
                     four_foot=0.05)  # fmt: skip
    headings = [p.heading for p in gait.phases if len(p.stance) == 2]
    np.testing.assert_allclose(np.diff(headings), math.radians(turn), atol=1e-12)
    assert any(len(p.stance) == 4 and 0.5 < p.start < gait.phases[-1].start for p in gait.phases)
    # on the spot, every foot stays on the circle through its nominal place
    radius = math.hypot(0.25, 0.15)
    for phase in gait.phases:
        for _, (x, y) in phase.feet:
            assert math.hypot(x, y) == pytest.approx(radius, abs=1e-12)
    last = gait.phases[-1]
    angle = math.atan2(last.foot("FL")[1], last.foot("FL")[0]) - math.atan2(0.15, 0.25)
    assert angle == pytest.approx(math.radians(4 * turn), abs=1e-12)  # squared at B_{n−1}


def test_crawl_lifts_one_foot_at_a_time_with_the_zmp_at_the_triangle_incentre():
    gait = plan_crawl(n_steps=8, step_length=0.05, swing_duration=0.4, shift_duration=0.4)
    swings = [p for p in gait.phases if len(p.stance) == 3]
    assert [p.swing[0] for p in swings] == ["RL", "FL", "RR", "FR"] * 2
    for p in swings:
        tri = np.array([p.foot(n) for n in p.stance])
        target = np.array(p.zmp_from)
        np.testing.assert_allclose(p.zmp_to, p.zmp_from)
        # the incentre is equally far from the three edges' lines, inside the triangle
        dists = []
        for i in range(3):
            a, b = tri[i], tri[(i + 1) % 3]
            e = b - a
            dists.append(abs(e[0] * (target - a)[1] - e[1] * (target - a)[0]) / np.hypot(*e))
        np.testing.assert_allclose(dists, dists[0], rtol=1e-9)
        assert dists[0] > 0.05
    # four-foot phases between the swings bring the ZMP from one incentre to the next
    for before, shift in zip(gait.phases[1:-1], gait.phases[2:], strict=False):
        if len(shift.stance) == 4 and len(before.stance) == 3:
            np.testing.assert_allclose(shift.zmp_from, before.zmp_to)


def test_swing_targets_run_from_lift_off_to_foothold_with_their_derivatives():
    """The controller's swing paths (both feet of a diagonal at once, into the tick's swing
    array): from each foot's point at the phase's first tick to its foothold on the ground,
    apex swing_height over the straight line at mid-swing, and the velocity and
    acceleration columns the derivatives of the position's (central differences)."""
    scenario = load_scenario("quadruped_trot", overrides=["planner.kind=preview"])
    robot = load_robot(scenario.robot)
    controller = quadruped_controller(scenario, robot, robot.stand_qpos())
    gait = controller.gait
    i = next(k for k, p in enumerate(gait.phases) if len(p.swing) == 2 and k > 2)
    phase, after = gait.phases[i], gait.phases[i + 1]
    held = tuple(FEET[n] for n in phase.stance)
    *_, swinging, _ = controller._feet(i, held)
    feet, feet_rows, _, swing = swinging
    names = {FEET[n]: n for n in QUADRUPED_FEET}
    assert sorted(feet.tolist()) == sorted(FEET[n] for n in phase.swing)
    points = np.zeros((4, 3))
    for n in QUADRUPED_FEET:
        points[FEET[n]] = (*phase.foot(n), 0.02)  # lifted off 2 cm above the ground

    def rows(t):
        controller._swing_targets(i, *controller._progress(i, t), points, swinging)
        # pos, vel, acc of each swinging foot
        return {k: swing[r].reshape(3, 3).copy() for k, r in zip(feet, feet_rows, strict=True)}

    ground, dur, h = controller.ground, phase.duration, gait.swing_height
    start, mid, end = rows(phase.start), rows(phase.start + dur / 2), rows(phase.end)
    for k in feet:
        name = names[k]
        # exact: the blend is 0 and 1 and sin²(π s) vanishes at the ends
        np.testing.assert_allclose(start[k][0], points[k], rtol=0, atol=1e-15)
        np.testing.assert_allclose(end[k][0], (*after.foot(name), ground), rtol=0, atol=1e-15)
        apex = (points[k] + (*after.foot(name), ground)) / 2 + np.array([0.0, 0.0, h])
        np.testing.assert_allclose(mid[k][0], apex, rtol=0, atol=1e-15)
    step = 1e-5  # [s]: central differences' error ~ step² · 5th derivative, ~1e-7 here
    for s in (0.1, 0.37, 0.5, 0.8):
        t = phase.start + s * dur
        now, before, later = rows(t), rows(t - step), rows(t + step)
        for k in now:
            for der in (1, 2):  # velocity from the position's, acceleration from the velocity's
                fd = (later[k][der - 1] - before[k][der - 1]) / (2 * step)
                np.testing.assert_allclose(now[k][der], fd, rtol=1e-6, atol=1e-6)


def test_zmp_track_reproduces_the_trot_targets():
    gait = plan_trot(n_steps=6, step_length=0.1, step_duration=0.3, turn_deg=5.0)
    track = ZmpTrack(gait)
    times = np.random.default_rng(0).uniform(0.0, gait.duration, 500)
    # the target is linear between the table's knots: only rounding separates the two
    np.testing.assert_allclose(track(times), gait.zmp_target(times), atol=1e-9)


# ----------------------------------------------------------------------------- closed loop


def _phases(contact: np.ndarray, n: int = 20) -> np.ndarray:
    """Contact states that last ≥ n ticks, dated at their first tick (shorter runs take the
    previous lasting state)."""
    out = contact.copy()
    state = contact[0].copy()
    k = 0
    while k < len(contact):
        j = k
        while j < len(contact) and np.array_equal(contact[j], contact[k]):
            j += 1
        if j - k >= n:
            state = contact[k].copy()
        out[k:j] = state
        k = j
    return out


def _diagonal_rows(ts):
    phases = _phases(ts["foot_contact"])
    change = np.flatnonzero(np.any(phases[1:] != phases[:-1], axis=1)) + 1
    near = np.zeros(len(phases), dtype=bool)
    for i in change:
        near[max(0, i - 10) : i + 11] = True  # 20 ms
    pairs = ({"FL", "RR"}, {"FR", "RL"})
    names = [{n for n in QUADRUPED_FEET if row[FEET[n]]} for row in phases]
    diagonal = np.array([s in pairs for s in names]) & ~near
    return np.flatnonzero(diagonal), phases


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _segment_distance(p, a, b):
    s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * (b - a))))


def _check_diagonal_support(ts):
    rows, phases = _diagonal_rows(ts)
    assert rows.size > 1000
    feet = ts["foot_position"][:, :, :2]
    dist = np.array([_segment_distance(ts["zmp_ref"][k], *feet[k][phases[k]]) for k in rows])
    assert np.mean(dist <= 0.01) >= 0.99
    err = np.linalg.norm(ts["zmp_measured"][rows] - ts["zmp_ref"][rows], axis=1)
    assert np.sqrt(np.mean(err**2)) <= 0.02


@pytest.fixture(scope="module")
def trot(background_run):
    return background_run("quadruped_trot")  # computed in another process (conftest.py)


def _passes(result):
    failed = {k: v for k, v in result.summary["criteria"].items() if not v["passed"]}
    assert result.status is RunStatus.OK, result.summary.get("reason")
    assert not failed


def test_quadruped_trot_meets_the_issue(trot):
    _passes(trot)
    ts = trot.timeseries
    t, cog = ts["t"], ts["cog"]
    assert (cog[-1, 0] - cog[0, 0]) / (t[-1] - t[0]) >= 0.3
    assert t[-1] >= 10.0
    assert abs(cog[-1, 1] - cog[0, 1]) <= 0.15
    # roll and pitch from the base quaternion (the trunk is the base)
    w, x, y, z = ts["qpos"][:, 3:7].T
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)))
    assert np.abs(roll).max() <= 5.0 and np.abs(pitch).max() <= 5.0
    touchdowns = np.sum(_phases(ts["foot_contact"])[1:] & ~_phases(ts["foot_contact"])[:-1])
    assert touchdowns >= 20
    assert np.mean(ts["saturation"] > 0) <= 0.02
    _check_diagonal_support(ts)


def test_quadruped_trot_swing_feet_land_on_time(trot):
    """No swing foot touches the ground more than 30 ms before its scheduled touchdown."""
    ts = trot.timeseries
    contact = ts["foot_contact"]
    # the run's schedule (its footholds start from the feet where they stand; the times are
    # the scenario's)
    gait = plan_trot(n_steps=33, step_length=0.11, step_duration=0.3, start_delay=0.5)
    early = swings = 0
    for phase in gait.phases:
        if len(phase.stance) != 2:
            continue
        for name in phase.swing:
            k = FEET[name]
            lift, land = round(phase.start / PERIOD), round(phase.end / PERIOD)
            air = np.flatnonzero(~contact[lift:land, k])
            assert air.size, f"{name} never left the ground in the phase at {phase.start:.2f} s"
            first = lift + air[0]
            touch = np.flatnonzero(contact[first:, k])
            swings += 1
            early += bool(touch.size and (first + touch[0]) * PERIOD < phase.end - 0.03)
    assert swings == 66
    assert early <= 0.01 * swings


@pytest.mark.parametrize("name", ["quadruped_trot_in_place", "quadruped_turn", "quadruped_push"])
def test_quadruped_trot_scenarios_meet_their_criteria(name, background_run):
    result = background_run(name)
    _passes(result)
    ts = result.timeseries
    if name != "quadruped_push":  # the undisturbed trot's numbers; pushes move the ZMP off
        _check_diagonal_support(ts)
    cog = ts["cog"][:, :2]
    if name == "quadruped_turn":  # ≥ 0.3 rad/s over the whole run, start and stop included
        w, x, y, z = ts["qpos"][:, 3:7].T
        yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        assert (yaw[-1] - yaw[0]) / (ts["t"][-1] - ts["t"][0]) >= 0.3
    elif name == "quadruped_push":  # each push felt (impulse / mass ≈ 0.18 m/s), then walked on
        pushes = result.summary["pushes"]
        assert [p["impulse"] for p in pushes] == pytest.approx([4.5] * 5)
        phases = sorted(round((p["start"] - 0.5) % 0.3, 3) for p in pushes)
        assert phases == pytest.approx([0.0, 0.06, 0.12, 0.18, 0.24])
        assert all(0.12 <= p["max_com_velocity_change"] <= 0.6 for p in pushes)
        assert (cog[-1, 0] - cog[0, 0]) / (ts["t"][-1] - ts["t"][0]) >= 0.25
    else:
        assert np.linalg.norm(cog[-1] - cog[0]) <= 0.05


def test_quadruped_crawl_keeps_the_zmp_inside_the_support_triangle(background_run):
    result = background_run("quadruped_crawl")
    _passes(result)
    ts = result.timeseries
    phases = _phases(ts["foot_contact"])
    change = np.flatnonzero(np.any(phases[1:] != phases[:-1], axis=1)) + 1
    near = np.zeros(len(phases), dtype=bool)
    for i in change:
        near[max(0, i - 10) : i + 11] = True
    three = np.flatnonzero((phases.sum(axis=1) == 3) & ~near)
    assert three.size > 2000
    feet = ts["foot_position"][:, :, :2]
    margins = []
    for k in three:  # distance to the nearest edge of the triangle, positive inside
        tri = feet[k][phases[k]]
        z = ts["zmp_measured"][k]
        sign = np.sign(_cross(tri[1] - tri[0], tri[2] - tri[0]))
        edges = []
        for i in range(3):
            e = tri[(i + 1) % 3] - tri[i]
            edges.append(sign * _cross(e, z - tri[i]) / np.linalg.norm(e))
        margins.append(min(edges))
    assert np.percentile(margins, 1) >= 0.01


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("quadruped_trot", ["gait.step_length=0.07", "gait.n_steps=14", "duration=5.5",
                            "seed=7"]),
        ("quadruped_trot", ["gait.step_length=0.14", "gait.n_steps=14", "duration=5.5",
                            "seed=3", "gait.double_support=0.04"]),
        ("quadruped_crawl", ["gait.step_length=0.07", "gait.n_steps=8", "duration=7.5",
                             "seed=5"]),
    ],
)  # fmt: skip
def test_other_step_lengths_and_seeds(name, overrides, background_run):
    result = background_run(name, overrides)
    assert result.status is RunStatus.OK, result.summary.get("reason")
    keep = {"max_tilt_deg", "max_saturation_fraction", "min_on_time_touchdown_fraction",
            "min_diagonal_ref_on_segment_fraction", "max_diagonal_zmp_tracking_rms",
            "min_3foot_zmp_margin_p1", "max_lateral_drift", "max_heading_drift_deg"}  # fmt: skip
    failed = {k: v for k, v in result.summary["criteria"].items() if k in keep and not v["passed"]}
    assert not failed


def test_quadruped_trot_is_deterministic():
    # seeds 0 and 7: the other runs' (the swing-leg RHC's model is compiled per initial pose,
    # so per seed: any other seed costs a compilation, ~15 s on CI)
    scenario = load_scenario("quadruped_trot", ["duration=1.6", "gait.n_steps=3", "seed=0"])
    a, b = run_scenario(scenario).timeseries, run_scenario(scenario).timeseries
    for key in ("qpos", "qvel", "ctrl", "zmp_ref", "zmp_measured", "cog_ref"):
        np.testing.assert_array_equal(a[key], b[key])
    other = run_scenario(load_scenario("quadruped_trot", ["duration=1.6", "gait.n_steps=3",
                                                          "seed=7"])).timeseries  # fmt: skip
    assert not np.array_equal(a["qpos"], other["qpos"])


def test_held_feet_are_the_planned_ones_down_or_held_and_contacts_read_only_to_land():
    robot = load_robot("quadruped")
    scenario = load_scenario("quadruped_crawl")
    controller = quadruped_controller(scenario, robot, robot.stand_qpos())
    i = next(k for k, p in enumerate(controller._planned) if len(p) == 3)
    planned = controller._planned[i]
    reads = []

    def contacts(down):
        def read():
            reads.append(down)
            return np.array([k in down for k in range(4)])

        return read

    # every planned foot held already: the plan, the contacts not read
    controller._held = planned
    controller._in_contact = contacts(())
    assert controller._support(i) == planned and not reads
    # one to land, not down yet: left out; down: held
    landing, *rest = planned
    controller._held = tuple(rest)
    assert controller._support(i) == tuple(rest) and reads == [()]
    controller._in_contact = contacts((landing,))
    assert controller._support(i) == planned  # held since, as the rest
    # none held and none down: the plan (never let go of everything it stands on)
    controller._held = ()
    controller._in_contact = contacts(())
    assert controller._support(i) == planned
