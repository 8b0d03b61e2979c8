"""Where the solvers' numba kernels come from: built once per problem, and cached on disk.

A solver's kernels are closures over one problem's generated functions. They are built once per
problem and process (:func:`cached_kernels`, keyed in ``CompiledOcp._solver_cache``, which
problems of the same definition share). Closures numba compiles anew in every process (some
15 s before a run's first update), so C/GMRES and the multiple-shooting methods write the body
of their kernel builder out as a module (:func:`kernel_source`) and import it
(:func:`import_generated`): module-level functions numba caches on disk.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import textwrap
import types
from collections.abc import Callable, Hashable

from zmpwalk.ocp import CompiledOcp, cache_dir


def cached_kernels(ocp: CompiledOcp, key: Hashable, build: Callable[[], object]):
    """``build()`` the first time ``key`` is asked of this problem, its result after that."""
    if key not in ocp._solver_cache:
        ocp._solver_cache[key] = build()
    return ocp._solver_cache[key]


def kernel_source(builder: Callable, last: str) -> str:
    """``builder`` from its first ``@numba.njit`` kernel to its ``return`` line starting with
    ``last`` (excluded), dedented, each kernel cached by numba."""
    lines = inspect.getsource(builder).splitlines()
    first = next(i for i, line in enumerate(lines) if line.strip().startswith("@numba.njit"))
    end = max(i for i, line in enumerate(lines) if line.strip().startswith(last))
    body = textwrap.dedent("\n".join(lines[first:end]))
    return body.replace("@numba.njit(cache=False)", "@numba.njit(cache=True)") + "\n"


def import_generated(kind: str, problem: str, source: str) -> types.ModuleType:
    """The module of ``source``, written once per machine into the OCP cache directory as
    ``{kind}_{problem}_{hash}.py`` (atomically: concurrent processes never read half a file)
    and imported once per process as ``zmpwalk._{kind}_{problem}_{hash}``."""
    key = hashlib.sha256(source.encode()).hexdigest()[:20]
    name = f"zmpwalk._{kind}_{problem}_{key}"
    if name in sys.modules:
        return sys.modules[name]
    path = cache_dir() / f"{kind}_{problem}_{key}.py"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    generated = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generated)
    sys.modules[name] = generated
    return generated
