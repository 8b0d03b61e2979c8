#!/usr/bin/env python
"""Regenerate the tables of ``docs/scenarios.md`` from the schema and the bundled scenarios.

Two sections are the script's, each between marker comments:

- ``GENERATED KEY TABLE``: every scenario key (dotted path, type, default, allowed values,
  unit, description) and every pass criterion, from the dataclasses of
  ``src/zmpwalk/scenario.py`` (:func:`zmpwalk.scenario.schema_markdown`);
- ``GENERATED SCENARIO TABLE``: every bundled scenario of ``scenarios/`` with its robot,
  duration, description and the pass criteria its file sets.

``tests/test_docs.py`` checks that the committed file equals this script's output.

Usage:
    python scripts/gen_scenario_docs.py [--check]
"""

from __future__ import annotations

import argparse
import sys

from docgen import DOCS, replace_section, table
from zmpwalk.criteria import CRITERIA
from zmpwalk.scenario import list_bundled_scenarios, load_scenario, schema_markdown

PATH = DOCS / "scenarios.md"


_SHOWN_UNITS = {"m": " m", "m/s": " m/s", "deg": "°"}  # the others are counts and fractions


def _threshold(name: str, value: float) -> str:
    c = CRITERIA[name]
    sign = "≤" if c.kind == "max" else "≥"
    return f"`{name}` {sign} {value:g}{_SHOWN_UNITS.get(c.unit, '')}"


def scenario_table() -> str:
    """One row per bundled scenario: robot, duration, description, its pass criteria."""
    rows = []
    for name in list_bundled_scenarios():
        s = load_scenario(name)
        criteria = "; ".join(_threshold(k, v) for k, v in s.criteria.items()) or "none"
        robot = s.robot.rsplit("/", 1)[-1].removesuffix(".xml")
        rows.append([f"`{name}`", robot, f"{s.duration:g} s", s.description, criteria])
    return table(["scenario", "robot", "duration", "what it runs", "pass criteria"], rows)


def render(text: str) -> str:
    """``text`` (the current docs/scenarios.md) with both generated sections rewritten."""
    text = replace_section(text, "GENERATED KEY TABLE", schema_markdown())
    return replace_section(text, "GENERATED SCENARIO TABLE", scenario_table())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file is out of date")
    args = ap.parse_args(argv)
    current = PATH.read_text()
    fresh = render(current)
    if args.check:
        if fresh != current:
            print(f"{PATH.name} is out of date: run python scripts/gen_scenario_docs.py")
            return 1
        return 0
    PATH.write_text(fresh)
    print(f"wrote {PATH.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
