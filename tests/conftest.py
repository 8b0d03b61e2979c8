"""Expensive runs shared or moved off pytest's process: the bundled biped_walk runs once per
session for two modules; reproduction cases (BackgroundCases) and closed-loop runs
(BACKGROUND_RUNS) are computed in another process while this one runs other tests (CI has two
cores, pytest keeps one busy). Every run is the scenario or case as the tests name it; the tests
read its run directory, as they would read `zmpwalk run`'s."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def biped_walk_run():
    """The bundled biped_walk, run once: its acceptance criteria (tests/test_walking.py) and its
    swing-leg RHC's planned ticks (tests/test_swing_leg_rhc.py) are read from this run."""
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    return run_scenario(load_scenario("biped_walk"))


class BackgroundCases:
    """Reproduction cases run by ``run_case``, in order, in one other Python process, while this
    one computes something else: CI has two cores and pytest keeps only one busy. The cases
    share that process's compiled solvers, as they would here; each writes its run directory,
    which the tests then read as they read an in-process case's."""

    def __init__(self, outs: dict, log_dir):
        import subprocess
        import sys

        script = (
            "import sys\n"
            "from zmpwalk.reproductions import run_case\n"
            "for name, out in zip(sys.argv[1::2], sys.argv[2::2]):\n"
            "    run_case(name, out)\n"
        )
        args = [str(a) for pair in outs.items() for a in pair]
        self._log = open(log_dir / "background.log", "w+")  # closed by wait() or stop()
        self._proc = subprocess.Popen([sys.executable, "-c", script, *args],
                                      stdout=self._log, stderr=subprocess.STDOUT)  # fmt: skip
        self.names = tuple(outs)

    def wait(self, timeout: float = 1800) -> None:
        """Block until every case has been written; fail with the process's output if not."""
        if self._log.closed:
            return
        code = self._proc.wait(timeout=timeout)
        self._log.seek(0)
        output = self._log.read()
        self._log.close()
        assert code == 0, f"the background reproductions {self.names} failed:\n{output[-4000:]}"

    def stop(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        if not self._log.closed:
            self._log.close()


@pytest.fixture(scope="session")
def background_cases():
    """:class:`BackgroundCases`, for a module's fixture to start and to stop at its teardown."""
    return BackgroundCases


# Closed-loop runs whose checks read only the result (status, summary, time series): one other
# process computes them, in this order, from the session's start while pytest runs the rest,
# and writes each run directory (zmpwalk.rundir, as `zmpwalk run` does); the tests read it back.
# (the test modules that check it, bundled scenario, overrides)
BACKGROUND_RUNS = [
    ("test_quadruped.py test_swing_leg_rhc.py", "quadruped_trot", ()),
    ("test_quadruped.py", "quadruped_trot_in_place", ()),
    ("test_quadruped.py", "quadruped_turn", ()),
    ("test_quadruped.py", "quadruped_push", ()),
    ("test_quadruped.py", "quadruped_crawl", ()),
    ("test_quadruped.py", "quadruped_trot", ("gait.step_length=0.07", "gait.n_steps=14",
                                             "duration=5.5", "seed=7")),
    ("test_quadruped.py", "quadruped_trot", ("gait.step_length=0.14", "gait.n_steps=14",
                                             "duration=5.5", "seed=3",
                                             "gait.double_support=0.04")),
    ("test_quadruped.py", "quadruped_crawl", ("gait.step_length=0.07", "gait.n_steps=8",
                                              "duration=7.5", "seed=5")),
    ("test_terrain.py", "biped_slope", ("terrain.slope=4.0",)),
    ("test_terrain.py", "biped_slope", ("terrain.slope=-4.0",)),
    ("test_terrain.py", "biped_step", ()),
    ("test_walking.py", "biped_step_in_place", ()),
    ("test_walking.py", "biped_turn", ()),
    ("test_walking.py", "biped_lateral", ()),
    ("test_walking.py", "biped_sway", ()),
    ("test_walking.py", "biped_push", ()),
    ("test_walking.py", "biped_walk", ("gait.step_length=0.2", "seed=1")),
    ("test_walking.py", "biped_walk", ("gait.step_length=0.25", "seed=2")),
]  # fmt: skip

_RUNNER = """\
import json, sys
from pathlib import Path
from zmpwalk.rundir import write_run_dir
from zmpwalk.scenario import load_scenario
from zmpwalk.simulation import run_scenario
for name, overrides, out in json.loads(sys.argv[1]):
    scenario = load_scenario(name, overrides)
    write_run_dir(out, run_scenario(scenario), scenario)
    (Path(out) / "done").touch()  # every file of the run directory is written
"""


def _read_run(out):
    """The RunResult of the run directory ``out``, read back as a user's script would."""
    import json

    import mujoco
    import numpy as np

    from zmpwalk.results import RunResult, RunStatus

    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "timeseries.npz") as npz:
        timeseries = {k: npz[k] for k in npz.files}
    model = mujoco.MjModel.from_binary_path(str(out / "model.mjb"))
    return RunResult(RunStatus(summary["status"]), summary, timeseries, model)


