"""Closed-loop runs that several test modules check: each bundled scenario here runs once per
session (a full biped_walk is ~15 s of loop on CI), as shipped."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def biped_walk_run():
    """The bundled biped_walk, run once: its acceptance criteria (tests/test_walking.py) and its
    swing-leg RHC's planned ticks (tests/test_swing_leg_rhc.py) are read from this run."""
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    return run_scenario(load_scenario("biped_walk"))
