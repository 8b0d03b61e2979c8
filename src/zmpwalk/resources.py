"""Where the bundled robots and scenarios live, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """Directory of bundled data of one kind (``"assets"`` or ``"scenarios"``).

    An installed wheel carries them inside the package (``zmpwalk/assets``); an editable install
    of a checkout finds them at the repository's top level.
    """
    if kind not in ("assets", "scenarios"):
        raise ValueError(f"unknown data kind {kind!r}: expected 'assets' or 'scenarios'")
    for candidate in (_PACKAGE_DIR / kind, _PACKAGE_DIR.parent.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"zmpwalk's bundled {kind} directory is missing from this install")


def bundled_robot(name: str) -> Path:
    """Path of a bundled robot's MJCF file (``biped`` -> ``assets/biped.xml``)."""
    return data_dir("assets") / f"{name}.xml"


def bundled_scenario(name: str) -> Path:
    """Path of a bundled scenario file (``biped_walk`` -> ``scenarios/biped_walk.toml``)."""
    return data_dir("scenarios") / f"{name}.toml"
