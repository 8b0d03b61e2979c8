"""What every solver shares: status, result, horizon schedule, parameters along the horizon.

Every receding-horizon solver has the same public face::

    u = solver.update(t, x)        # first input of the optimal input over [t, t + T(t)]
    solver.status, solver.opt_error, solver.horizon_length, solver.iterations
    solver.result()                # a frozen SolverResult of the last update

``opt_error`` is the optimality residual of the last update, as the RMS over the horizon's
stages of the stacked optimality conditions [H_u; C] (C/GMRES, RHGM), or the norm of the
transversality error λ(t, T) − φ_x(x(t, T)) (seed eq. 2.6; backward sweep), so it does not grow
with the number of divisions.
"""

from __future__ import annotations

import abc
import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from zmpwalk import jit_cache  # noqa: F401 (numba's disk cache, locked for concurrent processes)
from zmpwalk.errors import SolverError

__all__ = [
    "CompiledParams",
    "HorizonSchedule",
    "ParamsFn",
    "RecedingHorizonSolver",
    "SolverResult",
    "SolverStatus",
    "all_finite",
    "horizon_at",
]


@numba.njit(cache=True)
def all_finite(x: np.ndarray) -> bool:
    """``np.isfinite(x).all()`` in one compiled call (numpy's costs ~1.4 us: per update of
    each RHC, and per tick of the loop's checks)."""
    for v in x.flat:
        if not math.isfinite(v):
            return False
    return True


class SolverStatus(enum.IntEnum):
    """Outcome of one solver update."""

    OK = 0  # residual below the solver's tolerance
    NOT_CONVERGED = 1  # finite, but the residual is above tolerance (iteration cap reached)
    DIVERGED = 2  # non-finite values: the solution cannot be used
    NOT_STARTED = 3  # no update yet
    FALLBACK = 4  # the update's own solution was unusable (non-finite, or a residual above the
    # solver's bound): the input comes from the previous solution shifted or a re-initialisation


@dataclass(frozen=True)
class SolverResult:
    """The outcome of one update.

    Attributes:
        t: Time of the update [s].
        u: First input of the horizon, (nu,).
        status: See :class:`SolverStatus`.
        opt_error: Optimality residual (see the module docstring).
        horizon: Horizon length T(t) [s].
        iterations: Inner iterations used (GMRES, gradient steps or Newton steps).
    """

    t: float
    u: np.ndarray
    status: SolverStatus
    opt_error: float
    horizon: float
    iterations: int


_KIND_CODES = {"fixed": 0, "linear": 1, "exponential": 2}


@dataclass(frozen=True)
class HorizonSchedule:
    """Horizon length T(t) over real time.

    Attributes:
        t_max: Final horizon length [s] (> 0).
        growth: ``"linear"``: T = min(T_max, T0 + t) (the seed's T_{i+1} = T_i + dτ with
            dτ = dt); ``"exponential"``: T = T_max (1 − e^{−αt}) (Ohtsuka 2004); ``"fixed"``:
            T = T_max from the start.
        rate: α [1/s] of the exponential growth; ignored otherwise.
        t0: Time at which growth starts [s]: T(t0) = 0 for growing schedules.
    """

    t_max: float
    growth: str = "linear"
    rate: float = 1.0
    t0: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_max) and self.t_max > 0):
            raise SolverError(f"horizon t_max must be a positive number, got {self.t_max!r}")
        if self.growth not in _KIND_CODES:
            raise SolverError(
                f"horizon growth {self.growth!r}: expected one of {list(_KIND_CODES)}"
            )
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise SolverError(f"horizon rate must be a positive number, got {self.rate!r}")

    @property
    def code(self) -> int:
        return _KIND_CODES[self.growth]

    def __call__(self, t: float) -> float:
        return horizon_at(self.code, self.t_max, self.rate, self.t0, t)

    def derivative(self, t: float) -> float:
        return horizon_rate_at(self.code, self.t_max, self.rate, self.t0, t)


@numba.njit(cache=True)
def horizon_at(code: int, t_max: float, rate: float, t0: float, t: float) -> float:
    s = max(t - t0, 0.0)
    if code == 0:
        return t_max
    if code == 1:
        return min(t_max, s)
    return t_max * (1.0 - math.exp(-rate * s))


@numba.njit(cache=True)
def horizon_rate_at(code: int, t_max: float, rate: float, t0: float, t: float) -> float:
    s = t - t0
    if code == 0 or s < 0.0:
        return 0.0
    if code == 1:
        return 1.0 if s < t_max else 0.0
    return t_max * rate * math.exp(-rate * s)


@numba.njit(cache=True)
def _node_times(t: float, horizon: float, n_div: int) -> np.ndarray:
    """(n_div + 1,) t + np.linspace(0, horizon, n_div + 1), as numpy computes it, in one
    compiled call (numpy's costs some microseconds, twice per update)."""
    out = np.empty(n_div + 1)
    node_times_into(t, horizon, out)
    return out


@numba.njit(cache=True)
def node_times_into(t: float, horizon: float, out: np.ndarray) -> None:
    """:func:`_node_times` into out (n_div + 1,) (no array to return: a caller keeping its
    own)."""
    n_div = out.shape[0] - 1
    out[0] = 0.0
    if n_div > 0:
        step = horizon / n_div
        for i in range(n_div + 1):
            out[i] = i * step
        out[n_div] = horizon
    for i in range(n_div + 1):
        out[i] += t


