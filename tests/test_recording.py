"""Recorders: the Rerun file is valid and holds the logged entities; the null one is inert."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from zmpwalk.recording import NullRecorder, RerunRecorder


def rerun_cli() -> str:
    local = Path(sys.executable).parent / "rerun"
    found = str(local) if local.is_file() else shutil.which("rerun")
    if found is None:
        pytest.fail("the rerun CLI (installed with rerun-sdk) is missing")
    return found


def rrd(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [rerun_cli(), "rrd", *args], capture_output=True, text=True, timeout=60, check=False
    )


def test_rerun_recording_is_valid_and_lists_entities(tmp_path):
    path = tmp_path / "sub" / "recording.rrd"
    t = np.linspace(0.0, 1.0, 51)
    with RerunRecorder(path, recording_name="test") as rec:
        rec.series("zmp/measured", t, np.c_[np.sin(t), np.cos(t)], names=["x", "y"])
        rec.series("solver/time", t, 1e-4 * np.ones_like(t))
        rec.points_series("world/com", t, np.c_[t, 0 * t, 0.9 + 0 * t])
        rec.points_series("ground/zmp", t, np.c_[t, t])
        rec.text("notes/readme", "# zmpwalk test")
    assert path.is_file()
    assert not path.with_name(path.name + ".part").exists()
    verify = rrd("verify", str(path))
    assert verify.returncode == 0, verify.stderr
    listing = rrd("print", "-v", str(path))
    assert listing.returncode == 0, listing.stderr
    chunks = [line for line in listing.stdout.splitlines() if line.startswith("Chunk(")]
    for entity, component in [
        ("/zmp/measured", "Scalars:scalars"),
        ("/zmp/measured", "SeriesLines:names"),
        ("/solver/time", "Scalars:scalars"),
        ("/world/com", "Points3D:positions"),
        ("/ground/zmp", "Points2D:positions"),
        ("/notes/readme", "TextDocument:text"),
    ]:
        assert any(f" - {entity} - " in c and component in c for c in chunks), (entity, chunks)
    # Batched: one chunk of 51 rows per series, not 51 log calls of one row.
    (scalars,) = [c for c in chunks if " - /zmp/measured - " in c and "Scalars" in c]
    assert "with 51 rows" in scalars


def test_empty_recording_closes_cleanly(tmp_path):
    path = tmp_path / "empty.rrd"
    rec = RerunRecorder(path)
    rec.close()
    rec.close()  # idempotent
    assert rrd("verify", str(path)).returncode == 0
    with pytest.raises(RuntimeError, match="closed"):
        rec.series("x", [0.0], [1.0])


def test_shapes_are_checked(tmp_path):
    for rec in (NullRecorder(), RerunRecorder(tmp_path / "r.rrd")):
        with rec:
            with pytest.raises(ValueError, match="values must have shape"):
                rec.series("x", [0.0, 1.0], [1.0, 2.0, 3.0])
            with pytest.raises(ValueError, match="points must have shape"):
                rec.points_series("p", [0.0], [[1.0, 2.0, 3.0, 4.0]])
    with RerunRecorder(tmp_path / "n.rrd") as rec, pytest.raises(ValueError, match="names"):
        rec.series("x", [0.0], [[1.0, 2.0]], names=["only one"])


def test_null_recorder_does_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with NullRecorder() as rec:
        rec.series("a", [0.0, 1.0], [[1.0, 2.0], [3.0, 4.0]], names=["u", "v"])
        rec.points_series("b", [0.0], [[0.0, 0.0]])
        rec.text("c", "hello")
    assert list(tmp_path.iterdir()) == []


def test_recording_module_imports_rerun_lazily():
    code = "import zmpwalk.recording, sys; print('rerun' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_a_walking_run_records_the_robot_zmps_support_and_layout(tmp_path):
    from zmpwalk.robot import load_robot
    from zmpwalk.run_record import record_run
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    result = run_scenario(load_scenario("biped_walk", overrides=["duration=0.8"]))
    ts = result.timeseries
    robot = load_robot("biped")
    path = tmp_path / "walk.rrd"
    with RerunRecorder(path, recording_name="walk") as rec:
        record_run(
            rec, ts, result.model, robot_bodies=robot.index.robot_bodies,
            foot_names=robot.foot_names, actuator_names=robot.index.actuator_names,
            scenario_text='robot = "biped"', footsteps=[(0.3, -0.1, 0.0)], sole=(0.22, 0.12),
        )  # fmt: skip
    assert rrd("verify", str(path)).returncode == 0
    listing = rrd("print", "-v", str(path))
    chunks = [line for line in listing.stdout.splitlines() if line.startswith("Chunk(")]
    n = len(ts["t"])
    for entity, component in [
        ("/world/robot/torso", "Transform3D:translation"),
        ("/world/robot/torso/boxes", "Boxes3D:half_sizes"),
        ("/world/robot/left_thigh/capsules", "Capsules3D:lengths"),
        ("/world/support", "LineStrips3D:strips"),
        ("/world/contact_forces", "Arrows3D:vectors"),
        ("/world/zmp_reference", "Points3D:positions"),
        ("/world/footsteps", "LineStrips3D:strips"),
        ("/solver/residual", "Scalars:scalars"),
        ("/scenario", "TextDocument:text"),
        ("/world/plan/zmp", "LineStrips3D:strips"),
        ("/world/plan/com", "LineStrips3D:strips"),
    ]:
        assert any(f" - {entity} - " in c and component in c for c in chunks), entity
    # one sample per tick of the ZMP series, body poses and support polygon
    for entity in ("/zmp/measured", "/zmp/reference", "/world/robot/torso", "/world/support"):
        rows = [c for c in chunks if f" - {entity} - " in c and "static" not in c]
        assert any(f"with {n} rows" in c for c in rows), (entity, rows)
    # the blueprint (default layout) is in the recording: its viewport and views
    assert any(" - /viewport - " in c and "ViewportBlueprint" in c for c in chunks)
    assert sum("ViewBlueprint:display_name" in c for c in chunks) >= 5


def test_a_trot_run_records_the_quadruped_its_footholds_and_plan(tmp_path):
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    path = tmp_path / "trot.rrd"
    with RerunRecorder(path, recording_name="trot") as rec:
        result = run_scenario(load_scenario("quadruped_trot", ["duration=0.8"]), recorder=rec)
    assert result.status.value == "ok"
    assert rrd("verify", str(path)).returncode == 0
    chunks = [c for c in rrd("print", "-v", str(path)).stdout.splitlines()
              if c.startswith("Chunk(")]  # fmt: skip
    for entity, component in [
        ("/world/robot/trunk/boxes", "Boxes3D:half_sizes"),
        ("/world/robot/FL_calf/capsules", "Capsules3D:lengths"),
        ("/world/robot/RR_foot/spheres", "Ellipsoids3D:half_sizes"),
        ("/world/support", "LineStrips3D:strips"),
        ("/world/footsteps", "LineStrips3D:strips"),
        ("/world/plan/zmp", "LineStrips3D:strips"),
    ]:
        assert any(f" - {entity} - " in c and component in c for c in chunks), entity


def test_footstep_adjustments_are_in_the_summary_and_the_recording(tmp_path):
    """A push the sole cannot absorb moves footsteps: each change is listed in the summary and
    drawn as an arrow at its instant."""
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    push = '[{body="torso", force=[0,-60,0], start=2.45, duration=0.1}]'
    path = tmp_path / "push.rrd"
    with RerunRecorder(path, recording_name="push") as rec:
        result = run_scenario(
            load_scenario("biped_push", ["duration=4.0", f"disturbances={push}"]), recorder=rec
        )
    moved = result.summary["footstep_adjustments"]
    assert moved and all(2.45 <= m["t"] <= 4.0 for m in moved)
    assert sum(m["delta"][1] for m in moved) < -0.02  # pushed right: the footstep goes right
    chunks = [c for c in rrd("print", "-v", str(path)).stdout.splitlines()
              if c.startswith("Chunk(")]  # fmt: skip
    rows = [c for c in chunks if " - /world/footstep_adjustments - " in c]
    assert any("Arrows3D:vectors" in c for c in rows)
    assert any(f"with {len(moved)} rows" in c for c in rows)


def test_a_run_recording_reads_back_equal_to_the_timeseries(tmp_path):
    """Read the .rrd back with Rerun's own reader: one ZMP sample per tick, equal to the npz."""
    import rerun.chunk

    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "zmpwalk", "run", "biped_stand", "--set", "duration=0.5",
         "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode in (0, 1), proc.stderr
    ts = np.load(out / "timeseries.npz")
    assert rrd("verify", str(out / "recording.rrd")).returncode == 0
    series = {}
    for chunk in rerun.chunk.RrdReader(out / "recording.rrd").stream():
        if chunk.is_static or chunk.entity_path not in ("/zmp/measured", "/zmp/reference"):
            continue
        batch = chunk.to_record_batch()
        times = np.asarray(batch.column("time").cast("int64").to_numpy()) * 1e-9
        values = np.array(batch.column("Scalars:scalars").to_pylist(), dtype=float)
        series[chunk.entity_path] = (times, values)
    for entity, key in (("/zmp/measured", "zmp_measured"), ("/zmp/reference", "zmp_ref")):
        times, values = series[entity]
        np.testing.assert_allclose(times, ts["t"], atol=1e-9)  # durations are whole ns
        np.testing.assert_array_equal(values, ts[key])  # float64 round trip


