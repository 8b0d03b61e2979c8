"""An MP4 of a run directory, rendered headless by MuJoCo's offscreen renderer.

The frames replay ``timeseries.npz``'s ``qpos`` in the run's ``model.mjb`` (the model actually
simulated) at real time: frame i shows the state at ``t[0] + i / fps``, so a run of D seconds
gives ``round(D · fps)`` frames. A tracking camera follows the floating base's body (the body
of the model's free joint). Drawn into the scene: the reference ZMP (blue disc), the measured
ZMP (red disc), the measured support polygon (yellow outline on the ground) and pushes (orange
arrows at the pushed body, 2 mm per N).

Headless OpenGL: ``MUJOCO_GL`` if set to ``egl`` or ``osmesa``, else EGL if it works, else
OSMesa; each is probed in a child process first, because PyOpenGL binds one platform per
process at its import and a failed attempt could not be undone. Needed system packages
(Debian): ``libegl1``, ``libopengl0`` and Mesa's ``libegl-mesa0`` and ``libgl1-mesa-dri`` (its
software renderer, for machines without a GPU) for EGL, or ``libosmesa6`` for OSMesa.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from zmpwalk.errors import UsageError

if TYPE_CHECKING:
    import mujoco

__all__ = ["VIDEO_FILE", "RenderStats", "frame_times", "gl_backend", "render_run", "trunk_body"]

VIDEO_FILE = "video.mp4"
BACKENDS = ("egl", "osmesa")
SYSTEM_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 (EGL) or libosmesa6 (OSMesa)"
PUSH_SCALE = 2e-3  # [m per N] push arrow length
ZMP_RADIUS = 0.025  # [m] disc drawn at a ZMP
_PROBE = (
    "import mujoco, os\n"
    "from importlib import import_module\n"
    "ctx = import_module('mujoco.' + os.environ['MUJOCO_GL']).GLContext(16, 16)\n"
    "ctx.make_current()\n"
    "ctx.free()\n"
)


@dataclass(frozen=True)
class RenderStats:
    """How a render went.

    Attributes:
        path: The MP4 written.
        frames: Frames encoded.
        wall_time: Rendering and encoding time [s].
        backend: The OpenGL platform used (``egl`` or ``osmesa``).
    """

    path: Path
    frames: int
    wall_time: float
    backend: str

    @property
    def frames_per_second(self) -> float:
        """Frames rendered and encoded per second of wall time."""
        return self.frames / self.wall_time if self.wall_time > 0 else float("inf")


def _probe(backend: str) -> str | None:
    """None if an offscreen ``backend`` context can be made here, else the reason (one line)."""
    env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                              text=True, timeout=60)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if done.returncode == 0:
        return None
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {done.returncode}"


@functools.cache
def gl_backend() -> str:
    """The headless OpenGL platform to render with (see the module docstring).

    Raises:
        UsageError: Neither EGL nor OSMesa can make a context; names the system packages.
    """
    bound = os.environ.get("PYOPENGL_PLATFORM", "").lower()
    if "OpenGL" in sys.modules:  # PyOpenGL is loaded: its platform is fixed in this process
        if bound in BACKENDS:
            return bound
        raise UsageError(
            f"PyOpenGL is already loaded for platform {bound or 'default'!r} in this process; "
            "headless rendering needs egl or osmesa: set MUJOCO_GL=egl before importing mujoco"
        )
    requested = os.environ.get("MUJOCO_GL", "").lower()
    candidates = (requested,) if requested in BACKENDS else BACKENDS
    if bound in BACKENDS:
        candidates = tuple(c for c in candidates if c == bound) or (bound,)
    reasons = []
    for backend in candidates:
        reason = _probe(backend)
        if reason is None:
            return backend
        reasons.append(f"{backend}: {reason}")
    raise UsageError(
        f"no headless OpenGL for rendering ({'; '.join(reasons)}); install the system "
        f"packages {SYSTEM_PACKAGES}, e.g. apt-get install -y libegl1 libegl-mesa0 "
        "libgl1-mesa-dri libopengl0"
    )


def _gl_context(backend: str, width: int, height: int):
    from importlib import import_module

    return import_module(f"mujoco.{backend}").GLContext(width, height)


def trunk_body(model: mujoco.MjModel) -> int:
    """The floating base: the body of the model's free joint (the world body if none)."""
    import mujoco

    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    return int(model.jnt_bodyid[free[0]]) if free.size else 0


