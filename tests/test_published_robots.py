"""The published models (Unitree Go2, Berkeley Humanoid, Booster T1), converted at load time,
stand under the posture controller with the criteria of their scenarios; the gaits that meet
their targets walk as slow tests."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from zmpwalk.results import RunStatus
from zmpwalk.robot import Robot, load_robot
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

SETTLE = 0.5  # [s] landing transient excluded, as in the metrics
STANDS = ("go2_stand", "berkeley_stand", "t1_stand")


@pytest.mark.parametrize("name", STANDS)
def test_published_robot_stands(name):
    result = run_scenario(load_scenario(name, overrides=["duration=2.0"]))
    assert result.status is RunStatus.OK
    assert result.passed, result.summary["criteria"]
    ts = result.timeseries
    late = ts["t"] >= SETTLE
    robot = Robot(result.model)
    fz = ts["contact_force_total"][late, 2]
    assert np.max(np.abs(fz - robot.weight())) / robot.weight() < 0.01  # Σf_z = m g within 1 %
    assert np.all(ts["foot_contact"][late])  # every foot carries > 2 % of the weight
    # the torques stay within the published range (the converted ctrlrange, gear 1)
    model = result.model
    torque = ts["ctrl"] * model.actuator_gear[:, 0]
    low, high = (model.actuator_ctrlrange * model.actuator_gear[:, :1]).T
    assert np.all((torque >= low - 1e-9) & (torque <= high + 1e-9))  # float rounding only
    # only the feet touch the ground (a knee or the trunk on the floor would carry weight)
    data = mujoco.MjData(model)
    data.qpos[:] = ts["qpos"][-1]
    mujoco.mj_forward(model, data)
    idx = robot.index
    floor = idx.floor_geom
    for c in data.contact[: data.ncon]:
        if floor in (c.geom1, c.geom2):
            other = c.geom2 if c.geom1 == floor else c.geom1
            if robot.family == "quadruped":  # the foot sphere, not the calf it is on
                assert other in idx.contact_geoms
            else:  # a sole's foot body (its box and any other geom of the foot)
                assert idx.foot_of_body[model.geom_bodyid[other]] >= 0


@pytest.mark.slow
def test_t1_walks_with_its_criteria():
    """t1_walk as bundled: speed ≥ 0.25 m/s, ≥ 12 touchdowns, measured ZMP ≥ 5 mm inside on
    99 % of single-support ticks, tracking RMS ≤ 2.5 cm, saturation ≤ 2 % (its criteria)."""
    result = run_scenario(load_scenario("t1_walk"))
    assert result.status is RunStatus.OK
    assert result.passed, result.summary["criteria"]
    criteria = result.summary["criteria"]
    assert criteria["min_forward_speed"]["value"] >= 0.25
    assert criteria["max_ss_zmp_tracking_rms"]["value"] <= 0.025
    # the posture task holds the joints no leg uses (waist, head, arms) near the stance
    model = result.model
    robot = Robot(model)
    posture = [model.joint(j).qposadr[0] for j in robot.description.posture_joints]
    drift = np.abs(result.timeseries["qpos"][:, posture] - robot.stand_qpos()[posture])
    assert drift.max() < 0.2  # [rad] held (the waist yaws 0.14 rad with the steps), not hanging


@pytest.mark.slow
def test_go2_crawls_on_three_feet_or_more():
    """go2_crawl shortened to 8 swings: it moves forward and at least three feet carry it at
    every tick after the landing."""
    result = run_scenario(
        load_scenario("go2_crawl", overrides=["gait.n_steps=8", "duration=7.5"])
    )
    assert result.status is RunStatus.OK
    ts = result.timeseries
    late = ts["t"] >= SETTLE
    assert ts["foot_contact"][late].sum(axis=1).min() >= 3
    assert ts["cog"][-1, 0] - ts["cog"][0, 0] > 0.15  # [m] 7 swings of 0.05 m, less the start
    criteria = result.summary["criteria"]
    assert criteria["min_3foot_zmp_margin_p1"]["passed"]
    assert criteria["max_saturation_fraction"]["passed"]


@pytest.mark.slow
def test_go2_trots_on_its_feet_only():
    """go2_trot as bundled passes its criteria (≥ 0.3 m/s, ≥ 20 touchdowns, reference ZMP within
    1 cm of the diagonal, tilt ≤ 5°, saturation ≤ 2 %), and only the foot spheres touch the
    ground (not a calf or a thigh, which are on the foot's body or above it)."""
    result = run_scenario(load_scenario("go2_trot"))
    assert result.status is RunStatus.OK
    assert result.passed, result.summary["criteria"]
    model = result.model
    idx = Robot(model).index
    data = mujoco.MjData(model)
    for qpos in result.timeseries["qpos"][::10]:  # every 20 ms
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            if idx.floor_geom in (c.geom1, c.geom2) and c.dist < 0:
                other = c.geom2 if c.geom1 == idx.floor_geom else c.geom1
                assert other in idx.contact_geoms, model.geom(other).name


@pytest.mark.slow
def test_berkeley_humanoid_walks_with_its_criteria():
    """berkeley_walk as bundled: speed ≥ 0.2 m/s, ≥ 12 touchdowns, measured ZMP ≥ 5 mm inside on
    99 % of single-support ticks, tracking RMS ≤ 2 cm, saturation ≤ 2 % (its criteria)."""
    result = run_scenario(load_scenario("berkeley_walk"))
    assert result.status is RunStatus.OK
    assert result.passed, result.summary["criteria"]
    criteria = result.summary["criteria"]
    assert criteria["min_forward_speed"]["value"] >= 0.2
    assert criteria["min_ss_zmp_margin_p1"]["value"] >= 0.005
    assert criteria["max_ss_zmp_tracking_rms"]["value"] <= 0.02


# --- pushes -----------------------------------------------------------------------------------

PUSH_RATE = 1.0  # [N per kg] for 0.1 s: an impulse of 0.1 N·s per kg of robot mass
PUSH_DURATION = 0.1  # [s]
FIRST_PUSH = 1.5  # [s] after the first steps (the walks start at 0.5 s)
RECOVERY = 1.5  # [s] simulated after each push starts
PHASES = 4  # push instants spread over one gait cycle
# the walks shortened to the steps the runs reach (the gait ends after the run: the multibody
# correction pass costs its length)
PUSH_WALKS = {"go2_trot": 14, "berkeley_walk": 8, "t1_walk": 8}
# pushes a walk does not survive yet, (scenario, direction, phase index): the Berkeley
# Humanoid's 5 N·m ankle-roll motors hold its CoP in a 5.5 cm wide sole, so a lateral push moves
# its footstep by up to 0.17 m, and its trunk rolls over (its stance foot flat, no motor
# saturated) before the moved foot lands
FALLS = {("berkeley_walk", "lateral", k) for k in (0, 2, 3)}


def _push_case(name: str, direction: str, k: int):
    nominal = load_scenario(name)
    cycle = 2 * (nominal.gait.single_support + nominal.gait.double_support)  # two steps
    start = round(FIRST_PUSH + k * cycle / PHASES, 3)
    marks = ()
    if (name, direction, k) in FALLS:
        marks = pytest.mark.xfail(
            strict=True,
            reason="a known limit of the Berkeley Humanoid: its 5 N·m ankle-roll motors and "
            "5.5 cm sole cannot catch this lateral push; the trunk rolls over (docs/robots.md)",
        )
    return pytest.param(name, direction, start, id=f"{name}-{direction}-{start:g}s", marks=marks)


PUSHES = [_push_case(n, d, k) for n in PUSH_WALKS for d in ("forward", "lateral")
           for k in range(PHASES)]  # fmt: skip


@pytest.mark.parametrize(("name", "direction", "start"), PUSHES)
def test_published_walks_survive_a_push_at_any_phase(name, direction, start):
    """A push of 0.1 N·s per kg of the robot's mass (1 N per kg for 0.1 s) at the trunk,
    forward (+x) or lateral (+y; the gait cycle's other half meets it from the other side), at
    four instants over one gait cycle: the walk goes on without a fall for 1.5 s, the trunk
    tilts no more than the walk's own criterion allows and the torques stay in range."""
    nominal = load_scenario(name)
    mass = load_robot(nominal.robot).total_mass()  # [kg] the model's, whatever its file says
    f = PUSH_RATE * mass  # [N]
    fx, fy = (f, 0.0) if direction == "forward" else (0.0, f)
    push = (f'[{{body="trunk", force=[{fx!r}, {fy!r}, 0.0], start={start!r}, '
            f"duration={PUSH_DURATION!r}}}]")  # fmt: skip
    overrides = [f"gait.n_steps={PUSH_WALKS[name]}", f"duration={start + RECOVERY!r}",
                 f"disturbances={push}"]  # fmt: skip
    result = run_scenario(load_scenario(name, overrides=overrides))
    assert result.status is RunStatus.OK, result.summary.get("reason")
    (response,) = result.summary["pushes"]
    assert response["impulse"] == pytest.approx(0.1 * mass, rel=1e-12)  # [N·s] as asked
    # the robot was walking: a foot touched down after the push
    ts = result.timeseries
    phase = ts["foot_phase"]
    after = ts["t"][1:] > start
    assert (phase[1:] & ~phase[:-1])[after].any()
    assert response["max_tilt_deg"] <= nominal.criteria["max_tilt_deg"]
    model = result.model
    torque = ts["ctrl"] * model.actuator_gear[:, 0]
    low, high = (model.actuator_ctrlrange * model.actuator_gear[:, :1]).T
    assert np.all((torque >= low - 1e-9) & (torque <= high + 1e-9))  # float rounding only
