"""The ``zmpwalk`` command line: a thin layer over the Python API.

Exit codes: 0 every criterion passed, 1 a criterion failed (or the robot fell, the solver
diverged, or the run was interrupted in its loop: its run directory says ``interrupted``), 2 bad
input (scenario errors, malformed robot models, unknown case or option, an ``--out`` that is a
file or cannot be written), 130 interrupted before a run's loop, or an interrupted sweep (it
keeps what it computed; ``--resume`` completes it). User errors print one line
``zmpwalk: error: <message>`` on stderr, never a traceback.

Interrupting ``run`` (Ctrl-C, SIGINT, or SIGTERM): once its control loop has started (its first
tick done), the signal only sets a flag the loop reads before each tick, so the run stops there
and its directory is written whole (status ``interrupted``, the ticks done, a valid recording;
exit 1). Before that (loading the model, compiling kernels, warming up) the process ends at
once with exit 130, removing what the run had created: no run files at all (a directory it
created is removed if empty; an earlier run's files in it are left as they were). Further
signals while an interrupted run writes its directory are ignored.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import FrameType
from typing import Any, NoReturn, TextIO

import zmpwalk
from zmpwalk.errors import UsageError, ZmpwalkError, caused_by_interrupt

__all__ = ["console", "main"]

EXIT_PASSED = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

_REUSED_DIR = (
    "A run directory holds one run: the run files a previous run left there (summary.json, "
    "timeseries.npz, recording.rrd, model.mjb, scenario.toml, robot.json, summary.png, "
    "video.mp4) are replaced or removed when the new run writes it; other files are kept."
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"zmpwalk: error: {message} (see '{self.prog} --help')\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="zmpwalk",
        description="Receding-horizon ZMP walking in MuJoCo: run scenarios, reproduce the seed.",
    )
    parser.add_argument("--version", action="version", version=f"zmpwalk {zmpwalk.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser(
        "run",
        help="run one closed-loop scenario",
        description="Run one closed-loop scenario and write its run directory. " + _REUSED_DIR
        + " Ctrl-C stops the run at its current tick and still writes the directory (status "
        "interrupted, exit 1); before the loop starts it ends the run at once and writes "
        "nothing (exit 130).",
    )  # fmt: skip
    run.add_argument("scenario", metavar="SCENARIO", help="scenario .toml file or bundled name")
    run.add_argument(
        "--out",
        type=Path,
        help="run directory (default: runs/<scenario name>); a previous run's files in it are "
        "replaced",
    )
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scenario key by dotted path, value in TOML (repeatable), "
        "e.g. gait.step_length=0.25 or disturbances.0.force=[0,80,0]",
    )
    run.add_argument("--no-record", action="store_true", help="do not write recording.rrd")
    run.add_argument("--video", action="store_true",
                     help="also write video.mp4 (headless rendering, as 'render')")  # fmt: skip
    run.add_argument(
        "--criteria",
        choices=("on", "off"),
        default="on",
        help="off: ignore the scenario's pass criteria (e.g. a walk shortened by --set); the "
        "run passes when it ends without a fall, divergence or interrupt (default on)",
    )

    rep = sub.add_parser("reproduce", help="model-only reproduction of a seed example")
    rep.add_argument("case", metavar="CASE", help="case name (see 'zmpwalk list')")
    rep.add_argument("--out", type=Path, help="output directory (default: runs/<case>)")
    rep.add_argument("--no-record", action="store_true", help="do not write recording.rrd")

    check = sub.add_parser("check", help="validate scenario, robot (.toml) or MJCF (.xml) files")
    check.add_argument("files", nargs="+", metavar="FILE", help="scenario files or names")
    _add_robot_parser(sub)

    sub.add_parser("list", help="list bundled scenarios and reproduction cases")

    sweep = sub.add_parser("sweep", help="run a parameter sweep (grid, random, bisection)")
    sweep.add_argument("file", metavar="SWEEP", help="sweep file (docs/sweeps.md) or a bundled "
                       "study's name (see 'zmpwalk list')")  # fmt: skip
    sweep.add_argument("--workers", type=int, default=1, help="parallel variants (default 1)")
    sweep.add_argument("--backend", choices=("local", "ray"), default="local",
                       help="local process pool (default) or a Ray cluster")  # fmt: skip
    sweep.add_argument("--address", help="Ray cluster address (default: start a local one)")
    sweep.add_argument("--out", type=Path, help="output directory (default sweeps/NAME)")
    sweep.add_argument("--resume", action="store_true", help="skip variants already done")

    view = sub.add_parser("view", help="open a run's or reproduction's recording in Rerun")
    view.add_argument("target", metavar="RUN_DIR|FILE.rrd", help="a run directory or .rrd file")

    plot = sub.add_parser("plot", help="draw a run directory's summary figure (summary.png)")
    plot.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a `zmpwalk run` directory")
    plot.add_argument("--out", type=Path, help="PNG to write (default RUN_DIR/summary.png)")

    render = sub.add_parser("render", help="render a run directory to an MP4 (headless)")
    render.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a `zmpwalk run` directory")
    render.add_argument("--out", type=Path, help="MP4 to write (default RUN_DIR/video.mp4)")
    render.add_argument("--fps", type=int, default=30, help="frames per second (default 30)")
    render.add_argument("--width", type=int, default=640, help="frame width [px] (default 640)")
    render.add_argument("--height", type=int, default=480,
                        help="frame height [px] (default 480)")  # fmt: skip
    return parser


# --------------------------------------------------------------------------------------------
# Output helpers


class _Progress:
    """The control loop's ``progress(t_sim, duration)``: marks the loop started (the first
    call comes after its first tick) and, when given a stream, draws a progress line there:
    simulated time, the realtime factor and the time left (tqdm, redrawn at most 10 times a
    second)."""

    def __init__(self, label: str, stream: TextIO | None, on_start: Callable[[], None]):
        self.label = label
        self.stream = stream
        self.on_start = on_start
        self.started = False
        self.bar: Any = None
        self.start = 0.0

    def __call__(self, t_sim: float, duration: float) -> None:
        if not self.started:
            self.started = True
            self.start = time.monotonic()
            self.on_start()
            if self.stream is not None:
                from tqdm import tqdm

                # a terminal that reports no size (0 × 0) gets 80 × 24: tqdm would hide the
                # line (it draws no bar below the terminal's last row)
                size = shutil.get_terminal_size()
                self.bar = tqdm(
                    total=duration, desc=self.label, file=self.stream, mininterval=0.1,
                    ncols=size.columns, nrows=size.lines,
                    bar_format="{desc} {bar:20} {n:.2f}/{total:.2f} s{postfix} "
                    "[{elapsed}<{remaining}]",
                )  # fmt: skip
        if self.bar is None:
            return
        elapsed = time.monotonic() - self.start
        if elapsed > 0:
            self.bar.set_postfix_str(f"{t_sim / elapsed:.2f}x realtime", refresh=False)
        self.bar.update(min(t_sim, duration) - self.bar.n)

    def finish(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _fmt(value: Any, unit: str = "", digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int | float):
        return f"{value:.{digits}g}{(' ' + unit) if unit else ''}"
    return str(value)


def _unit(name: str) -> str:
    from zmpwalk.criteria import CRITERIA

    crit = CRITERIA.get(name)
    return crit.unit if crit and crit.unit in ("m", "deg", "m/s") else ""


def _print_run_summary(summary: Mapping[str, Any], out_dir: Path, thresholds: Mapping[str, float],
                       criteria_off: bool) -> None:  # fmt: skip
    """The run's verdict, why it stopped early, its criteria and headline numbers.

    One margin and one tracking RMS are shown: those the scenario's criteria use, by their
    criterion names (``thresholds``, applied or turned off); a scenario without criteria
    shows the summary's ``min_zmp_margin`` and ``zmp_tracking_rms``.
    """
    from zmpwalk.criteria import CRITERIA
    from zmpwalk.rundir import RUN_FILES

    status = summary.get("status")
    verdict = "PASSED" if summary.get("passed") else "FAILED"
    criteria: Mapping[str, Any] = summary.get("criteria") or {}
    reason = summary.get("reason") or ""
    if status == "ok":
        failed = sum(not c.get("passed") for c in criteria.values())
        how = "ran to the end"
        if failed:
            how += f", {failed} of {len(criteria)} criteria failed"
    elif status == "fell":
        at = summary.get("stopped_at_time")
        how = f"fell: {reason}" + ("" if at is None else f" at {at:.2f} s")
    elif status == "diverged":
        how = f"diverged: {reason}"
    else:
        how = reason or str(status)  # "interrupted at t = ..."
    print(f"{summary.get('scenario', '')}: {verdict} — {how}")
    if criteria:
        print("criteria:")
        width = max(len(n) for n in criteria)
        for name, c in criteria.items():
            crit = CRITERIA.get(name)
            unit = _unit(name)
            op = "<=" if crit is None or crit.kind == "max" else ">="
            mark = "PASS" if c.get("passed") else "FAIL"
            print(
                f"  {name:<{width}}  {_fmt(c.get('value'), unit):>14} {op} "
                f"{_fmt(c.get('threshold'), unit):<12} {mark}"
            )
    elif criteria_off:
        print(f"criteria: off ({len(thresholds)} of the scenario's not applied; pass = ran to "
              "the end)")  # fmt: skip
    else:
        print("criteria: none set (pass = ran to the end)")
    metrics: Mapping[str, Any] = summary.get("metrics") or {}
    if thresholds:
        margin = next((n for n in thresholds if "zmp_margin" in n), None)
        rms = next((n for n in thresholds if "tracking_rms" in n), None)
    else:
        margin, rms = "min_zmp_margin", "zmp_tracking_rms"
    ms = 1e3
    median, p99 = summary.get("solver_time_median"), summary.get("solver_time_p99")
    rows = [("distance", _fmt(summary.get("distance"), "m"))]
    rows += [(name, _fmt(metrics.get(name, summary.get(name)), "m")) for name in (margin, rms)
             if name is not None]  # fmt: skip
    rows += [
        ("realtime factor", _fmt(summary.get("realtime_factor"), "x")),
        (
            "solver time",
            f"median {_fmt(None if median is None else median * ms, 'ms')}, "
            f"p99 {_fmt(None if p99 is None else p99 * ms, 'ms')}",
        ),
    ]
    width = max(len(label) for label, _ in rows)
    for label, text in rows:
        print(f"{label:<{width}}  {text}")
    written = [name for name in RUN_FILES if (out_dir / name).is_file()]
    print(f"wrote {out_dir}/ ({', '.join(written)})")


# --------------------------------------------------------------------------------------------
# Commands


class _RunSignals:
    """SIGINT and SIGTERM during ``zmpwalk run`` (module docstring, "Interrupting").

    Until :meth:`loop_started`, a signal removes what :meth:`created` was told of and ends the
    process with exit 130 (``os._exit``: an exception raised from here could land inside a
    compiled kernel, where it ends as a SystemError and a traceback); after, it sets
    :attr:`stop`, which the loop reads before each tick. The handler writes with ``os.write``:
    a signal may arrive while ``sys.stderr`` is in the middle of a write.
    """

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.in_loop = False
        self.paths: list[Path] = []  # files set-up created, removed on a set-up interrupt
        self.directory: Path | None = None  # removed too, if created by the run and empty

    def created(self, *paths: Path, directory: Path | None = None) -> None:
        self.paths.extend(paths)
        if directory is not None:
            self.directory = directory

    def loop_started(self) -> None:
        self.in_loop = True

    def remove_created(self) -> None:
        for path in self.paths:
            try:
                path.unlink()
            except OSError:  # not there (yet), or already gone
                pass
        if self.directory is not None:
            try:
                self.directory.rmdir()
            except OSError:  # not empty (the user's files) or gone
                pass

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if not self.in_loop:
            self.remove_created()
            os.write(2, b"\nzmpwalk: interrupted before the run's loop started: nothing written\n")
            os._exit(EXIT_INTERRUPTED)
        if self.stop.is_set():
            return  # the run is already stopping: its directory is being written
        self.stop.set()
        os.write(2, b"\nzmpwalk: stopping the run at its current tick; its directory is "
                    b"written with the ticks done (further interrupts are ignored)\n")  # fmt: skip

    def install(self) -> dict[int, Any]:
        """Install the handler for SIGINT and SIGTERM (main thread only); the previous ones."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {signum: signal.signal(signum, self) for signum in (signal.SIGINT, signal.SIGTERM)}


