"""The walking biped under disturbances and plant-only model error (issue 8).

Every run here reuses the planner compiled by the first walk of the session (numba), so each
one costs its simulated time at ~3x real time; the pushes share runs (several per walk) to keep
CI time low.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from zmpwalk.errors import ScenarioError
from zmpwalk.gait import plan_biped_walk
from zmpwalk.planner import ZmpTrack
from zmpwalk.results import RunStatus
from zmpwalk.robot import load_robot
from zmpwalk.scenario import Disturbance, load_scenario
from zmpwalk.simulation import run_scenario
from zmpwalk.walking import shift_footsteps


def test_trunk_mass_scale_scales_the_trunk_only():
    nominal = load_robot("biped").model
    heavy = load_robot("biped", SimpleNamespace(trunk_mass_scale=1.08)).model
    torso = nominal.body("torso").id
    ratio = heavy.body_mass / np.where(nominal.body_mass > 0, nominal.body_mass, 1.0)
    assert ratio[torso] == pytest.approx(1.08, rel=1e-12)
    others = np.arange(1, nominal.nbody) != torso
    np.testing.assert_allclose(ratio[1:][others], 1.0, rtol=1e-12)
    np.testing.assert_allclose(heavy.body_inertia[torso], 1.08 * nominal.body_inertia[torso])


def test_trunk_mass_scale_is_validated():
    with pytest.raises(ScenarioError, match=r"robot_variation\.trunk_mass_scale.*\[0\.5, 2\]"):
        load_scenario("biped_walk", overrides=["robot_variation.trunk_mass_scale=0.4"])


@pytest.fixture
def controllers(monkeypatch):
    """The walking controllers the runs of a test build (to read their footstep changes)."""
    import zmpwalk.simulation as simulation

    built = []
    make = simulation._walking_controller

    def capture(*args, **kwargs):
        built.append(make(*args, **kwargs))
        return built[-1]

    monkeypatch.setattr(simulation, "_walking_controller", capture)
    return built


def test_walks_with_a_heavier_torso_than_its_model(controllers):
    result = run_scenario(load_scenario("biped_heavy_trunk"))
    assert result.status is RunStatus.OK, result.summary.get("reason")
    # the plant carries the extra 2.4 kg (8 % of the 30 kg torso); the controller does not
    assert result.summary["robot_mass"] == pytest.approx(45.0 + 0.08 * 30.0)
    failed = {k: v for k, v in result.summary["criteria"].items() if not v["passed"]}
    assert not failed
    assert result.summary["metrics"]["min_forward_speed"] >= 0.3
    # no push: the capture point stays within what the soles absorb, no footstep moves
    assert controllers[0].adjustments == []


# --- footstep adjustment --------------------------------------------------------------------


def test_shift_footsteps_moves_the_touchdown_and_every_later_one():
    gait = plan_biped_walk(n_steps=4, step_length=0.3, step_width=0.2, single_support=0.6,
                           double_support=0.1, start_delay=0.5)  # fmt: skip
    swings = [i for i, p in enumerate(gait.phases) if p.swing_to is not None]
    i = swings[1]  # the second step
    delta = np.array([-0.05, 0.03])
    moved = shift_footsteps(gait, i, delta)
    before, after = (
        np.array([f.position for f in gait.footsteps]),
        np.array([f.position for f in moved.footsteps]),
    )
    np.testing.assert_array_equal(after[:1], before[:1])  # the first step has landed
    np.testing.assert_allclose(after[1:], before[1:] + delta, atol=1e-15)
    # every phase stands on the moved footsteps from the touchdown on, the stance foot of
    # the step (and its lift-off point) stays
    assert moved.phases[i].swing_from == gait.phases[i].swing_from
    for old, new in zip(gait.phases[i + 1 :], moved.phases[i + 1 :], strict=True):
        for a, b in ((old.left, new.left), (old.right, new.right)):
            shift = np.subtract(b.position, a.position)
            assert np.allclose(shift, delta) or np.allclose(shift, 0.0)
    assert moved.phases[-1].left.position == pytest.approx(
        tuple(np.add(gait.phases[-1].left.position, delta))
    )
    # the ZMP track retargeted from the touchdown on is the moved gait's own track
    track = ZmpTrack(gait)
    track.retarget(moved, after=gait.phases[i].end)
    np.testing.assert_allclose(track(track.t), ZmpTrack(moved)(track.t), atol=1e-12)


# --- pushes while walking -------------------------------------------------------------------

STEP = 0.7  # [s] one step of biped_walk's gait: 0.6 s single support, then 0.1 s double
FIRST_STEP = 0.6  # [s] the first lift-off (start_delay + double_support)
# where in its step each push starts [s]: early, mid and late single support on the one foot
# and the other (the steps alternate), and double support
PHASES = (0.05, 0.2, 0.35, 0.5, 0.62)
PUSHED_STEPS = (1, 4, 7, 10, 13)  # 2.1 s apart plus the phase: ≥ 1.65 s between pushes
WINDOW = 2 * STEP  # [s] the walking speed after a push is measured over one stride


def _pushed_walk(force, *overrides):
    """biped_walk's gait, 16 steps (the last push has a stride of walking after it), with a
    0.1 s push of ``force`` [N] on the torso at each of PHASES."""
    scenario = load_scenario(
        "biped_walk", overrides=["gait.n_steps=16", "duration=13.1", *overrides]
    )
    pushes = tuple(
        Disturbance(body="torso", force=tuple(force), start=FIRST_STEP + STEP * k + phase,
                    duration=0.1)
        for k, phase in zip(PUSHED_STEPS, PHASES, strict=True)
    )  # fmt: skip
    return run_scenario(dataclasses.replace(scenario, disturbances=pushes))


@pytest.mark.parametrize(
    "force",
    [(0.0, 60.0, 0.0), (0.0, -60.0, 0.0), (80.0, 0.0, 0.0), (-80.0, 0.0, 0.0)],
    ids=["left-60N", "right-60N", "forward-80N", "backward-80N"],
)
def test_the_walk_survives_pushes_at_five_gait_phases(force, controllers):
    result = _pushed_walk(force)
    # no fall: the run stops as "fell" when the base drops, the trunk tilts over 45° or a
    # geom other than a foot touches the ground
    assert result.status is RunStatus.OK, result.summary.get("reason")
    ts = result.timeseries
    pushes = result.summary["pushes"]
    assert [p["impulse"] for p in pushes] == pytest.approx([np.linalg.norm(force) * 0.1] * 5)
    speeds = []
    for p in pushes:
        t0 = p["start"]
        window = (ts["t"] >= t0) & (ts["t"] <= t0 + WINDOW)
        x = ts["cog"][window, 0]
        speeds.append((x[-1] - x[0]) / WINDOW)
        assert p["max_com_velocity_change"] > 0.05  # the push moved it (measured ≥ 0.16 m/s)
        assert "step_after" in p
    assert min(speeds) >= 0.25, speeds  # keeps walking after every push
    touchdowns = np.sum(ts["foot_phase"][1:] & ~ts["foot_phase"][:-1])
    assert touchdowns >= 16
    # the footsteps moved with the pushes, in their direction (the net change of the walk's
    # footsteps; measured 1.6 cm forward, where the soles absorb most, 0.35-0.48 m sideways,
    # 0.67 m backward)
    moved = np.sum([a.delta for a in controllers[0].adjustments], axis=0)
    axis = int(np.argmax(np.abs(force[:2])))
    assert moved[axis] * np.sign(force[axis]) > 0.01, moved


def test_without_footstep_adjustment_a_lateral_push_topples_the_walk():
    # the same pushes with the footsteps as planned: the ZMP inside the sole cannot absorb
    # them (this is what the capture-point adjustment adds)
    result = _pushed_walk((0.0, -60.0, 0.0), "gait.adjust_steps=false")
    assert result.status is RunStatus.FELL


def test_a_push_magnitude_scales_its_force_along_its_direction():
    probe = load_scenario("biped_push_probe")
    assert probe.disturbances[0].force == pytest.approx((0.0, 60.0, 0.0))
    s = load_scenario(
        "biped_push_probe",
        overrides=["disturbances.0.force=[3.0, -4.0, 0.0]", "disturbances.0.magnitude=80.0"],
    )
    assert s.disturbances[0].force == pytest.approx((48.0, -64.0, 0.0), rel=1e-12)
    with pytest.raises(ScenarioError, match=r"disturbances\.0\.magnitude.*nonzero force"):
        load_scenario("biped_push_probe", overrides=["disturbances.0.force=[0.0, 0.0, 0.0]"])
    with pytest.raises(ScenarioError, match=r"disturbances\.0\.magnitude.*2000"):
        load_scenario("biped_push_probe", overrides=["disturbances.0.magnitude=2500.0"])
