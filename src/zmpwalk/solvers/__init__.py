"""Receding-horizon solvers behind one interface, and the offline gradient baseline."""

from zmpwalk.solvers.base import HorizonSchedule, SolverResult, SolverStatus
from zmpwalk.solvers.cgmres import CGMRES
from zmpwalk.solvers.mscgmres import MultipleShootingCGMRES

__all__ = ["CGMRES", "HorizonSchedule", "MultipleShootingCGMRES", "SolverResult", "SolverStatus"]
