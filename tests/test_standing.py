"""Closed-loop standing and swaying: physical invariants of the measured ZMP, replay, falls."""

import mujoco
import numpy as np
import pytest

from zmpwalk.errors import ScenarioError
from zmpwalk.results import RunStatus
from zmpwalk.robot import Robot
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario
from zmpwalk.zmp import measure

SETTLE = 0.5  # [s] landing transient excluded, as in the metrics
SWAY = ['gait.kind="sway"', "gait.sway_amplitude=0.03", "gait.start_delay=0.5"]


@pytest.fixture(scope="module")
def biped_stand():
    return run_scenario(load_scenario("biped_stand"))


@pytest.fixture(scope="module")
def quadruped_stand():
    return run_scenario(load_scenario("quadruped_stand"))


@pytest.fixture(scope="module")
def biped_sway():
    return run_scenario(load_scenario("biped_stand", overrides=SWAY))


def _late(result):
    return result.timeseries["t"] >= SETTLE


@pytest.mark.parametrize("run", ["biped_stand", "quadruped_stand"])
def test_standing_physics_invariants(run, request):
    result = request.getfixturevalue(run)
    assert result.status is RunStatus.OK
    assert result.passed, result.summary["criteria"]
    ts = result.timeseries
    late = _late(result)
    robot = Robot(result.model)
    weight = robot.weight()
    fz = ts["contact_force_total"][late, 2]
    assert np.max(np.abs(fz - weight)) / weight < 0.01  # issue 4: Σf_z = m g within 1 %
    d = np.linalg.norm(ts["zmp_measured"][late] - ts["cog"][late, :2], axis=1)
    assert np.max(d) < 0.005  # issue 4: static CoP under the CoM within 5 mm
    e = np.linalg.norm(ts["zmp_wbd"][late] - ts["zmp_measured"][late], axis=1)
    assert np.nanmax(e) < 0.005  # issue 4: whole-body ZMP = CoP within 5 mm
    assert np.all(ts["foot_contact"][late])  # every foot carries > 2 % of the weight
    assert np.min(ts["zmp_margin"][late]) > 0.02  # the CoP is well inside the support
    assert ts["t"].shape == (2500,)  # 5 s at 2 ms: one row per control tick


def test_sway_moves_the_zmp_and_whole_body_zmp_agrees(biped_sway):
    result = biped_sway
    assert result.status is RunStatus.OK
    ts = result.timeseries
    late = _late(result)
    zmp_y = ts["zmp_measured"][late, 1]
    # LIPM: the ZMP swings A (1 + ω² z / g) ≈ 0.06 m; a static robot would stay near 0
    assert np.ptp(zmp_y) > 0.08
    e = np.linalg.norm(ts["zmp_wbd"][late] - ts["zmp_measured"][late], axis=1)
    assert np.nanmax(e) < 0.005  # issue 4: whole-body ZMP = CoP within 5 mm while moving
    track = np.linalg.norm(ts["zmp_measured"][late] - ts["zmp_ref"][late], axis=1)
    assert np.sqrt(np.mean(track**2)) < 0.015  # the measured ZMP follows the LIPM reference
    assert np.all(ts["foot_contact"][late])  # both feet stay loaded: a double-support sway


def _replay(result, tmp_path):
    """zmp_measured recomputed from the logged rows via mj_forward on the saved model.mjb."""
    path = tmp_path / "model.mjb"
    mujoco.mj_saveModel(result.model, str(path))
    model = mujoco.MjModel.from_binary_path(str(path))
    robot = Robot(model)
    data = mujoco.MjData(model)
    ts = result.timeseries
    out = np.full_like(ts["zmp_measured"], np.nan)
    for k in range(len(ts["t"])):
        data.qpos[:] = ts["qpos"][k]
        data.qvel[:] = ts["qvel"][k]
        data.ctrl[:] = ts["ctrl"][k]
        data.xfrc_applied[:] = ts["xfrc_applied"][k]
        mujoco.mj_forward(model, data)
        out[k] = measure(robot, data).zmp[:2]
    return out


@pytest.mark.parametrize("run", ["biped_stand", "biped_sway"])
def test_replay_reproduces_logged_zmp_at_the_same_instant(run, request, tmp_path):
    result = request.getfixturevalue(run)
    replay = _replay(result, tmp_path)
    logged = result.timeseries["zmp_measured"]
    assert np.array_equal(np.isnan(replay), np.isnan(logged))  # contact in the same rows
    err = np.linalg.norm(replay - logged, axis=1)
    err = err[np.isfinite(err)]
    assert np.median(err) < 1e-4  # issue 4: 0.1 mm median
    assert np.max(err) < 1e-3  # issue 4: 1 mm worst
    if run == "biped_sway":
        # the check sees a one-tick offset: the sway moves the ZMP ~0.1 mm per tick
        shifted = np.linalg.norm(replay[1:] - logged[:-1], axis=1)
        assert np.nanmedian(shifted) > 10 * max(np.median(err), 1e-9)


def test_push_makes_the_biped_fall():
    scenario = load_scenario(
        "biped_stand",
        overrides=[
            "duration=3.0",
            'disturbances=[{body="torso", force=[0, 900, 0], start=0.2, duration=0.3}]',
        ],
    )
    result = run_scenario(scenario)
    assert result.status is RunStatus.FELL
    assert not result.passed
    assert result.summary["status"] == "fell"
    assert len(result.timeseries["t"]) < 1500  # the run stopped at the fall


