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


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is, or comes of, a KeyboardInterrupt: a Ctrl-C that lands in an
    extension module's import ends as an ImportError, in a compiled kernel as a SystemError,
    the interrupt their cause or context."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return True
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return False
