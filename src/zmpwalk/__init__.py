"""zmpwalk: receding-horizon ZMP walking testbed for legged robots in MuJoCo."""

from zmpwalk import reproductions
from zmpwalk.errors import ModelError, ScenarioError, SolverError, UsageError, ZmpwalkError
from zmpwalk.scenario import load_scenario

__version__ = "0.1.0"  # the package's version (pyproject.toml reads it from here)

__all__ = [
    "ModelError",
    "ScenarioError",
    "SolverError",
    "UsageError",
    "ZmpwalkError",
    "__version__",
    "load_scenario",
    "reproductions",
]
