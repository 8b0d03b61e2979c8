"""The robot description: inference from the MJCF, robot files, and names that do not matter.

The strong property: a copy of a bundled model with every body, joint, geom, site and actuator
renamed is described without help (``zmpwalk robot init``), walks through the same code, and
gives the same arrays as the original, bit for bit (names must not change physics).
"""

from __future__ import annotations

import ast
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from zmpwalk.cli import main
from zmpwalk.errors import ModelError
from zmpwalk.robot import load_description, load_robot
from zmpwalk.robot_description import FootKind
from zmpwalk.robot_file import RobotFileError

REPO = Path(__file__).resolve().parents[1]
ASSETS = REPO / "assets"
# attributes that refer to another element by name (MJCF), renamed with their target
REFERENCES = ("joint", "body", "geom", "site", "target", "targetbody", "objname", "body1",
              "body2", "geom1", "geom2", "joint1", "joint2", "tendon")  # fmt: skip
WALL_CLOCK = ("solver_time", "swing_solve_time")  # [s] per tick, measured, never repeatable
KEEP = ("floor",)  # the world's ground keeps its name; keyframes are not renamed either


def renamed_copy(src: Path, dst: Path) -> dict[str, str]:
    """Write ``src`` with every body, joint, geom, site and actuator renamed (the floor and
    the keyframes kept), references updated; returns old name → new name. Only name
    attributes change: the numbers are the original's text."""
    tree = ET.parse(src)
    mapping: dict[str, str] = {}
    for element in tree.iter():
        name = element.get("name")
        if name is None or element.tag in ("key", "mujoco") or name in KEEP:
            continue
        new = mapping.setdefault(name, f"n{len(mapping)}_{element.tag}")
        element.set("name", new)
    for element in tree.iter():
        if element.tag in ("default",):
            continue
        for attr in REFERENCES:
            value = element.get(attr)
            if value is not None and value in mapping:
                element.set(attr, mapping[value])
    tree.write(dst, encoding="unicode")
    return mapping


@pytest.fixture(scope="module")
def renamed(tmp_path_factory):
    """Renamed copies of both bundled robots and their robot files by ``zmpwalk robot init``:
    {name: (robot file, old → new names)}."""
    out = {}
    for name in ("biped", "quadruped"):
        folder = tmp_path_factory.mktemp(name)
        mapping = renamed_copy(ASSETS / f"{name}.xml", folder / f"{name}_renamed.xml")
        robot_file = folder / f"{name}_renamed.toml"
        assert main(["robot", "init", str(folder / f"{name}_renamed.xml"), "--out",
                     str(robot_file)]) == 0  # fmt: skip
        out[name] = (robot_file, mapping)
    return out


def test_renamed_copy_renames_every_name_but_the_floor_and_keyframes(renamed):
    for name, (robot_file, mapping) in renamed.items():
        text = Path(str(robot_file).replace(".toml", ".xml")).read_text()
        names = set(re.findall(r' name="([^"]+)"', text))
        assert names & set(mapping) == set(), name  # no old name survives
        assert "floor" in names and "stand" in names


@pytest.mark.parametrize("name", ["biped", "quadruped"])
def test_robot_init_describes_the_renamed_robot_as_the_original(renamed, name, capsys):
    robot_file, mapping = renamed[name]
    original = load_description(name)
    described = load_description(robot_file)
    assert described.family == original.family == name
    assert described.trunk == mapping[original.trunk]
    assert described.floor == original.floor == "floor"
    assert described.stance_key == original.stance_key == "stand"
    assert [leg.name for leg in described.legs] == [leg.name for leg in original.legs]
    for new, old in zip(described.legs, original.legs, strict=True):
        assert new.foot == mapping[old.foot]
        assert new.joints == tuple(mapping[j] for j in old.joints)
        assert new.bodies == tuple(mapping[b] for b in old.bodies)
        assert new.hip_pitch == mapping[old.hip_pitch] and new.knee == mapping[old.knee]
        assert new.contact.geom == mapping[old.contact.geom]
        assert new.contact.kind == old.contact.kind and new.contact.size == old.contact.size
    assert {mapping[j]: v for j, v in original.torque_limits.items()} == dict(
        described.torque_limits
    )
    # the robot file's inference, without the file: the MJCF alone gives the same legs
    inferred = load_description(str(robot_file).replace(".toml", ".xml"))
    assert inferred.legs == described.legs and inferred.trunk == described.trunk


