"""Robot files: a small TOML file that points at an MJCF and completes or overrides what
:func:`zmpwalk.robot_inference.describe` infers from it.

Schema (every key but ``model`` optional; unknown keys and wrong types are errors)::

    model = "my_biped.xml"        # the MJCF, relative to this file
    stance_key = "home"           # the standing keyframe (default: "stance", "stand", the first)
    floor = "ground"              # the ground plane geom (default: the worldbody's only plane)

    [trunk]
    body = "pelvis"               # default: the body of the free joint

    [[legs]]                      # all legs or none (none: inferred)
    name = "left"                 # left/right (biped); FL/FR/RL/RR (quadruped)
    joints = ["l_hip_z", "l_hip_x", "l_hip_y", "l_knee_y", ...]
    foot = "l_ankle_link"         # the chain's last body
    contact = "sole"              # "sole" (box geom) or "point" (sphere geom)
    geom = "l_sole"               # optional: default the foot's box or sphere geom
    hip_pitch = "l_hip_y"         # optional: default inferred from the joint axes
    knee = "l_knee_y"             # optional: likewise

    [conversion]                  # optional: load-time edits of a published model (MjSpec)
    actuators = "torque"          # servos become torque motors within their force range
    timestep = 0.0005             # [s] physics step, in (0, 0.001]

Every error is a :class:`RobotFileError` naming the file and the key.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from zmpwalk.errors import ModelError
from zmpwalk.robot_conversion import ACTUATOR_CONVERSIONS, MAX_TIMESTEP, Conversion
from zmpwalk.robot_description import BIPED_LEGS, QUADRUPED_LEGS, FootKind, RobotDescription

__all__ = [
    "LegSpec",
    "RobotFile",
    "RobotFileError",
    "is_robot_file_text",
    "load_robot_file",
    "robot_file_text",
]

MAX_BYTES = 1 << 20  # [bytes] a robot file is a few lines


class RobotFileError(ModelError):
    """A robot file is invalid: the message names the file, the key and what is allowed."""

    def __init__(self, message: str, *, path: str | None = None, key: str | None = None):
        self.path = path
        self.key = key
        where = ": ".join(p for p in (path, key) if p)
        super().__init__(f"{where}: {message}" if where else message)


@dataclass(frozen=True)
class LegSpec:
    """One ``[[legs]]`` table: what the file says about a leg (None: infer it)."""

    name: str
    joints: tuple[str, ...]
    foot: str
    contact: FootKind
    geom: str | None = None
    hip_pitch: str | None = None
    knee: str | None = None


@dataclass(frozen=True)
class RobotFile:
    """A validated robot file.

    Attributes:
        path: The file.
        model: The MJCF it points at (absolute).
        stance_key, floor, trunk: Overrides (None: inferred).
        legs: Every leg, or None (inferred).
        conversion: Load-time edits of the model (:mod:`zmpwalk.robot_conversion`); None:
            the model is simulated as authored.
    """

    path: str
    model: str
    stance_key: str | None = None
    floor: str | None = None
    trunk: str | None = None
    legs: tuple[LegSpec, ...] | None = None
    conversion: Conversion | None = None

    def fail(self, key: str, message: str) -> RobotFileError:
        return RobotFileError(message, path=self.path, key=key)


_TOP = ("model", "stance_key", "floor", "trunk", "legs", "conversion")
_CONVERSION = ("actuators", "timestep")
_TRUNK = ("body",)
_LEG = ("name", "joints", "foot", "contact", "geom", "hip_pitch", "knee")
_LEG_REQUIRED = ("name", "joints", "foot", "contact")


def _shown(value: Any) -> str:
    kind = {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)
    return f"{kind} ({value!r})" if not isinstance(value, dict | list) else kind


def is_robot_file_text(text: str) -> bool:
    """Whether TOML ``text`` is a robot file (a top-level ``model``, no scenario ``robot``)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return False
    return "model" in raw and "robot" not in raw


