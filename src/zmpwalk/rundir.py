"""Run directories: what ``zmpwalk run`` and ``zmpwalk reproduce`` leave on disk.

``run``: ``summary.json``, ``timeseries.npz``, ``model.mjb``, ``scenario.toml`` (the resolved
scenario, overrides applied), ``robot.json`` (the resolved robot description, docs/robots.md)
and ``recording.rrd`` (written by the recorder). ``reproduce``:
``summary.json``, ``timeseries.npz``, plus the figure and recording written by their producers.
Every file is written to a temporary name in the same directory and renamed into place, so a
crash never leaves a half-written file under the final name.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from zmpwalk.results import RunResult, json_safe

if TYPE_CHECKING:
    from zmpwalk.scenario import Scenario

__all__ = [
    "MODEL_FILE",
    "ROBOT_FILE",
    "SCENARIO_FILE",
    "SUMMARY_FILE",
    "TIMESERIES_FILE",
    "write_reproduction_dir",
    "write_run_dir",
]

SUMMARY_FILE = "summary.json"
TIMESERIES_FILE = "timeseries.npz"
MODEL_FILE = "model.mjb"
SCENARIO_FILE = "scenario.toml"
ROBOT_FILE = "robot.json"
RECORDING_FILE = "recording.rrd"


def _atomic_write(path: Path, write: Callable[[IO[bytes], str], None]) -> None:
    """Call ``write(file, temp_name)`` on a temporary file, then rename it to ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh, tmp)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _write_summary(out: Path, summary: Mapping[str, Any]) -> None:
    text = json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n"
    _atomic_write(out / SUMMARY_FILE, lambda fh, _: fh.write(text.encode()))


def _write_timeseries(out: Path, timeseries: Mapping[str, np.ndarray]) -> None:
    arrays = {str(k): np.asarray(v) for k, v in timeseries.items()}
    _atomic_write(out / TIMESERIES_FILE, lambda fh, _: np.savez_compressed(fh, **arrays))


def write_run_dir(out_dir: str | os.PathLike, result: RunResult, scenario: Scenario) -> Path:
    """Write a closed-loop run's files into ``out_dir`` (created if needed).

    Writes ``summary.json`` (indent 2, no NaN), ``timeseries.npz`` (compressed),
    ``model.mjb`` (when ``result.model`` is not None), ``scenario.toml`` (the resolved
    scenario; ``load_scenario`` reads it back to an equal one) and ``robot.json`` (when
    ``result.robot`` is not None).

    Returns:
        The run directory.
    """
    from zmpwalk.scenario import scenario_to_toml

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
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
    return out


def write_reproduction_dir(
    out_dir: str | os.PathLike,
    summary: Mapping[str, Any],
    timeseries: Mapping[str, np.ndarray],
) -> Path:
    """Write a model-only reproduction's ``summary.json`` and ``timeseries.npz``.

    Keys of ``timeseries`` are ``<method>/t``, ``<method>/x``, ... (DESIGN.md §5). The figure
    and the recording are written by their producers into the same directory.

    Returns:
        The directory.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _write_summary(out, summary)
    _write_timeseries(out, timeseries)
    return out
