"""Unconstrained equivalents of constrained problems, for solvers without multipliers (RHGM).

A constraint C_j(x, u) = a_j(x, u') e_j + b_j(x, u') that is linear in one input e_j (and whose
other inputs u' exclude every eliminated input) is solved for it, e_j = −b_j / a_j, and the
expression is substituted into f and L. For the legged models:

    u_zmp = x − z u_x / u_z                        (ZMP constraint, a = u_z ≠ 0)
    u_slack = (S̈|_{u_slack=0} + k1 Ṡ + k0 S) / (2 d)   (slack constraint, a = −2 d, d ≠ 0)

so the reduced problem has the remaining inputs only, the same optimum wherever a_j ≠ 0, and the
eliminated inputs are recomputed from (x, u') by :meth:`Elimination.full_input`, keeping the
seed's input order in logs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from zmpwalk.errors import SolverError
from zmpwalk.ocp import OcpDefinition

__all__ = ["Elimination", "eliminate_inputs"]


@dataclass(frozen=True)
class Elimination:
    """A reduced, unconstrained problem and the map back to the full input.

    Attributes:
        reduced: The unconstrained definition, inputs u' = the kept inputs in their order.
        full: The original definition.
        kept: Indices of the kept inputs in the full input, (nu',).
        eliminated: Indices of the eliminated inputs, (ne,).
    """

    reduced: OcpDefinition
    full: OcpDefinition
    kept: tuple[int, ...]
    eliminated: tuple[int, ...]
    _solution: object  # callable (x, ũ', p) -> eliminated values
    offset: np.ndarray  # (nu,) u = ũ + offset on the kept inputs

    def full_input(self, x, u_reduced, p=None) -> np.ndarray:
        """The full input (seed order) from a state and a reduced input, (nu,)."""
        p = np.asarray(self.full.default_params if p is None else p, dtype=float)
        out = np.empty(len(self.full.u))
        out[list(self.kept)] = u_reduced
        values = self._solution(*np.asarray(x, float), *np.asarray(u_reduced, float), *p)
        out[list(self.eliminated)] = np.asarray(values, dtype=float).ravel()
        return out + self.offset


def eliminate_inputs(
    definition: OcpDefinition,
    inputs: Sequence[str],
    name: str | None = None,
    offsets: dict[str, float] | None = None,
) -> Elimination:
    """Eliminate one input per constraint (constraint j ↔ ``inputs[j]``), see the module doc.

    Args:
        definition: A problem with nc constraints.
        inputs: Names (``input_names``) of the inputs to eliminate, one per constraint, in order.
        name: Name of the reduced problem (default: ``<name>_reduced``).
        offsets: Kept inputs to shift, u = ũ + offset (e.g. ``{"u_z": g}``), so that a solver
            starting from ũ = 0 starts where the eliminated expressions are defined (u_z ≠ 0).
    """
    d = definition
    offsets = dict(offsets or {})
    shift = {
        d.u[d.input_names.index(n)]: d.u[d.input_names.index(n)] + o for n, o in offsets.items()
    }
    if shift:
        d = OcpDefinition(
            name=d.name, x=d.x, u=d.u, p=d.p,
            f=tuple(sp.sympify(e).xreplace(shift) for e in d.f),
            stage_cost=sp.sympify(d.stage_cost).xreplace(shift),
            terminal_cost=d.terminal_cost,
            constraints=tuple(sp.sympify(e).xreplace(shift) for e in d.constraints),
            default_params=d.default_params, state_names=d.state_names, input_names=d.input_names,
        )  # fmt: skip
    if len(inputs) != len(d.constraints):
        raise SolverError(
            f"{d.name}: {len(inputs)} inputs to eliminate for {len(d.constraints)} constraints"
        )
    idx = [d.input_names.index(n) for n in inputs]
    targets = [d.u[i] for i in idx]
    solution = {}
    for c, e in zip(d.constraints, targets, strict=True):
        a = sp.diff(c, e)
        if a.has(*targets):
            raise SolverError(f"{d.name}: constraint is not linear in {e} alone: cannot eliminate")
        b = c.xreplace({e: 0})
        if b.has(*targets):
            raise SolverError(f"{d.name}: constraint for {e} involves other eliminated inputs")
        solution[e] = -b / a
    kept = tuple(i for i in range(len(d.u)) if i not in idx)
    reduced = OcpDefinition(
        name=name or f"{d.name}_reduced",
        x=d.x,
        u=tuple(d.u[i] for i in kept),
        p=d.p,
        f=tuple(sp.sympify(fi).xreplace(solution) for fi in d.f),
        stage_cost=sp.sympify(d.stage_cost).xreplace(solution),
        terminal_cost=d.terminal_cost,
        constraints=(),
        default_params=d.default_params,
        state_names=d.state_names,
        input_names=tuple(d.input_names[i] for i in kept),
    )
    fun = sp.lambdify(
        [*d.x, *reduced.u, *d.p], [solution[e] for e in targets], modules="math", cse=True
    )
    offset = np.zeros(len(d.u))
    for n, o in offsets.items():
        offset[d.input_names.index(n)] = o
    return Elimination(reduced, definition, kept, tuple(idx), fun, offset)
