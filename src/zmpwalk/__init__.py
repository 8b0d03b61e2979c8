"""zmpwalk: receding-horizon ZMP walking testbed for legged robots in MuJoCo."""

from zmpwalk import jit_cache
from zmpwalk.errors import ModelError, ScenarioError, SolverError, UsageError, ZmpwalkError
from zmpwalk.scenario import load_scenario

jit_cache.install()  # before any kernel is compiled: concurrent processes share the cache

__version__ = "0.1.0"

__all__ = [
    "ModelError",
    "ScenarioError",
    "SolverError",
    "UsageError",
    "ZmpwalkError",
    "__version__",
    "load_scenario",
]