@numba.njit(cache=True)
def _node_time_pair(t0: float, horizon0: float, t1: float, horizon1: float, n_div: int):
    """(2 (n_div + 1),) the nodes of two horizons, :func:`_node_times` of each, end to end."""
    return np.concatenate((_node_times(t0, horizon0, n_div), _node_times(t1, horizon1, n_div)))


# A stage-parameter provider: absolute times (K,) -> parameters (K, np), each row a function
# of its own time alone (so the nodes of two horizons can be asked for in one call).
ParamsFn = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class CompiledParams:
    """A stage-parameter provider that is one numba kernel: ``kernel(times, *args())``, times
    (K,) -> (K, np), each row a function of its own time alone (as any :data:`ParamsFn`).

    A solver that knows the form (:class:`~zmpwalk.solvers.cgmres.CGMRES`) calls the kernel
    from inside its own compiled update, the node times computed there too: a provider's
    Python (a method, its attribute reads, the checks on what it returns) and a second
    dispatch of some twenty arguments cost about as much as the kernel's arithmetic, every
    update. Any other caller just calls it.

    Attributes:
        kernel: The ``@numba.njit(cache=True)`` function, defined at a module's top level (the
            solver imports it by module and name into its generated module).
        args: The kernel's arguments after ``times``, as of the update (a tuple: arrays are
            passed by reference, so ones changed in place need no new tuple).
    """

    kernel: Callable
    args: Callable[[], tuple]

    def __call__(self, times: np.ndarray) -> np.ndarray:
        return self.kernel(np.asarray(times, dtype=float), *self.args())


class ParameterTrack:
    """Stage parameters along the horizon: constant, or from a provider of absolute times."""

    def __init__(self, np_: int, default: np.ndarray, provider: ParamsFn | None, n_nodes: int):
        self.provider = provider
        self.np = np_
        self.constant = np.tile(np.asarray(default, dtype=float), (n_nodes, 1))  # (N+1, np)

    def at(self, t: float, horizon: float, n_div: int) -> np.ndarray:
        """Parameters at the nodes t + i T/N, i = 0..N, (N+1, np)."""
        if self.provider is None:
            return self.constant[: n_div + 1]
        return self._provide(_node_times(t, horizon, n_div))

    def at_pair(
        self, t0: float, horizon0: float, t1: float, horizon1: float, n_div: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`at` of two horizons, (N+1, np) each, from one call of the provider (the
        same numbers: its rows depend on their own times alone). C/GMRES needs the
        parameters at t and at t + h every update; the provider's own cost per call
        (its Python, a compiled call or two) is then paid once."""
        if self.provider is None:
            constant = self.constant[: n_div + 1]
            return constant, constant
        params = self._provide(_node_time_pair(t0, horizon0, t1, horizon1, n_div))
        return params[: n_div + 1], params[n_div + 1 :]

    def _provide(self, times: np.ndarray) -> np.ndarray:
        params = np.ascontiguousarray(self.provider(times), dtype=float)
        if params.shape != (len(times), self.np):
            raise SolverError(
                f"parameter provider returned shape {params.shape}, expected "
                f"{(len(times), self.np)}"
            )
        return params


def check_grid(dt: float, **counts: int) -> None:
    """Refuse a non-positive count (named in the message, in order) or sampling period ``dt``."""
    if any(n < 1 for n in counts.values()):
        *rest, last = counts
        names = f"{', '.join(rest)} and {last}" if rest else last
        raise SolverError(f"{names} must be ≥ 1")
    if not dt > 0:
        raise SolverError(f"dt must be positive, got {dt}")


def check_state(x, nx: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (nx,):
        raise SolverError(f"state has shape {x.shape}, expected ({nx},)")
    return x


class RecedingHorizonSolver(abc.ABC):
    """Bookkeeping every receding-horizon solver shares: the report of its last update.

    Subclasses call :meth:`_start_report` in ``__init__``/``reset`` and :meth:`_report` at the
    end of ``update``, and define :meth:`_first_input`.
    """

    name = "solver"

    def _start_report(self, horizon: float = math.nan) -> None:
        self._t = math.nan
        self.status = SolverStatus.NOT_STARTED
        self.opt_error = math.nan
        self.horizon_length = horizon
        self.iterations = 0

    def _report(self, t: float, horizon: float, err: float, iterations: int, tol: float) -> None:
        """Record one update: OK below ``tol``, NOT_CONVERGED above, DIVERGED if non-finite."""
        self._t = t
        self.horizon_length = horizon
        self.opt_error = err
        self.iterations = iterations
        if not math.isfinite(err):
            self.status = SolverStatus.DIVERGED
        else:
            self.status = SolverStatus.OK if err <= tol else SolverStatus.NOT_CONVERGED

    @abc.abstractmethod
    def _first_input(self) -> np.ndarray:
        """The first input of the current solution, (nu,)."""

    def result(self) -> SolverResult:
        """The last update as a frozen :class:`SolverResult`."""
        return SolverResult(
            t=self._t,
            u=self._first_input().copy(),
            status=self.status,
            opt_error=self.opt_error,
            horizon=self.horizon_length,
            iterations=self.iterations,
        )
