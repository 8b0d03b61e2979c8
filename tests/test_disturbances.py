"""The walking biped under disturbances and plant-only model error (issue 8).

Every run here reuses the planner compiled by the first walk of the session (numba), so each
one costs its simulated time at ~3x real time; the pushes share runs (several per walk) to keep
CI time low.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from zmpwalk.errors import ScenarioError
from zmpwalk.results import RunStatus
from zmpwalk.robot import load_robot
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario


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


def test_walks_with_a_heavier_torso_than_its_model():
    result = run_scenario(load_scenario("biped_heavy_trunk"))
    assert result.status is RunStatus.OK, result.summary.get("reason")
    # the plant carries the extra 2.4 kg (8 % of the 30 kg torso); the controller does not
    assert result.summary["robot_mass"] == pytest.approx(45.0 + 0.08 * 30.0)
    failed = {k: v for k, v in result.summary["criteria"].items() if not v["passed"]}
    assert not failed
    assert result.summary["metrics"]["min_forward_speed"] >= 0.3
