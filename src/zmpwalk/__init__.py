"""zmpwalk: receding-horizon ZMP walking testbed for legged robots in MuJoCo."""

import importlib
from typing import TYPE_CHECKING, Any

from zmpwalk.errors import ModelError, ScenarioError, SolverError, UsageError, ZmpwalkError

if TYPE_CHECKING:  # (what __getattr__ below gives, for type checkers)
    from zmpwalk import ocp as ocp
    from zmpwalk import recording as recording
    from zmpwalk import reproductions as reproductions
    from zmpwalk import results as results
    from zmpwalk import rundir as rundir
    from zmpwalk import simulation as simulation
    from zmpwalk import solvers as solvers
    from zmpwalk import sweep as sweep
    from zmpwalk.scenario import load_scenario as load_scenario

__version__ = "0.1.0"  # the package's version (pyproject.toml reads it from here)

# The Python API's modules (README), attributes of the package once it is imported
# (``zmpwalk.reproductions.run_case``), each imported on its first use (PEP 562): imported here,
# numpy, numba, sympy and MuJoCo would load before every command, ``zmpwalk --help`` included,
# and a Ctrl-C in those seconds would end in a traceback before the CLI's handlers exist.
_API_MODULES = ("ocp", "recording", "reproductions", "results", "rundir", "simulation", "solvers",
                "sweep")  # fmt: skip

__all__ = [
    "ModelError",
    "ScenarioError",
    "SolverError",
    "UsageError",
    "ZmpwalkError",
    "__version__",
    "load_scenario",
]


def __getattr__(name: str) -> Any:
    if name in _API_MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name == "load_scenario":
        return importlib.import_module(f"{__name__}.scenario").load_scenario
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