def frame_times(t: np.ndarray, fps: int) -> tuple[np.ndarray, np.ndarray]:
    """The video's frame times and, for each, the row of ``t`` it shows.

    Args:
        t: (K,) tick times [s], increasing; the run lasts K ticks of ``t[1] - t[0]``.
        fps: Frames per second.

    Returns:
        Frame times (F,) [s] with F = round(duration · fps), and the last tick at or before
        each (F,).
    """
    if len(t) == 0:
        return np.zeros(0), np.zeros(0, dtype=int)
    period = float(t[1] - t[0]) if len(t) > 1 else 0.0
    duration = float(t[-1] - t[0]) + period
    n = max(1, round(duration * fps))
    times = t[0] + np.arange(n) / fps
    rows = np.clip(np.searchsorted(t, times + 1e-9, side="right") - 1, 0, len(t) - 1)
    return times, rows


def _add_geom(scene, kind, size, pos, rgba, mat=None) -> object | None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    rotation = np.eye(3).ravel() if mat is None else mat
    mujoco.mjv_initGeom(geom, kind, np.asarray(size, float), np.asarray(pos, float), rotation,
                        np.asarray(rgba, np.float32))  # fmt: skip
    scene.ngeom += 1
    return geom


def _add_connector(scene, kind, width: float, a, b, rgba) -> None:
    import mujoco

    geom = _add_geom(scene, kind, np.zeros(3), np.zeros(3), rgba)
    if geom is not None:
        mujoco.mjv_connector(geom, kind, width, np.asarray(a, float), np.asarray(b, float))


def _draw_overlays(scene, ts, k: int, data) -> None:
    """Reference and measured ZMP, support polygon and pushes of tick k into ``scene``."""
    import mujoco

    lift = 0.003  # [m] above the floor, so the ground does not hide them
    disc = [ZMP_RADIUS, ZMP_RADIUS, 0.002]
    for key, rgba in (("zmp_ref", (0.1, 0.3, 1.0, 0.9)), ("zmp_measured", (1.0, 0.1, 0.1, 0.9))):
        xy = ts[key][k]
        if np.isfinite(xy).all():
            _add_geom(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, disc, [xy[0], xy[1], lift], rgba)
    poly = ts["support_polygon"][k]
    poly = poly[np.isfinite(poly).all(axis=1)]
    if len(poly) >= 2:
        ring = poly if len(poly) == 2 else np.vstack([poly, poly[:1]])
        for a, b in itertools.pairwise(ring):
            _add_connector(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, [a[0], a[1], lift],
                           [b[0], b[1], lift], (1.0, 0.85, 0.0, 1.0))  # fmt: skip
    force = ts["xfrc_applied"][k, :, :3]
    for body in np.flatnonzero(np.any(force != 0.0, axis=1)):
        start = data.xipos[body]
        _add_connector(scene, mujoco.mjtGeom.mjGEOM_ARROW, 0.02, start,
                       start + PUSH_SCALE * force[body], (1.0, 0.5, 0.0, 1.0))  # fmt: skip


def _draw_floor_grid(scene, centre, reach: float) -> None:
    """Lines every 0.25 m on the floor around ``centre``: a moving camera shows the walk's
    progress against them (the floor itself is one flat colour)."""
    import mujoco

    spacing = 0.25  # [m]
    half = spacing * math.ceil(1.5 * reach / spacing)
    rgba = (0.35, 0.4, 0.35, 1.0)
    x0 = spacing * round(centre[0] / spacing)
    y0 = spacing * round(centre[1] / spacing)
    for offset in np.arange(-half, half + 1e-9, spacing):
        _add_connector(scene, mujoco.mjtGeom.mjGEOM_LINE, 1.0, [x0 + offset, y0 - half, 0.001],
                       [x0 + offset, y0 + half, 0.001], rgba)  # fmt: skip
        _add_connector(scene, mujoco.mjtGeom.mjGEOM_LINE, 1.0, [x0 - half, y0 + offset, 0.001],
                       [x0 + half, y0 + offset, 0.001], rgba)  # fmt: skip


def _check_sizes(fps: int, width: int, height: int) -> None:
    if not 1 <= fps <= 240:
        raise UsageError(f"--fps {fps}: expected an integer from 1 to 240")
    for name, value in (("width", width), ("height", height)):
        if not 16 <= value <= 4096 or value % 2:
            raise UsageError(f"--{name} {value}: expected an even number of pixels, 16 to 4096")


