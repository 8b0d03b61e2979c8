"""Run directories: what ``zmpwalk run`` and ``zmpwalk reproduce`` leave on disk.

``run``: ``summary.json``, ``timeseries.npz``, ``model.mjb``, ``scenario.toml`` (the resolved
scenario, overrides applied), ``robot.json`` (the resolved robot description, docs/robots.md)
and ``recording.rrd`` (written by the recorder to a staging name, moved into place by
:func:`write_run_dir`); the summary figure and the video are written by their producers
(:data:`RUN_FILES` names them all). ``reproduce``:
``summary.json``, ``timeseries.npz``, plus the figure and recording written by their producers.
Every file is written to a temporary name in the same directory and renamed into place, so a
crash never leaves a half-written file under the final name.

A directory holds one run: :func:`write_run_dir` removes the run files an earlier run left
there that this run does not write (a ``recording.rrd`` beside a ``--no-record`` run's summary
would describe another run). Files that are not run files, the user's own, are left alone.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from zmpwalk.errors import UsageError
from zmpwalk.results import RunResult, json_safe

if TYPE_CHECKING:
    from zmpwalk.scenario import Scenario

__all__ = [
    "FIGURE_FILE",
    "MODEL_FILE",
    "RECORDING_FILE",
    "ROBOT_FILE",
    "RUN_FILES",
    "SCENARIO_FILE",
    "SUMMARY_FILE",
    "TIMESERIES_FILE",
    "VIDEO_FILE",
    "clear_run_files",
    "prepare_out_dir",
    "staged_recording",
    "write_reproduction_dir",
    "write_run_dir",
]

SUMMARY_FILE = "summary.json"
TIMESERIES_FILE = "timeseries.npz"
MODEL_FILE = "model.mjb"
SCENARIO_FILE = "scenario.toml"
ROBOT_FILE = "robot.json"
RECORDING_FILE = "recording.rrd"
FIGURE_FILE = "summary.png"
VIDEO_FILE = "video.mp4"

RUN_FILES = (
    SUMMARY_FILE,
    TIMESERIES_FILE,
    RECORDING_FILE,
    MODEL_FILE,
    SCENARIO_FILE,
    ROBOT_FILE,
    FIGURE_FILE,
    VIDEO_FILE,
)
"""Every file a run directory can hold; a new run in the directory replaces or removes each."""


def prepare_out_dir(out_dir: str | os.PathLike, option: str = "--out") -> bool:
    """Make sure ``out_dir`` is a directory this process can write, before anything runs.

    Creates it (and its parents) when missing.

    Returns:
        Whether it was created here (an interrupted run removes it again if still empty).

    Raises:
        UsageError: ``out_dir`` names an existing file, cannot be created, or is not writable
            (the message names the option, the path and the reason).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{option} {out}: an existing file, not a directory")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a parent is a file, no permission, read-only file system
        raise UsageError(f"{option} {out}: cannot create the directory: {exc.strerror}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {out}: the directory is not writable")
    return created


def staged_recording(out_dir: str | os.PathLike) -> Path:
    """Where a run's recorder writes before :func:`write_run_dir` moves the file into place
    (a hidden name: an interrupted or failed run never leaves a ``recording.rrd``)."""
    return Path(out_dir) / f".{RECORDING_FILE}.staged"


def clear_run_files(out_dir: str | os.PathLike, keep: Collection[str] = ()) -> None:
    """Remove the run files (:data:`RUN_FILES`) in ``out_dir`` except those named in ``keep``,
    and the temporary files of interrupted writes; nothing else is touched."""
    out = Path(out_dir)
    for name in RUN_FILES:
        if name not in keep:
            with contextlib.suppress(FileNotFoundError):
                (out / name).unlink()
        for leftover in out.glob(f".{name}.*.part"):  # _atomic_write's, from a killed write
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()


def _atomic_write(path: Path, write: Callable[[IO[bytes], str], None]) -> None:
    """Call ``write(file, temp_name)`` on a temporary file, then rename it to ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 would hide the run from others
        with os.fdopen(fd, "wb") as fh:
            write(fh, tmp)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0o022)  # (reading the mask means setting it: put it back at once)
    os.umask(mask)
    return mask


def _write_summary(out: Path, summary: Mapping[str, Any]) -> None:
    text = json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n"
    _atomic_write(out / SUMMARY_FILE, lambda fh, _: fh.write(text.encode()))


def _write_timeseries(out: Path, timeseries: Mapping[str, np.ndarray]) -> None:
    arrays = {str(k): np.asarray(v) for k, v in timeseries.items()}
    _atomic_write(out / TIMESERIES_FILE, lambda fh, _: np.savez_compressed(fh, **arrays))


def write_run_dir(
    out_dir: str | os.PathLike,
    result: RunResult,
    scenario: Scenario,
    *,
    recording: str | os.PathLike | None = None,
) -> Path:
    """Write a closed-loop run's files into ``out_dir`` (created if needed).

    Writes ``summary.json`` (indent 2, no NaN), ``timeseries.npz`` (compressed),
    ``model.mjb`` (when ``result.model`` is not None), ``scenario.toml`` (the resolved
    scenario; ``load_scenario`` reads it back to an equal one) and ``robot.json`` (when
    ``result.robot`` is not None), and moves ``recording``, the
    run's finished ``.rrd`` file, to ``recording.rrd`` (from a path in the same file system,
    e.g. :func:`staged_recording`; a recorder that wrote ``recording.rrd`` itself passes that
    path). The run files an earlier run left in ``out_dir`` that this run does not write are
    removed first (:func:`clear_run_files`): with ``recording=None`` (a run without one) an
    old ``recording.rrd`` too.

    Returns:
        The run directory.
    """
    from zmpwalk.scenario import scenario_to_toml

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {SUMMARY_FILE, TIMESERIES_FILE, SCENARIO_FILE}
    if result.model is not None:
        written.add(MODEL_FILE)
    if result.robot is not None:
        written.add(ROBOT_FILE)
    if recording is not None:
        written.add(RECORDING_FILE)
    clear_run_files(out, keep=written)
    _write_summary(out, result.summary)
    _write_timeseries(out, result.timeseries)
    if result.model is not None:
        import mujoco

        def save_model(_fh: IO[bytes], tmp: str) -> None:
            mujoco.mj_saveModel(result.model, tmp, None)

        _atomic_write(out / MODEL_FILE, save_model)
    toml_text = scenario_to_toml(scenario).encode()
    _atomic_write(out / SCENARIO_FILE, lambda fh, _: fh.write(toml_text))
    if result.robot is not None:
        robot_text = json.dumps(json_safe(result.robot), indent=2, allow_nan=False) + "\n"
        _atomic_write(out / ROBOT_FILE, lambda fh, _: fh.write(robot_text.encode()))
    if recording is not None:
        os.replace(recording, out / RECORDING_FILE)
    return out


def write_reproduction_dir(
    out_dir: str | os.PathLike,
    summary: Mapping[str, Any],
    timeseries: Mapping[str, np.ndarray],
) -> Path:
    """Write a model-only reproduction's ``summary.json`` and ``timeseries.npz``.

    Keys of ``timeseries`` are ``<method>/t``, ``<method>/x``, ... (README). The figure
    and the recording are written by their producers into the same directory.

    Returns:
        The directory.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_summary(out, summary)
    _write_timeseries(out, timeseries)
    return out