def test_the_loops_body_poses_are_forward_kinematics_of_the_logged_states(tmp_path):
    """The recording's body poses come from the loop's kinematics of each tick (mj_step1's):
    the same numbers as forward kinematics of the logged qpos, to the bit."""
    import mujoco

    from zmpwalk.run_record import _body_poses
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    captured = {}

    class Capture(RerunRecorder):
        def poses(self, entity, t, positions, quaternions):
            captured[entity] = (np.array(positions), np.array(quaternions))
            super().poses(entity, t, positions, quaternions)

    with Capture(tmp_path / "trot.rrd", recording_name="trot") as rec:
        result = run_scenario(load_scenario("quadruped_trot", ["duration=0.3"]), recorder=rec)
    model = result.model
    bodies = [b for b in range(model.nbody) if f"world/robot/{model.body(b).name}" in captured]
    assert len(bodies) == 17  # the trunk and four legs of four bodies
    pos, quat = _body_poses(model, mujoco.MjData(model), result.timeseries["qpos"], bodies)
    for j, b in enumerate(bodies):
        got_pos, got_quat = captured[f"world/robot/{model.body(b).name}"]
        np.testing.assert_array_equal(got_pos, pos[:, j])
        np.testing.assert_array_equal(got_quat, quat[:, j])


