"""The command line: exit codes, one-line errors without tracebacks, thin layer over the API."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import types
from pathlib import Path

import pytest

from zmpwalk import cli
from zmpwalk.errors import ModelError
from zmpwalk.results import RunResult, RunStatus, make_summary

REPO = Path(__file__).resolve().parents[1]
GOOD = 'robot = "biped"\nduration = 1.0\n[criteria]\nmin_zmp_margin = 0.005\n'


def zmpwalk(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zmpwalk", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
        check=False,
    )


def assert_one_line_error(proc: subprocess.CompletedProcess[str], code: int = 2) -> str:
    assert proc.returncode == code, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("zmpwalk: error: ")
    return lines[0]


@pytest.fixture
def good_file(tmp_path: Path) -> Path:
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    return path


@pytest.fixture
def bad_file(tmp_path: Path) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(GOOD + "[gait]\nstep_lenght = 0.2\n")
    return path


# --- subprocess: exit codes and one-line errors ---------------------------------------------


def test_unknown_subcommand():
    line = assert_one_line_error(zmpwalk("fly"))
    assert "invalid choice: 'fly'" in line


def test_unknown_option(good_file):
    line = assert_one_line_error(zmpwalk("check", str(good_file), "--frobnicate"))
    assert "--frobnicate" in line


def test_missing_argument():
    assert "required" in assert_one_line_error(zmpwalk("run"))


def test_help_exits_zero():
    proc = zmpwalk("--help")
    assert proc.returncode == 0 and "reproduce" in proc.stdout


def test_check_good_and_bad_files(good_file, bad_file):
    proc = zmpwalk("check", str(good_file))
    assert proc.returncode == 0 and proc.stdout == f"ok {good_file}\n"
    proc = zmpwalk("check", str(good_file), str(bad_file))
    assert proc.returncode == 2
    assert proc.stdout == f"ok {good_file}\n"
    line = assert_one_line_error(proc)
    assert str(bad_file) in line and "gait.step_lenght" in line


def test_check_missing_and_non_toml_file(tmp_path):
    not_toml = tmp_path / "x.toml"
    not_toml.write_text("robot: biped\n")
    proc = zmpwalk("check", str(tmp_path / "absent.toml"), str(not_toml))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.splitlines()) == 2


def test_run_with_bad_scenario_is_bad_input(bad_file, tmp_path):
    line = assert_one_line_error(zmpwalk("run", str(bad_file), "--out", str(tmp_path / "o")))
    assert "unknown key 'step_lenght'" in line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("gait.step_length", "without '='"),
        ("disturbances.0.force=[0,80,0]", "index '0' out of range"),
        ("gait.step_length=true", "expected a number"),
    ],
)
def test_run_with_bad_override_is_bad_input(good_file, tmp_path, override, fragment):
    proc = zmpwalk("run", str(good_file), "--set", override, "--out", str(tmp_path / "o"))
    assert fragment in assert_one_line_error(proc)


def test_unknown_reproduce_case():
    proc = zmpwalk("reproduce", "no-such-case")
    line = assert_one_line_error(proc)
    try:
        import zmpwalk.reproductions as reproductions
    except ModuleNotFoundError:
        assert "not available" in line
    else:
        assert "unknown case 'no-such-case': allowed cases are" in line
        assert all(case in line for case in reproductions.CASES)


def test_list_runs():
    proc = zmpwalk("list")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("scenarios:")


def test_every_repo_scenario_passes_check():
    files = sorted((REPO / "scenarios").glob("*.toml"))
    assert files, "the bundled scenarios are missing"
    proc = zmpwalk("check", *map(str, files))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [f"ok {f}" for f in files]


# --- in process: run and reproduce over fake back ends --------------------------------------


class FakeSimulation(types.ModuleType):
    """Stands in for zmpwalk.simulation: records its call, returns a canned result."""

    def __init__(
        self,
        margin: float = 0.01,
        error: BaseException | None = None,
        status: RunStatus = RunStatus.OK,
        extra: dict | None = None,
        metrics: dict | None = None,
    ):
        super().__init__("zmpwalk.simulation")
        self.margin = margin
        self.error = error
        self.status = status
        self.extra = extra or {}
        self.metrics = metrics or {}
        self.calls: list = []

    def run_scenario(self, scenario, *, recorder, progress=None, stop=None):
        self.calls.append((scenario, recorder, progress))
        if self.error is not None:
            raise self.error
        progress(0.0, scenario.duration)  # as the loop does after its first tick
        recorder.series("metrics/zmp_margin", [0.0, 0.002], [self.margin, self.margin])
        metrics = {
            "min_zmp_margin": self.margin,
            "distance": 0.0,
            "realtime_factor": 3.2,
            "solver_time_median": 1e-4,
            "solver_time_p99": 3e-4,
            **self.metrics,
        }
        summary = make_summary(self.status, scenario, metrics, self.extra)
        return RunResult(self.status, summary, {"t": [0.0, 0.002]}, None)


def test_run_passes_writes_run_dir_and_prints_summary(good_file, tmp_path, monkeypatch, capsys):
    fake = FakeSimulation(margin=0.01)
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    out = tmp_path / "run"
    code = cli.main(["run", str(good_file), "--out", str(out), "--set", "gait.kind=sway"])
    assert code == 0
    ((scenario, recorder, progress),) = fake.calls
    assert scenario.gait.kind == "sway"  # the override reached the API
    assert progress.started and progress.bar is None  # stderr is not a TTY: nothing drawn
    assert type(recorder).__name__ == "RerunRecorder"
    names = sorted(p.name for p in out.iterdir())
    assert names == ["recording.rrd", "scenario.toml", "summary.json", "timeseries.npz"]
    assert json.loads((out / "summary.json").read_text())["passed"] is True
    text = capsys.readouterr().out
    assert "PASSED" in text and "min_zmp_margin" in text and "PASS" in text
    assert "realtime factor" in text and "solver time" in text and str(out) in text


def test_run_fails_criterion_exit_1_and_no_record(good_file, tmp_path, monkeypatch, capsys):
    fake = FakeSimulation(margin=0.001)
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    out = tmp_path / "run"
    assert cli.main(["run", str(good_file), "--out", str(out), "--no-record"]) == 1
    assert type(fake.calls[0][1]).__name__ == "NullRecorder"
    assert not (out / "recording.rrd").exists()
    assert "FAIL" in capsys.readouterr().out


def test_run_respects_record_disabled_in_scenario(good_file, tmp_path, monkeypatch):
    fake = FakeSimulation()
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    out = tmp_path / "run"
    assert (
        cli.main(["run", str(good_file), "--out", str(out), "--set", "record.enabled=false"]) == 0
    )
    assert not (out / "recording.rrd").exists()


def test_run_default_out_dir_is_runs_name(good_file, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", FakeSimulation())
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(good_file), "--no-record"]) == 0
    assert (tmp_path / "runs" / "good" / "summary.json").is_file()


def test_errors_from_the_api_are_one_line(good_file, tmp_path, monkeypatch, capsys):
    fake = FakeSimulation(error=ModelError("good.toml: disturbances.0.body: no body 'torsoo'"))
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    assert cli.main(["run", str(good_file), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == "zmpwalk: error: good.toml: disturbances.0.body: no body 'torsoo'\n"


def test_keyboard_interrupt_exits_130(good_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(
        sys.modules, "zmpwalk.simulation", FakeSimulation(error=KeyboardInterrupt())
    )
    assert cli.main(["run", str(good_file), "--out", str(tmp_path / "o")]) == 130
    assert capsys.readouterr().err == "zmpwalk: interrupted\n"


def fake_reproductions(passed: bool, calls: list) -> types.ModuleType:
    module = types.ModuleType("zmpwalk.reproductions")
    module.CASES = {"vdp": "2-state example of seed §2.1", "three-link": "Table 2 arm"}

    def run_case(name, out_dir, record=True):
        calls.append((name, Path(out_dir), record))
        return {"passed": passed, "headline": f"{name}: transversality error 1e-6", "n": 3}

    module.run_case = run_case
    return module


def test_reproduce_known_case(tmp_path, monkeypatch, capsys):
    calls: list = []
    monkeypatch.setitem(sys.modules, "zmpwalk.reproductions", fake_reproductions(True, calls))
    assert cli.main(["reproduce", "vdp", "--out", str(tmp_path), "--no-record"]) == 0
    assert calls == [("vdp", tmp_path, False)]
    assert "transversality error 1e-6" in capsys.readouterr().out
    monkeypatch.setitem(sys.modules, "zmpwalk.reproductions", fake_reproductions(False, calls))
    monkeypatch.chdir(tmp_path)
    assert cli.main(["reproduce", "three-link"]) == 1
    assert calls[-1] == ("three-link", Path("runs") / "three-link", True)


def test_reproduce_unknown_case_lists_allowed(monkeypatch, capsys):
    calls: list = []
    monkeypatch.setitem(sys.modules, "zmpwalk.reproductions", fake_reproductions(True, calls))
    assert cli.main(["reproduce", "vdpp"]) == 2
    assert calls == []  # validated before running
    err = capsys.readouterr().err
    assert err == "zmpwalk: error: unknown case 'vdpp': allowed cases are vdp, three-link\n"


def test_list_shows_scenarios_and_cases(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "zmpwalk.reproductions", fake_reproductions(True, []))
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    assert "scenarios:" in out
    assert "reproduction cases:" in out and "three-link  Table 2 arm" in out


def test_progress_line_is_rate_limited_and_shows_time_left():
    import io

    stream = io.StringIO()
    starts = []
    progress = cli._Progress("demo", stream, lambda: starts.append(1))
    for k in range(1000):  # a fast loop: far more calls than redraws
        progress(k * 0.001, 1.0)
    progress(1.0, 1.0)  # the final state is always drawn
    progress.finish()
    text = stream.getvalue()
    assert starts == [1]  # the loop's start is signalled once
    assert 2 <= text.count("\r") <= 12  # 10 redraws a second at most, plus first and last
    assert "1.00/1.00 s" in text and "x realtime" in text and "<00:00]" in text
    assert text.endswith("\n")


def test_progress_without_a_stream_draws_nothing():
    starts = []
    progress = cli._Progress("demo", None, lambda: starts.append(1))
    progress(0.0, 1.0)
    progress(0.5, 1.0)
    progress.finish()
    assert starts == [1] and progress.bar is None


def test_view_names_a_missing_recording(tmp_path):
    line = assert_one_line_error(zmpwalk("view", str(tmp_path)))
    assert "recording.rrd" in line and str(tmp_path) in line


def test_view_without_a_display_says_how(tmp_path):
    import os

    path = tmp_path / "recording.rrd"
    from zmpwalk.recording import RerunRecorder

    with RerunRecorder(path) as rec:
        rec.text("notes", "hello")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run(
        [sys.executable, "-m", "zmpwalk", "view", str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=60, check=False,
    )  # fmt: skip
    assert proc.returncode == 1
    assert "no display available" in proc.stderr and "--serve-web" in proc.stderr


def test_sigterm_mid_run_keeps_what_was_computed(tmp_path):
    """SIGTERM once the loop is running (its progress bar, on a pseudo-terminal, has been
    drawn): the run stops there and still writes its run directory and a valid recording. The
    signal comes early in the loop, so the recording `rerun rrd verify` reads stays small."""
    import json
    import os
    import pty
    import select
    import signal
    import time

    import numpy as np

    out = tmp_path / "run"
    master, slave = pty.openpty()  # stderr a TTY: the CLI draws its progress bar there
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "zmpwalk", "run", "biped_stand", "--set", "duration=600",
             "--out", str(out)],
            stdout=subprocess.PIPE, stderr=slave, text=True,
        )  # fmt: skip
        os.close(slave)
        err = b""
        end = time.monotonic() + 300  # import and model set-up first
        while b"/600.00 s" not in err:  # the first redraw: t ≥ 0.1 s of the loop simulated
            assert time.monotonic() < end and proc.poll() is None, err
            if select.select([master], [], [], 0.5)[0]:
                err += os.read(master, 4096)
        time.sleep(0.5)  # well inside the loop (600 s simulated would take minutes)
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
        while select.select([master], [], [], 0.1)[0]:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the other end closed (Linux raises EIO)
                break
            if not chunk:
                break
            err += chunk
    finally:
        os.close(master)
    assert proc.returncode not in (0, None), err
    assert (out / "summary.json").is_file(), (proc.returncode, err.decode(errors="replace"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted", summary
    ts = np.load(out / "timeseries.npz")
    assert 0 < len(ts["t"]) < 600 / 0.002
    assert np.all(np.diff(ts["t"]) > 0)
    from test_recording import rrd

    assert rrd("verify", str(out / "recording.rrd")).returncode == 0


# --- --out, reused run directories, --criteria off, --version, studies by name ---------------


@pytest.mark.parametrize("command", ["run", "reproduce", "sweep"])
def test_out_naming_a_file_fails_before_anything_runs(tmp_path, good_file, command):
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    target = {"run": str(good_file), "reproduce": "vdp", "sweep": "sole_sweep"}[command]
    for out, fragment in ((afile, "an existing file"), (afile / "sub", "cannot create")):
        proc = zmpwalk(command, target, "--out", str(out))
        line = assert_one_line_error(proc)
        assert f"--out {out}: {fragment}" in line
    assert afile.read_text() == "mine\n"


def test_out_checked_before_the_simulation(good_file, tmp_path, monkeypatch, capsys):
    fake = FakeSimulation()
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    afile = tmp_path / "afile"
    afile.write_text("")
    assert cli.main(["run", str(good_file), "--out", str(afile)]) == 2
    assert fake.calls == []
    assert capsys.readouterr().err.startswith("zmpwalk: error: --out ")


def test_a_reused_run_directory_holds_one_run(good_file, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", FakeSimulation())
    out = tmp_path / "run"
    assert cli.main(["run", str(good_file), "--out", str(out)]) == 0
    assert (out / "recording.rrd").is_file()
    (out / "notes.txt").write_text("mine\n")
    for stale in ("model.mjb", "video.mp4", "summary.png", "robot.json"):
        (out / stale).write_text("from an earlier run\n")
    assert cli.main(["run", str(good_file), "--out", str(out), "--no-record"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["notes.txt", "scenario.toml", "summary.json", "timeseries.npz"]


def test_help_documents_the_reused_directory():
    proc = zmpwalk("run", "--help")
    text = " ".join(proc.stdout.split())
    assert proc.returncode == 0
    assert "holds one run" in text and "other files are kept" in text
    assert "--criteria {on,off}" in text


def test_criteria_off_passes_a_run_that_fails_its_criteria(good_file, tmp_path, monkeypatch,
                                                          capsys):  # fmt: skip
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", FakeSimulation(margin=0.001))
    out = tmp_path / "run"
    assert cli.main(["run", str(good_file), "--out", str(out)]) == 1  # 1 mm < 5 mm
    capsys.readouterr()
    assert cli.main(["run", str(good_file), "--out", str(out), "--criteria", "off"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] is True and summary["criteria"] == {}
    assert summary["criteria_off"] == {"min_zmp_margin": 0.005}
    text = capsys.readouterr().out
    assert "criteria: off" in text
    assert re.search(r"\nmin_zmp_margin +0.001 m\n", text)  # shown, by its criterion's name


def test_criteria_off_does_not_pass_a_fall(good_file, tmp_path, monkeypatch, capsys):
    fake = FakeSimulation(
        status=RunStatus.FELL,
        extra={"reason": "trunk tilted 46° (> 45°)", "stopped_at_time": 3.668},
    )
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    out = tmp_path / "run"
    assert cli.main(["run", str(good_file), "--out", str(out), "--criteria", "off"]) == 1
    first = capsys.readouterr().out.splitlines()[0]
    assert first == "good: FAILED — fell: trunk tilted 46° (> 45°) at 3.67 s"


def test_summary_shows_the_margin_and_rms_the_criteria_use(tmp_path, monkeypatch, capsys):
    path = tmp_path / "walk.toml"
    path.write_text(
        'robot = "biped"\nduration = 1.0\n[criteria]\nmin_ss_zmp_margin_p1 = 0.005\n'
        "max_ss_zmp_tracking_rms = 0.025\n"
    )
    metrics = {"min_ss_zmp_margin_p1": 0.0206, "max_ss_zmp_tracking_rms": 0.0124,
               "zmp_tracking_rms": 0.0343}  # fmt: skip
    fake = FakeSimulation(margin=-0.0027, metrics=metrics)  # the summary's worst-tick margin
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", fake)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0] == "walk: PASSED — ran to the end"
    headline = text[text.index("\ndistance") :]
    assert re.search(r"\nmin_ss_zmp_margin_p1 +0.0206 m\n", headline)
    assert re.search(r"\nmax_ss_zmp_tracking_rms +0.0124 m\n", headline)
    # the other margin and RMS, which the criteria do not use, are not shown
    assert "-0.0027" not in text and "0.0343" not in text and "ZMP margin" not in text


def test_cold_kernel_cache_is_announced_on_a_terminal(good_file, tmp_path, monkeypatch,
                                                     capsys):  # fmt: skip
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", FakeSimulation())
    # the fake run's series are too few for a summary figure; its warning is not the subject
    monkeypatch.setattr(cli, "_run_dir_pictures", lambda out_dir, video: [])
    assert cli.main(["run", str(good_file), "--out", str(tmp_path / "quiet")]) == 0
    assert capsys.readouterr().err == ""  # stderr not a terminal: errors only
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    monkeypatch.setenv("ZMPWALK_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    assert cli.main(["run", str(good_file), "--out", str(tmp_path / "a")]) == 0
    assert "compiling the model kernels (first run" in capsys.readouterr().err
    compiled = tmp_path / "cache" / "ocp" / "__pycache__"
    compiled.mkdir(parents=True)
    (compiled / "ocp_point_mass_3d_0123.f-1.py311.nbi").write_bytes(b"")
    assert cli.main(["run", str(good_file), "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert "compiling" not in err and "good: setting up" in err
    assert "0.00/1.00 s" in err  # the progress line


def test_version():
    import importlib.metadata

    import zmpwalk as package

    proc = zmpwalk("--version")
    assert proc.returncode == 0 and proc.stdout == f"zmpwalk {package.__version__}\n"
    assert package.__version__ == "0.1.0"
    # an installed package reports the same version (pyproject.toml reads it from zmpwalk)
    assert importlib.metadata.version("zmpwalk") == package.__version__


def test_python_api_as_the_readme_documents_it():
    """A fresh interpreter: ``import zmpwalk`` alone gives zmpwalk.reproductions.run_case."""
    code = (
        "import sys, zmpwalk\n"
        "print('numba' in sys.modules)\n"  # imported when first used, not by every command
        "print(callable(zmpwalk.reproductions.run_case), callable(zmpwalk.load_scenario))\n"
        "print(zmpwalk.simulation.run_scenario.__module__, zmpwalk.rundir.write_run_dir.__name__)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "False\nTrue True\nzmpwalk.simulation write_run_dir\n"


def test_bundled_studies_by_name_from_anywhere(tmp_path, monkeypatch):
    from zmpwalk.sweep import load_sweep

    monkeypatch.chdir(tmp_path)  # no scenarios/ here
    for name, base in (("sole_sweep", "biped_walk.toml"), ("max_push", "biped_push_probe.toml")):
        spec = load_sweep(name)
        assert Path(spec.source).name == f"{name}.toml" and Path(spec.base).name == base
        assert Path(spec.base).is_file()
    proc = zmpwalk("check", "sole_sweep", "max_push", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout == "ok sole_sweep\nok max_push\n", proc.stderr
    line = assert_one_line_error(zmpwalk("sweep", "no_such_study", cwd=tmp_path))
    assert "no_such_study" in line and "bundled studies: max_push, sole_sweep" in line


def _kernel_error() -> SystemError:
    """What a Ctrl-C inside a compiled kernel raises: a SystemError, the interrupt its context."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError("CPUDispatcher(...) returned a result with an exception set")  # noqa: B904
    except SystemError as exc:
        return exc


def test_an_interrupt_turned_into_another_error_is_an_interrupt(good_file, tmp_path,
                                                                 monkeypatch, capsys):  # fmt: skip
    from zmpwalk.errors import caused_by_interrupt

    assert caused_by_interrupt(_kernel_error()) and not caused_by_interrupt(SystemError("x"))
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", FakeSimulation(error=_kernel_error()))
    out = tmp_path / "o"
    assert cli.main(["run", str(good_file), "--out", str(out)]) == 130
    assert capsys.readouterr().err == "zmpwalk: interrupted\n"
    assert not out.exists()  # created by the run, removed again with its staged recording
    monkeypatch.setitem(sys.modules, "zmpwalk.simulation", FakeSimulation(error=SystemError("x")))
    with pytest.raises(SystemError):  # a real fault is not hidden
        cli.main(["run", str(good_file), "--out", str(out)])