def test_the_bundled_robots_are_described_as_the_docs_say():
    biped = load_description("biped")
    assert biped.trunk == biped.base == "torso"
    assert [leg.foot for leg in biped.legs] == ["left_foot", "right_foot"]
    assert [leg.hip_pitch for leg in biped.legs] == ["left_hip_pitch", "right_hip_pitch"]
    assert biped.foot_kind is FootKind.SOLE
    assert biped.legs[0].contact.size == pytest.approx((0.11, 0.06, 0.02))
    assert biped.torque_limits["left_knee"] == (-300.0, 300.0)
    assert biped.posture_joints == ()
    quadruped = load_description("quadruped")
    assert [leg.foot for leg in quadruped.legs] == ["FL_foot", "FR_foot", "RL_foot", "RR_foot"]
    assert [leg.knee for leg in quadruped.legs] == ["FL_knee", "FR_knee", "RL_knee", "RR_knee"]
    assert quadruped.groups["diagonal_FL_RR"] == ("FL", "RR")
    assert quadruped.legs[0].contact.size == (0.025,)


@pytest.mark.slow
@pytest.mark.parametrize("name, scenario", [("biped", "biped_walk"),
                                            ("quadruped", "quadruped_trot")])  # fmt: skip
def test_the_renamed_robot_passes_and_gives_the_originals_arrays(
    renamed, name, scenario, biped_walk_run, tmp_path
):
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import run_scenario

    robot_file, mapping = renamed[name]
    out = tmp_path / "run"
    code = main(["run", scenario, "--set", f'robot="{robot_file}"', "--out", str(out),
                 "--no-record"])  # fmt: skip
    assert code == 0  # every criterion of the scenario holds
    if name == "biped":  # the whole walk, against the session's run of the original
        original = biped_walk_run
        with np.load(out / "timeseries.npz") as ts:
            series = {k: ts[k] for k in ts.files}
    else:  # the trot's first 2 s (its first eight swings), both robots run here
        short = "duration=2.0"
        original = run_scenario(load_scenario(scenario, [short]))
        series = run_scenario(load_scenario(scenario, [f'robot="{robot_file}"', short])).timeseries
    assert set(series) == set(original.timeseries)
    # the solve times are wall-clock measurements: they differ between any two runs
    physics = [k for k in series if k not in WALL_CLOCK]
    different = [
        k for k in physics if not np.array_equal(series[k], original.timeseries[k], equal_nan=True)
    ]
    assert len(physics) > 20 and "qpos" in physics and "ctrl" in physics
    assert different == []  # names do not change physics: the same arrays, bit for bit
    robot_json = json.loads((out / "robot.json").read_text())
    expected = load_description(name)
    assert robot_json["trunk"] == mapping[expected.trunk]
    assert [f["body"] for f in robot_json["feet"]] == [mapping[f] for f in expected.feet]
    assert {f["contact"] for f in robot_json["feet"]} == {expected.foot_kind.value}
    assert robot_json["joints"] == [mapping[j] for j in expected.joints]
    assert set(robot_json["torque_limits"]) == {mapping[j] for j in expected.torque_limits}


def test_a_push_on_trunk_acts_on_the_descriptions_trunk(renamed):
    from zmpwalk.scenario import load_scenario
    from zmpwalk.simulation import _disturbance_bodies

    robot_file, mapping = renamed["biped"]
    push = 'disturbances=[{body="trunk", force=[0, 80, 0], start=1.0, duration=0.1}]'
    scenario = load_scenario("biped_walk", [f'robot="{robot_file}"', push])
    robot = load_robot(scenario.robot)
    assert _disturbance_bodies(scenario, robot) == [robot.model.body(mapping["torso"]).id]


def _bundled_names() -> set[str]:
    """Every body and joint name of the bundled MJCFs."""
    names = set()
    for name in ("biped", "quadruped"):
        for element in ET.parse(ASSETS / f"{name}.xml").iter():
            if element.tag in ("body", "joint", "freejoint") and element.get("name"):
                names.add(element.get("name"))
    return names


