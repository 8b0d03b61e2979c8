"""Receding-horizon solvers behind one interface, and the offline gradient baseline."""

from zmpwalk.solvers.base import HorizonSchedule, SolverResult, SolverStatus
from zmpwalk.solvers.cgmres import CGMRES
from zmpwalk.solvers.mscgmres import MultipleShootingCGMRES
from zmpwalk.solvers.mssweep import MultipleShootingSweep

__all__ = [
    "CGMRES",
    "HorizonSchedule",
    "MultipleShootingCGMRES",
    "MultipleShootingSweep",
    "SolverResult",
    "SolverStatus",
]