def _cmd_run(args: argparse.Namespace) -> int:
    signals = _RunSignals()
    previous = signals.install()  # first: an interrupt while importing numpy is set-up too
    try:
        from zmpwalk.rundir import prepare_out_dir
        from zmpwalk.scenario import load_scenario

        scenario = load_scenario(args.scenario, args.overrides)
        out_dir: Path = args.out if args.out is not None else Path("runs") / scenario.name
        created = prepare_out_dir(out_dir)
        signals.created(directory=out_dir if created else None)
        return _run(args, scenario, out_dir, signals)
    except BaseException:
        signals.remove_created()
        raise
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _run(args: argparse.Namespace, scenario: Any, out_dir: Path, signals: _RunSignals) -> int:
    """Set up, run and write one scenario (the signals set up by :func:`_cmd_run`)."""
    from zmpwalk.recording import NullRecorder, Recorder, RerunRecorder
    from zmpwalk.resources import kernel_cache_is_cold
    from zmpwalk.rundir import staged_recording, write_run_dir

    thresholds = dict(scenario.criteria)
    criteria_off = args.criteria == "off"
    if criteria_off:
        scenario = dataclasses.replace(scenario, criteria={})
    tty = sys.stderr.isatty()  # else quiet: stderr holds errors only (one line each)
    if tty and kernel_cache_is_cold():
        print("zmpwalk: compiling the model kernels (first run, a minute or two)",
              file=sys.stderr, flush=True)  # fmt: skip
    elif tty:
        print(f"{scenario.name}: setting up (model, controller, warm-up)", file=sys.stderr)
    simulation = _import_optional("zmpwalk.simulation", "closed-loop simulation")
    staged = staged_recording(out_dir)
    record = scenario.record.enabled and not args.no_record
    recorder: Recorder
    if record:
        signals.created(staged, staged.with_name(staged.name + ".part"))
        recorder = RerunRecorder(staged, application_id="zmpwalk", recording_name=scenario.name)
    else:
        recorder = NullRecorder()
    progress = _Progress(scenario.name, sys.stderr if tty else None, signals.loop_started)
    try:
        with recorder:
            result = simulation.run_scenario(scenario, recorder=recorder, progress=progress,
                                             stop=signals.stop)  # fmt: skip
    finally:
        progress.finish()
    if criteria_off:
        result.summary["criteria_off"] = thresholds
    write_run_dir(out_dir, result, scenario, recording=staged if record else None)
    _run_dir_pictures(out_dir, video=args.video)
    _print_run_summary(result.summary, out_dir, thresholds, criteria_off)
    if signals.stop.is_set() and result.status.value != "interrupted":
        print("zmpwalk: the interrupt came after the run's loop had ended: the run is complete",
              file=sys.stderr)  # fmt: skip
    return EXIT_PASSED if result.passed else EXIT_FAILED