def _load(run_dir: Path):
    import mujoco

    if not run_dir.is_dir():
        raise UsageError(f"{run_dir}: not a directory (expected a `zmpwalk run` directory)")
    model_path, ts_path = run_dir / "model.mjb", run_dir / "timeseries.npz"
    for path in (model_path, ts_path):
        if not path.is_file():
            raise UsageError(f"{path}: missing (expected a complete `zmpwalk run` directory)")
    try:
        model = mujoco.MjModel.from_binary_path(str(model_path))
    except Exception as exc:  # MuJoCo raises ValueError or its own errors on a bad file
        raise UsageError(f"{model_path}: not a MuJoCo binary model ({exc})") from None
    try:
        with np.load(ts_path) as npz:
            keys = ("t", "qpos", "zmp_ref", "zmp_measured", "support_polygon", "xfrc_applied")
            missing = [k for k in keys if k not in npz.files]
            if missing:
                raise UsageError(f"{ts_path}: lacks {', '.join(missing)}")
            ts = {k: npz[k] for k in keys}
    except (OSError, ValueError) as exc:
        raise UsageError(f"{ts_path}: unreadable ({exc})") from None
    if ts["qpos"].ndim != 2 or ts["qpos"].shape[1] != model.nq or len(ts["t"]) == 0:
        raise UsageError(
            f"{ts_path}: qpos {ts['qpos'].shape} does not fit {model_path} (nq = {model.nq}) "
            "or the run has no ticks"
        )
    return model, ts


def render_run(
    run_dir: str | os.PathLike,
    out: str | os.PathLike | None = None,
    *,
    fps: int = 30,
    width: int = 640,
    height: int = 480,
    progress: Callable[[int, int], None] | None = None,
) -> RenderStats:
    """Render a run directory's ``model.mjb`` and ``timeseries.npz`` to an MP4.

    Args:
        run_dir: A ``zmpwalk run`` directory.
        out: The MP4 to write (default ``run_dir/video.mp4``); written under a temporary name
            and renamed into place.
        fps: Frames per second of real (simulated) time.
        width, height: Frame size [px], even.
        progress: Called as ``progress(frames_done, frames_total)`` while rendering.

    Returns:
        What was written and how fast (:class:`RenderStats`).

    Raises:
        UsageError: A missing or incomplete run directory, bad sizes, or no headless OpenGL.
    """
    _check_sizes(fps, width, height)
    run_dir = Path(run_dir)
    path = Path(out) if out is not None else run_dir / VIDEO_FILE
    if not path.parent.is_dir():
        raise UsageError(f"{path}: its directory does not exist")
    model, ts = _load(run_dir)
    backend = gl_backend()

    import imageio_ffmpeg
    import mujoco

    wall0 = time.perf_counter()
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    context = _gl_context(backend, width, height)
    context.make_current()
    mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100.value)
    mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, mjr)
    scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 400)
    # software OpenGL spends most of a frame on shadows and reflections; the video needs neither
    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    option, perturb = mujoco.MjvOption(), mujoco.MjvPerturb()
    # the robot drawn see-through, so the ZMP and the support polygon under its feet show
    option.flags[mujoco.mjtVisFlag.mjVIS_TRANSPARENT] = 1
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = trunk_body(model)
    data.qpos[:] = ts["qpos"][0]
    mujoco.mj_kinematics(model, data)
    # frame the robot by its size at the start: its bodies' extent, from the floor up
    bodies = data.xpos[1:]
    size = max(np.ptp(bodies[:, 0]), np.ptp(bodies[:, 1]), bodies[:, 2].max()) if len(bodies) else 1
    camera.distance = max(0.5, 2.4 * float(size))
    camera.elevation = -20.0
    camera.azimuth = 110.0  # looking along +y, a little back: a walk along +x goes right
    rect = mujoco.MjrRect(0, 0, width, height)
    rgb = np.empty((height, width, 3), dtype=np.uint8)

    times, rows = frame_times(ts["t"], fps)
    tmp = path.with_name(f".{path.stem}.part{path.suffix or '.mp4'}")
    writer = imageio_ffmpeg.write_frames(
        str(tmp), (width, height), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
        macro_block_size=2, quality=7, ffmpeg_log_level="error",
    )  # fmt: skip
    try:
        writer.send(None)  # start ffmpeg
        for i, k in enumerate(rows):
            data.qpos[:] = ts["qpos"][k]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)  # the tracking camera looks at the subtree's CoM
            mujoco.mj_camlight(model, data)
            mujoco.mjv_updateScene(model, data, option, perturb, camera,
                                   mujoco.mjtCatBit.mjCAT_ALL.value, scene)  # fmt: skip
            _draw_floor_grid(scene, data.xpos[camera.trackbodyid], camera.distance)
            _draw_overlays(scene, ts, int(k), data)
            mujoco.mjr_render(rect, scene, mjr)
            mujoco.mjr_readPixels(rgb, None, rect, mjr)
            writer.send(np.ascontiguousarray(rgb[::-1]))  # OpenGL rows are bottom-up
            if progress is not None:
                progress(i + 1, len(rows))
        writer.close()
        os.replace(tmp, path)
    finally:
        writer.close()
        tmp.unlink(missing_ok=True)
        mjr.free()
        context.free()
    return RenderStats(path, len(times), time.perf_counter() - wall0, backend)
