"""Headless video of a run directory (zmpwalk.video), `zmpwalk render` and `run --video`."""

import subprocess
import sys
from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest

from synthetic_run import DURATION, PERIOD, write_synthetic_run
from zmpwalk import video
from zmpwalk.errors import UsageError

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    write_synthetic_run(out)
    return out


def _frames(path: Path) -> tuple[tuple[int, int], float, list[np.ndarray]]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]
    return (w, h), meta["fps"], frames


def test_render_writes_real_time_frames_that_show_the_scene(run_dir, tmp_path):
    fps = 10
    stats = video.render_run(run_dir, tmp_path / "small.mp4", fps=fps, width=96, height=72)
    assert stats.backend in video.BACKENDS
    n, seconds = imageio_ffmpeg.count_frames_and_secs(str(stats.path))
    assert n == stats.frames == round(DURATION * fps)
    assert abs(seconds - DURATION) <= 1.0 / fps  # real time within one frame
    size, rate, frames = _frames(stats.path)
    assert size == (96, 72) and rate == pytest.approx(fps)
    # an empty or failed render is one colour (std ≈ 0, codec noise a few levels); the robot,
    # the floor's grid and the sky give tens
    assert min(float(f.std()) for f in frames) > 10.0
    assert not list(tmp_path.glob(".*part*"))  # written under a temporary name, renamed


def test_overlays_are_the_zmps_the_polygon_and_the_push(run_dir):
    import zmpwalk.video as v

    model = mujoco.MjModel.from_binary_path(str(run_dir / "model.mjb"))
    data = mujoco.MjData(model)
    with np.load(run_dir / "timeseries.npz") as npz:
        ts = {k: npz[k] for k in npz.files}
    scene = mujoco.MjvScene(model, maxgeom=50)
    for tick, pushes in ((100, 0), (round(0.55 / PERIOD), 1)):  # before and during the push
        scene.ngeom = 0
        mujoco.mj_kinematics(model, data)
        v._draw_overlays(scene, ts, tick, data)
        kinds = [int(scene.geoms[i].type) for i in range(scene.ngeom)]
        assert kinds.count(mujoco.mjtGeom.mjGEOM_CYLINDER) == 2  # reference and measured ZMP
        assert kinds.count(mujoco.mjtGeom.mjGEOM_CAPSULE) == 4  # the 4 edges of the polygon
        assert kinds.count(mujoco.mjtGeom.mjGEOM_ARROW) == pushes
        disc = scene.geoms[0]
        np.testing.assert_allclose(disc.pos[:2], ts["zmp_ref"][tick], atol=1e-6)


def test_trunk_is_the_free_joint_s_body():
    from zmpwalk.robot import load_robot

    for name in ("biped", "quadruped"):
        model = load_robot(name).model
        trunk = video.trunk_body(model)
        (free,) = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
        assert trunk == model.jnt_bodyid[free] != 0
        assert model.body_parentid[trunk] == 0  # a child of the world


def test_frame_times_sample_the_ticks_in_real_time():
    t = np.arange(750) * PERIOD  # 1.5 s
    times, rows = video.frame_times(t, 30)
    assert len(times) == 45
    np.testing.assert_allclose(np.diff(times), 1 / 30)
    assert np.all(t[rows] <= times + 1e-9) and np.all(times - t[rows] < PERIOD)


def test_no_headless_opengl_is_one_line_naming_the_packages(monkeypatch):
    video.gl_backend.cache_clear()
    monkeypatch.delitem(sys.modules, "OpenGL", raising=False)
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(video, "_probe", lambda backend: f"no {backend} library")
    try:
        with pytest.raises(UsageError, match=r"libegl1.*libosmesa6") as info:
            video.gl_backend()
    finally:
        video.gl_backend.cache_clear()
    assert "egl: no egl library; osmesa: no osmesa library" in str(info.value)


def test_render_cli_rejects_bad_input(run_dir, tmp_path):
    for args in ([str(tmp_path / "nothing")], [str(run_dir), "--fps", "0"],
                 [str(run_dir), "--width", "33"]):  # fmt: skip
        done = subprocess.run([sys.executable, "-m", "zmpwalk", "render", *args],
                              capture_output=True, text=True)  # fmt: skip
        assert done.returncode == 2, args
        assert done.stderr.startswith("zmpwalk: error:") and done.stderr.count("\n") == 1


@pytest.mark.slow
def test_run_with_video_writes_figure_and_mp4(tmp_path):
    out = tmp_path / "stand"
    done = subprocess.run(
        [sys.executable, "-m", "zmpwalk", "run", str(REPO / "scenarios" / "biped_stand.toml"),
         "--set", "duration=1", "--no-record", "--video", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert "summary.png" in done.stdout and "video.mp4" in done.stdout
    assert (out / "summary.png").stat().st_size > 50_000
    n, seconds = imageio_ffmpeg.count_frames_and_secs(str(out / "video.mp4"))
    assert n == 30 and abs(seconds - 1.0) <= 1 / 30  # 1 s at the default 30 fps
