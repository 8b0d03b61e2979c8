"""Parameter sweeps: many variants of one scenario, in parallel, locally or on a Ray cluster.

A sweep file (TOML, documented in ``docs/sweeps.md``)::

    base = "biped_walk"                 # a bundled scenario or a path (relative to this file)
    set = ["duration=6.0"]              # overrides applied to every variant (optional)
    record = false                      # write recording.rrd per variant (default false)

    [grid]                              # every combination of the listed values
    "gait.step_length" = [0.2, 0.25, 0.3]
    seed = [0, 1]

    # or: [random] samples = 8, seed = 0, and [random.ranges] "key" = [low, high]
    # or: [bisect] key = "...", low = ..., high = ..., iterations = 5: the largest value
    #     of one key for which the variant passes (assumed to pass at low, fail at high)

Each variant is the base scenario with ``--set`` overrides; every variant is validated before
anything runs (a bad key or value fails the sweep with exit 2, naming it). Output in ``--out``:
``variants/NNNN/`` (the run directory of each variant), ``results.csv`` (one row per variant:
its parameters, status, passed, error, and the summary metrics), ``summary.json``. A variant that
raises is recorded with its error and the others finish; ``--resume`` skips variants whose run
directory already holds their result.

**Interruption.** SIGINT (Ctrl-C) or SIGTERM to the sweep stops it without losing what was
computed: no further variant starts, each running variant is stopped like an interrupted
``zmpwalk run`` (its run directory is written with status ``interrupted`` when it got as far
as the control loop), ``results.csv`` keeps every finished variant (the others say
``interrupted`` or ``not run``) and ``summary.json`` says ``"status": "interrupted"``.
``--resume`` then runs the interrupted and the missing variants only.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zmpwalk.errors import ScenarioError, caused_by_interrupt

__all__ = ["SweepSpec", "load_sweep", "run_sweep"]

ROW_FILE = "variant.json"
INTERRUPTED = "interrupted"

# In a sweep worker process: whether a variant is running, and whether a stop signal came.
_in_variant = False
_stopped = False


def _worker_stop(signum: int, frame: Any) -> None:
    """SIGINT/SIGTERM in a worker: stop the running variant once, as Ctrl-C stops a run.

    Later signals are ignored, so that the interrupted variant's run directory is written
    whole (a terminal's Ctrl-C reaches the workers and the sweep, which forwards it too); a
    signal between variants only marks the worker stopped (its next variant does not start).
    """
    global _stopped
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _stopped = True
    if _in_variant:
        raise KeyboardInterrupt


def _worker_init() -> None:
    signal.signal(signal.SIGINT, _worker_stop)
    signal.signal(signal.SIGTERM, _worker_stop)


class _Interrupted(Exception):
    """The sweep was stopped by a signal (raised between bisection rounds)."""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep (see the module docstring)."""

    source: str
    base: str
    common: tuple[str, ...]
    mode: str  # "grid", "random" or "bisect"
    variants: tuple[dict[str, Any], ...] = ()  # grid and random
    bisect: dict[str, Any] = field(default_factory=dict)
    record: bool = False

    def overrides(self, params: Mapping[str, Any]) -> list[str]:
        return [*self.common, *(f"{k}={_toml(v)}" for k, v in params.items())]


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def load_sweep(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a sweep file; every variant is checked against the scenario schema.

    Args:
        path: A sweep file, or a bundled study's name (``sole_sweep``: the file of that name
            among the bundled scenarios, whose ``base`` resolves beside it).

    Raises:
        ScenarioError: The file, a key or a value is invalid (message names file and key).
    """
    from zmpwalk.scenario import list_bundled_sweeps, load_scenario

    p = Path(path)
    text = os.fspath(path)
    studies = {study.stem: study for study in list_bundled_sweeps()}
    if not p.is_file() and text in studies:
        p = studies[text]
    where = str(p)
    if not p.is_file():
        shown = f" (bundled studies: {', '.join(studies)})" if studies else ""
        raise ScenarioError(f"no such sweep file, nor a bundled study of that name{shown}",
                            path=where)  # fmt: skip
    try:
        raw = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"not a TOML file: {exc}", path=where) from None
    allowed = {"base", "set", "record", "grid", "random", "bisect", "description"}
    for key in raw:
        if key not in allowed:
            raise ScenarioError(
                f"unknown key: allowed are {', '.join(sorted(allowed))}", path=where, key=key
            )
    base = raw.get("base")
    if not isinstance(base, str) or not base:
        raise ScenarioError("required: a scenario name or path", path=where, key="base")
    if base.endswith(".toml") and not Path(base).is_absolute():
        base = str((p.parent / base).resolve())
    common = raw.get("set", [])
    if not isinstance(common, list) or not all(isinstance(s, str) for s in common):
        raise ScenarioError("expected an array of KEY=VALUE strings", path=where, key="set")
    record = raw.get("record", False)
    if not isinstance(record, bool):
        raise ScenarioError("expected true or false", path=where, key="record")
    modes = [m for m in ("grid", "random", "bisect") if m in raw]
    if len(modes) != 1:
        raise ScenarioError("give exactly one of [grid], [random] or [bisect]", path=where)
    mode = modes[0]
    variants: list[dict[str, Any]] = []
    bisect: dict[str, Any] = {}
    table = raw[mode]
    if not isinstance(table, dict):
        raise ScenarioError("expected a table", path=where, key=mode)
    if mode == "grid":
        if not table:
            raise ScenarioError('expected keys with arrays of values, e.g. "seed" = [0, 1]',
                                path=where, key="grid")  # fmt: skip
        for key, values in table.items():
            if not isinstance(values, list) or not values:
                raise ScenarioError("expected a non-empty array of values", path=where,
                                    key=f"grid.{key}")  # fmt: skip
        keys = list(table)
        variants = [
            dict(zip(keys, combo, strict=True)) for combo in itertools.product(*table.values())
        ]
    elif mode == "random":
        variants = _random_variants(table, where)
    else:
        bisect = _bisect_spec(table, where)
    spec = SweepSpec(where, base, tuple(common), mode, tuple(variants), bisect, record)
    # validate every variant (and the bisection's end points) before anything runs
    checks = list(variants) or [{bisect["key"]: bisect["low"]}, {bisect["key"]: bisect["high"]}]
    for params in checks:
        try:
            load_scenario(base, spec.overrides(params))
        except ScenarioError as exc:
            raise ScenarioError(f"variant {params}: {exc}", path=where) from None
    return spec


def _random_variants(table: dict, where: str) -> list[dict[str, Any]]:
    for key in table:
        if key not in ("samples", "seed", "ranges"):
            raise ScenarioError("unknown key: allowed are samples, seed, ranges", path=where,
                                key=f"random.{key}")  # fmt: skip
    samples, seed, ranges = table.get("samples"), table.get("seed", 0), table.get("ranges")
    if not isinstance(samples, int) or isinstance(samples, bool) or not 1 <= samples <= 100_000:
        raise ScenarioError("expected an integer in [1, 100000]", path=where, key="random.samples")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ScenarioError("expected an integer ≥ 0", path=where, key="random.seed")
    if not isinstance(ranges, dict) or not ranges:
        raise ScenarioError('expected a table of "key" = [low, high]', path=where,
                            key="random.ranges")  # fmt: skip
    for key, r in ranges.items():
        ok = isinstance(r, list) and len(r) == 2 and all(_is_number(x) for x in r)
        if not ok or not r[0] < r[1]:
            raise ScenarioError("expected [low, high] with finite low < high", path=where,
                                key=f"random.ranges.{key}")  # fmt: skip
    rng = np.random.default_rng(seed)
    draws = {k: rng.uniform(r[0], r[1], samples) for k, r in ranges.items()}
    return [{k: float(v[i]) for k, v in draws.items()} for i in range(samples)]


def _bisect_spec(table: dict, where: str) -> dict[str, Any]:
    for key in table:
        if key not in ("key", "low", "high", "iterations"):
            raise ScenarioError("unknown key: allowed are key, low, high, iterations",
                                path=where, key=f"bisect.{key}")  # fmt: skip
    key, low, high = table.get("key"), table.get("low"), table.get("high")
    iterations = table.get("iterations", 5)
    if not isinstance(key, str) or not key:
        raise ScenarioError("required: the dotted scenario key to bisect", path=where,
                            key="bisect.key")  # fmt: skip
    if not (_is_number(low) and _is_number(high) and low < high):
        raise ScenarioError("expected finite numbers low < high", path=where, key="bisect.low")
    if not isinstance(iterations, int) or isinstance(iterations, bool) or not 1 <= iterations <= 30:
        raise ScenarioError("expected an integer in [1, 30]", path=where, key="bisect.iterations")
    return {"key": key, "low": float(low), "high": float(high), "iterations": iterations}


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


# ------------------------------------------------------------------------------------ running


def run_variant(base: str, overrides: list[str], out_dir: str, record: bool) -> dict[str, Any]:
    """Run one variant into ``out_dir``; never raises (an error becomes the row's ``error``)."""
    from zmpwalk.recording import NullRecorder, RerunRecorder
    from zmpwalk.rundir import staged_recording, write_run_dir
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    global _in_variant
    start = time.perf_counter()
    row: dict[str, Any] = {"status": "error", "passed": False, "error": ""}
    if _stopped:  # this worker was told to stop before the variant started
        return {**row, "status": INTERRUPTED, "wall_time": 0.0}
    _in_variant = True
    try:
        scenario = load_scenario(base, overrides)
        staged = staged_recording(out_dir) if record else None
        recorder = RerunRecorder(staged) if staged is not None else NullRecorder()
        with recorder:
            result = run_scenario(scenario, recorder=recorder)
        write_run_dir(out_dir, result, scenario, recording=staged)
        row.update(status=result.status.value, passed=bool(result.passed))
        row.update({k: v for k, v in result.summary.get("metrics", {}).items()
                    if isinstance(v, int | float)})  # fmt: skip
    except KeyboardInterrupt:  # stopped before the loop (or after it): no run directory
        row["status"] = INTERRUPTED
    except Exception as exc:  # a failed variant must not stop the sweep
        if caused_by_interrupt(exc):  # the stop landed in a compiled kernel or an import
            row["status"] = INTERRUPTED
        else:
            row["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    finally:
        _in_variant = False
    row["wall_time"] = time.perf_counter() - start
    return row


class _Local:
    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn: a clean interpreter per worker (MuJoCo and numba state are not fork-safe)
        self.workers = workers
        self.pool = ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init
        )
        self.signalled = False

    def map(
        self, jobs: list[tuple], done: Callable[[int, dict], None], stop: threading.Event
    ) -> None:
        """Run the jobs, at most ``workers`` at a time (none waits in the pool's queue, so a
        stop leaves every job either finished, interrupted while running, or not started)."""
        from concurrent.futures import FIRST_COMPLETED, wait

        queue = list(jobs)
        running: dict[Any, int] = {}
        while queue or running:
            while queue and len(running) < self.workers and not stop.is_set():
                job = queue.pop(0)
                running[self.pool.submit(run_variant, *job[1:])] = job[0]
            if not running:
                break
            finished, _ = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
            if stop.is_set() and not self.signalled:
                self._stop_workers()
            for future in finished:
                i = running.pop(future)
                try:
                    row = future.result()
                except BaseException as exc:  # a worker died (e.g. killed): lost, not raised
                    status = INTERRUPTED if stop.is_set() else "error"
                    row = {"status": status, "passed": False, "error": f"{type(exc).__name__}"}
                done(i, row)

    def _stop_workers(self) -> None:
        """Forward the stop to every worker (SIGTERM to the sweep reaches it alone)."""
        self.signalled = True
        for process in list(getattr(self.pool, "_processes", {}).values()):
            try:
                os.kill(process.pid, signal.SIGINT)
            except (OSError, AttributeError):  # already gone
                pass

    def close(self) -> None:
        self.pool.shutdown(cancel_futures=True)


class _Ray:
    def __init__(self, address: str | None, workers: int):
        try:
            import ray
        except ModuleNotFoundError:
            raise ScenarioError(
                '--backend ray needs Ray: pip install "zmpwalk[ray]" (or ray itself)'
            ) from None
        self.ray = ray
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        self.remote = ray.remote(run_variant)

    def map(
        self, jobs: list[tuple], done: Callable[[int, dict], None], stop: threading.Event
    ) -> None:
        refs = {self.remote.remote(*job[1:]): job[0] for job in jobs}
        pending = list(refs)
        cancelled = False
        while pending:
            ready, pending = self.ray.wait(pending, num_returns=1, timeout=0.2)
            if stop.is_set() and not cancelled:  # queued tasks are dropped, running ones
                cancelled = True  # get a KeyboardInterrupt (they end as interrupted runs)
                for ref in pending:
                    self.ray.cancel(ref)
            for ref in ready:
                try:
                    row = self.ray.get(ref)
                except Exception as exc:  # cancelled (or the task's worker died)
                    if not cancelled:
                        raise
                    row = {"status": INTERRUPTED, "passed": False, "error": type(exc).__name__}
                done(refs[ref], row)

    def close(self) -> None:
        self.ray.shutdown()


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Run every variant; write ``results.csv`` and ``summary.json`` into ``out_dir``.

    SIGINT and SIGTERM stop the sweep (module docstring): the summary's ``status`` is then
    ``"interrupted"`` (else ``"complete"``); the handlers are installed for the sweep's
    duration when called from the main thread.

    Returns:
        The sweep's summary (also written to ``summary.json``).
    """
    out = Path(out_dir)
    (out / "variants").mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda *_: stop.set())
    try:
        return _run_sweep(spec, out, workers, backend, address, resume, progress, stop)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _run_sweep(
    spec: SweepSpec,
    out: Path,
    workers: int,
    backend: str,
    address: str | None,
    resume: bool,
    progress: Callable[[int, int], None] | None,
    stop: threading.Event,
) -> dict[str, Any]:
    engine = _Ray(address, workers) if backend == "ray" else _Local(max(1, workers))
    rows: dict[int, dict[str, Any]] = {}
    params_of: dict[int, dict[str, Any]] = {}
    total = [0]
    study: dict[str, Any] = {}
    try:

        def submit(variants: list[dict[str, Any]]) -> list[int]:
            jobs = []
            ids = []
            for params in variants:
                i = len(params_of)
                params_of[i] = params
                ids.append(i)
                vdir = out / "variants" / f"{i:04d}"
                cached = _cached(vdir, spec.overrides(params)) if resume else None
                if cached is not None:
                    rows[i] = cached
                    continue
                vdir.mkdir(parents=True, exist_ok=True)
                jobs.append((i, spec.base, spec.overrides(params), str(vdir), spec.record))
            total[0] += len(variants)

            def done(i: int, row: dict[str, Any]) -> None:
                row = {"overrides": spec.overrides(params_of[i]), **row}
                (out / "variants" / f"{i:04d}" / ROW_FILE).write_text(json.dumps(row, indent=2))
                rows[i] = row
                if progress is not None:
                    progress(len(rows), total[0])

            engine.map(jobs, done, stop)
            if progress is not None:
                progress(len(rows), total[0])
            if stop.is_set():
                raise _Interrupted
            return ids

        if spec.mode == "bisect":
            study = _bisect(spec, submit, rows, workers)
        else:
            submit(list(spec.variants))
    except _Interrupted:
        pass
    finally:
        engine.close()
    keys = sorted({k for p in params_of.values() for k in p})
    _write_csv(out / "results.csv", keys, params_of, rows)
    summary = {
        "sweep": spec.source,
        "base": spec.base,
        "mode": spec.mode,
        "variants": len(params_of),
        "status": INTERRUPTED if stop.is_set() else "complete",
        "passed": sum(bool(r.get("passed")) for r in rows.values()),
        "errors": sum(
            bool(r.get("error")) and r.get("status") != INTERRUPTED for r in rows.values()
        ),
        "interrupted": sum(r.get("status") == INTERRUPTED for r in rows.values()),
        "not_run": len(params_of) - len(rows),
        **study,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _cached(vdir: Path, overrides: list[str]) -> dict[str, Any] | None:
    path = vdir / ROW_FILE
    if not path.is_file():
        return None
    try:
        row = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    if row.get("overrides") != overrides or row.get("error") or row.get("status") == INTERRUPTED:
        return None  # run again: a different variant, an error or an interrupted run
    return row


def _bisect(spec: SweepSpec, submit, rows, workers: int) -> dict[str, Any]:
    """Largest passing value of one key: each round evaluates ``workers`` interior points."""
    key, low, high = spec.bisect["key"], spec.bisect["low"], spec.bisect["high"]
    n = max(1, workers)
    for _ in range(spec.bisect["iterations"]):
        points = [low + (high - low) * (j + 1) / (n + 1) for j in range(n)]
        ids = submit([{key: p} for p in points])
        passed = [bool(rows[i].get("passed")) for i in ids]
        new_low, new_high = low, high
        for p, ok in zip(points, passed, strict=True):
            if ok:
                new_low = max(new_low, p)
        above = [p for p, ok in zip(points, passed, strict=True) if not ok and p > new_low]
        new_high = min(above) if above else high
        low, high = new_low, new_high
    return {"bisect_key": key, "largest_passing": low, "smallest_failing": high}


def _write_csv(path: Path, keys, params_of, rows) -> None:
    metric_keys = sorted({k for r in rows.values() for k in r
                          if k not in ("overrides", "status", "passed", "error")})  # fmt: skip
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["variant", *keys, "status", "passed", "error", *metric_keys])
        for i in sorted(params_of):
            r = rows.get(i, {"status": "not run", "passed": False, "error": ""})
            writer.writerow([
                f"{i:04d}", *(params_of[i].get(k, "") for k in keys), r.get("status"),
                r.get("passed"), r.get("error", ""), *(r.get(k, "") for k in metric_keys),
            ])  # fmt: skip


def print_progress(done: int, total: int, stream=sys.stderr) -> None:
    """A one-line progress bar on a terminal."""
    width = 30
    filled = round(width * done / max(total, 1))
    stream.write(f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
    if done >= total:
        stream.write("\n")
    stream.flush()
