#!/usr/bin/env python
"""Render the README's picture: frames of a walk, from a run directory, headless.

Loads the run's ``model.mjb`` (the model actually simulated) and its ``timeseries.npz``, sets
the logged ``qpos`` of a few instants and renders each with MuJoCo's offscreen renderer
(``MUJOCO_GL=egl`` needs no display), the camera following the trunk from the side and in
front; the frames are placed side by side in one PNG.

Usage:
    zmpwalk run biped_walk --out runs/biped_walk
    python scripts/gen_readme_image.py runs/biped_walk --out docs/img/walk.png
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np


def render_frames(run_dir: Path, times, width: int, height: int) -> list[np.ndarray]:
    model = mujoco.MjModel.from_binary_path(str(run_dir / "model.mjb"))
    ts = np.load(run_dir / "timeseries.npz")
    data = mujoco.MjData(model)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.elevation, camera.azimuth = 3.0, -14.0, 135.0
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for t in times:
            k = int(np.clip(np.searchsorted(ts["t"], t), 0, len(ts["t"]) - 1))
            data.qpos[:] = ts["qpos"][k]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = [*ts["cog"][k][:2], 0.6]
            renderer.update_scene(data, camera)
            # the floor's shadow map aliases at this distance: flat shading reads better
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
            frames.append(renderer.render())
    return frames


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/img/walk.png"))
    ap.add_argument("--times", type=float, nargs="+", default=[3.0, 3.35, 3.7],
                    help="instants to render [s]")  # fmt: skip
    ap.add_argument("--size", type=int, nargs=2, default=[420, 480], metavar=("W", "H"))
    args = ap.parse_args(argv)
    frames = render_frames(args.run_dir, args.times, *args.size)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.imsave(args.out, np.concatenate(frames, axis=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
