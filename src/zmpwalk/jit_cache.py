"""numba's on-disk cache (``cache=True``) shared by processes that fill it at once.

Two processes that meet a new version of one kernel at the same moment (test workers, a
sweep's workers, on an empty cache) would both compile it, and numba's cache is not safe for
that: it names a new version's data file by the first number the function's index does not
use, then writes the index and the data file, each atomically but not together, so both
processes can take one number and the index of one then points at the other's machine code,
loaded later for the wrong argument types.

Importing this module (every module that defines cached kernels does) calls :func:`install`,
which makes a cached kernel's "load it from the cache, or compile it and save it"
one step under an exclusive lock (``flock``) on a file beside its index: a second process
waits while the first compiles, then loads what it saved instead of compiling it again. The
lock is re-entrant within a process (a kernel's compilation compiles its callees, each under
its own lock: callers before callees, so two processes never wait on each other in a cycle).
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os

from numba.core import caching
from numba.core.dispatcher import Dispatcher

_installed = False
_held: dict[str, list] = {}  # lock path -> [open file, depth] of the locks this process holds


@contextlib.contextmanager
def _locked(path: str):
    held = _held.get(path)
    if held is not None:
        held[1] += 1
        try:
            yield
        finally:
            held[1] -= 1
        return
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        fh = open(path, "a")  # (closed in the finally below)
    except OSError:  # an unwritable cache directory: numba copes as it did without the lock
        yield
        return
    try:
        fcntl.flock(fh, fcntl.LOCK_EX)
        _held[path] = [fh, 1]
        yield
    finally:
        _held.pop(path, None)
        fh.close()  # (releases the lock)


def _lock_path(dispatcher) -> str | None:
    cache = getattr(dispatcher, "_cache", None)
    index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
    return None if index is None else index + ".lock"


def install() -> None:
    """Lock each cached kernel's load-or-compile (once per process; idempotent)."""
    global _installed
    if _installed:
        return
    compile_ = Dispatcher.compile

    @functools.wraps(compile_)
    def compile(self, sig):
        path = _lock_path(self) if isinstance(self._cache, caching.FunctionCache) else None
        if path is None:
            return compile_(self, sig)
        with _locked(path):
            return compile_(self, sig)

    Dispatcher.compile = compile
    _installed = True


install()  # on import: before any kernel of the importing module can compile