def _string_parts(tree: ast.AST):
    """Every string constant of the code that is not a docstring (f-strings' literal parts
    included), with its line."""
    docstrings = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            value = body[0].value
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                docstrings.add(id(value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            if id(node) not in docstrings:
                yield node.lineno, node.value


def test_no_bundled_body_or_joint_name_is_typed_into_the_code():
    # "trunk" is the scenario's word for the description's trunk (disturbances' body), not a
    # lookup of the quadruped's body of that name
    names = _bundled_names() - {"trunk"}
    assert {"torso", "left_foot", "left_hip_pitch", "FL_foot", "FL_hip_flexion"} <= names
    found = []
    for file in sorted((REPO / "src" / "zmpwalk").rglob("*.py")):
        for line, text in _string_parts(ast.parse(file.read_text())):
            if text in names:  # a lookup by a name ("torso", "root")
                found.append(f"{file.relative_to(REPO)}:{line}: {text!r}")
            for word in re.findall(r"[A-Za-z0-9_]+", text):
                # a compound name in a message or an f-string ("left_hip_pitch"), or a
                # fragment f-strings build names from ("left_", "_foot"); single words such
                # as "root" only as a whole string (above): they are English too
                whole = "_" in word.strip("_") and word in names
                prefix = word.endswith("_") and any(n.startswith(word) for n in names)
                suffix = word.startswith("_") and any(n.endswith(word) for n in names)
                if whole or prefix or suffix:
                    found.append(f"{file.relative_to(REPO)}:{line}: {word!r}")
    assert found == []


# --- robot files: schema and errors -------------------------------------------------------


def _robot_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(f'model = "{ASSETS / "biped.xml"}"\n{text}')
    return path


@pytest.mark.parametrize(
    "text, key, fragment",
    [
        ("colour = 1\n", "colour", "unknown key 'colour': allowed at the top level are model"),
        ("stance_key = 3\n", "stance_key", "expected a non-empty string, got an integer"),
        ("[trunk]\nname = 'torso'\n", "trunk.name", "allowed in [trunk] are body"),
        ("[trunk]\nbody = 'pelvis'\n", "trunk.body", "'pelvis' is not a body"),
        ("stance_key = 'crouch'\n", "stance_key", "no keyframe 'crouch'"),
        ("floor = 'ground'\n", "floor", "'ground' is not a plane geom"),
        ("[[legs]]\nname = 'left'\njoints = ['left_knee', 'left_elbow']\nfoot = 'left_foot'\n"
         "contact = 'sole'\n", "legs.0.joints.1", "the model has no joint 'left_elbow'"),
        ("[[legs]]\nname = 'left'\njoints = ['left_knee']\nfoot = 'left_foot'\n"
         "contact = 'disc'\n", "legs.0.contact", "unknown contact 'disc'"),
        ("[[legs]]\nname = 'middle'\njoints = ['left_knee']\nfoot = 'left_foot'\n"
         "contact = 'sole'\n", "legs.0.name", "unknown leg 'middle'"),
        ("[[legs]]\nname = 'left'\nfoot = 'left_foot'\ncontact = 'sole'\n", "legs.0.joints",
         "missing"),
    ],
)  # fmt: skip
def test_robot_file_errors_name_the_file_and_the_key(tmp_path, text, key, fragment):
    path = _robot_file(tmp_path, text)
    with pytest.raises(RobotFileError) as err:
        load_description(path)
    assert err.value.key == key and err.value.path == str(path)
    assert str(err.value).startswith(f"{path}: {key}: ") and fragment in str(err.value)


def test_robot_file_legs_must_list_the_whole_chain(tmp_path):
    desc = load_description("biped")
    legs = ""
    for leg in desc.legs:
        joints = list(leg.joints[:-1]) if leg.name == "left" else list(leg.joints)
        legs += (f"[[legs]]\nname = '{leg.name}'\njoints = {joints}\nfoot = '{leg.foot}'\n"
                 "contact = 'sole'\n")  # fmt: skip
    with pytest.raises(RobotFileError, match=r"legs\.0\.joints: expected every joint from the"):
        load_description(_robot_file(tmp_path, legs))


def test_robot_file_roles_override_the_inferred_ones(tmp_path):
    desc = load_description("biped")
    legs = ""
    for leg in desc.legs:
        legs += (f"[[legs]]\nname = '{leg.name}'\njoints = {list(leg.joints)}\n"
                 f"foot = '{leg.foot}'\ncontact = 'sole'\n"
                 f"hip_pitch = '{leg.name}_hip_roll'\n")  # fmt: skip
    got = load_description(_robot_file(tmp_path, legs))
    assert got.leg("left").hip_pitch == "left_hip_roll" and got.leg("left").knee == "left_knee"


def test_robot_init_refuses_a_model_it_cannot_describe(tmp_path, capsys):
    # the left leg lifted in the stance keyframe: one foot touches the ground
    text = (ASSETS / "biped.xml").read_text()
    text = text.replace("0 0 -0.2 0.4 -0.2 0\n", "0 0 -1.2 1.6 -0.2 0\n", 1)
    model = tmp_path / "lifted.xml"
    model.write_text(text)
    assert main(["robot", "init", str(model)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot describe the robot" in err
    assert "found 1 feet" in err and "right_foot" in err
    assert not (tmp_path / "lifted.toml").exists()


def test_check_validates_robot_and_model_files(renamed, tmp_path, capsys):
    robot_file, _ = renamed["quadruped"]
    assert main(["check", str(robot_file), str(ASSETS / "biped.xml")]) == 0
    out = capsys.readouterr().out
    assert f"ok {robot_file}" in out and "family  quadruped" in out and "family  biped" in out
    bad = _robot_file(tmp_path, "[trunk]\nbody = 'pelvis'\n")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert (
        err == f"zmpwalk: error: {bad}: trunk.body: 'pelvis' is not a body of the floating "
        "robot (the free joint's body 'torso' or below it)\n"
    )


def test_a_scenario_takes_a_robot_file(renamed):
    from zmpwalk.errors import ScenarioError
    from zmpwalk.scenario import load_scenario

    robot_file, _ = renamed["biped"]
    assert load_scenario("biped_walk", [f'robot="{robot_file}"']).robot == str(robot_file)
    with pytest.raises(ScenarioError, match=r"must be an MJCF file ending in \.xml or a robot"):
        load_scenario("biped_walk", ['robot="robots/biped.json"'])


def test_lumped_leg_sums_every_body_between_the_joints(tmp_path):
    """A thigh split into two bodies (no joint between) lumps to the same 2-link leg."""
    from zmpwalk.walking import leg_geometry

    text = (ASSETS / "biped.xml").read_text()
    split = text.replace(
        '<geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.05" mass="4"/>\n'
        '        <body name="left_shank" pos="0 0 -0.5">',
        '<geom name="left_thigh" type="capsule" fromto="0 0 0 0 0 -0.25" size="0.05" mass="2"/>\n'
        '        <body name="left_thigh_lower" pos="0 0 -0.25">\n'
        '        <geom name="left_thigh_lower" type="capsule" fromto="0 0 0 0 0 -0.25" size="0.05"'
        ' mass="2"/>\n'
        '        <body name="left_shank" pos="0 0 -0.25">',
    ).replace(
        '<site name="left_sole_center" pos="0.02 0 -0.06" size="0.01"/>\n'
        "          </body>\n        </body>",
        '<site name="left_sole_center" pos="0.02 0 -0.06" size="0.01"/>\n'
        "          </body>\n        </body>\n        </body>",
    )
    assert split != text
    model = tmp_path / "split.xml"
    model.write_text(split)
    robot = load_robot(model)
    assert robot.description.leg("left").bodies[:2] == ("left_thigh", "left_thigh_lower")
    got, want = leg_geometry(robot), leg_geometry(load_robot("biped"))
    assert got.lengths == pytest.approx(want.lengths, abs=1e-12)  # the same geometry
    # the two halves' moments about the hip add up to the whole thigh's (2·0.125 + 2·0.375 =
    # 4·0.25); rounding only
    assert got.masses == pytest.approx(want.masses, rel=1e-12)


def test_a_model_with_two_legs_of_point_feet_is_refused(tmp_path):
    text = (ASSETS / "biped.xml").read_text()
    text = text.replace('<geom type="box" size="0.11 0.06 0.02"', '<geom type="sphere" size="0.03"')
    model = tmp_path / "points.xml"
    model.write_text(text)
    with pytest.raises(ModelError, match="a biped needs box soles on both feet"):
        load_description(model)


def test_legs_hang_from_a_waist_and_arms_are_posture_joints(tmp_path):
    """Legs below a waist joint shared by both (the waist and an arm are posture joints)."""
    text = (ASSETS / "biped.xml").read_text()
    text = text.replace(
        '      <body name="left_thigh" pos="0 0.1 -0.05">',
        '      <body name="arm" pos="0 0.2 0.4">\n'
        '        <joint name="shoulder" axis="0 1 0" range="-1 1"/>\n'
        '        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="1"/>\n'
        "      </body>\n"
        '      <body name="waist" pos="0 0 0">\n'
        '      <joint name="waist_yaw" axis="0 0 1" range="-1 1"/>\n'
        '      <geom type="sphere" size="0.05" mass="1"/>\n'
        '      <body name="left_thigh" pos="0 0.1 -0.05">',
    )
    text = text.replace("    </body>\n  </worldbody>", "    </body>\n    </body>\n  </worldbody>")
    text = text.replace(
        "  </actuator>",
        '    <motor name="waist_yaw" joint="waist_yaw" ctrlrange="-50 50"/>\n'
        '    <motor name="shoulder" joint="shoulder" ctrlrange="-50 50"/>\n  </actuator>',
    )
    # the keyframe: the shoulder and the waist come before the legs in qpos
    text = text.replace('qpos="0 0 1.0902 1 0 0 0', 'qpos="0 0 1.0902 1 0 0 0 0 0')
    model = tmp_path / "waist.xml"
    model.write_text(text)
    desc = load_description(model)
    assert desc.posture_joints == ("shoulder", "waist_yaw")
    assert desc.leg("left").bodies == ("left_thigh", "left_shank", "left_foot")
    assert desc.leg("right").joints[0] == "right_hip_yaw"
    assert desc.torque_limits["waist_yaw"] == (-50.0, 50.0)
    # robot init writes it out and reads it back to the same description (it checks that)
    assert main(["robot", "init", str(model)]) == 0
    assert load_description(tmp_path / "waist.toml") == desc


def test_an_unnamed_sole_is_found_by_its_place_on_the_foot(tmp_path):
    from types import SimpleNamespace

    text = (ASSETS / "biped.xml").read_text()
    text = text.replace('name="left_sole" ', "").replace('name="right_sole" ', "")
    model = tmp_path / "unnamed.xml"
    model.write_text(text)
    desc = load_description(model)
    assert [(leg.contact.geom, leg.contact.index) for leg in desc.legs] == [("", 0), ("", 0)]
    robot = load_robot(model, SimpleNamespace(sole_length=0.3, sole_width=None))
    assert robot.sole_size(1) == pytest.approx([0.3, 0.12])  # the variation found it too
    bundled = load_robot("biped")
    assert robot.index.contact_geoms == bundled.index.contact_geoms


def test_robot_json_in_the_run_directory(tmp_path):
    from zmpwalk.results import RunResult, RunStatus
    from zmpwalk.rundir import ROBOT_FILE, write_run_dir
    from zmpwalk.scenario import load_scenario

    robot = load_robot("quadruped")
    result = RunResult(RunStatus.OK, {"passed": True}, {"t": np.zeros(1)},
                       robot=robot.description.to_json())  # fmt: skip
    out = write_run_dir(tmp_path / "run", result, load_scenario("quadruped_trot"))
    written = json.loads((out / ROBOT_FILE).read_text())
    assert written["trunk"] == "trunk" and written["family"] == "quadruped"
    assert written["feet"][0] == {"leg": "FL", "body": "FL_foot", "contact": "point",
                                  "geom": "FL_foot", "geom_index": 0, "radius": 0.025}  # fmt: skip
    assert written["torque_limits"]["FL_knee"] == [-60.0, 60.0]
    assert written["joints"][:3] == ["FL_hip_abduction", "FL_hip_flexion", "FL_knee"]
    assert written["groups"]["diagonal_FR_RL"] == ["FR", "RL"]
