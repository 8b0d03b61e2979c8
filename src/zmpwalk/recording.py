"""Recorders: where a run's time series go. The only module that imports Rerun.

The control loop takes a :class:`Recorder` and calls its batched methods once per signal (never
once per tick): :class:`NullRecorder` (the default everywhere) drops everything,
:class:`RerunRecorder` writes a Rerun ``.rrd`` file. Time is the ``"time"`` timeline, a
duration in seconds of simulated time.

Example::

    with RerunRecorder("runs/demo/recording.rrd") as rec:
        rec.series("zmp/measured", t, zmp, names=["x", "y"])
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["TIMELINE", "NullRecorder", "Recorder", "RerunRecorder"]

TIMELINE = "time"
"""Name of the timeline every recorder logs on: simulated time [s]."""


def _as_series(times: ArrayLike, values: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(times, dtype=float)  # (K,)
    v = np.asarray(values, dtype=float)  # (K,) or (K, n)
    if t.ndim != 1:
        raise ValueError(f"times must have shape (K,), got {t.shape}")
    if v.ndim not in (1, 2) or v.shape[0] != t.shape[0]:
        raise ValueError(
            f"values must have shape ({t.shape[0]},) or ({t.shape[0]}, n), got {v.shape}"
        )
    return t, v


def _as_points(times: ArrayLike, points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(times, dtype=float)  # (K,)
    p = np.asarray(points, dtype=float)  # (K, 2) or (K, 3)
    if t.ndim != 1:
        raise ValueError(f"times must have shape (K,), got {t.shape}")
    if p.ndim != 2 or p.shape[0] != t.shape[0] or p.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape ({t.shape[0]}, 2 or 3), got {p.shape}")
    return t, p


class Recorder:
    """Interface of every recorder (and a usable no-op base). A context manager.

    Methods are batched: one call carries a whole signal over K instants.
    """

    def series(
        self,
        entity_path: str,
        times: ArrayLike,
        values: ArrayLike,
        names: Sequence[str] | None = None,
    ) -> None:
        """Record scalar series at ``entity_path``.

        Args:
            entity_path: Where the series live (``"zmp/margin"``).
            times: Instants [s], shape (K,).
            values: Values, shape (K,) for one series or (K, n) for n series.
            names: Legend names of the n series (optional).
        """
        _as_series(times, values)

    def points_series(self, entity_path: str, times: ArrayLike, points: ArrayLike) -> None:
        """Record one moving point: ``points[k]`` at ``times[k]``, shape (K, 2) or (K, 3) [m]."""
        _as_points(times, points)

    def text(self, entity_path: str, text: str) -> None:
        """Record a static (timeless) Markdown text document."""

    def close(self) -> None:
        """Flush and release the recording. Safe to call twice."""

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class NullRecorder(Recorder):
    """Records nothing (still checks shapes, so a bug shows without Rerun too)."""


class RerunRecorder(Recorder):
    """Writes a Rerun recording to an ``.rrd`` file.

    Owns an explicit ``rerun.RecordingStream`` (no global stream, no viewer spawned). Data is
    streamed to ``<path>.part`` and renamed to ``path`` by :meth:`close`, so a crashed run never
    leaves a truncated file under the final name.

    Args:
        path: The ``.rrd`` file to write (its directory is created).
        application_id: Rerun application id (groups recordings in the viewer).
        recording_name: Human-readable name of this recording (e.g. the scenario name).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        application_id: str = "zmpwalk",
        recording_name: str | None = None,
    ):
        import rerun as rr

        self._rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(self.path.name + ".part")
        self._stream: Any = rr.RecordingStream(
            application_id, recording_id=uuid.uuid4(), default_enabled=True
        )
        self._stream.save(self._partial)
        if recording_name is not None:
            self._stream.send_recording_name(recording_name)
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"recorder for {self.path} is closed")

    def _time(self, t: np.ndarray) -> Any:
        return self._rr.TimeColumn(TIMELINE, duration=t)

    def series(
        self,
        entity_path: str,
        times: ArrayLike,
        values: ArrayLike,
        names: Sequence[str] | None = None,
    ) -> None:
        self._check_open()
        t, v = _as_series(times, values)
        rr = self._rr
        n = 1 if v.ndim == 1 else v.shape[1]
        if names is not None:
            if len(names) != n:
                raise ValueError(f"{len(names)} names for {n} series at {entity_path!r}")
            self._stream.log(entity_path, rr.SeriesLines(names=list(names)), static=True)
        columns = rr.Scalars.columns(scalars=v.reshape(-1)).partition(np.full(len(t), n))
        self._stream.send_columns(entity_path, indexes=[self._time(t)], columns=columns)

    def points_series(self, entity_path: str, times: ArrayLike, points: ArrayLike) -> None:
        self._check_open()
        t, p = _as_points(times, points)
        archetype = self._rr.Points3D if p.shape[1] == 3 else self._rr.Points2D
        self._stream.send_columns(
            entity_path, indexes=[self._time(t)], columns=archetype.columns(positions=p)
        )

    def text(self, entity_path: str, text: str) -> None:
        self._check_open()
        rr = self._rr
        document = rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN)
        self._stream.log(entity_path, document, static=True)

    def close(self) -> None:
        """Flush everything to disk, close the file and move it to its final name."""
        if self._closed:
            return
        self._closed = True
        try:
            self._stream.flush()
        finally:
            self._stream.disconnect()
            with contextlib.suppress(FileNotFoundError):
                os.replace(self._partial, self.path)
