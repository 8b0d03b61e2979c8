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