def load_robot_file(path: str | os.PathLike) -> RobotFile:
    """Read and validate a robot file (names are checked against the model by ``describe``).

    Raises:
        RobotFileError: Missing or unreadable file, TOML syntax, unknown key, wrong type,
            duplicate leg, missing MJCF.
    """
    file = Path(path).expanduser()
    where = str(file)

    def fail(key: str | None, message: str) -> RobotFileError:
        return RobotFileError(message, path=where, key=key)

    if not file.is_file():
        raise fail(None, "robot file does not exist" if not file.exists() else "not a file")
    try:
        data = file.read_bytes()[: MAX_BYTES + 1]
    except OSError as exc:
        raise fail(None, f"cannot read the robot file: {exc.strerror or exc}") from None
    if len(data) > MAX_BYTES:
        raise fail(None, f"larger than {MAX_BYTES} bytes: not a robot file")
    try:
        raw = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise fail(None, f"not valid TOML: {exc}") from None

    def keys(table: dict, allowed: tuple[str, ...], prefix: str) -> None:
        for name in table:
            if name not in allowed:
                scope = f"in [{prefix}]" if prefix else "at the top level"
                key = f"{prefix}.{name}" if prefix else name
                raise fail(key, f"unknown key {name!r}: allowed {scope} are {', '.join(allowed)}")

    def text(value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise fail(key, f"expected a non-empty string, got {_shown(value)}")
        return value

    keys(raw, _TOP, "")
    if "model" not in raw:
        raise fail("model", "missing: the MJCF file this robot file describes (relative to it)")
    model = Path(text(raw["model"], "model")).expanduser()
    if not model.is_absolute():
        model = file.parent / model
    if not model.is_file():
        raise fail("model", f"MJCF file {str(model)!r} does not exist")
    trunk = None
    if "trunk" in raw:
        if not isinstance(raw["trunk"], dict):
            raise fail(
                "trunk", f"expected a table ([trunk] body = ...), got {_shown(raw['trunk'])}"
            )
        keys(raw["trunk"], _TRUNK, "trunk")
        if "body" in raw["trunk"]:
            trunk = text(raw["trunk"]["body"], "trunk.body")
    legs = None
    if "legs" in raw:
        if not isinstance(raw["legs"], list) or not raw["legs"]:
            raise fail("legs", "expected an array of tables ([[legs]]), one per leg")
        specs = []
        for i, table in enumerate(raw["legs"]):
            prefix = f"legs.{i}"
            if not isinstance(table, dict):
                raise fail(prefix, f"expected a table, got {_shown(table)}")
            keys(table, _LEG, prefix)
            for name in _LEG_REQUIRED:
                if name not in table:
                    raise fail(f"{prefix}.{name}", "missing (required in every [[legs]] table)")
            name = text(table["name"], f"{prefix}.name")
            if name not in BIPED_LEGS + QUADRUPED_LEGS:
                raise fail(
                    f"{prefix}.name",
                    f"unknown leg {name!r}: a biped's legs are {', '.join(BIPED_LEGS)}, a "
                    f"quadruped's {', '.join(QUADRUPED_LEGS)}",
                )
            joints = table["joints"]
            if not isinstance(joints, list) or not joints:
                raise fail(f"{prefix}.joints", "expected a non-empty array of joint names")
            joints = tuple(text(j, f"{prefix}.joints.{k}") for k, j in enumerate(joints))
            if len(set(joints)) != len(joints):
                raise fail(f"{prefix}.joints", "a joint is listed twice")
            contact = text(table["contact"], f"{prefix}.contact")
            if contact not in ("sole", "point"):
                raise fail(
                    f"{prefix}.contact",
                    f'unknown contact {contact!r}: expected "sole" (a box geom) or "point" '
                    "(a sphere geom)",
                )
            optional = {
                k: text(table[k], f"{prefix}.{k}") if k in table else None
                for k in ("geom", "hip_pitch", "knee")
            }
            specs.append(
                LegSpec(
                    name=name,
                    joints=joints,
                    foot=text(table["foot"], f"{prefix}.foot"),
                    contact=FootKind(contact),
                    **optional,
                )
            )
        names = [s.name for s in specs]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise fail(f"legs.{i}.name", f"leg {n!r} is given twice")
        legs = tuple(specs)
    conversion = None
    if "conversion" in raw:
        table = raw["conversion"]
        if not isinstance(table, dict):
            raise fail("conversion", f"expected a table ([conversion] ...), got {_shown(table)}")
        keys(table, _CONVERSION, "conversion")
        actuators = None
        if "actuators" in table:
            actuators = text(table["actuators"], "conversion.actuators")
            if actuators not in ACTUATOR_CONVERSIONS:
                raise fail(
                    "conversion.actuators",
                    f"unknown conversion {actuators!r}: expected \"torque\" (servos become "
                    "torque motors within their force range)",
                )
        timestep = None
        if "timestep" in table:
            value = table["timestep"]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise fail("conversion.timestep", f"expected a number [s], got {_shown(value)}")
            if not (math.isfinite(value) and 0.0 < value <= MAX_TIMESTEP):
                raise fail(
                    "conversion.timestep",
                    f"{value!r} s: expected a physics step in (0, {MAX_TIMESTEP:g}] s",
                )
            timestep = float(value)
        conversion = Conversion(actuators=actuators, timestep=timestep)
    return RobotFile(
        path=where,
        model=str(model.resolve()),
        stance_key=text(raw["stance_key"], "stance_key") if "stance_key" in raw else None,
        floor=text(raw["floor"], "floor") if "floor" in raw else None,
        trunk=trunk,
        legs=legs,
        conversion=conversion,
    )


def robot_file_text(description: RobotDescription, out: str | os.PathLike) -> str:
    """A robot file (TOML) stating every part of ``description`` explicitly, its ``model``
    relative to the directory of ``out`` where that is possible."""
    model = Path(description.model).resolve()
    try:
        shown = os.path.relpath(model, Path(out).resolve().parent)
    except ValueError:  # another drive (Windows)
        shown = str(model)

    def q(s: str) -> str:  # a TOML basic string (JSON's escapes are TOML's)
        return json.dumps(s, ensure_ascii=False)

    lines = [
        "# zmpwalk robot file: the robot description of an MJCF (docs/robots.md)",
        f"model = {q(shown)}",
        f"stance_key = {q(description.stance_key)}"
        if description.stance_key
        else "# stance_key: the model has no keyframe (qpos0 is the stance)",
        f"floor = {q(description.floor)}",
        "",
        "[trunk]",
        f"body = {q(description.trunk)}",
    ]
    for leg in description.legs:
        joints = ", ".join(q(j) for j in leg.joints)
        lines += [
            "",
            "[[legs]]",
            f"name = {q(leg.name)}",
            f"joints = [{joints}]",
            f"foot = {q(leg.foot)}",
            f"contact = {q(leg.contact.kind.value)}",
            f"geom = {q(leg.contact.geom)}"
            if leg.contact.geom
            else f"# geom: unnamed, the foot body's geom #{leg.contact.index}",
            f"hip_pitch = {q(leg.hip_pitch)}",
            f"knee = {q(leg.knee)}",
        ]
    if description.posture_joints:
        lines += ["", "# posture joints (not in a leg): " + ", ".join(description.posture_joints)]
    limits = [
        f"{j} {lo:g}..{hi:g}"
        for j, (lo, hi) in description.torque_limits.items()
        if math.isfinite(lo) and math.isfinite(hi)
    ]
    if limits:  # a comment: the limits are the MJCF's, the file does not change them
        lines += ["", "# torque limits [N·m] (the MJCF's ctrlrange × gear):"]
        lines += [f"#   {limit}" for limit in limits]
    return "\n".join(lines) + "\n"
