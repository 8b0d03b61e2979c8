"""What a closed-loop run puts in its recording (through a :class:`~zmpwalk.recording.Recorder`).

One batched call per signal, after the loop (the loop itself never waits on the recorder):

- ``world/robot/<body>``: the body's boxes, capsules and spheres and its meshes (one
  ``meshes`` entity, each geom's vertices placed in the body's frame, coloured by its material
  or rgba), static in the body's frame, and the body's pose every tick (bodies are separate
  entities); only the geoms of the groups MuJoCo's viewer shows by default (0-2), so a
  published model's hidden collision primitives (group 3) stay out of its visual meshes;
  ``world/floor``: the ground;
- ``world/zmp`` (measured from the contact forces), ``world/zmp_reference``,
  ``world/zmp_whole_body``, ``world/com``, ``world/com_reference``: points;
- ``world/support``: the measured support polygon, a closed line strip every tick;
- ``world/contact_forces``: each foot's ground force as an arrow (1 mm per N) at its sole;
- ``world/pushes``: external forces while they act (1 mm per N) at the pushed body;
- ``world/footsteps``: the planned footsteps' sole outlines (point feet: rings), static, when
  there is a plan;
- ``world/footstep_adjustments``: each footstep the controller moved (a push it could not
  absorb in the sole), an arrow from the old place to the new at the instant of the change;
- ``world/plan/{com,zmp}``: the RHC's prediction over its horizon, a polyline every 20 ms;
- time series: ``zmp/{measured,reference,whole_body,margin}``, ``com/{position,reference}``,
  ``contact/*``, ``ctrl``, ``base/*``, ``solver/{time_ms,residual,status}``;
- ``scenario``: the resolved scenario as text; a default layout (:func:`walking_layout`).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from zmpwalk.recording import Mesh, Recorder, Shape, walking_layout

__all__ = ["FORCE_SCALE", "record_run"]

FORCE_SCALE = 1e-3  # [m per N] arrow length of contact forces and pushes
FOOTHOLD_RADIUS = 0.025  # [m] ring drawn at a point foot's planned foothold
_RING = np.linspace(0.0, 2.0 * np.pi, 13)
VISIBLE_GROUPS = 3  # geom groups 0-2: those MuJoCo's viewer shows by default

_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
}


def _body_shapes(model: mujoco.MjModel, body: int) -> list[Shape]:
    shapes = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or int(model.geom_type[g]) not in _KINDS:
            continue
        if model.geom_group[g] >= VISIBLE_GROUPS:
            continue
        kind = _KINDS[int(model.geom_type[g])]
        size = model.geom_size[g]
        dims = {"box": tuple(size), "capsule": (size[0], size[1]), "sphere": (size[0],)}[kind]
        shapes.append(
            Shape(
                kind=kind,
                size=tuple(float(x) for x in dims),
                position=tuple(float(x) for x in model.geom_pos[g]),
                quaternion=tuple(float(x) for x in model.geom_quat[g]),
                rgba=tuple(float(x) for x in model.geom_rgba[g]),
            )
        )
    return shapes


def _geom_rgba(model: mujoco.MjModel, g: int) -> tuple[float, float, float, float]:
    """The geom's colour as MuJoCo draws it: its material's, if it has one, else its rgba."""
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return tuple(float(x) for x in rgba)


def _body_meshes(model: mujoco.MjModel, body: int) -> list[Mesh]:
    """The body's mesh geoms, each mesh's vertices moved by the geom's pose into the body's
    frame (the compiled mesh is in the geom's frame)."""
    meshes = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        if model.geom_group[g] >= VISIBLE_GROUPS:
            continue
        m = int(model.geom_dataid[g])
        v0, nv = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        vertices = model.mesh_vert[v0 : v0 + nv] @ rot.reshape(3, 3).T + model.geom_pos[g]
        meshes.append(Mesh(vertices, model.mesh_face[f0 : f0 + nf], _geom_rgba(model, g)))
    return meshes


def _sole_outline(x: float, y: float, yaw: float, length: float, width: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    return corners @ np.array([[c, s], [-s, c]]) + [x, y]


def _body_poses(model, data, qpos_rows, bodies) -> tuple[np.ndarray, np.ndarray]:
    """Positions (K, B, 3) and quaternions (K, B, 4) of ``bodies`` by forward kinematics of
    each row of qpos_rows (K, nq): every body's pose copied whole per row into a block of
    rows, the robot's picked per block (a fancy index per row cost twice the kinematics)."""
    qpos, xpos, xquat = data.qpos, data.xpos, data.xquat
    pos = np.zeros((len(qpos_rows), len(bodies), 3))
    quat = np.zeros((len(qpos_rows), len(bodies), 4))
    block = 1024
    block_pos = np.zeros((block, model.nbody, 3))
    block_quat = np.zeros((block, model.nbody, 4))
    for start in range(0, len(qpos_rows), block):
        rows = qpos_rows[start : start + block]
        for k, q in enumerate(rows):
            qpos[:] = q
            mujoco.mj_kinematics(model, data)
            block_pos[k] = xpos
            block_quat[k] = xquat
        pos[start : start + len(rows)] = block_pos[: len(rows), bodies]
        quat[start : start + len(rows)] = block_quat[: len(rows), bodies]
    return pos, quat


def record_run(
    recorder: Recorder,
    ts: dict[str, np.ndarray],
    model: mujoco.MjModel,
    *,
    robot_bodies: Sequence[int],
    foot_names: Sequence[str],
    actuator_names: Sequence[str],
    scenario_text: str | None = None,
    footsteps: Sequence[tuple[float, float, float]] = (),
    sole: tuple[float, float] | None = None,
    adjustments: Sequence[tuple[float, float, float, float, float]] = (),
    body_poses: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """Hand a run's arrays to ``recorder`` (see the module docstring).

    Args:
        recorder: Where the recording goes.
        ts: The run's arrays (``timeseries.npz`` keys and the extras of ``run_scenario``).
        model: The compiled model simulated (geometry and kinematics of the bodies).
        robot_bodies: Ids of the robot's bodies.
        foot_names / actuator_names: Legend names.
        scenario_text: The resolved scenario (TOML), recorded as text.
        adjustments: Footstep changes the controller made, (t, x, y, dx, dy): at t the
            footstep at (x, y) moved by (dx, dy) [s, m]; drawn as arrows at their instants.
        footsteps: Planned footsteps (x, y, yaw), drawn as sole outlines with ``sole``.
        body_poses: The robot bodies' positions (K, B, 3) and quaternions (K, B, 4) per tick,
            in ``robot_bodies``' order, if the loop logged them; else forward kinematics of
            the logged qpos gives them here.
    """
    t = ts["t"]
    if len(t) == 0:
        return
    recorder.layout(walking_layout())
    if scenario_text is not None:
        recorder.text("scenario", f"```toml\n{scenario_text}\n```")
    recorder.shapes(
        "world/floor",
        [Shape("box", (10.0, 10.0, 0.001), (0.0, 0.0, -0.001), (1.0, 0.0, 0.0, 0.0),
               (0.8, 0.85, 0.8, 1.0))],
    )  # fmt: skip
    # body poses every tick: the loop's, else from the logged qpos
    data = mujoco.MjData(model)
    bodies = list(robot_bodies)
    pos, quat = _body_poses(model, data, ts["qpos"], bodies) if body_poses is None else body_poses
    for j, b in enumerate(bodies):
        entity = f"world/robot/{model.body(b).name or f'body{b}'}"
        recorder.shapes(entity, _body_shapes(model, b))
        recorder.meshes(entity, _body_meshes(model, b))
        recorder.poses(entity, t, pos[:, j], quat[:, j])
    # ZMPs and CoG on the ground / in space
    for name, key in (("zmp", "zmp_measured"), ("zmp_reference", "zmp_ref"),
                      ("zmp_whole_body", "zmp_wbd")):  # fmt: skip
        xy = ts[key]
        ok = np.isfinite(xy).all(axis=1)
        if ok.any():
            recorder.points_series(
                f"world/{name}", t[ok], np.column_stack([xy[ok], np.zeros(ok.sum())])
            )
    recorder.points_series("world/com", t, ts["cog"])
    recorder.points_series("world/com_reference", t, ts["cog_ref"])
    recorder.polygons_series("world/support", t, ts["support_polygon"])
    if "foot_position" in ts:
        recorder.arrows_series(
            "world/contact_forces", t, ts["foot_position"], FORCE_SCALE * ts["foot_force"]
        )
    # the bodies ever pushed: reduced over the ticks first (numpy's reduction over both axes
    # at once cost some 2 ms)
    pushed = np.flatnonzero((ts["xfrc_applied"][:, :, :3] != 0.0).any(axis=0).any(axis=1))
    if pushed.size:
        force = ts["xfrc_applied"][:, pushed, :3]
        origins = np.zeros(force.shape)
        for k, q in enumerate(ts["qpos"]):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            origins[k] = data.xipos[pushed]
        active = np.any(force != 0.0, axis=2, keepdims=True)
        vectors = np.where(active, FORCE_SCALE * force, np.nan)
        recorder.arrows_series("world/pushes", t, origins, vectors)
    if footsteps and sole is not None:
        outlines = [_sole_outline(x, y, yaw, *sole) for x, y, yaw in footsteps]
        recorder.outlines("world/footsteps", outlines)
    elif footsteps:  # point feet: a ring of the foot sphere's size at each foothold
        ring = FOOTHOLD_RADIUS * np.stack([np.cos(_RING), np.sin(_RING), 0.0 * _RING], axis=-1)
        rings = [ring + np.array([x, y, 0.0]) for x, y, _ in footsteps]
        recorder.outlines("world/footsteps", rings)
    if adjustments:  # each footstep change, at the instant the controller made it
        a = np.asarray(adjustments, dtype=float).reshape(-1, 5)
        zero = np.zeros((len(a), 1, 1))
        origins = np.concatenate([a[:, None, 1:3], zero], axis=2)
        vectors = np.concatenate([a[:, None, 3:5], zero], axis=2)
        recorder.arrows_series("world/footstep_adjustments", a[:, 0], origins, vectors)
    if "horizon_t" in ts:  # the planner's prediction over its horizon (every 20 ms)
        recorder.strips_series("world/plan/com", ts["horizon_t"], ts["horizon_com"])
        recorder.strips_series("world/plan/zmp", ts["horizon_t"], ts["horizon_zmp"])
    # time series
    recorder.series("zmp/measured", t, ts["zmp_measured"], names=["x", "y"])
    recorder.series("zmp/reference", t, ts["zmp_ref"], names=["x", "y"])
    recorder.series("zmp/whole_body", t, ts["zmp_wbd"], names=["x", "y"])
    recorder.series("zmp/margin", t, ts["zmp_margin"])
    recorder.series("com/position", t, ts["cog"], names=["x", "y", "z"])
    recorder.series("com/reference", t, ts["cog_ref"], names=["x", "y", "z"])
    recorder.series("contact/force_total", t, ts["contact_force_total"], names=["x", "y", "z"])
    recorder.series("contact/normal_force", t, ts["foot_force"][:, :, 2], names=list(foot_names))
    recorder.series("ctrl", t, ts["ctrl"], names=list(actuator_names))
    recorder.series("base/height", t, ts["base_height"])
    recorder.series("base/tilt_deg", t, ts["trunk_tilt"])
    solve = ts["solver_time"]
    if np.isfinite(solve).any():
        ok = np.isfinite(solve)
        recorder.series("solver/time_ms", t[ok], 1e3 * solve[ok])
        recorder.series("solver/residual", t[ok], ts["opt_error"][ok])
        if "solver_status" in ts:  # SolverStatus: 0 ok, 1 not converged, 2 diverged, ...
            recorder.series("solver/status", t[ok], ts["solver_status"][ok].astype(float))
    swing = ts.get("swing_opt_error")
    if swing is not None and np.isfinite(swing).any():  # the swing-leg RHC, in each swing
        ok = np.isfinite(swing)
        recorder.series("solver/swing_leg/time_ms", t[ok], 1e3 * ts["swing_solve_time"][ok])
        recorder.series("solver/swing_leg/residual", t[ok], swing[ok])