def test_unknown_disturbance_body_names_the_key():
    scenario = load_scenario(
        "biped_stand",
        overrides=['disturbances=[{body="nose", force=[0, 10, 0], start=0.1, duration=0.1}]'],
    )
    with pytest.raises(ScenarioError, match=r"disturbances\.0\.body.*'nose'"):
        run_scenario(scenario)


def test_unavailable_gait_and_infeasible_sway_are_scenario_errors():
    with pytest.raises(ScenarioError, match=r"gait\.kind"):
        run_scenario(load_scenario("biped_stand", overrides=['gait.kind="trot"']))
    too_wide = ['gait.kind="sway"', "gait.sway_amplitude=0.1"]
    with pytest.raises(ScenarioError, match=r"gait\.sway_amplitude"):
        run_scenario(load_scenario("biped_stand", overrides=too_wide))


def test_runs_are_deterministic_for_a_seed_and_progress_is_reported():
    calls = []
    short = ["duration=0.3"]
    a = run_scenario(
        load_scenario("quadruped_stand", overrides=short), progress=lambda *x: calls.append(x)
    )
    b = run_scenario(load_scenario("quadruped_stand", overrides=short))
    c = run_scenario(load_scenario("quadruped_stand", overrides=[*short, "seed=7"]))
    np.testing.assert_array_equal(a.timeseries["qpos"], b.timeseries["qpos"])
    assert not np.array_equal(a.timeseries["qpos"][0], c.timeseries["qpos"][0])
    times = np.array([t for t, _ in calls])
    assert np.all(np.diff(times[:-1]) >= 0.1 - 1e-9)  # at most every 0.1 s of simulated time
    assert calls[-1] == (pytest.approx(0.3), 0.3)


def test_timeseries_has_the_contract_keys_and_shapes(biped_stand):
    ts = biped_stand.timeseries
    model = biped_stand.model
    k = len(ts["t"])
    shapes = {
        "qpos": (k, model.nq),
        "qvel": (k, model.nv),
        "ctrl": (k, model.nu),
        "xfrc_applied": (k, model.nbody, 6),
        "zmp_ref": (k, 2),
        "zmp_measured": (k, 2),
        "zmp_margin": (k,),
        "cog_ref": (k, 3),
        "cog": (k, 3),
        "solver_time": (k,),
        "opt_error": (k,),
        "zmp_wbd": (k, 2),
        "contact_force_total": (k, 3),
        "foot_contact": (k, 2),
    }
    for key, shape in shapes.items():
        assert ts[key].shape == shape, key
    assert ts["support_polygon"].shape[0] == k and ts["support_polygon"].shape[2] == 2
    lows, highs = model.actuator_ctrlrange.T
    assert np.all(ts["ctrl"] >= lows) and np.all(ts["ctrl"] <= highs)  # after saturation


@pytest.mark.parametrize(
    ("name", "override"),
    [
        ("quadruped_stand", "robot_variation.mass_scale=1.3"),  # plant-only: controller unaware
        ("biped_stand", "terrain.slope=3.0"),  # the general (tilted-plane) ZMP form
    ],
)
def test_standing_holds_under_plant_error_and_on_a_slope(name, override):
    result = run_scenario(load_scenario(name, overrides=["duration=2.0", override]))
    assert result.status is RunStatus.OK
    values = result.summary["metrics"]
    assert values["max_weight_error"] < 0.01  # the plant's weight, not the nominal one
    assert values["max_zmp_com_distance"] < 0.005  # static: CoP on the plane below the CoM
    assert values["max_wbd_zmp_error"] < 0.005


def test_metrics_on_synthetic_arrays():
    from zmpwalk.metrics import debounce, run_metrics

    raw = np.array([0, 1, 1, 0, 1, 1, 1, 1, 0, 0, 0], dtype=bool)[:, None]
    # a change counts once it has held 3 samples: the 2-sample blip is ignored
    np.testing.assert_array_equal(debounce(raw, 3)[:, 0], [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 0])
    k = 11
    t = np.arange(k) * 0.1
    mass, g = 10.0, 9.81
    force = np.tile([0.0, 0.0, mass * g], (k, 1))
    force[8, 2] *= 1.02  # a 2 % weight error after settling
    force[1, 2] *= 1.5  # ... and a larger one during the settling, which is ignored
    cog = np.zeros((k, 3))
    zmp = np.zeros((k, 2))
    zmp[9] = [0.003, 0.004]  # 5 mm from the CoM projection
    ts = {
        "t": t,
        "contact_force_total": force,
        "cog": cog,
        "zmp_measured": zmp,
        "zmp_ref": np.zeros((k, 2)),
        "zmp_wbd": zmp + 0.001,
        "zmp_margin": np.full(k, 0.05),
        "trunk_tilt": np.zeros(k),
        "base_height": np.ones(k),
        "saturation": np.zeros(k),
        "foot_contact": raw,
        "solver_time": np.full(k, np.nan),
    }
    values = run_metrics(ts, mass=mass, gravity=g, settle_time=0.5)
    assert values["max_weight_error"] == pytest.approx(0.02)
    assert values["max_zmp_com_distance"] == pytest.approx(0.005)
    assert values["max_wbd_zmp_error"] == pytest.approx(np.sqrt(2) * 0.001)
    assert values["min_touchdowns"] == 2.0  # 0.1 s ticks exceed the 40 ms debounce: both count
    assert np.isnan(values["solver_time_median"])  # no solver: not measured, not zero