def test_a_published_robots_recording_has_its_meshes(tmp_path):
    """go2_stand's recording holds each body's mesh geoms (the Go2's visual meshes), placed in
    the body's frame and read back with their triangles; its hidden collision primitives
    (geom group 3) are not drawn over them."""
    import mujoco
    import rerun.chunk

    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    path = tmp_path / "go2.rrd"
    with RerunRecorder(path, recording_name="go2") as rec:
        result = run_scenario(load_scenario("go2_stand", ["duration=0.1"]), recorder=rec)
    assert rrd("verify", str(path)).returncode == 0
    model = result.model
    meshes = {}
    for chunk in rerun.chunk.RrdReader(path).stream():
        if chunk.is_static and chunk.entity_path.endswith("/meshes"):
            batch = chunk.to_record_batch()
            vertices = np.array(batch.column("Mesh3D:vertex_positions").to_pylist()[0])
            triangles = np.array(batch.column("Mesh3D:triangle_indices").to_pylist()[0])
            meshes[chunk.entity_path] = (vertices, triangles)
        if chunk.entity_path.startswith("/world/robot/"):  # no collision box, capsule, ball
            assert not chunk.entity_path.endswith(("/boxes", "/capsules", "/spheres"))
    mesh_geoms = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
    bodies = {model.body(model.geom_bodyid[g]).name for g in mesh_geoms}
    assert set(meshes) == {f"/world/robot/{b}/meshes" for b in bodies}
    # the trunk's: every vertex of its mesh geoms, each moved by its geom's pose
    trunk = model.body("base").id
    expected = []
    for g in mesh_geoms[model.geom_bodyid[mesh_geoms] == trunk]:
        m = model.geom_dataid[g]
        first = model.mesh_vertadr[m]
        local = model.mesh_vert[first : first + model.mesh_vertnum[m]]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        expected.append(local @ rot.reshape(3, 3).T + model.geom_pos[g])
    vertices, triangles = meshes["/world/robot/base/meshes"]
    np.testing.assert_allclose(vertices, np.concatenate(expected), atol=1e-6)  # float32 storage
    assert triangles.shape[1] == 3 and triangles.max() < len(vertices)


def test_the_bundled_biped_records_no_meshes(tmp_path):
    """The bundled biped (boxes and capsules, no mesh) records the same entities as before
    meshes were drawn: one per body with its boxes or capsules, no ``meshes`` entity."""
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    path = tmp_path / "biped.rrd"
    with RerunRecorder(path, recording_name="biped") as rec:
        run_scenario(load_scenario("biped_stand", ["duration=0.1"]), recorder=rec)
    chunks = [c for c in rrd("print", "-v", str(path)).stdout.splitlines()
              if c.startswith("Chunk(")]  # fmt: skip
    robot = sorted({c.split(" - ")[1] for c in chunks if " - /world/robot/" in c})
    bodies = ["torso", "left_thigh", "left_shank", "left_foot",
              "right_thigh", "right_shank", "right_foot"]  # fmt: skip
    kinds = {"torso": "boxes", "left_foot": "boxes", "right_foot": "boxes"}
    expected = sorted(
        [f"/world/robot/{b}" for b in bodies]
        + [f"/world/robot/{b}/{kinds.get(b, 'capsules')}" for b in bodies]
    )
    assert robot == expected


def test_mesh_normals_point_out_and_bad_meshes_are_refused():
    from zmpwalk.recording import Mesh, _vertex_normals

    # a tetrahedron, its triangles counter-clockwise seen from outside (MuJoCo's winding)
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    triangles = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    normals = _vertex_normals(vertices, triangles)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, rtol=1e-12)
    centre = vertices.mean(axis=0)
    assert np.all(np.einsum("ij,ij->i", normals, vertices - centre) > 0.0)  # outwards
    with pytest.raises(ValueError, match="triangle index 4 beyond its 4 vertices"):
        Mesh(vertices, [[0, 1, 4]])
    with pytest.raises(ValueError, match=r"vertices must have shape \(V, 3\)"):
        Mesh(vertices[:, :2], triangles)