def _run_dir_pictures(out_dir: Path, *, video: bool) -> list[str]:
    """The summary figure (and with ``video`` the MP4) of a written run directory; the names
    written. A picture that cannot be made is reported and skipped: the run's data stand."""
    from zmpwalk.figures import FIGURE_FILE, write_summary_figure

    written = []
    try:
        write_summary_figure(out_dir)
        written.append(FIGURE_FILE)
    except ZmpwalkError as exc:
        print(_one_line(f"zmpwalk: warning: no {FIGURE_FILE}: {exc}"), file=sys.stderr)
    if video:
        from zmpwalk.video import VIDEO_FILE, render_run

        try:
            render_run(out_dir, progress=_render_progress())
            written.append(VIDEO_FILE)
        except ZmpwalkError as exc:  # the run's verdict stands; `zmpwalk render` can retry
            print(_one_line(f"zmpwalk: warning: no {VIDEO_FILE}: {exc}"), file=sys.stderr)
    return written


def _render_progress() -> Any:
    """A frame counter for long renders on a TTY (tqdm if installed), else None."""
    if not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ModuleNotFoundError:
        return None
    bar: Any = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, unit="frame", desc="video", leave=False)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return progress


def _cmd_plot(args: argparse.Namespace) -> int:
    from zmpwalk.figures import write_summary_figure

    path = write_summary_figure(args.run_dir, args.out)
    print(f"wrote {path}")
    return EXIT_PASSED


