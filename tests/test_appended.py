"""The appended formulation: one RHC of the CoG with the swing leg appended (no MuJoCo here
but the scenario checks)."""

import math

import numpy as np
import pytest

from zmpwalk.errors import ScenarioError
from zmpwalk.gait import plan_biped_walk
from zmpwalk.leg_planner import LegGeometry, ankle_path_spec, leg_angles
from zmpwalk.planner import AppendedPlanner, AppendedWeights, HeightProfile, ZmpTrack
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario

LEG = LegGeometry(lengths=(0.5, 0.5), masses=(2.0, 2.25), sole=(0.02, 0.06), knee=-1.0)
HIP_DROP = 0.1  # [m] the hip under the CoM


def _gait():
    return plan_biped_walk(n_steps=4, step_length=0.3, step_width=0.2, single_support=0.6,
                           double_support=0.1, start_delay=0.5)  # fmt: skip


def _planner(weights: AppendedWeights | None = None) -> AppendedPlanner:
    return AppendedPlanner(
        ZmpTrack(_gait()), height=HeightProfile(0.95, 0.95, 0.0), dt=0.002, leg=LEG,
        horizon=0.8, n_div=40, zeta=50.0, leg_weights=weights or AppendedWeights(),
    )  # fmt: skip


def phase_of_first_swing():
    return next(p for p in _gait().phases if p.swing_to is not None)


def _swing(planner: AppendedPlanner, t: float):
    """Set the first swing (its lift-off at t) with the leg where its path starts (the swing
    foot at its lift-off footstep, the CoM over the middle of the feet, at rest); return the
    phase, the CoM and the hip."""
    phase = phase_of_first_swing()
    path = ankle_path_spec(phase, 0.0, _gait().swing_height, LEG.sole)[None]
    a = phase.swing_from.position
    end = np.array([a[0] - LEG.sole[0], a[1], LEG.sole[1]])
    com = np.array([0.0, 0.0, 0.95])
    hip = np.array([end[0], end[1], com[2] - HIP_DROP])
    zero = np.zeros(3)
    planner.set_swing(phase.start, path, com=com, hip=hip, end=end, hip_vel=zero,
                      end_vel=zero)  # fmt: skip
    return phase, com, hip


def test_a_lift_off_starts_the_appended_problem_on_its_solution():
    planner = _planner()
    planner.update(0.598, np.array([0.0, 0.0, 0.95]), np.zeros(3))  # double support
    phase, com, _ = _swing(planner, 0.6)
    plan = planner.update(phase.start, com, np.zeros(3))
    # the carried-over CoG part, the path-following leg guess and the short Newton solve:
    # well under the loop's residuals (0.1-1), which the continuation then keeps
    assert planner.switch_residuals[-1] < 1e-3, planner.switch_residuals
    assert planner.ready and plan.opt_error < 1e-3
    # the leg state is the measured one: θ from the hip-to-ankle vector (knee forward)
    rel = np.array([0.0, -(com[2] - HIP_DROP - LEG.sole[1])])
    th1, th2, _, _ = leg_angles(rel, (0.0, 0.0), LEG.lengths, LEG.knee)
    assert planner.x[3:5] == pytest.approx((th1, th2), abs=1e-12)
    # ... and its slack the measured clearance's: d² = the ankle's height over the floor
    floor = LEG.sole[1] - AppendedWeights().margin
    assert planner.x[10] ** 2 == pytest.approx(LEG.sole[1] - floor, rel=1e-12)


def _follow(planner: AppendedPlanner, start: float, com, hip, ticks: int) -> None:
    """``ticks`` updates from ``start``, the measured CoM and leg moving as the plan's model
    says between them (Euler over the control period), the hip rigid on the CoM."""
    x = planner.x
    hip_offset = np.asarray(hip) - com
    com, com_vel = np.array(com, dtype=float), np.zeros(3)
    path = ankle_path_spec(phase_of_first_swing(), 0.0, _gait().swing_height, LEG.sole)[None]
    for k in range(ticks):
        planner.update(start + 0.002 * k, com, com_vel)
        # (f reads only the heading of the parameters: the defaults', along +x as here)
        xn = x + 0.002 * planner.ocp.dynamics(x, planner.u, planner.ocp.default_params)
        com, com_vel = xn[0:3].copy(), xn[5:8].copy()
        th1, th2, w1, w2 = xn[3], xn[4], xn[8], xn[9]
        (l1, l2), t12 = LEG.lengths, th1 + th2
        rel = np.array([l1 * math.cos(th1) + l2 * math.cos(t12), 0.0,
                        l1 * math.sin(th1) + l2 * math.sin(t12)])  # fmt: skip
        rel_v = np.array([-l1 * math.sin(th1) * w1 - l2 * math.sin(t12) * (w1 + w2), 0.0,
                          l1 * math.cos(th1) * w1 + l2 * math.cos(t12) * (w1 + w2)])  # fmt: skip
        hip = com + hip_offset
        planner.set_swing(start, path, com=com, hip=hip, end=hip + rel,
                          hip_vel=com_vel, end_vel=com_vel + rel_v)  # fmt: skip


