"""Scenario loading: strict validation, overrides, round trip, docs in sync with the schema."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import pytest

from zmpwalk import resources
from zmpwalk.criteria import CRITERIA, evaluate
from zmpwalk.errors import ScenarioError
from zmpwalk.scenario import (
    Disturbance,
    Scenario,
    list_bundled_scenarios,
    load_scenario,
    parse_override,
    scenario_from_dict,
    scenario_to_dict,
    scenario_to_toml,
    schema_markdown,
)

DATA = Path(__file__).parent / "data"
FULL = DATA / "full_scenario.toml"
REPO = Path(__file__).resolve().parents[1]

MINIMAL = """\
robot = "biped"
duration = 2.0

[[disturbances]]
body = "torso"
force = [0, 50, 0]
start = 1.0
duration = 0.1
"""


def write(tmp_path: Path, text: str, name: str = "scn.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def assert_error(exc: pytest.ExceptionInfo[ScenarioError], path: Path | str, key: str) -> str:
    """The error names the file and the exact key path, in its attributes and its message."""
    message = str(exc.value)
    assert str(path) in message
    assert exc.value.key == key
    assert re.search(rf"(^|: ){re.escape(key)}: ", message), message
    return message


# --- valid documents ------------------------------------------------------------------------


def test_minimal_document_takes_documented_defaults(tmp_path):
    path = write(tmp_path, MINIMAL)
    s = load_scenario(path)
    assert s.name == "scn"  # the file's stem
    assert s.source == str(path)
    assert s.robot == "biped"
    assert s.duration == 2.0 and isinstance(s.duration, float)  # int-like TOML floats are floats
    assert s.seed == 0
    assert s.initial_perturbation == 0.002
    assert (s.sim.timestep, s.sim.control_period) == (0.0005, 0.002)
    assert s.gait.kind == "stand" and s.gait.step_width == 0.2 and s.gait.n_steps == 0
    assert (s.planner.kind, s.planner.solver, s.planner.n_div) == ("rhc", "cgmres", 40)
    assert s.terrain.slope == 0.0
    assert s.robot_variation.sole_length is None and s.robot_variation.friction is None
    assert s.robot_variation.com_offset == (0.0, 0.0, 0.0)
    assert s.disturbances == (Disturbance(body="torso", force=(0, 50, 0), start=1, duration=0.1),)
    assert dict(s.criteria) == {}
    assert s.record.enabled is True


def test_full_fixture_loads_every_section():
    s = load_scenario(FULL)
    assert s.name == "full" and s.description == "every key set"
    assert s.gait.kind == "walk" and s.gait.n_steps == 4
    assert s.planner.zeta == 450.0 and isinstance(s.planner.zeta, float)
    assert s.robot_variation.com_offset == (0.01, -0.005, 0.0)
    assert [d.force for d in s.disturbances] == [(0.0, 50.0, 0.0), (-30.0, 0.0, 0.0)]
    assert dict(s.criteria) == {"min_zmp_margin": 0.005, "max_tilt_deg": 10.0, "min_touchdowns": 4}
    assert s.record.enabled is False


def test_scenario_is_frozen_and_criteria_immutable():
    s = load_scenario(FULL)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.duration = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        s.criteria["min_zmp_margin"] = 0.0  # type: ignore[index]
    hash(s)  # usable as a dict key (e.g. sweep caches)


def test_relative_robot_path_resolves_against_the_scenario_file(tmp_path):
    (tmp_path / "models").mkdir()
    xml = tmp_path / "models" / "bot.xml"
    xml.write_text("<mujoco/>")
    sub = tmp_path / "scenarios"
    sub.mkdir()
    path = write(sub, 'robot = "../models/bot.xml"\nduration = 1\n')
    assert load_scenario(path).robot == str(xml.resolve())


def test_bundled_name_resolves_to_bundled_file():
    names = list_bundled_scenarios()
    files = resources.data_dir("scenarios").glob("*.toml")
    # every bundled file but the studies (sweep files, which name a base scenario)
    assert names == tuple(
        sorted(p.stem for p in files if "base" not in tomllib.loads(p.read_text()))
    )
    if names:  # scenarios/ is filled by the scenario authors
        assert load_scenario(names[0]).source == str(resources.bundled_scenario(names[0]))
    with pytest.raises(ScenarioError, match="no bundled scenario named 'no_such_bundled'"):
        load_scenario("no_such_bundled")


def test_every_bundled_scenario_is_valid():
    for name in list_bundled_scenarios():
        load_scenario(name)


# --- overrides ------------------------------------------------------------------------------


def test_overrides_apply_in_order(tmp_path):
    path = write(tmp_path, MINIMAL)
    s = load_scenario(
        path,
        [
            "gait.step_length=0.25",
            "disturbances.0.force=[0,80,0]",
            "robot=quadruped",
            "gait.kind=walk",
            "criteria.min_zmp_margin=0.01",
            "record.enabled=false",
            "seed=3",
            "seed=4",
        ],
    )
    assert s.gait.step_length == 0.25
    assert s.disturbances[0].force == (0.0, 80.0, 0.0)
    assert s.robot == "quadruped"
    assert s.gait.kind == "walk"
    assert dict(s.criteria) == {"min_zmp_margin": 0.01}
    assert s.record.enabled is False
    assert s.seed == 4


def test_override_can_replace_a_whole_array(tmp_path):
    path = write(tmp_path, 'robot = "biped"\nduration = 2\n')
    s = load_scenario(
        path, ['disturbances=[{body="torso", force=[1, 2, 3], start=0.5, duration=0.2}]']
    )
    assert s.disturbances == (Disturbance(body="torso", force=(1, 2, 3), start=0.5, duration=0.2),)


@pytest.mark.parametrize(
    ("expression", "expected"),
    [
        ("gait.step_length=0.25", (("gait", "step_length"), 0.25)),
        ("disturbances.0.force=[0,80,0]", (("disturbances", "0", "force"), [0, 80, 0])),
        ("robot=biped", (("robot",), "biped")),  # a bare word is a string
        ("robot=../models/bot.xml", (("robot",), "../models/bot.xml")),
        ('gait.kind="walk"', (("gait", "kind"), "walk")),
        ("record.enabled=false", (("record", "enabled"), False)),
        (" seed = 5 ", (("seed",), 5)),
    ],
)
def test_parse_override(expression, expected):
    assert parse_override(expression) == expected


@pytest.mark.parametrize(
    ("expression", "fragment"),
    [
        ("gait.step_length", "without '='"),
        ("=0.25", "empty key"),
        ("gait..step_length=1", "empty key"),
        ("seed=", "empty value"),
        ("disturbances.0.force=[0,80", "malformed TOML value"),
        ("gait.step_length=1.2.3", "malformed TOML value"),
    ],
)
def test_malformed_override_is_rejected(tmp_path, expression, fragment):
    path = write(tmp_path, MINIMAL)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path, [expression])
    assert fragment in str(exc.value)
    assert str(path) in str(exc.value)
    assert expression in str(exc.value)


@pytest.mark.parametrize(
    ("expression", "key", "fragment"),
    [
        ("gait.step_lenght=0.2", "gait.step_lenght", "unknown key 'step_lenght'"),
        ("gaits.kind=walk", "gaits.kind", "unknown key 'gaits'"),
        ("disturbances.1.force=[0,1,0]", "disturbances.1.force", "index '1' out of range"),
        ("disturbances.x.force=[0,1,0]", "disturbances.x.force", "out of range"),
        ("disturbances.0.forse=[0,1,0]", "disturbances.0.forse", "unknown key 'forse'"),
        ("criteria.max_fun=1", "criteria.max_fun", "unknown criterion 'max_fun'"),
        ("duration.x=1", "duration.x", "is a value, not a table"),
        ("gait.step_length=0.7", "gait.step_length", "out of range"),
        ("gait.n_steps=2.5", "gait.n_steps", "expected an integer"),
    ],
)
def test_invalid_override_names_file_and_key(tmp_path, expression, key, fragment):
    path = write(tmp_path, MINIMAL)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path, [expression])
    message = assert_error(exc, path, key)
    assert fragment in message


# --- invalid documents ----------------------------------------------------------------------


BAD_DOCUMENTS = [
    # (TOML appended to a valid document or replacing keys, key path, message fragment)
    ("colour = 1", "colour", "unknown key 'colour': allowed at the top level are name,"),
    ("[gait]\nstep_lenght = 0.2", "gait.step_lenght", "allowed in [gait] are kind, step_length"),
    ("[planner]\nsolver = 'ipopt'", "planner.solver", 'expected one of "cgmres", "sweep"'),
    ("[sim]\ntimestep = true", "sim.timestep", "got boolean true"),
    ("[gait]\nstep_length = true", "gait.step_length", "expected a number in [-0.6, 0.6]"),
    ("[gait]\nn_steps = true", "gait.n_steps", "expected an integer in [0, 1000]"),
    ("[gait]\nn_steps = 2.0", "gait.n_steps", "got number 2.0"),
    ("[gait]\nkind = 3", "gait.kind", "got integer 3"),
    ("[gait]\nstep_length = nan", "gait.step_length", "must be finite"),
    ("[terrain]\nslope = inf", "terrain.slope", "must be finite"),
    ("[terrain]\nslope = -inf", "terrain.slope", "must be finite"),
    ("[terrain]\nslope = 25", "terrain.slope", "25 is out of range: expected a number in [-20"),
    ("[gait]\nsingle_support = 0", "gait.single_support", "expected a number in (0, 5]"),
    ("[planner]\nn_div = 0", "planner.n_div", "out of range"),
    ("[robot_variation]\nmass_scale = 0.4", "robot_variation.mass_scale", "[0.5, 2]"),
    ("[robot_variation]\nsole_width = 1.0", "robot_variation.sole_width", "out of range"),
    ("[robot_variation]\ncom_offset = [0, 0]", "robot_variation.com_offset", "array of 3"),
    ("[robot_variation]\ncom_offset = [0, 0, 0.2]", "robot_variation.com_offset.2", "[-0.1, 0.1]"),
    ("[robot_variation]\ncom_offset = [0, true, 0]", "robot_variation.com_offset.1", "boolean"),
    ("[record]\nenabled = 1", "record.enabled", "expected true or false"),
    ("[criteria]\nmin_zmp_marjin = 0.01", "criteria.min_zmp_marjin", "unknown criterion"),
    ("[criteria]\nmin_zmp_margin = nan", "criteria.min_zmp_margin", "must be finite"),
    ("[criteria]\nmin_zmp_margin = '0.01'", "criteria.min_zmp_margin", "got string"),
    ("gait = 3", "gait", "expected a table"),
    ("disturbances = 3", "disturbances", "expected an array of tables"),
    ("[sim]\ncontrol_period = 0.0011", "sim.control_period", "not an integer multiple"),
    ("[sim]\ntimestep = 0.003", "sim.timestep", "(0, 0.002]"),
    ("seed = -1", "seed", "[0, 4294967295]"),
    ("seed = 4294967296", "seed", "out of range"),
    ("name = 'a/b'", "name", "path separators"),
]


@pytest.mark.parametrize(("extra", "key", "fragment"), BAD_DOCUMENTS)
def test_invalid_value_names_file_and_key(tmp_path, extra, key, fragment):
    base = 'robot = "biped"\nduration = 2\n'
    # Tables go after the top-level keys, top-level keys before them.
    path = write(tmp_path, base + extra + "\n" if extra.startswith("[") else extra + "\n" + base)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert fragment in assert_error(exc, path, key)


@pytest.mark.parametrize(
    ("entry", "key", "fragment"),
    [
        ("forse = [0, 1, 0]", "disturbances.1.forse", "allowed in [disturbances.1] are body"),
        ("force = [0, 1]", "disturbances.1.force", "array of 3 numbers"),
        ("force = [0, 2500, 0]", "disturbances.1.force.1", "[-2000, 2000]"),
        ("duration = 0", "disturbances.1.duration", "(0, 60]"),
        ("start = -1", "disturbances.1.start", "out of range"),
        ("body = ''", "disturbances.1.body", "non-empty"),
    ],
)
def test_invalid_disturbance_entry(tmp_path, entry, key, fragment):
    base = 'body = "torso"\nforce = [0, 1, 0]\nstart = 0\nduration = 0.1\n'
    name = entry.split(" =")[0]
    lines = [ln for ln in base.splitlines() if not ln.startswith(name + " ")]
    second = "\n".join([*lines, entry])
    path = write(tmp_path, f"{MINIMAL}\n[[disturbances]]\n{second}\n")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert fragment in assert_error(exc, path, key)


def test_missing_disturbance_key(tmp_path):
    path = write(tmp_path, f'{MINIMAL}\n[[disturbances]]\nbody = "torso"\nstart = 0\n')
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert "missing required key" in assert_error(exc, path, "disturbances.1.force")


@pytest.mark.parametrize("key", ["robot", "duration"])
def test_required_top_level_keys(tmp_path, key):
    text = "\n".join(ln for ln in MINIMAL.splitlines() if not ln.startswith(f"{key} ="))
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert "missing required key" in assert_error(exc, path, key)


@pytest.mark.parametrize(
    ("robot", "fragment"),
    [
        ("hexapod", "unknown bundled robot 'hexapod': expected one of berkeley_humanoid, biped, "
                    "booster_t1, go2, quadruped"),
        ("missing.xml", "does not exist"),
        ("models/robot.urdf", "must be an MJCF file ending in .xml"),
    ],
)
def test_invalid_robot(tmp_path, robot, fragment):
    path = write(tmp_path, f'robot = "{robot}"\nduration = 1\n')
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert fragment in assert_error(exc, path, "robot")


def test_not_toml_file(tmp_path):
    path = write(tmp_path, "robot: biped\nduration: 2\n", name="scn.yaml")
    with pytest.raises(ScenarioError, match="not a valid TOML file") as exc:
        load_scenario(path)
    assert str(path) in str(exc.value)


def test_binary_file(tmp_path):
    path = tmp_path / "scn.toml"
    path.write_bytes(b"\xff\xfe\x00robot")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert str(path) in str(exc.value)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(ScenarioError, match="scenario file not found") as exc:
        load_scenario(path)
    assert exc.value.path == str(path)


def test_invalid_value_never_falls_back_to_default(tmp_path):
    # The default of gait.step_width is valid, so a silent fallback would load fine.
    path = write(tmp_path, 'robot = "biped"\nduration = 1\n[gait]\nstep_width = -0.1\n')
    with pytest.raises(ScenarioError):
        load_scenario(path)


def test_control_period_multiple_tolerance(tmp_path):
    # 0.003 / 0.0005 is 6 within floating-point error: accepted.
    ok = write(tmp_path, 'robot = "biped"\nduration = 1\n[sim]\ncontrol_period = 0.003\n')
    assert load_scenario(ok).sim.control_period == 0.003
    bad = write(tmp_path, 'robot = "biped"\nduration = 1\n[sim]\ncontrol_period = 0.0002\n')
    with pytest.raises(ScenarioError) as exc:  # shorter than the physics step
        load_scenario(bad)
    assert_error(exc, bad, "sim.control_period")


# --- round trip -----------------------------------------------------------------------------


def test_toml_round_trip(tmp_path):
    original = load_scenario(FULL, ["gait.turn=-12.5", 'description="quote \\" and ünïcode"'])
    path = write(tmp_path, scenario_to_toml(original), name="resolved.toml")
    again = load_scenario(path)
    assert again == original
    assert again.source == str(path)  # source is where it was read, not part of equality
    assert scenario_to_dict(again) == scenario_to_dict(original)


def test_dict_round_trip():
    original = load_scenario(FULL)
    assert scenario_from_dict(scenario_to_dict(original), source=FULL) == original


def test_round_trip_of_defaults(tmp_path):
    original = load_scenario(write(tmp_path, MINIMAL))
    path = write(tmp_path, scenario_to_toml(original), name="resolved.toml")
    assert load_scenario(path) == original
    assert "sole_length" not in scenario_to_dict(original)["robot_variation"]  # absent stays so


def test_scenario_from_dict_without_source(tmp_path):
    s = scenario_from_dict({"robot": "biped", "duration": 1})
    assert s.name == "scenario" and s.source is None
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict({"robot": "biped", "duration": 0})
    assert exc.value.key == "duration" and exc.value.path is None


# --- criteria -------------------------------------------------------------------------------


def test_criteria_registry_has_the_documented_names():
    required = {
        "max_weight_error": "max",
        "max_zmp_com_distance": "max",
        "max_wbd_zmp_error": "max",
        "max_tilt_deg": "max",
        "min_zmp_margin": "min",
        "min_base_height": "min",
        "min_forward_speed": "min",
        "max_lateral_drift": "max",
        "max_heading_drift_deg": "max",
        "max_saturation_fraction": "max",
        "max_zmp_tracking_rms": "max",
        "min_touchdowns": "min",
    }
    assert {name: CRITERIA[name].kind for name in required} == required
    for name, criterion in CRITERIA.items():
        assert criterion.name == name
        assert name.startswith(criterion.kind + "_")  # the name says which way it passes


def test_evaluate_min_max_missing_and_nan():
    report = evaluate(
        {
            "max_tilt_deg": 5.0,
            "min_zmp_margin": 0.001,
            "min_touchdowns": 4,
            "max_lateral_drift": math.nan,
        },
        {
            "max_tilt_deg": 5.0,  # equal to a max threshold passes
            "min_zmp_margin": 0.005,
            "min_touchdowns": 4,  # equal to a min threshold passes
            "max_lateral_drift": 0.1,
            "min_base_height": 0.5,  # not measured
        },
    )
    assert report["max_tilt_deg"] == {"value": 5.0, "threshold": 5.0, "passed": True}
    assert report["min_zmp_margin"]["passed"] is False
    assert report["min_touchdowns"]["passed"] is True
    assert report["max_lateral_drift"] == {"value": None, "threshold": 0.1, "passed": False}
    assert report["min_base_height"] == {"value": None, "threshold": 0.5, "passed": False}
    with pytest.raises(KeyError, match="unknown criterion"):
        evaluate({}, {"max_fun": 1.0})


# --- docs -----------------------------------------------------------------------------------


def test_docs_key_table_is_generated_from_the_schema():
    doc = (REPO / "docs" / "scenarios.md").read_text()
    begin, end = "<!-- BEGIN GENERATED KEY TABLE -->\n", "<!-- END GENERATED KEY TABLE -->"
    assert begin in doc and end in doc
    table = doc.split(begin, 1)[1].split(end, 1)[0]
    assert table == schema_markdown(), (
        "docs/scenarios.md is out of date: run python scripts/gen_scenario_docs.py"
    )


def test_every_schema_key_is_documented():
    table = schema_markdown()

    def keys(cls, prefix):
        for f in dataclasses.fields(cls):
            if f.name == "source":
                continue
            meta = f.metadata
            if "section" in meta:
                yield from keys(meta["section"], f"{prefix}{f.name}.")
            elif "array" in meta:
                yield from keys(meta["array"], f"{prefix}{f.name}.N.")
            elif "spec" in meta:
                yield f"{prefix}{f.name}"

    for key in keys(Scenario, ""):
        assert f"| `{key}` |" in table
    for name in CRITERIA:
        assert f"| `{name}` |" in table


def test_docs_example_is_a_valid_scenario(tmp_path):
    doc = (REPO / "docs" / "scenarios.md").read_text()
    example = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    s = load_scenario(write(tmp_path, example))
    assert s.name == "biped_walk_push" and s.disturbances[0].force == (0.0, 60.0, 0.0)


def test_bare_name_loads_the_bundled_file(tmp_path, monkeypatch):
    real = resources.data_dir
    (tmp_path / "demo.toml").write_text(MINIMAL)
    monkeypatch.setattr(
        resources, "data_dir", lambda kind: tmp_path if kind == "scenarios" else real(kind)
    )
    assert list_bundled_scenarios() == ("demo",)
    s = load_scenario("demo", ["seed=9"])
    assert (s.name, s.source, s.seed) == ("demo", str(tmp_path / "demo.toml"), 9)
    with pytest.raises(ScenarioError, match="bundled scenarios are demo"):
        load_scenario("demo2")


def test_tracking_defaults_are_the_walking_controllers():
    """[tracking]'s defaults are WalkingGains' own: a scenario without the section walks as
    before."""
    import dataclasses

    from zmpwalk.scenario import TrackingConfig
    from zmpwalk.walking import WalkingGains

    defaults = WalkingGains()
    for f in dataclasses.fields(TrackingConfig):
        assert getattr(TrackingConfig(), f.name) == getattr(defaults, f.name), f.name
