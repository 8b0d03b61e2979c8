"""numba's on-disk cache (``cache=True``), safe for processes that fill it at once.

numba names a new compiled version's data file by the first number its function's index does
not use, then writes the index and the data file, each atomically but not together: two
processes that compile two versions of one function at the same moment (test workers, a sweep's
workers, on an empty cache) can both take the same number, and the index of one then points at
the other's machine code, loaded later for the wrong argument types. :func:`install` makes each
index's read-modify-write and its data file's write one step under an exclusive lock on a file
beside the index (``flock``; a load takes it too, so it never reads an index whose data file is
not written yet).
"""

from __future__ import annotations

import fcntl
import functools
import os

from numba.core import caching

_installed = False


def _locked(method):
    @functools.wraps(method)
    def locked(self, *args):
        try:
            os.makedirs(self._cache_path, exist_ok=True)
            fh = open(self._index_path + ".lock", "a")  # (closed by the with below)
        except OSError:  # an unwritable cache: numba itself falls back or fails as before
            return method(self, *args)
        with fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            return method(self, *args)  # (the lock goes with the file's closing)

    return locked


def install() -> None:
    """Lock numba's cache index files (once per process; idempotent)."""
    global _installed
    if _installed:
        return
    cls = caching.IndexDataCacheFile
    cls.save = _locked(cls.save)
    cls.load = _locked(cls.load)
    _installed = True