def test_the_swing_task_follows_the_appended_plan_and_its_leg_weights():
    """The whole-body layer's swing target is the appended RHC's (J Θ̈ + J̇ Θ̇ of its leg
    state and first input): other leg weights, other targets."""
    targets = []
    for weights in (AppendedWeights(), AppendedWeights(end=1000.0, end_vel=300.0)):
        planner = _planner(weights)
        phase, com, hip = _swing(planner, 0.6)
        _follow(planner, phase.start, com, hip, 25)  # 50 ms into the swing
        assert planner.ready and planner.swing_residuals[-1] < 1.0  # the loop's level
        nv = 6
        rng = np.random.default_rng(0)
        jac, jac_dot, hip_jac, hip_jac_dot = (rng.normal(size=(3, nv)) for _ in range(4))
        path = (np.zeros(3), np.zeros(3), np.zeros(3))
        _, _, acc = planner.swing_task(jac, jac_dot, hip_jac, hip_jac_dot, np.zeros(nv),
                                       np.zeros(3), path)  # fmt: skip
        assert acc == pytest.approx(planner.end_acceleration(), abs=1e-12)
        targets.append(acc)
    # other weights, another plan: the targets differ by far more than the residual moves them
    assert np.linalg.norm(targets[0] - targets[1]) > 0.05 * np.linalg.norm(targets[0])


def test_a_touchdown_hands_the_cog_part_back_to_the_point_mass():
    planner = _planner()
    phase, com, _ = _swing(planner, 0.6)
    for k in range(5):
        planner.update(phase.start + 0.002 * k, com, np.zeros(3))
    planner.set_swing(None)
    plan = planner.update(phase.start + 0.01, com, np.zeros(3))
    assert not planner.ready  # no leg in double support
    assert len(planner.switch_residuals) == 2
    assert planner.switch_residuals[-1] < 1e-3  # the point mass's Newton solve after it
    assert math.isfinite(plan.opt_error) and plan.opt_error < 1.0


def test_planner_formulation_is_validated_with_its_key():
    with pytest.raises(ScenarioError, match=r"planner\.formulation"):
        load_scenario("biped_walk", overrides=['planner.formulation="coupled"'])


@pytest.mark.parametrize(
    ("scenario", "overrides"),
    [
        ("quadruped_trot", []),
        ("biped_walk", ['planner.kind="preview"']),
        ("biped_walk", ["terrain.slope=5.0"]),
    ],
)
def test_appended_refuses_what_it_does_not_plan_with_its_key(scenario, overrides):
    s = load_scenario(scenario, overrides=['planner.formulation="appended"', *overrides,
                                           "duration=0.01"])  # fmt: skip
    with pytest.raises(ScenarioError, match=r"planner\.formulation"):
        run_scenario(s)


def test_biped_walk_appended_in_closed_loop_through_its_first_swing():
    """The first two swings (lift-offs at 0.6 and 1.3 s, a touchdown between): the appended
    RHC plans every single-support tick, each switch's solve converges, the residual stays
    at the loop's level and the planned sole above the clearance's floor."""
    s = load_scenario("biped_walk", overrides=['planner.formulation="appended"',
                                               "duration=1.5"])  # fmt: skip
    result = run_scenario(s)
    summary = result.summary
    assert result.status.value == "ok"
    assert summary["formulation"] == "appended"
    rhc = summary["appended_rhc"]
    assert rhc["switches"] == 3  # lift-off, touchdown, lift-off
    assert rhc["switch_residual_max"] < 1e-3  # converged, not merely improved
    assert rhc["fallbacks"] == 0 and rhc["swing_ticks"] == 400  # 0.6-1.2 s and 1.3-1.5 s
    # bundled walks: single-support median 0.2, p99 under 2 (the point mass's touchdown
    # transients, up to ~20, are the decoupled formulation's too)
    assert rhc["swing_opt_error_median"] < 0.5 and rhc["swing_opt_error_p99"] < 10.0
    # the clearance holds the ankle above the floor: the sole at most the margin below ground
    assert rhc["min_planned_sole_height"] > -AppendedWeights().margin
