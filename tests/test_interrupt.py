"""Ctrl-C (a real SIGINT) at different moments of `zmpwalk run` ends it the same way every time.

In the control loop: exit 1 and a complete run directory (status interrupted, the ticks done, a
recording that verifies). Before it (importing, loading, compiling, warming up): exit 130 and no
run file at all. Never a traceback. Each run's stderr is a pseudo-terminal, so the CLI shows
its set-up line and its progress line there: those say which phase the run is in.
"""

from __future__ import annotations

import json
import os
import pty
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from zmpwalk.rundir import RUN_FILES

# a walk long enough that the loop is still running when the signal comes (it ends there)
DURATION = 60.0
PROGRESS = f"/{DURATION:.2f} s".encode()  # in the progress line, once the loop has started
SETTING_UP = (b"setting up", b"compiling the model kernels")  # printed before the set-up


class Run:
    """`zmpwalk run biped_walk` with stderr on a pseudo-terminal, read as it comes."""

    def __init__(self, out: Path, *extra: str):
        self.master, slave = pty.openpty()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "zmpwalk", "run", "biped_walk", "--set",
             f"duration={DURATION}", "--out", str(out), *extra],
            stdout=subprocess.PIPE, stderr=slave, text=True,
        )  # fmt: skip
        os.close(slave)
        self.err = b""

    def _read(self, timeout: float) -> None:
        if select.select([self.master], [], [], timeout)[0]:
            try:
                self.err += os.read(self.master, 4096)
            except OSError:  # the other end closed (Linux raises EIO)
                pass

    def wait_for(self, *markers: bytes, timeout: float = 300) -> None:
        """Until stderr shows one of ``markers`` (set-up and compiling come first)."""
        end = time.monotonic() + timeout
        while not any(m in self.err for m in markers):
            assert time.monotonic() < end and self.proc.poll() is None, self.text()
            self._read(0.05)

    def interrupt(self, *delays: float) -> None:
        """A SIGINT after each delay [s] in turn."""
        for delay in delays:
            time.sleep(delay)
            self.proc.send_signal(signal.SIGINT)

    def finish(self) -> tuple[int, str]:
        stdout, _ = self.proc.communicate(timeout=120)
        for _ in range(100):  # what is left on the terminal
            before = len(self.err)
            self._read(0.05)
            if len(self.err) == before:
                break
        os.close(self.master)
        return self.proc.returncode, stdout

    def text(self) -> str:
        return self.err.decode(errors="replace")


def rrd_verify(path: Path) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).parent / "rerun"
    return subprocess.run([str(exe), "rrd", "verify", str(path)], capture_output=True,
                          text=True, timeout=120, check=False)  # fmt: skip


def assert_no_traceback(err: str) -> None:
    assert "Traceback" not in err and "SystemError" not in err, err


@pytest.mark.parametrize(
    "delays",
    [
        pytest.param((0.0,), id="at-first-progress"),
        pytest.param((0.7,), id="mid-loop"),
        pytest.param((0.3, 0.05), id="twice"),  # the second while the first is honoured
    ],
)
def test_interrupt_in_the_loop_writes_an_interrupted_run(tmp_path, delays):
    out = tmp_path / "run"
    run = Run(out)
    run.wait_for(PROGRESS)
    run.interrupt(*delays)
    code, stdout = run.finish()
    err = run.text()
    assert code == 1, (code, stdout, err)
    assert_no_traceback(err)
    assert "interrupted at t = " in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["passed"] is False
    with np.load(out / "timeseries.npz") as ts:
        n = len(ts["t"])
        assert n == summary["stopped_at_tick"] + 1 == summary["ticks"]
        assert 0 < n < DURATION / 0.002  # stopped before the end
        assert ts["qpos"].shape[0] == n and np.all(np.diff(ts["t"]) > 0)
        assert summary["stopped_at_time"] == pytest.approx(ts["t"][-1])
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["summary.json", "timeseries.npz", "recording.rrd", "model.mjb",
                            "scenario.toml", "robot.json", "summary.png"])  # fmt: skip
    # (no staged recording left)
    verify = rrd_verify(out / "recording.rrd")
    assert verify.returncode == 0, verify.stdout + verify.stderr


@pytest.mark.parametrize("delay", [0.0, 2.5, 6.0], ids=["at-set-up-line", "importing", "late"])
def test_interrupt_during_set_up_writes_nothing(tmp_path, delay):
    out = tmp_path / "run"
    run = Run(out)
    run.wait_for(*SETTING_UP)
    run.interrupt(delay)
    code, stdout = run.finish()
    err = run.text()
    if PROGRESS in run.err:  # set-up was done by the time the signal came: a loop interrupt
        assert code == 1, (code, stdout, err)
        assert_no_traceback(err)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "interrupted"
        return
    assert code == 130, (code, stdout, err)
    assert_no_traceback(err)
    assert "interrupted before the run's loop started" in err
    assert not out.exists()  # the run created it: it is removed again


def test_interrupt_during_set_up_keeps_a_previous_run(tmp_path):
    """A reused directory: an earlier run's files and the user's stay as they were."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text('{"old": true}\n')
    (out / "notes.txt").write_text("mine\n")
    run = Run(out)
    run.wait_for(*SETTING_UP)
    run.interrupt(0.0)
    code, _ = run.finish()
    assert code == 130, run.text()
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.json"]
    assert (out / "summary.json").read_text() == '{"old": true}\n'
    assert set(RUN_FILES) >= {"summary.json", "recording.rrd"}
