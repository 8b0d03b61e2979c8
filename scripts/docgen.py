"""Shared helpers of the scripts that write sections of ``docs/*.md``.

A generated section sits between two marker comments, ``<!-- BEGIN NAME -->`` and
``<!-- END NAME -->``; a script replaces what is between them and nothing else, so the prose
around a table stays hand-written and the table stays the script's.
"""

from __future__ import annotations

import os
import platform
import re
import sys
from datetime import UTC, datetime
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"


def markers(name: str) -> tuple[str, str]:
    return f"<!-- BEGIN {name} -->\n", f"<!-- END {name} -->"


def section(text: str, name: str) -> str:
    """The text between the markers of section ``name`` (a ``KeyError`` when they are absent)."""
    begin, end = markers(name)
    if begin not in text or end not in text:
        raise KeyError(f"no section {name!r}: expected the lines {begin.strip()} and {end}")
    return text.split(begin, 1)[1].split(end, 1)[0]


def replace_section(text: str, name: str, body: str) -> str:
    """``text`` with section ``name``'s body replaced by ``body`` (ending in a newline)."""
    begin, end = markers(name)
    section(text, name)  # raises when the markers are missing
    head, rest = text.split(begin, 1)
    tail = rest.split(end, 1)[1]
    return head + begin + body + end + tail


def write_section(path: Path, name: str, body: str) -> None:
    path = Path(path)
    path.write_text(replace_section(path.read_text(), name, body))
    shown = path.relative_to(REPO) if path.is_relative_to(REPO) else path
    print(f"wrote section {name} of {shown}")


def cpu_model() -> str:
    """The CPU's model name (Linux ``/proc/cpuinfo``, else what ``platform`` knows)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_line() -> str:
    """One line naming the machine and the versions a benchmark ran with."""
    import mujoco
    import numba
    import numpy

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (
        f"{cpu_model()}, {cores} cores available, {platform.system()} {platform.release()}; "
        f"Python {sys.version.split()[0]}, numpy {numpy.__version__}, numba {numba.__version__}, "
        f"MuJoCo {mujoco.__version__}"
    )


def provenance(command: str) -> str:
    """The lines that open a benchmark's section: the command, the date and the machine."""
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    return f"Written by `{command}` on {when}.\nMachine: {machine_line()}.\n\n"


def _cell(value: object) -> str:
    """A table cell, its pipes escaped (those already escaped are kept)."""
    return re.sub(r"(?<!\\)\|", r"\\|", str(value))


def table(header: list[str], rows: list[list[object]]) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(map(_cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(_cell, row)) + " |" for row in rows]
    return "\n".join(lines) + "\n"
