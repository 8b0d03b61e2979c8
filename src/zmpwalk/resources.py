"""Where the bundled robots and scenarios live, installed or in a checkout, and where the
compiled kernels are cached."""

from __future__ import annotations

import os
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
    """Path of a bundled robot: its MJCF file (``biped`` -> ``assets/biped.xml``) or, for a
    published model, its robot file (``go2`` -> ``assets/robots/go2.toml``)."""
    assets = data_dir("assets")
    robot_file = assets / "robots" / f"{name}.toml"
    if not (assets / f"{name}.xml").is_file() and robot_file.is_file():
        return robot_file
    return assets / f"{name}.xml"


def bundled_robot_names() -> tuple[str, ...]:
    """Names of the bundled robots (MJCF files and published models' robot files)."""
    try:
        assets = data_dir("assets")
    except FileNotFoundError:
        return ()
    names = {p.stem for p in assets.glob("*.xml")} | {
        p.stem for p in (assets / "robots").glob("*.toml")
    }
    return tuple(sorted(names))


def bundled_scenario(name: str) -> Path:
    """Path of a bundled scenario file (``biped_walk`` -> ``scenarios/biped_walk.toml``)."""
    return data_dir("scenarios") / f"{name}.toml"


def kernel_cache_dir() -> Path:
    """Where generated kernels are cached: ``$ZMPWALK_CACHE_DIR/ocp``, by default
    ``~/.cache/zmpwalk/ocp``."""
    root = os.environ.get("ZMPWALK_CACHE_DIR") or Path.home() / ".cache" / "zmpwalk"
    return Path(root) / "ocp"


def kernel_cache_is_cold() -> bool:
    """Whether no problem was ever compiled into the kernel cache (a machine's first run, or
    a new ``$ZMPWALK_CACHE_DIR``): a run then spends a minute or two compiling its kernels.

    ``zmpwalk.ocp.compile_ocp`` writes each problem's generated module ``ocp_*.py`` there,
    and numba its machine code beside it in ``__pycache__`` (unless ``$NUMBA_CACHE_DIR``
    moves numba's cache elsewhere: then the modules alone are looked for).
    """
    directory = kernel_cache_dir()
    pattern = "ocp_*.py" if os.environ.get("NUMBA_CACHE_DIR") else "__pycache__/ocp_*.nbi"
    return not (directory.is_dir() and any(directory.glob(pattern)))
