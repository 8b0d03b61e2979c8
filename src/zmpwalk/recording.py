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
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "TIMELINE",
    "Mesh",
    "NullRecorder",
    "Recorder",
    "RerunRecorder",
    "Shape",
    "walking_layout",
]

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


@dataclass(frozen=True)
class Shape:
    """A primitive in its entity's frame: ``kind`` "box" (size = half sizes), "capsule" (size
    = (radius, half length along z)) or "sphere" (size = (radius,)); position (3,) [m] and
    quaternion (4,) w-x-y-z; colour RGBA in [0, 1]."""

    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.75, 1.0)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh in its entity's frame: vertices (V, 3) [m], triangles (F, 3) indices
    into them, counter-clockwise seen from outside; colour RGBA in [0, 1]."""

    vertices: np.ndarray  # (V, 3)
    triangles: np.ndarray  # (F, 3)
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.75, 1.0)

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=np.float32)
        f = np.asarray(self.triangles, dtype=np.uint32)
        if v.ndim != 2 or v.shape[1] != 3:
            raise ValueError(f"mesh vertices must have shape (V, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"mesh triangles must have shape (F, 3), got {f.shape}")
        if f.size and int(f.max()) >= len(v):
            raise ValueError(f"mesh triangle index {int(f.max())} beyond its {len(v)} vertices")
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "triangles", f)


def _vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(V, 3) unit normals: each vertex's sum of its triangles' area-weighted normals (a vertex
    no triangle uses gets +z)."""
    a, b, c = (vertices[triangles[:, k]].astype(np.float64) for k in range(3))
    face = np.cross(b - a, c - a)  # (F, 3), length twice the area
    normals = np.zeros((len(vertices), 3))
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 0.0, normals / np.where(length > 0.0, length, 1.0), [0.0, 0.0, 1.0])


