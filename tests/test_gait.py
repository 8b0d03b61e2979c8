"""The biped gait schedule: phases, footsteps and ZMP targets."""

import itertools
import math

import numpy as np
import pytest

from zmpwalk.errors import ScenarioError
from zmpwalk.gait import Side, SupportPhase, plan_biped_walk
from zmpwalk.geometry import signed_margin

WALK = dict(n_steps=6, step_length=0.3, step_width=0.2, single_support=0.6, double_support=0.1)


def test_phases_cover_time_without_gaps_and_alternate():
    g = plan_biped_walk(**WALK)
    for a, b in zip(g.phases, g.phases[1:], strict=False):
        assert a.end == pytest.approx(b.start)
    kinds = [p.kind for p in g.phases]
    singles = [k for k in kinds if k is not SupportPhase.DOUBLE]
    assert len(singles) == 7  # six steps and the closing step
    assert all(a is not b for a, b in itertools.pairwise(singles))  # L, R, L, ...
    assert kinds[0] is SupportPhase.DOUBLE and kinds[-1] is SupportPhase.DOUBLE
    assert g.duration == pytest.approx(0.6 + 7 * 0.7 + 0.5)


def test_footsteps_advance_by_the_step_length_and_end_side_by_side():
    g = plan_biped_walk(**WALK)
    steps = g.footsteps
    xs = [s.position[0] for s in steps]
    np.testing.assert_allclose(xs[:6], 0.3 * np.arange(1, 7))
    last = g.phases[-1]
    assert last.left.position[0] == pytest.approx(last.right.position[0])  # feet together
    assert last.left.position[1] - last.right.position[1] == pytest.approx(0.2)
    assert [s.side for s in steps[:2]] == [Side.RIGHT, Side.LEFT]


def test_turning_accumulates_heading_and_keeps_the_width():
    g = plan_biped_walk(**(WALK | {"turn_deg": 15.0}))
    steps = g.footsteps
    assert steps[5].yaw == pytest.approx(math.radians(90.0))
    for a, b in itertools.pairwise(steps):
        d = np.subtract(b.position, a.position)
        lateral = -math.sin(b.yaw) * d[0] + math.cos(b.yaw) * d[1]  # in b's heading frame
        assert abs(lateral) == pytest.approx(0.2)


def test_lateral_walk_moves_sideways():
    g = plan_biped_walk(
        **(WALK | {"step_length": 0.0, "lateral_step": 0.05, "first_swing": Side.LEFT})
    )
    end = g.phases[-1]
    mid_y = 0.5 * (end.left.position[1] + end.right.position[1])
    assert mid_y == pytest.approx(6 * 0.05)


def test_zmp_target_is_inside_the_planned_support_and_continuous():
    g = plan_biped_walk(**WALK)
    t = np.arange(0.0, g.duration, 0.002)
    zmp = g.zmp_target(t)
    margins = [
        signed_margin(z, g.support_polygon(tk, 0.22, 0.12)) for z, tk in zip(zmp, t, strict=True)
    ]
    assert min(margins) >= 0.06 - 1e-9  # at a sole centre or between soles: half the width
    # No jumps: at most the diagonal from sole to sole, crossed linearly over 0.1 s.
    assert (
        np.max(np.linalg.norm(np.diff(zmp, axis=0), axis=1))
        < math.hypot(0.3, 0.2) * 0.002 / 0.1 + 1e-9
    )


def test_swing_foot_lifts_and_lands_softly():
    g = plan_biped_walk(**WALK)
    p = g.phases[1]
    side, start = g.swing_foot(p.start)
    _, mid = g.swing_foot(0.5 * (p.start + p.end))
    assert side is Side.RIGHT and start[2] == pytest.approx(0.0)
    assert mid[2] == pytest.approx(0.05) and mid[0] == pytest.approx(0.15)
    assert g.swing_foot(0.1) is None  # double support


def test_bad_plans_are_refused():
    with pytest.raises(ScenarioError, match="step_width"):
        plan_biped_walk(**(WALK | {"step_width": 0.0}))
