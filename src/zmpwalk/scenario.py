"""Scenarios: TOML files read into frozen, validated configuration.

A scenario is one closed-loop experiment: which robot, how long, which gait, planner, terrain,
robot variation, disturbances and pass criteria. The schema is declarative: every key is one
field of a frozen dataclass below, whose :func:`_key` metadata gives its type, default, range,
unit and meaning. Validation, the ``--set`` override paths, the TOML writer and the key table of
``docs/scenarios.md`` (:func:`schema_markdown`) are all derived from it, so a new key is one line.

Every invalid input raises :class:`~zmpwalk.errors.ScenarioError` naming the file, the dotted
key path and what is allowed. A missing key takes its documented default; an invalid value never
falls back to it.

Example::

    from zmpwalk import load_scenario

    s = load_scenario("biped_walk", overrides=["gait.step_length=0.25"])
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from zmpwalk import resources
from zmpwalk.criteria import CRITERIA
from zmpwalk.errors import ScenarioError

__all__ = [
    "Disturbance",
    "GaitConfig",
    "PlannerConfig",
    "RecordConfig",
    "RobotVariation",
    "Scenario",
    "SimConfig",
    "TerrainConfig",
    "list_bundled_scenarios",
    "load_scenario",
    "parse_override",
    "scenario_from_dict",
    "scenario_to_dict",
    "scenario_to_toml",
    "schema_markdown",
]

_REQUIRED = object()


@dataclass(frozen=True)
class _Spec:
    """How one scenario key is typed, bounded and documented."""

    kind: str  # "float", "int", "str", "bool", "vector"
    doc: str
    unit: str = ""
    default: Any = _REQUIRED
    low: float | None = None
    high: float | None = None
    low_open: bool = False  # low bound excluded
    high_open: bool = False  # high bound excluded
    choices: tuple[str, ...] | None = None
    length: int | None = None  # "vector": exact number of elements
    optional: bool = False  # may be absent, then None
    nonempty: bool = False  # "str": the empty string is not allowed

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED and not self.optional

    def type_text(self) -> str:
        """The value's TOML type, in words (the docs' type column)."""
        if self.choices is not None:
            return "string"
        return {
            "float": "number",
            "int": "integer",
            "str": "string",
            "bool": "boolean",
            "vector": f"array of {self.length} numbers",
        }[self.kind]

    def range_text(self) -> str:
        """The allowed values beyond the type, in words (the docs' range column; "" for any)."""
        if self.choices is not None:
            return ", ".join(f'"{c}"' for c in self.choices)
        if self.low is None and self.high is None:
            return "non-empty" if self.nonempty else ""
        each = "each " if self.kind == "vector" else ""
        if self.high is None:
            return f"{each}{'>' if self.low_open else '≥'} {_fmt(self.low)}"
        if self.low is None:
            return f"{each}{'<' if self.high_open else '≤'} {_fmt(self.high)}"
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        return f"{each}{lo}{_fmt(self.low)}, {_fmt(self.high)}{hi}"

    def allowed(self) -> str:
        """What values are allowed, in words (used in error messages and the docs)."""
        if self.choices is not None:
            return "one of " + ", ".join(f'"{c}"' for c in self.choices)
        noun = {
            "float": "a number",
            "int": "an integer",
            "str": "a string",
            "bool": "true or false",
            "vector": f"an array of {self.length} numbers",
        }[self.kind]
        if self.low is None and self.high is None:
            return noun
        each = " each" if self.kind == "vector" else ""
        if self.high is None:
            return f"{noun}{each} {'>' if self.low_open else '≥'} {_fmt(self.low)}"
        if self.low is None:
            return f"{noun}{each} {'<' if self.high_open else '≤'} {_fmt(self.high)}"
        lo = "(" if self.low_open else "["
        hi = ")" if self.high_open else "]"
        low, high = _fmt(self.low), _fmt(self.high)
        return f"{noun}{each} in {lo}{low}, {high}{hi}"


def _key(kind: str, doc: str, default: Any = _REQUIRED, **spec: Any) -> Any:
    """A dataclass field carrying its scenario-key spec."""
    s = _Spec(kind, doc, default=default, **spec)
    if s.optional:
        default = None
    if default is _REQUIRED:
        return field(metadata={"spec": s})
    return field(default=default, metadata={"spec": s})


def _fmt(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


# --------------------------------------------------------------------------------------------
# The schema. Attribute names are a contract other modules code against.


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """``[sim]``: physics and control rates."""

    timestep: float = _key(
        "float",
        "MuJoCo physics step; smaller is more accurate and slower",
        0.0005,
        unit="s",
        low=0.0,
        high=0.002,
        low_open=True,
    )
    control_period: float = _key(
        "float",
        "RHC/tracking period (the chapter's 2 ms); must be an integer multiple of sim.timestep",
        0.002,
        unit="s",
        low=0.0,
        high=0.05,
        low_open=True,
    )


@dataclass(frozen=True, kw_only=True)
class GaitConfig:
    """``[gait]``: the footstep plan and contact schedule."""

    kind: str = _key(
        "str",
        "gait pattern: stand still, sway the CoM, walk (biped), trot or crawl (quadruped)",
        "stand",
        choices=("stand", "sway", "walk", "trot", "crawl"),
    )
    step_length: float = _key(
        "float",
        "forward length of each step (negative walks backwards)",
        0.0,
        unit="m",
        low=-0.6,
        high=0.6,
    )
    step_width: float = _key(
        "float",
        "lateral distance between left and right footholds",
        0.2,
        unit="m",
        low=0.0,
        high=1.0,
    )
    lateral_step: float = _key(
        "float",
        "sideways displacement per step (positive to the left)",
        0.0,
        unit="m",
        low=-0.3,
        high=0.3,
    )
    turn: float = _key(
        "float",
        "heading change per step (positive counter-clockwise)",
        0.0,
        unit="deg",
        low=-45.0,
        high=45.0,
    )
    n_steps: int = _key("int", "number of steps; 0 plans none (stand/sway)", 0, low=0, high=1000)
    single_support: float = _key(
        "float",
        "duration of each single-support (swing) phase",
        0.6,
        unit="s",
        low=0.0,
        high=5.0,
        low_open=True,
    )
    double_support: float = _key(
        "float",
        "duration of each double-support (ZMP transfer) phase",
        0.1,
        unit="s",
        low=0.0,
        high=5.0,
    )
    swing_height: float = _key(
        "float",
        "apex height of the swing foot above the ground",
        0.05,
        unit="m",
        low=0.0,
        high=0.3,
    )
    sway_amplitude: float = _key(
        "float",
        "lateral CoM sway amplitude of the sway gait",
        0.05,
        unit="m",
        low=0.0,
        high=0.3,
    )
    sway_period: float = _key(
        "float", "period of the sway gait", 2.0, unit="s", low=0.0, high=30.0, low_open=True
    )
    adjust_steps: bool = _key(
        "bool",
        "biped walk: move the next footsteps where a push exceeds what the ZMP inside the "
        "sole absorbs (capture point)",
        True,
    )
    start_delay: float = _key(
        "float",
        "standing time before the first step or sway",
        0.5,
        unit="s",
        low=0.0,
        high=10.0,
    )


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    """``[planner]``: the receding-horizon planner and its solver."""

    kind: str = _key(
        "str",
        "planner: the chapter's RHC, or a linear preview-control baseline",
        "rhc",
        choices=("rhc", "preview"),
    )
    solver: str = _key(
        "str",
        "RHC solver: C/GMRES (Ohtsuka), the chapter's backward sweep, or RHGM",
        "cgmres",
        choices=("cgmres", "sweep", "rhgm"),
    )
    horizon: float = _key(
        "float",
        "prediction horizon; about one step covers the CoG time constant",
        0.8,
        unit="s",
        low=0.0,
        high=5.0,
        low_open=True,
    )
    n_div: int = _key(
        "int", "grid points along the horizon; more is finer and slower", 40, low=1, high=1000
    )
    zeta: float = _key(
        "float",
        "continuation stabilisation gain ζ (dF/dt = −ζF)",
        50.0,
        unit="1/s",
        low=0.0,
        high=1e5,
        low_open=True,
    )
    gmres_iterations: int = _key("int", "GMRES (Krylov) iterations per update", 10, low=1, high=100)
    formulation: str = _key(
        "str",
        'RHC: "decoupled" solves the CoG RHC, then (with planner.swing_leg) a swing-leg RHC '
        'along its plan; "appended" solves one RHC of the CoG with the swinging leg '
        "appended (the seed's eq. 4.11: nonlinear leg, slack clearance, the ZMP an input; the "
        "point mass alone in double support; the biped on flat ground)",
        "decoupled",
        choices=("decoupled", "appended"),
    )
    swing_leg: bool = _key(
        "bool",
        "RHC: plan each swing with the chapter's swing-leg RHC (slack clearance, §4; the biped's "
        "2-link leg, a trot's swinging diagonal pair; not the crawl, not on terrain); false "
        "(and the preview baseline): the swing feet follow their paths. The decoupled "
        "formulation's second RHC: the appended one plans the swing leg in its own problem "
        "either way",
        False,
    )


@dataclass(frozen=True, kw_only=True)
class TrackingConfig:
    """``[tracking]``: the biped walking controller's task bandwidths and weights (its
    ``WalkingGains``; the defaults are the bundled biped's). A robot whose trunk is a small
    part of its mass (the legs a third each) needs a stiffer trunk task: the swing leg's
    reaction otherwise rolls the trunk."""

    trunk_omega: float = _key(
        "float",
        "bandwidth of the trunk orientation's PD; higher holds the trunk stiffer",
        20.0,
        unit="rad/s",
        low=0.0,
        high=200.0,
        low_open=True,
    )
    w_trunk: float = _key(
        "float",
        "weight of the trunk orientation task against the swing (30) and posture (0.3) tasks",
        3.0,
        low=0.0,
        high=1e4,
        low_open=True,
    )
    swing_omega: float = _key(
        "float",
        "bandwidth of the swing foot's PD (critically damped)",
        40.0,
        unit="rad/s",
        low=0.0,
        high=200.0,
        low_open=True,
    )
    w_swing: float = _key(
        "float", "weight of the swing foot task", 30.0, low=0.0, high=1e4, low_open=True
    )
    posture_omega: float = _key(
        "float",
        "bandwidth of the joint-posture regularisation (holds joints no task uses: waist, arms)",
        5.0,
        unit="rad/s",
        low=0.0,
        high=200.0,
        low_open=True,
    )
    w_posture: float = _key(
        "float", "weight of the joint-posture task", 0.3, low=0.0, high=1e4, low_open=True
    )
    cop_margin: float = _key(
        "float",
        "each foot's CoP is kept this far inside its sole; larger is safer, leaves less reach",
        0.01,
        unit="m",
        low=0.0,
        high=0.1,
    )


@dataclass(frozen=True, kw_only=True)
class TerrainConfig:
    """``[terrain]``: the ground the robot walks on."""

    slope: float = _key(
        "float", "ground inclination, uphill along +x", 0.0, unit="deg", low=-20.0, high=20.0
    )
    step_height: float = _key(
        "float",
        "height of a ground step (negative: a step down)",
        0.0,
        unit="m",
        low=-0.2,
        high=0.2,
    )
    step_x: float = _key(
        "float", "x position of the ground step's edge", 1.0, unit="m", low=0.0, high=100.0
    )


@dataclass(frozen=True, kw_only=True)
class RobotVariation:
    """``[robot_variation]``: changes to the robot.

    ``sole_length`` and ``sole_width`` change the robot itself (planner and plant alike);
    ``mass_scale``, ``trunk_mass_scale``, ``com_offset``, ``friction`` and ``force_noise`` are
    plant-only errors the planner does not know.
    """

    sole_length: float | None = _key(
        "float",
        "biped sole length (planner and plant); absent keeps the model's",
        unit="m",
        low=0.05,
        high=0.5,
        optional=True,
    )
    sole_width: float | None = _key(
        "float",
        "biped sole width (planner and plant); absent keeps the model's",
        unit="m",
        low=0.03,
        high=0.4,
        optional=True,
    )
    mass_scale: float = _key(
        "float", "plant-only factor on every body mass and inertia", 1.0, low=0.5, high=2.0
    )
    trunk_mass_scale: float = _key(
        "float",
        "plant-only factor on the trunk's (the robot description's) mass and inertia, on top "
        "of mass_scale",
        1.0,
        low=0.5,
        high=2.0,
    )
    com_offset: tuple[float, float, float] = _key(
        "vector",
        "plant-only shift of the trunk's centre of mass (x, y, z)",
        (0.0, 0.0, 0.0),
        unit="m",
        low=-0.1,
        high=0.1,
        length=3,
    )
    friction: float | None = _key(
        "float",
        "plant-only sliding friction of the feet; absent keeps the model's",
        low=0.05,
        high=3.0,
        optional=True,
    )
    force_noise: float = _key(
        "float",
        "std of seeded Gaussian noise on measured contact forces",
        0.0,
        unit="N",
        low=0.0,
        high=100.0,
    )


@dataclass(frozen=True, kw_only=True)
class Disturbance:
    """One ``[[disturbances]]`` entry: a constant external force on a body for a while."""

    body: str = _key(
        "str",
        "body the force acts on: trunk (the robot description's trunk) or a MuJoCo body name",
        nonempty=True,
    )
    force: tuple[float, float, float] = _key(
        "vector",
        "force at the body's CoM, world frame",
        unit="N",
        low=-2000.0,
        high=2000.0,
        length=3,
    )
    start: float = _key("float", "when the push starts", unit="s", low=0.0)
    duration: float = _key(
        "float", "how long the push lasts", unit="s", low=0.0, high=60.0, low_open=True
    )
    magnitude: float | None = _key(
        "float",
        "the force's norm: force is scaled to it and gives only the direction (a scalar to "
        "sweep, e.g. bisect); absent keeps force as written",
        unit="N",
        low=0.0,
        high=2000.0,
        optional=True,
    )


@dataclass(frozen=True, kw_only=True)
class RecordConfig:
    """``[record]``: what the run records."""

    enabled: bool = _key(
        "bool",
        "write recording.rrd (Rerun) into the run directory; --no-record overrides",
        True,
    )


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One closed-loop experiment, validated. Build it with :func:`load_scenario`.

    ``source`` (the file it came from) does not take part in equality: two scenarios with the
    same content are equal wherever they were read from.
    """

    name: str = _key(
        "str", "run name (empty: the file's stem); the default run directory is runs/NAME", ""
    )
    description: str = _key("str", "one-line description shown by `zmpwalk list`", "")
    robot: str = _key(
        "str",
        "bundled robot (biped, quadruped; the published go2, berkeley_humanoid, booster_t1), "
        "or path to an MJCF .xml file or a robot .toml file (docs/robots.md), relative to the "
        "scenario file",
    )
    duration: float = _key("float", "simulated time", unit="s", low=0.0, high=3600.0, low_open=True)
    seed: int = _key(
        "int",
        "seed of every random element (initial perturbation, noise)",
        0,
        low=0,
        high=2**32 - 1,
    )
    initial_perturbation: float = _key(
        "float",
        "scale of the seeded random perturbation of the initial state",
        0.002,
        unit="m or rad",
        low=0.0,
        high=0.05,
    )
    sim: SimConfig = field(
        default_factory=SimConfig,
        metadata={"section": SimConfig, "doc": "physics and control rates"},
    )
    gait: GaitConfig = field(
        default_factory=GaitConfig,
        metadata={"section": GaitConfig, "doc": "footstep plan and contact schedule"},
    )
    planner: PlannerConfig = field(
        default_factory=PlannerConfig,
        metadata={"section": PlannerConfig, "doc": "RHC planner and solver"},
    )
    tracking: TrackingConfig = field(
        default_factory=TrackingConfig,
        metadata={"section": TrackingConfig, "doc": "biped walking controller's task gains"},
    )
    terrain: TerrainConfig = field(
        default_factory=TerrainConfig, metadata={"section": TerrainConfig, "doc": "ground shape"}
    )
    robot_variation: RobotVariation = field(
        default_factory=RobotVariation,
        metadata={"section": RobotVariation, "doc": "robot and plant-only errors"},
    )
    disturbances: tuple[Disturbance, ...] = field(
        default=(), metadata={"array": Disturbance, "doc": "external pushes"}
    )
    criteria: Mapping[str, float] = field(
        default_factory=lambda: MappingProxyType({}),
        hash=False,
        metadata={"criteria": True, "doc": "pass thresholds by criterion name"},
    )
    record: RecordConfig = field(
        default_factory=RecordConfig, metadata={"section": RecordConfig, "doc": "recording"}
    )
    source: str | None = field(default=None, compare=False)


BUNDLED_ROBOTS = ("biped", "quadruped")
"""Robots shipped in ``assets/`` (README)."""


# --------------------------------------------------------------------------------------------
# Validation


def _schema_keys(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls) if f.name != "source"]


def _type_name(value: Any) -> str:
    return {
        bool: "boolean",
        int: "integer",
        float: "number",
        str: "string",
        list: "array",
        dict: "table",
    }.get(type(value), type(value).__name__)


def _shown(value: Any) -> str:
    return f"{_type_name(value)} {json.dumps(value, default=str)}"


class _Checker:
    """Validates raw TOML data against the schema, naming ``path`` in every error."""

    def __init__(self, path: str | None):
        self.path = path

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(message, path=self.path, key=key)

    def number(self, key: str, value: Any, spec: _Spec, noun: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected {spec.allowed()}, got {_shown(value)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise self.fail(key, f"expected {spec.allowed()}, got {value} (must be finite)")
        below = spec.low is not None and (value <= spec.low if spec.low_open else value < spec.low)
        above = spec.high is not None and (
            value >= spec.high if spec.high_open else value > spec.high
        )
        if below or above:
            raise self.fail(key, f"{noun} {value} is out of range: expected {spec.allowed()}")
        return value

    def value(self, key: str, value: Any, spec: _Spec) -> Any:
        if spec.kind == "float":
            return float(self.number(key, value, spec, "value"))
        if spec.kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.fail(key, f"expected {spec.allowed()}, got {_shown(value)}")
            return int(self.number(key, value, spec, "value"))
        if spec.kind == "bool":
            if not isinstance(value, bool):
                raise self.fail(key, f"expected {spec.allowed()}, got {_shown(value)}")
            return value
        if spec.kind == "str":
            if not isinstance(value, str):
                raise self.fail(key, f"expected {spec.allowed()}, got {_shown(value)}")
            if spec.nonempty and not value.strip():
                raise self.fail(key, "expected a non-empty string")
            if spec.choices is not None and value not in spec.choices:
                raise self.fail(key, f"unknown value {value!r}: expected {spec.allowed()}")
            return value
        if spec.kind == "vector":
            if not isinstance(value, list) or len(value) != spec.length:
                raise self.fail(key, f"expected {spec.allowed()}, got {_shown(value)}")
            return tuple(
                float(self.number(f"{key}.{i}", v, spec, "element")) for i, v in enumerate(value)
            )
        raise AssertionError(spec.kind)

    def table(self, cls: type, raw: Any, prefix: str) -> dict[str, Any]:
        """Validated constructor arguments of schema dataclass ``cls`` from TOML table ``raw``."""
        if not isinstance(raw, dict):
            raise self.fail(prefix, f"expected a table, got {_shown(raw)}")
        allowed = _schema_keys(cls)
        for name in raw:
            if name not in allowed:
                where = f"{prefix}.{name}" if prefix else name
                scope = f"in [{prefix}]" if prefix else "at the top level"
                raise self.fail(
                    where, f"unknown key {name!r}: allowed {scope} are {', '.join(allowed)}"
                )
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.name == "source":
                continue
            key = f"{prefix}.{f.name}" if prefix else f.name
            meta = f.metadata
            if "section" in meta:
                if f.name in raw:
                    kwargs[f.name] = meta["section"](
                        **self.table(meta["section"], raw[f.name], key)
                    )
            elif "array" in meta:
                if f.name in raw:
                    kwargs[f.name] = self.array(meta["array"], raw[f.name], key)
            elif "criteria" in meta:
                if f.name in raw:
                    kwargs[f.name] = self.criteria(raw[f.name], key)
            else:
                spec: _Spec = meta["spec"]
                if f.name in raw:
                    kwargs[f.name] = self.value(key, raw[f.name], spec)
                elif spec.required:
                    raise self.fail(key, f"missing required key: expected {spec.allowed()}")
        return kwargs

    def array(self, cls: type, raw: Any, prefix: str) -> tuple[Any, ...]:
        if not isinstance(raw, list):
            raise self.fail(prefix, f"expected an array of tables, got {_shown(raw)}")
        return tuple(cls(**self.table(cls, entry, f"{prefix}.{i}")) for i, entry in enumerate(raw))

    def criteria(self, raw: Any, prefix: str) -> Mapping[str, float]:
        if not isinstance(raw, dict):
            raise self.fail(prefix, f"expected a table, got {_shown(raw)}")
        spec = _Spec("float", "threshold")
        out: dict[str, float] = {}
        for name, value in raw.items():
            key = f"{prefix}.{name}"
            if name not in CRITERIA:
                raise self.fail(
                    key, f"unknown criterion {name!r}: allowed are {', '.join(CRITERIA)}"
                )
            out[name] = float(self.number(key, value, spec, "threshold"))
        return MappingProxyType(out)


def _resolve_robot(robot: str, checker: _Checker) -> str:
    """A bundled robot's name as is, or an MJCF or robot-file path made absolute (relative to
    the scenario file)."""
    looks_like_path = robot.endswith((".xml", ".toml")) or "/" in robot or os.sep in robot
    if not looks_like_path:
        names = resources.bundled_robot_names()
        if robot not in names:
            raise checker.fail(
                "robot",
                f"unknown bundled robot {robot!r}: expected one of "
                f"{', '.join(names) or '(none installed)'}, a path to an MJCF .xml file or to "
                "a robot .toml file",
            )
        return robot
    if not robot.endswith((".xml", ".toml")):
        raise checker.fail(
            "robot",
            f"robot file {robot!r} must be an MJCF file ending in .xml or a robot file ending "
            "in .toml",
        )
    path = Path(robot).expanduser()
    if not path.is_absolute():
        base = Path(checker.path).parent if checker.path else Path.cwd()
        path = base / path
    if not path.is_file():
        raise checker.fail("robot", f"robot file {str(path)!r} does not exist")
    return str(path.resolve())


def _scaled_push(d: Disturbance, key: str, checker: _Checker) -> Disturbance:
    """The push with its force scaled to ``magnitude`` (when given): force keeps the direction."""
    if d.magnitude is None:
        return d
    norm = math.sqrt(sum(f * f for f in d.force))
    if norm == 0.0:
        raise checker.fail(
            f"{key}.magnitude",
            "a magnitude needs a direction: expected a nonzero force (its direction is kept)",
        )
    force = tuple(f * (d.magnitude / norm) for f in d.force)
    if max(abs(f) for f in force) > 2000.0:
        raise checker.fail(
            f"{key}.magnitude", f"{d.magnitude:g} N gives a force component beyond ±2000 N"
        )
    return dataclasses.replace(d, force=force)


def scenario_from_dict(
    data: Mapping[str, Any], source: str | os.PathLike | None = None
) -> Scenario:
    """Validate raw scenario data (as parsed from TOML) into a :class:`Scenario`.

    Args:
        data: The TOML document as nested dicts/lists.
        source: File the data came from: names errors, gives the default ``name`` (its stem)
            and the directory a relative ``robot`` path resolves against.

    Raises:
        ScenarioError: Any unknown key, wrong type, non-finite or out-of-range value.
    """
    src = None if source is None else str(source)
    checker = _Checker(src)
    kwargs = checker.table(Scenario, dict(data), "")
    kwargs["robot"] = _resolve_robot(kwargs["robot"], checker)
    name = kwargs.get("name") or (Path(src).stem if src else "scenario")
    if "/" in name or "\\" in name or name in (".", ".."):
        raise checker.fail("name", f"name {name!r} must not contain path separators")
    kwargs["name"] = name
    if "disturbances" in kwargs:
        kwargs["disturbances"] = tuple(
            _scaled_push(d, f"disturbances.{i}", checker)
            for i, d in enumerate(kwargs["disturbances"])
        )
    sim: SimConfig = kwargs.get("sim", SimConfig())
    ratio = sim.control_period / sim.timestep
    n = round(ratio)
    if n < 1 or abs(sim.control_period - n * sim.timestep) > 1e-9:
        raise checker.fail(
            "sim.control_period",
            f"{sim.control_period:g} s is not an integer multiple of sim.timestep "
            f"{sim.timestep:g} s: expected k × sim.timestep for an integer k ≥ 1",
        )
    return Scenario(source=src, **kwargs)


# --------------------------------------------------------------------------------------------
# Overrides


def _parse_toml_value(text: str) -> Any:
    return tomllib.loads(f"v = {text}")["v"]


def parse_override(expression: str) -> tuple[tuple[str, ...], Any]:
    """Parse one ``--set KEY=VALUE`` expression.

    The value is a TOML value (``0.25``, ``[0, 80, 0]``, ``true``, ``"walk"``); a bare word that
    is not a TOML value is taken as a string (``robot=biped``, ``gait.kind=walk``).

    Returns:
        The key path split at dots (``("disturbances", "0", "force")``) and the parsed value.

    Raises:
        ScenarioError: No ``=``, an empty key or key segment, an empty or malformed value.
    """
    return _parse_override(expression, None)


def _parse_override(expression: str, path: str | None) -> tuple[tuple[str, ...], Any]:
    where = f"(in --set {expression!r})"
    if "=" not in expression:
        raise ScenarioError(
            f"override without '=': expected KEY=VALUE, e.g. gait.step_length=0.25 {where}",
            path=path,
        )
    key, text = (s.strip() for s in expression.split("=", 1))
    parts = tuple(p.strip() for p in key.split("."))
    if not key or any(not p for p in parts):
        raise ScenarioError(
            f"empty key: expected a dotted key path like gait.step_length {where}", path=path
        )
    if not text:
        raise ScenarioError(f"empty value: expected a TOML value {where}", path=path, key=key)
    try:
        value = _parse_toml_value(text)
    except tomllib.TOMLDecodeError as exc:
        if text[0] in "[{\"'" or re.fullmatch(r"[+-]?[0-9][0-9_.eE+:-]*", text):
            raise ScenarioError(
                f"malformed TOML value {text!r} ({exc}) {where}", path=path, key=key
            ) from None
        value = text
    return parts, value


def _apply_override(
    data: dict[str, Any], parts: tuple[str, ...], value: Any, path: str | None
) -> None:
    """Set ``value`` at key path ``parts`` in raw ``data``, checking the path against the schema."""
    dotted = ".".join(parts)

    def fail(message: str) -> ScenarioError:
        return ScenarioError(f"{message} (in --set {dotted}=...)", path=path, key=dotted)

    cls: type | None = Scenario
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            # Inside an array of tables: the part is an index of an existing entry.
            if not part.isdigit() or int(part) >= len(node):
                raise fail(
                    f"index {part!r} out of range: {'.'.join(parts[:i])} has {len(node)} "
                    f"entries (indices 0..{len(node) - 1}); set the whole array to add entries"
                )
            index = int(part)
            if last:
                node[index] = value
                return
            if not isinstance(node[index], dict):
                raise fail(f"{'.'.join(parts[: i + 1])} is not a table")
            node = node[index]
            continue
        if cls is None:  # the criteria table
            if part not in CRITERIA or not last:
                raise fail(f"unknown criterion {part!r}: allowed are {', '.join(CRITERIA)}")
            node[part] = value
            return
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
        if part not in fields:
            scope = f"in [{'.'.join(parts[:i])}]" if i else "at the top level"
            raise fail(f"unknown key {part!r}: allowed {scope} are {', '.join(fields)}")
        if last:
            node[part] = value
            return
        meta = fields[part].metadata
        if "section" in meta:
            cls = meta["section"]
            node = node.setdefault(part, {})
        elif "array" in meta:
            cls = meta["array"]
            node = node.setdefault(part, [])
        elif "criteria" in meta:
            cls = None
            node = node.setdefault(part, {})
        else:
            raise fail(f"{'.'.join(parts[: i + 1])} is a value, not a table")
        if not isinstance(node, dict | list):
            raise fail(f"{'.'.join(parts[: i + 1])} is not a table in the scenario")


# --------------------------------------------------------------------------------------------
# Loading


def _resolve_path(path_or_name: str | os.PathLike) -> Path:
    text = os.fspath(path_or_name)
    path = Path(text)
    is_path = (
        isinstance(path_or_name, os.PathLike)
        or text.endswith(".toml")
        or "/" in text
        or os.sep in text
        or path.is_file()
    )
    if is_path:
        return path
    bundled = list_bundled_scenarios()
    if text not in bundled:
        allowed = f"bundled scenarios are {', '.join(bundled)}" if bundled else "none installed"
        raise ScenarioError(
            f"no bundled scenario named {text!r} and no such file: {allowed}; "
            "or pass a path to a .toml file",
            path=text,
        )
    return resources.bundled_scenario(text)


def load_scenario(path_or_name: str | os.PathLike, overrides: Sequence[str] = ()) -> Scenario:
    """Read, override and validate a scenario.

    Args:
        path_or_name: A TOML file, or a bundled scenario's name (``biped_stand``).
        overrides: ``--set`` expressions (``"gait.step_length=0.25"``) applied in order on top
            of the file, see :func:`parse_override`.

    Raises:
        ScenarioError: Missing or unreadable file, not TOML, or any invalid key or value.
    """
    path = _resolve_path(path_or_name)
    shown = str(path)
    if not path.is_file():
        bundled = list_bundled_scenarios()
        hint = f" (bundled scenarios: {', '.join(bundled)})" if bundled else ""
        raise ScenarioError(f"scenario file not found{hint}", path=shown)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"not a valid TOML file: {exc}", path=shown) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read the scenario file: {exc}", path=shown) from None
    for expression in overrides:
        parts, value = _parse_override(expression, shown)
        _apply_override(data, parts, value, shown)
    return scenario_from_dict(data, source=shown)


def list_bundled_scenarios() -> tuple[str, ...]:
    """Names of the bundled scenarios (load one with ``load_scenario(name)``)."""
    try:
        directory = resources.data_dir("scenarios")
    except FileNotFoundError:
        return ()
    return tuple(sorted(p.stem for p in directory.glob("*.toml") if not is_sweep_file(p)))


def list_bundled_sweeps() -> tuple[Path, ...]:
    """The bundled sweep files (studies) among ``scenarios/*.toml``."""
    try:
        directory = resources.data_dir("scenarios")
    except FileNotFoundError:
        return ()
    return tuple(sorted(p for p in directory.glob("*.toml") if is_sweep_file(p)))


def is_sweep_file(path: str | os.PathLike) -> bool:
    """Whether a TOML file is a sweep (it names a ``base`` scenario), not a scenario."""
    try:
        return "base" in tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False


# --------------------------------------------------------------------------------------------
# Writing


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The scenario as plain TOML-able data; ``scenario_from_dict`` of it gives it back.

    Absent optional keys (``None``) are left out; ``source`` is not a key.
    """

    def convert(obj: Any) -> Any:
        if dataclasses.is_dataclass(obj):
            return {
                f.name: convert(getattr(obj, f.name))
                for f in dataclasses.fields(obj)
                if f.name != "source" and getattr(obj, f.name) is not None
            }
        if isinstance(obj, tuple):
            return [convert(v) for v in obj]
        if isinstance(obj, Mapping):
            return {k: convert(v) for k, v in obj.items()}
        return obj

    return convert(scenario)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write non-finite {value} to a scenario")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # JSON string escapes are TOML escapes
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _toml_key(key: str) -> str:
    bare = key and all(c.isalnum() or c in "_-" for c in key) and key.isascii()
    return key if bare else json.dumps(key)


def scenario_to_toml(scenario: Scenario) -> str:
    """The scenario as a TOML document that :func:`load_scenario` reads back to an equal one."""
    data = scenario_to_dict(scenario)
    lines = [f"# Resolved scenario {scenario.name!r} (source: {scenario.source})"]
    tables: list[tuple[str, Any]] = []
    for key, value in data.items():
        if isinstance(value, dict) or (
            isinstance(value, list) and value and isinstance(value[0], dict)
        ):
            tables.append((key, value))
        else:
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    for key, value in tables:
        entries = value if isinstance(value, list) else [value]
        header = f"[[{_toml_key(key)}]]" if isinstance(value, list) else f"[{_toml_key(key)}]"
        for entry in entries:
            lines += ["", header]
            lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in entry.items()]
    return "\n".join(lines) + "\n"


def _cells(row: str) -> str:
    """Escape pipes inside the cells of a generated Markdown table row."""
    inner = row[2:-2].split(" | ")
    return "| " + " | ".join(c.replace("|", "\\|") for c in inner) + " |"


def schema_markdown() -> str:
    """The key table of ``docs/scenarios.md``: every key's path, type, default, range, unit and
    description, then the criteria."""
    rows = [
        "| key | type | default | allowed | unit | description |",
        "|---|---|---|---|---|---|",
    ]

    def default_text(spec: _Spec) -> str:
        if spec.optional:
            return "absent"
        if spec.default is _REQUIRED:
            return "**required**"
        if isinstance(spec.default, str):
            return f'`"{spec.default}"`' if spec.default else '`""`'
        default = spec.default
        return f"`{_toml_value(list(default) if isinstance(default, tuple) else default)}`"

    def walk(cls: type, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            if f.name == "source":
                continue
            key = f"{prefix}{f.name}"
            meta = f.metadata
            if "section" in meta:
                walk(meta["section"], f"{key}.")
            elif "array" in meta:
                rows.append(f"| `[[{key}]]` | array of tables | `[]` |  |  | {meta['doc']} |")
                walk(meta["array"], f"{key}.N.")
            elif "criteria" in meta:
                rows.append(
                    f"| `{key}.NAME` | number | none | finite | per criterion | "
                    f"{meta['doc']}; NAME from the criteria table below |"
                )
            else:
                spec: _Spec = meta["spec"]
                rows.append(
                    f"| `{key}` | {spec.type_text()} | {default_text(spec)} | "
                    f"{spec.range_text()} | {spec.unit} | {spec.doc} |"
                )

    walk(Scenario, "")
    rows[2:] = [_cells(r) for r in rows[2:]]
    rows += ["", "| criterion | passes when | unit | value |", "|---|---|---|---|"]
    for c in CRITERIA.values():
        sign = "value ≤ threshold" if c.kind == "max" else "value ≥ threshold"
        rows.append(_cells(f"| `{c.name}` | {sign} | {c.unit} | {c.doc} |"))
    return "\n".join(rows) + "\n"
