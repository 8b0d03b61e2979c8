"""Exception hierarchy: one base, specific subclasses, messages that name the culprit."""

from __future__ import annotations


class ZmpwalkError(Exception):
    """Base of every error zmpwalk raises on purpose."""


class ScenarioError(ZmpwalkError):
    """A scenario file, a ``--set`` override or a scenario value is invalid.

    The message names the file, the dotted key path and what is allowed.
    """

    def __init__(self, message: str, *, path: str | None = None, key: str | None = None):
        self.path = path
        self.key = key
        where = ": ".join(p for p in (path, key) if p)
        super().__init__(f"{where}: {message}" if where else message)


class ModelError(ZmpwalkError):
    """A robot model (MJCF) is malformed or lacks what zmpwalk needs."""


class SolverError(ZmpwalkError):
    """A solver was configured or called inconsistently (bad shapes, bad settings)."""


class UsageError(ZmpwalkError):
    """Bad command-line usage (unknown case, unknown option)."""
