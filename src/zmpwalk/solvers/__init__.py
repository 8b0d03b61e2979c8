"""Receding-horizon solvers behind one interface, and the offline gradient baseline."""

from zmpwalk.solvers.base import HorizonSchedule, SolverResult, SolverStatus
from zmpwalk.solvers.cgmres import CGMRES

__all__ = ["CGMRES", "HorizonSchedule", "SolverResult", "SolverStatus"]
