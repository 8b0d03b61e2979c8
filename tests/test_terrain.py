"""Walking on terrain (issue 8): the controller's ground model, and the biped up and down a
4° slope and onto a 3 cm step in closed loop."""

from __future__ import annotations

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from zmpwalk.gait import plan_biped_walk
from zmpwalk.planner import ZmpTrack
from zmpwalk.results import RunStatus
from zmpwalk.robot import load_robot
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario
from zmpwalk.terrain import Terrain
from zmpwalk.walking import STEP_LIFT, swing_path


def _mujoco_height(model, data, x, y):
    """Height of the model's ground at (x, y): a ray cast down onto the world's geoms."""
    geomid = np.zeros(1, dtype=np.int32)
    top = 5.0
    dist = mujoco.mj_ray(
        model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid
    )
    return top - dist


@pytest.mark.parametrize(
    ("slope", "step_height", "step_x"),
    [(4.0, 0.0, 1.0), (-4.0, 0.0, 1.0), (0.0, 0.03, 1.05), (5.0, 0.05, 0.8), (3.0, -0.04, 1.2)],
)
def test_terrain_heights_are_the_simulated_grounds(slope, step_height, step_x):
    terrain_cfg = SimpleNamespace(slope=slope, step_height=step_height, step_x=step_x)
    robot = load_robot("biped", None, terrain_cfg)
    model = robot.model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    # cast from above the robot's reach only where no robot geom is (far to the side)
    terrain = Terrain.from_config(terrain_cfg)
    edge = step_x * math.cos(math.radians(slope))
    xs = [x for x in np.linspace(-1.0, 3.0, 81) if abs(x - edge) > 0.01]  # off the riser
    for x in xs:
        assert terrain.height(x, 3.0) == pytest.approx(
            _mujoco_height(model, data, x, 3.0), abs=1e-9
        )  # both are exact planes: rounding only
    # the floor's normal is the terrain's
    floor = model.geom("floor").id
    np.testing.assert_allclose(data.geom_xmat[floor].reshape(3, 3)[:, 2], terrain.normal(),
                               atol=1e-12)  # fmt: skip
    # a sole on the terrain lies in the floor's plane: its z axis is the normal
    np.testing.assert_allclose(terrain.sole_rotation(0.3)[:, 2], terrain.normal(), atol=1e-12)


def test_the_zmp_plane_rises_with_the_footsteps_without_jumping():
    gait = plan_biped_walk(n_steps=6, step_length=0.3, step_width=0.2, single_support=0.6,
                           double_support=0.1, start_delay=0.5)  # fmt: skip
    terrain = Terrain(step_height=0.03, step_x=1.05)
    track = ZmpTrack(gait, terrain=terrain)
    heights = {round(float(terrain.height(*f.position)), 6) for f in gait.footsteps}
    assert heights == {0.0, 0.03}
    for phase in gait.phases:  # single support: the stance footstep's ground
        if phase.swing_to is not None:
            stance = phase.left if phase.swing_to.side.value == "right" else phase.right
            mid = 0.5 * (phase.start + phase.end)
            assert track.ground_at(mid) == pytest.approx(terrain.height(*stance.position))
    # continuous: at most 3 cm over a 0.1 s double support, i.e. ≤ 0.3 mm per 1 ms row
    assert np.max(np.abs(np.diff(track.ground))) <= 0.03 / 0.1 * 1e-3 + 1e-12


def test_a_swing_over_the_step_edge_rises_before_it_moves():
    gait = plan_biped_walk(n_steps=4, step_length=0.3, step_width=0.2, single_support=0.6,
                           double_support=0.1, start_delay=0.5)  # fmt: skip
    phase = next(p for p in gait.phases if p.swing_to is not None)
    p0 = [*phase.swing_from.position, 0.0]
    for lift in (0.0, STEP_LIFT):
        times = np.linspace(phase.start, phase.end, 301)
        path = [swing_path(phase, t, p0, 0.0, 0.03, 0.05, lift) for t in times]
        pos = np.array([p[0] for p in path])
        vel = np.array([p[1] for p in path])
        acc = np.array([p[2] for p in path])
        np.testing.assert_allclose(pos[-1], [*phase.swing_to.position, 0.03], atol=1e-12)
        np.testing.assert_allclose(vel[[0, -1]], 0.0, atol=1e-12)
        # velocity and acceleration are the derivatives of the path (central differences)
        h = times[1] - times[0]
        np.testing.assert_allclose((pos[2:] - pos[:-2]) / (2 * h), vel[1:-1], atol=2e-3)
        np.testing.assert_allclose((vel[2:] - vel[:-2]) / (2 * h), acc[1:-1], atol=0.2)
        # where the foot has moved 2 cm forward (a toe 2 cm behind the edge) its height
        i = np.argmax(pos[:, 0] - pos[0, 0] >= 0.02)
        if lift:
            assert pos[i, 2] >= 0.03 + 0.015  # over a 3 cm step with 1.5 cm to spare
        else:
            assert pos[i, 2] < 0.03  # the flat path would hit it


def _walk_on(background_run, name, *overrides):
    result = background_run(name, overrides)  # computed in another process (conftest.py)
    assert result.status is RunStatus.OK, result.summary.get("reason")
    failed = {k: v for k, v in result.summary["criteria"].items() if not v["passed"]}
    assert not failed
    return result


@pytest.mark.parametrize("slope", [4.0, -4.0], ids=["up", "down"])
def test_walks_up_and_down_a_4_degree_slope(slope, background_run):
    result = _walk_on(background_run, "biped_slope", f"terrain.slope={slope}")
    ts = result.timeseries
    # it climbs (descends) with the ground, 0.29 m over the walk, and keeps the CoM at its
    # walking height above the ground under it (after the start's lowering, by 0.6 s)
    terrain = Terrain(slope=math.radians(slope))
    above = ts["cog"][:, 2] - terrain.height(ts["cog"][:, 0])
    walking = ts["t"] >= 0.6
    assert abs(ts["cog"][-1, 2] - ts["cog"][0, 2]) >= 0.2
    assert np.ptp(above[walking]) <= 0.03, np.ptp(above[walking])
    assert result.summary["metrics"]["min_forward_speed"] >= 0.3


def test_walks_onto_a_3_cm_step(background_run):
    result = _walk_on(background_run, "biped_step")
    ts = result.timeseries
    feet = ts["foot_position"][-1]
    assert np.all(feet[:, 0] > 1.05 + 0.11)  # both soles on the step, clear of its edge
    np.testing.assert_allclose(feet[:, 2], 0.03, atol=0.003)  # standing on its top


def test_the_preview_baseline_refuses_terrain():
    from zmpwalk.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"planner\.kind.*flat ground"):
        run_scenario(load_scenario("biped_slope", overrides=['planner.kind="preview"']))