class InProcessRuns:
    """BACKGROUND_RUNS computed in this process when a test first asks for one: in a
    pytest-xdist worker (``-n 2``), where the workers keep both cores busy and each collects
    every test (a background process per worker would compute every run twice)."""

    def __init__(self, keys, base):
        self.outs = {key: base / f"run{i:02d}" for i, key in enumerate(keys)}  # (name, overrides)
        self._results = {}

    def __call__(self, name: str, overrides=(), timeout: float = 1800):
        from zmpwalk.rundir import write_run_dir
        from zmpwalk.scenario import load_scenario
        from zmpwalk.simulation import run_scenario

        key = (name, tuple(overrides))
        assert key in self.outs, f"{key!r} is not in BACKGROUND_RUNS for this module"
        if key not in self._results:
            scenario = load_scenario(name, list(overrides))
            write_run_dir(self.outs[key], run_scenario(scenario), scenario)
            self._results[key] = _read_run(self.outs[key])
        return self._results[key]

    def stop(self) -> None:
        pass


class BackgroundRuns:
    """The process computing BACKGROUND_RUNS (those the collected tests need)."""

    def __init__(self, keys, base):
        import json
        import subprocess
        import sys

        self.outs = {key: base / f"run{i:02d}" for i, key in enumerate(keys)}  # (name, overrides)
        jobs = [(name, list(overrides), str(out)) for (name, overrides), out in self.outs.items()]
        self._log = open(base / "background.log", "w+")  # closed by stop()
        self._proc = subprocess.Popen([sys.executable, "-c", _RUNNER, json.dumps(jobs)],
                                      stdout=self._log, stderr=subprocess.STDOUT)  # fmt: skip
        self._results = {}

    def __call__(self, name: str, overrides=(), timeout: float = 1800):
        """The run's RunResult, read from its run directory once the process has written it."""
        import time

        key = (name, tuple(overrides))
        if key in self._results:
            return self._results[key]
        assert key in self.outs, f"{key!r} is not in BACKGROUND_RUNS for this module"
        out = self.outs[key]
        end = time.monotonic() + timeout
        while not (out / "done").exists():
            if self._proc.poll() is not None and not (out / "done").exists():
                self._log.seek(0)
                raise AssertionError(f"the background runs stopped before {key!r}:\n"
                                     f"{self._log.read()[-4000:]}")  # fmt: skip
            assert time.monotonic() < end, f"{key!r} not computed in {timeout} s"
            time.sleep(0.2)
        self._results[key] = _read_run(out)
        return self._results[key]

    def stop(self) -> None:
        if self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        self._log.close()


@pytest.fixture(scope="session", autouse=True)
def _background_runs(request, tmp_path_factory):
    """Started with the session, for the modules collected: see BACKGROUND_RUNS."""
    import os
    from pathlib import Path

    modules = {Path(str(item.fspath)).name for item in request.session.items}
    keys = [(name, tuple(o)) for checked_by, name, o in BACKGROUND_RUNS
            if modules.intersection(checked_by.split())]  # fmt: skip
    kind = InProcessRuns if os.environ.get("PYTEST_XDIST_WORKER") else BackgroundRuns
    runs = kind(keys, tmp_path_factory.mktemp("background")) if keys else None
    yield runs
    if runs is not None:
        runs.stop()


@pytest.fixture(scope="session")
def background_run(_background_runs):
    """``background_run(name, overrides=())``: the RunResult of that run in BACKGROUND_RUNS."""
    return _background_runs