def _cmd_render(args: argparse.Namespace) -> int:
    from zmpwalk.video import render_run

    stats = render_run(args.run_dir, args.out, fps=args.fps, width=args.width,
                       height=args.height, progress=_render_progress())  # fmt: skip
    print(f"wrote {stats.path} ({stats.frames} frames at {args.fps} fps, "
          f"{args.width}×{args.height}; rendered {stats.frames_per_second:.0f} frames/s "
          f"with {stats.backend})")  # fmt: skip
    return EXIT_PASSED


def _import_optional(module: str, what: str) -> Any:
    """Import a zmpwalk module that may not be part of this install yet."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        raise UsageError(f"{what} is not available in this install ({module} is missing)") from None


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from zmpwalk.rundir import prepare_out_dir

    reproductions = _import_optional("zmpwalk.reproductions", "reproductions")
    cases: Mapping[str, str] = reproductions.CASES
    if args.case not in cases:
        raise UsageError(f"unknown case {args.case!r}: allowed cases are {', '.join(cases)}")
    out_dir: Path = args.out if args.out is not None else Path("runs") / args.case
    prepare_out_dir(out_dir)
    summary = reproductions.run_case(args.case, out_dir, record=not args.no_record)
    verdict = "PASSED" if summary.get("passed") else "FAILED"
    print(f"{args.case}: {verdict}")
    headline = summary.get("headline")
    if headline is not None:
        print(headline if isinstance(headline, str) else _scalars(headline))
    else:
        print(_scalars(summary))
    print(f"wrote {out_dir}/")
    return EXIT_PASSED if summary.get("passed") else EXIT_FAILED


def _scalars(mapping: Any) -> str:
    if not isinstance(mapping, Mapping):
        return str(mapping)
    return "\n".join(
        f"  {k}: {_fmt(v)}"
        for k, v in mapping.items()
        if v is None or isinstance(v, bool | int | float | str)
    )


def _cmd_check(args: argparse.Namespace) -> int:
    from zmpwalk.errors import ModelError, ScenarioError
    from zmpwalk.robot import load_robot
    from zmpwalk.scenario import is_sweep_file, list_bundled_sweeps, load_scenario
    from zmpwalk.sweep import load_sweep

    studies = {study.stem for study in list_bundled_sweeps()}
    ok = True
    for file in args.files:
        if _is_robot_input(file):
            ok = _check_robot(file) and ok
            continue
        try:
            if is_sweep_file(file) or (file in studies and not Path(file).exists()):
                # a study (sweep file, or a bundled one's name): its variants are checked too
                spec = load_sweep(file)
                scenario = load_scenario(spec.base, list(spec.common))
            else:
                scenario = load_scenario(file)
            # the robot model is untrusted input too: load, validate and compile it
            load_robot(scenario.robot, scenario.robot_variation, scenario.terrain)
        except (ScenarioError, ModelError) as exc:
            ok = False
            print(_one_line(f"zmpwalk: error: {exc}"), file=sys.stderr)
        else:
            print(f"ok {file}")
    return EXIT_PASSED if ok else EXIT_BAD_INPUT


def _cmd_list(_args: argparse.Namespace) -> int:
    from zmpwalk.scenario import list_bundled_scenarios, load_scenario

    print("scenarios:")
    names = list_bundled_scenarios()
    width = max((len(n) for n in names), default=0)
    for name in names:
        try:
            description = load_scenario(name).description
        except ZmpwalkError as exc:
            description = f"(invalid: {_one_line(str(exc))})"
        print(f"  {name:<{width}}  {description}")
    if not names:
        print("  (none bundled)")
    from zmpwalk.scenario import list_bundled_sweeps

    sweeps = list_bundled_sweeps()
    if sweeps:
        print("studies (zmpwalk sweep NAME):")
        for path in sweeps:
            import tomllib

            description = tomllib.loads(path.read_text()).get("description", "")
            print(f"  {path.stem:<{width}}  {description}")
    try:
        reproductions = importlib.import_module("zmpwalk.reproductions")
    except ModuleNotFoundError as exc:
        if exc.name != "zmpwalk.reproductions":
            raise
        return EXIT_PASSED
    print("reproduction cases:")
    width = max((len(n) for n in reproductions.CASES), default=0)
    for case, description in reproductions.CASES.items():
        print(f"  {case:<{width}}  {description}")
    return EXIT_PASSED


def _cmd_sweep(args: argparse.Namespace) -> int:
    from zmpwalk.rundir import prepare_out_dir
    from zmpwalk.sweep import load_sweep, print_progress, run_sweep

    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected an integer ≥ 1")
    spec = load_sweep(args.file)
    out = args.out if args.out is not None else Path("sweeps") / Path(args.file).stem
    prepare_out_dir(out)
    progress = print_progress if sys.stderr.isatty() else None
    summary = run_sweep(
        spec, out, workers=args.workers, backend=args.backend, address=args.address,
        resume=args.resume, progress=progress,
    )  # fmt: skip
    line = f"{summary['variants']} variants: {summary['passed']} passed, {summary['errors']} errors"
    if "largest_passing" in summary:
        line += (
            f"; largest passing {summary['bisect_key']} = {summary['largest_passing']:.4g} "
            f"(fails at {summary['smallest_failing']:.4g})"
        )
    print(line)
    print(f"wrote {out}/ (results.csv, summary.json, variants/)")
    if summary["status"] == "interrupted":
        done = summary["variants"] - summary["interrupted"] - summary["not_run"]
        print(
            f"zmpwalk: interrupted: {done} variants finished, {summary['interrupted']} "
            f"interrupted, {summary['not_run']} not run; --resume runs the rest",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    return EXIT_PASSED if summary["errors"] == 0 else EXIT_FAILED


def _cmd_view(args: argparse.Namespace) -> int:
    import os
    import shutil
    import subprocess

    target = Path(args.target)
    path = target / "recording.rrd" if target.is_dir() else target
    if not path.is_file():
        raise UsageError(
            f"{path}: no recording there (expected a run directory with recording.rrd, or an "
            ".rrd file; runs made with --no-record have none)"
        )
    viewer = Path(sys.executable).parent / "rerun"
    command = str(viewer) if viewer.is_file() else shutil.which("rerun")
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if command is None or headless:
        reason = "no display available" if command else "the rerun viewer is not installed"
        print(
            f"zmpwalk: {reason}. To look at {path}:\n"
            f"  - copy it to a machine with a screen and run `rerun {path.name}`, or\n"
            f"  - serve it to a browser from here: `rerun --serve-web {path}` (then open the "
            "printed address, forwarding the port if this machine is remote)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return subprocess.call([command, str(path)])


# --------------------------------------------------------------------------------------------
# Robot descriptions: `zmpwalk robot init` and `zmpwalk check` of robot and MJCF files


def _add_robot_parser(sub: Any) -> None:
    robot = sub.add_parser("robot", help="robot descriptions (robot files)")
    actions = robot.add_subparsers(dest="robot_command", required=True, metavar="ACTION")
    init = actions.add_parser("init", help="infer a robot file from an MJCF model")
    init.add_argument("model", metavar="MODEL.xml", help="the MJCF file (the whole world)")
    init.add_argument("--out", type=Path, help="robot file to write (default: MODEL.toml)")
    init.add_argument("--force", action="store_true", help="overwrite an existing robot file")


def _is_robot_input(file: str) -> bool:
    """An MJCF file, or a TOML file with a top-level ``model`` key (a robot file)."""
    if file.endswith(".xml"):
        return True
    if not file.endswith(".toml"):
        return False
    from zmpwalk.robot_file import is_robot_file_text

    try:
        return is_robot_file_text(Path(file).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        return False  # the scenario check reports the unreadable file


def _describe_lines(description: Any) -> list[str]:
    lines = [f"  family  {description.family}", f"  trunk   {description.trunk}",
             f"  floor   {description.floor}",
             f"  stance  keyframe {description.stance_key!r}" if description.stance_key
             else "  stance  qpos0 (no keyframe)"]  # fmt: skip
    for leg in description.legs:
        size = ", ".join(f"{v:g}" for v in leg.contact.size)
        geom = leg.contact.geom or f"#{leg.contact.index}"
        lines.append(
            f"  leg {leg.name:<5} foot {leg.foot} ({leg.contact.kind.value} {geom}: "
            f"{size} m), hip pitch {leg.hip_pitch}, knee {leg.knee}, joints "
            f"{' '.join(leg.joints)}"
        )
    if description.posture_joints:
        lines.append(f"  posture joints {' '.join(description.posture_joints)}")
    return lines


def _check_robot(file: str) -> bool:
    from zmpwalk.errors import ModelError
    from zmpwalk.robot import load_robot

    try:
        robot = load_robot(file)
    except ModelError as exc:
        print(_one_line(f"zmpwalk: error: {exc}"), file=sys.stderr)
        return False
    print(f"ok {file}")
    print("\n".join(_describe_lines(robot.description)))
    return True


def _cmd_robot(args: argparse.Namespace) -> int:
    from zmpwalk.errors import ModelError
    from zmpwalk.robot import load_description
    from zmpwalk.robot_file import robot_file_text

    model = Path(args.model)
    if not str(model).endswith(".xml"):
        raise UsageError(f"{model}: robot init reads an MJCF model (a .xml file)")
    out: Path = args.out if args.out is not None else model.with_suffix(".toml")
    if out.suffix != ".toml":
        raise UsageError(f"--out {out}: a robot file ends in .toml")
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists: use --force to overwrite it")
    notes: list[str] = []
    try:
        description = load_description(model, notes)
    except ModelError as exc:
        print(_one_line(f"zmpwalk: error: cannot describe the robot: {exc}"), file=sys.stderr)
        return EXIT_BAD_INPUT
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(robot_file_text(description, out), encoding="utf-8")
    # the file must describe the same robot: read it back through the robot-file path
    again = load_description(out)
    if again != description:
        raise ModelError(f"{out}: the written robot file does not read back to the description")
    print(f"inferred from {model}:")
    print("\n".join(f"  {note}" for note in notes))
    print("description:")
    print("\n".join(_describe_lines(description)))
    print("not inferred (zmpwalk's defaults apply): torque limits stay the MJCF's; leg roles "
          "beyond hip pitch and knee are not named")  # fmt: skip
    print(f"wrote {out}")
    return EXIT_PASSED


_COMMANDS = {
    "run": _cmd_run,
    "reproduce": _cmd_reproduce,
    "check": _cmd_check,
    "list": _cmd_list,
    "view": _cmd_view,
    "sweep": _cmd_sweep,
    "robot": _cmd_robot,
    "plot": _cmd_plot,
    "render": _cmd_render,
}


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _terminate(signum: int, frame: Any) -> NoReturn:
    raise KeyboardInterrupt


def console() -> NoReturn:
    """The ``zmpwalk`` console script: :func:`main`, then exit with its code.

    An interrupt while the interpreter shuts down (its exit handlers, after the command's work
    is done and written) ends the process at once with that code, instead of a
    KeyboardInterrupt there.
    """
    code = main()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, lambda signum, frame: os._exit(code))
        signal.signal(signal.SIGTERM, lambda signum, frame: os._exit(code))
    sys.exit(code)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``zmpwalk`` console script; returns the exit code."""
    try:
        return _main(argv)
    except KeyboardInterrupt:
        print("zmpwalk: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if not caused_by_interrupt(exc):
            raise
        print("zmpwalk: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _main(argv: Sequence[str] | None) -> int:
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    # SIGTERM ends other commands like Ctrl-C (``run`` and ``sweep`` install their own
    # handlers for their duration); only the main thread may set it
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _COMMANDS[args.command](args)
    except ZmpwalkError as exc:
        print(_one_line(f"zmpwalk: error: {exc}"), file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
