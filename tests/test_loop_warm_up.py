"""The loop's warm-up (a copy of the controller compiles its kernels before the clock) and
runs shorter than the contact debounce."""

from __future__ import annotations

import numpy as np
import pytest

import zmpwalk.simulation as simulation
from zmpwalk.results import RunStatus
from zmpwalk.scenario import load_scenario


@pytest.mark.parametrize("name", ["biped_walk", "quadruped_trot"])
def test_the_warm_up_leaves_the_run_bit_for_bit_unchanged(name, monkeypatch):
    # 0.7 s: past the first lift-off, so the warm-up's copy ran the swing-leg RHC's code too
    scenario = load_scenario(name, overrides=["duration=0.7"])
    warm = simulation.run_scenario(scenario).timeseries
    monkeypatch.setattr(simulation, "_warm_up", lambda *args: None)
    cold = simulation.run_scenario(scenario).timeseries
    for key in ("qpos", "qvel", "ctrl", "zmp_measured", "zmp_ref"):
        np.testing.assert_array_equal(warm[key], cold[key], err_msg=key)


@pytest.mark.parametrize("name", ["quadruped_trot", "quadruped_crawl"])
def test_a_run_shorter_than_the_contact_debounce_is_reported(name):
    # two ticks, under the 40 ms contact debounce: the criteria are evaluated (and fail: no
    # touchdown yet), not a traceback from the metrics
    result = simulation.run_scenario(load_scenario(name, overrides=["duration=0.004"]))
    assert result.status is RunStatus.OK
    assert result.summary["criteria"] and not result.summary["passed"]