def _as_polygons(times: ArrayLike, polygons: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(times, dtype=float)
    p = np.asarray(polygons, dtype=float)
    if p.ndim != 3 or p.shape[0] != t.shape[0] or p.shape[2] not in (2, 3):
        raise ValueError(f"polygons must have shape ({t.shape[0]}, P, 2 or 3), got {p.shape}")
    return t, p


def _finite_rows(a: np.ndarray) -> np.ndarray:
    """``np.isfinite(a).all(axis=-1)`` of an (..., 3) array: the three columns and-ed (numpy's
    reduction over so short an axis cost some 2 ms per 6000 polygons, most of the call)."""
    finite = np.isfinite(a)
    return finite[..., 0] & finite[..., 1] & finite[..., 2]


def _as_arrows(times: ArrayLike, origins: ArrayLike, vectors: ArrayLike):
    t = np.asarray(times, dtype=float)
    o = np.asarray(origins, dtype=float)
    v = np.asarray(vectors, dtype=float)
    if o.shape != v.shape or o.ndim != 3 or o.shape[0] != t.shape[0] or o.shape[2] != 3:
        raise ValueError(
            f"origins and vectors must both have shape ({t.shape[0]}, n, 3), got {o.shape} "
            f"and {v.shape}"
        )
    return t, o, v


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

    def shapes(self, entity_path: str, shapes: Sequence[Shape]) -> None:
        """Record static geometry in an entity's own frame (boxes, capsules, spheres)."""

    def meshes(self, entity_path: str, meshes: Sequence[Mesh]) -> None:
        """Record static triangle meshes in an entity's own frame (one entity for them all)."""

    def poses(
        self, entity_path: str, times: ArrayLike, positions: ArrayLike, quaternions: ArrayLike
    ) -> None:
        """Record an entity's pose over time: positions (K, 3) [m], quaternions (K, 4) w-x-y-z."""
        t, _ = _as_points(times, positions)
        q = np.asarray(quaternions, dtype=float)
        if q.shape != (len(t), 4):
            raise ValueError(f"quaternions must have shape ({len(t)}, 4), got {q.shape}")

    def polygons_series(self, entity_path: str, times: ArrayLike, polygons: ArrayLike) -> None:
        """Record one closed polygon per instant: (K, P, 2 or 3), rows NaN-padded [m]."""
        _as_polygons(times, polygons)

    def strips_series(self, entity_path: str, times: ArrayLike, strips: ArrayLike) -> None:
        """Record one open polyline per instant: (K, P, 3) [m] (e.g. a predicted trajectory)."""
        _as_polygons(times, strips)

    def outlines(self, entity_path: str, polygons: Sequence[ArrayLike]) -> None:
        """Record static closed polygons (each (P, 2 or 3) [m]), e.g. planned footsteps."""

    def arrows_series(
        self, entity_path: str, times: ArrayLike, origins: ArrayLike, vectors: ArrayLike
    ) -> None:
        """Record n arrows per instant: origins and vectors (K, n, 3); NaN rows are skipped."""
        _as_arrows(times, origins, vectors)

    def layout(self, blueprint: Any) -> None:
        """Record the default layout (a description the recorder understands; see
        :func:`walking_layout`)."""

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

    def shapes(self, entity_path: str, shapes: Sequence[Shape]) -> None:
        self._check_open()
        rr = self._rr

        def xyzw(q):
            return [q[1], q[2], q[3], q[0]]

        def rgba(c):
            return [round(255 * x) for x in c]

        boxes = [x for x in shapes if x.kind == "box"]
        caps = [x for x in shapes if x.kind == "capsule"]
        balls = [x for x in shapes if x.kind == "sphere"]
        if boxes:
            self._stream.log(f"{entity_path}/boxes", rr.Boxes3D(
                half_sizes=[b.size for b in boxes], centers=[b.position for b in boxes],
                quaternions=[xyzw(b.quaternion) for b in boxes],
                colors=[rgba(b.rgba) for b in boxes], fill_mode="solid",
            ), static=True)  # fmt: skip
        if caps:
            # a Rerun capsule runs along its +z from the origin; a MuJoCo one is centred
            tips = []
            for c in caps:
                rot = _quat_matrix(c.quaternion)
                tips.append(np.asarray(c.position) - rot[:, 2] * c.size[1])
            self._stream.log(f"{entity_path}/capsules", rr.Capsules3D(
                lengths=[2 * c.size[1] for c in caps], radii=[c.size[0] for c in caps],
                translations=tips, quaternions=[xyzw(c.quaternion) for c in caps],
                colors=[rgba(c.rgba) for c in caps],
            ), static=True)  # fmt: skip
        if balls:
            self._stream.log(f"{entity_path}/spheres", rr.Ellipsoids3D(
                half_sizes=[[b.size[0]] * 3 for b in balls], centers=[b.position for b in balls],
                colors=[rgba(b.rgba) for b in balls], fill_mode="solid",
            ), static=True)  # fmt: skip

    def meshes(self, entity_path: str, meshes: Sequence[Mesh]) -> None:
        self._check_open()
        if not meshes:
            return
        # one Mesh3D for all of them: the triangles re-indexed into the stacked vertices, the
        # colours per vertex
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        vertices = np.concatenate([m.vertices for m in meshes])
        triangles = np.concatenate(
            [m.triangles + np.uint32(o) for m, o in zip(meshes, offsets, strict=True)]
        )
        colors = np.concatenate([
            np.tile(np.round(255 * np.asarray(m.rgba)).astype(np.uint8), (len(m.vertices), 1))
            for m in meshes
        ])  # fmt: skip
        self._stream.log(f"{entity_path}/meshes", self._rr.Mesh3D(
            vertex_positions=vertices, triangle_indices=triangles,
            vertex_normals=_vertex_normals(vertices, triangles).astype(np.float32),
            vertex_colors=colors,
        ), static=True)  # fmt: skip

    def poses(self, entity_path, times, positions, quaternions) -> None:
        self._check_open()
        t, p = _as_points(times, positions)
        q = np.asarray(quaternions, dtype=float)
        columns = self._rr.Transform3D.columns(translation=p, quaternion=q[:, [1, 2, 3, 0]])
        self._stream.send_columns(entity_path, indexes=[self._time(t)], columns=columns)

    def polygons_series(self, entity_path, times, polygons) -> None:
        self._check_open()
        t, p = _as_polygons(times, polygons)
        if p.shape[2] == 2:
            p = np.concatenate([p, np.zeros((*p.shape[:2], 1))], axis=2)
        # one (K, P + 1, 3) array, converted at once: each row's vertices, then its first
        # vertex repeated to the end (closing the loop; the repeats draw nothing); a row
        # without a polygon stays NaN
        n = _finite_rows(p).sum(axis=1)  # (K,) valid vertices (NaN-padded at the end)
        closing = np.arange(p.shape[1] + 1)[None, :] >= n[:, None]  # (K, P + 1)
        strips = np.concatenate([p, p[:, :1]], axis=1)  # (K, P + 1, 3)
        np.copyto(strips, p[:, :1], where=closing[:, :, None])
        strips[n == 0] = np.nan
        columns = self._rr.LineStrips3D.columns(strips=strips).partition(np.ones(len(t), int))
        self._stream.send_columns(entity_path, indexes=[self._time(t)], columns=columns)

    def strips_series(self, entity_path: str, times: ArrayLike, strips: ArrayLike) -> None:
        self._check_open()
        t, p = _as_polygons(times, strips)
        if p.shape[2] == 2:
            p = np.concatenate([p, np.zeros((*p.shape[:2], 1))], axis=2)
        columns = self._rr.LineStrips3D.columns(strips=p).partition(np.ones(len(t), int))
        self._stream.send_columns(entity_path, indexes=[self._time(t)], columns=columns)

    def outlines(self, entity_path: str, polygons: Sequence[ArrayLike]) -> None:
        self._check_open()
        strips = []
        for poly in polygons:
            p = np.asarray(poly, dtype=float)
            if p.shape[1] == 2:
                p = np.column_stack([p, np.zeros(len(p))])
            strips.append(np.vstack([p, p[:1]]))
        self._stream.log(entity_path, self._rr.LineStrips3D(strips), static=True)

    def arrows_series(self, entity_path, times, origins, vectors) -> None:
        self._check_open()
        t, o, v = _as_arrows(times, origins, vectors)
        ok = _finite_rows(o) & _finite_rows(v)  # (K, n)
        columns = self._rr.Arrows3D.columns(origins=o[ok], vectors=v[ok]).partition(ok.sum(axis=1))
        self._stream.send_columns(entity_path, indexes=[self._time(t)], columns=columns)

    def layout(self, blueprint: Any) -> None:
        self._check_open()
        self._stream.send_blueprint(_blueprint(blueprint))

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


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def walking_layout() -> dict:
    """The default layout of a run's recording, as data (the recorder builds the blueprint):
    the robot in 3D, the feet and ZMPs from above, the ZMP x and y reference against
    measured, and the solver panel."""
    return {
        "3d": ("world",),
        "top": (
            "world/support",
            "world/zmp",
            "world/zmp_reference",
            "world/com",
            "world/plan",
            "world/footsteps",
        ),
        "zmp_x": ("zmp/reference/x", "zmp/measured/x"),
        "zmp_y": ("zmp/reference/y", "zmp/measured/y"),
        "solver": ("solver",),
        "scenario": "scenario",
    }


def _blueprint(layout: dict):
    import rerun.blueprint as rrb

    top = rrb.Spatial3DView(
        name="from above: support, ZMP, CoG",
        origin="/world",
        contents=[f"+ /{p}/**" for p in layout["top"]],
        eye_controls=rrb.EyeControls3D(
            position=(0.0, 0.0, 6.0), look_target=(0.0, 0.0, 0.0), eye_up=(1.0, 0.0, 0.0)
        ),
    )
    zmp = rrb.TimeSeriesView(
        name="ZMP x, y: reference vs measured",
        origin="/zmp",
        contents=["+ /zmp/reference", "+ /zmp/measured"],
    )
    left = rrb.Vertical(rrb.Spatial3DView(name="robot", origin="/world"), top)
    right = rrb.Vertical(
        zmp,
        rrb.TimeSeriesView(name="solver: time and residual", origin="/solver"),
        rrb.TextDocumentView(name="scenario", origin=f"/{layout['scenario']}"),
    )
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]), collapse_panels=True)
