"""The loop's warm-up (a copy of the controller compiles its kernels before the clock), runs
shorter than the contact debounce, and the set-up's objects frozen out of the garbage
collector during the loop only."""

from __future__ import annotations

import gc
import threading

import numpy as np
import pytest

import zmpwalk.simulation as simulation
from zmpwalk.results import RunStatus
from zmpwalk.scenario import load_scenario
from zmpwalk.tracking import PostureController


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


_NO_COMPILE_IN_LOOP = """
import json, sys
import numba.core.dispatcher as dispatcher
import zmpwalk.simulation as simulation
from zmpwalk.scenario import load_scenario

events, after_warm_up = [], [False]
compile_ = dispatcher.Dispatcher.compile
def compile(self, sig):  # numba's compilation or load from its cache of a new signature
    if after_warm_up[0]:
        events.append(self.py_func.__module__.rsplit(".", 1)[-1] + "." + self.py_func.__name__)
    return compile_(self, sig)
dispatcher.Dispatcher.compile = compile
warm_up = simulation._warm_up
def warmed(*args):
    warm_up(*args)
    after_warm_up[0] = True
simulation._warm_up = warmed
for name, overrides in json.loads(sys.argv[1]):
    after_warm_up[0] = False
    simulation.run_scenario(load_scenario(name, overrides))
    print(name, json.dumps(events))
    events.clear()
"""


def _kernels_met_in_the_loop(runs, env=None) -> list[str]:
    """Each run's line "name [kernels compiled or loaded after the warm-up]", from a fresh
    process (this one has every kernel loaded by the tests before)."""
    import json
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-c", _NO_COMPILE_IN_LOOP, json.dumps(runs)],
                          check=True, capture_output=True, text=True, timeout=2400,
                          env=env).stdout.splitlines()  # fmt: skip


def test_no_kernel_is_compiled_after_the_warm_up_on_empty_caches(tmp_path):
    # as a first run meets them: the generated kernels' cache and numba's empty, so every
    # kernel the loop meets first is compiled there (seconds of a first run's wall time). Past
    # the warm-up's span and the first lift-offs; the whole walks are the next test's
    import os

    env = dict(os.environ, ZMPWALK_CACHE_DIR=str(tmp_path / "zmpwalk"),
               NUMBA_CACHE_DIR=str(tmp_path / "numba"))  # fmt: skip
    # the trot alone: the robot whose warm-up once missed kernels on empty caches; the next
    # test runs both robots in a fresh process, where every kernel passes numba's compile()
    # at its first call as well (a load from the disk cache happens there too)
    runs = [("quadruped_trot", ["duration=1.5"])]
    assert _kernels_met_in_the_loop(runs, env) == ["quadruped_trot []"]
    assert any((tmp_path / "numba").rglob("*.nbi"))  # the caches it filled were the empty ones


def test_no_kernel_is_compiled_or_loaded_after_the_warm_up():
    # on the filled caches, the whole of both bundled walks, their swings restarted before and
    # at their lift-offs, their contacts, the recording's predictions: a kernel first met in
    # the loop costs 5-20 ms of a run's wall time there (a load from numba's cache)
    runs = [("biped_walk", []), ("quadruped_trot", [])]
    assert _kernels_met_in_the_loop(runs) == ["biped_walk []", "quadruped_trot []"]


def test_the_loop_gives_the_frozen_objects_back_to_the_garbage_collector(monkeypatch):
    # the loop runs with the set-up's objects frozen out of the collector (gc.freeze): they
    # are unfrozen when it ends, normally, on an interruption and on an error
    scenario = load_scenario("biped_stand", ["duration=0.05"])
    gc.unfreeze()
    simulation.run_scenario(scenario)
    assert gc.get_freeze_count() == 0
    stop = threading.Event()
    stop.set()  # interrupted at its first tick
    result = simulation.run_scenario(scenario, stop=stop)
    assert result.status is RunStatus.INTERRUPTED and gc.get_freeze_count() == 0
    original = PostureController.update
    frozen = []

    def failing_in_the_loop(self, state, t):  # (the warm-up's updates run before the freeze)
        if gc.get_freeze_count() == 0:
            return original(self, state, t)
        frozen.append(gc.get_freeze_count())
        raise RuntimeError("injected")

    monkeypatch.setattr(PostureController, "update", failing_in_the_loop)
    with pytest.raises(RuntimeError, match="injected"):
        simulation.run_scenario(scenario)
    assert frozen and frozen[0] > 10_000 and gc.get_freeze_count() == 0
