"""Optimal control problems as data: symbolic definition, generated and JIT-compiled derivatives.

A problem is stated once, symbolically (sympy), as

    ẋ = f(x, u, p),   J = φ(x(T), p) + ∫ L(x, u, p) dτ,   C(x, u, p) = 0,

with ``p`` a vector of stage parameters (references, weights) that may change along the horizon.
With the Hamiltonian H = L + λᵀ f + ρᵀ C, :func:`compile_ocp` generates plain scalar code for
every derivative a solver needs (f_x, f_u, H_x, H_u, φ_x, C_x, C_u and the second derivatives
H_xx, H_xu, H_uu, φ_xx of the backward sweep), with common subexpressions eliminated, and
compiles it with numba. Nothing is hand-differentiated.

Every generated kernel writes into a caller-owned output array, so solver loops allocate nothing:

    f(x, u, p, out)            out (nx,)
    fx(x, u, p, out)           out (nx, nx)
    fu(x, u, p, out)           out (nx, nu)
    hx(x, u, lmd, rho, p, out) out (nx,)
    hu(x, u, lmd, rho, p, out) out (nu,)
    stage(x, u, lmd, rho, p, out)  out (nu + nx + nc,): [H_u; H_x; C], sharing their terms
    hxx / hxu / huu(...)       out (nx, nx) / (nx, nu) / (nu, nu)
    c(x, u, p, out)            out (nc,)
    cx / cu(x, u, p, out)      out (nc, nx) / (nc, nu)
    phix(x, p, out)            out (nx,)
    phixx(x, p, out)           out (nx, nx)
    stage_cost(x, u, p) -> float,  terminal_cost(x, p) -> float
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numba
import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from zmpwalk import (
    jit_cache,  # noqa: F401 (numba's disk cache, locked for concurrent processes)
    resources,
)
from zmpwalk.errors import SolverError

__all__ = ["CompiledOcp", "OcpDefinition", "compile_ocp"]


@dataclass(frozen=True)
class OcpDefinition:
    """A continuous-time optimal control problem, stated symbolically.

    Attributes:
        name: Short identifier (used in logs and generated code).
        x: State symbols, (nx,).
        u: Input symbols, (nu,).
        p: Stage-parameter symbols, (np,): references and weights that may vary along τ.
        f: State derivative ẋ = f(x, u, p), (nx,).
        stage_cost: Running cost L(x, u, p).
        terminal_cost: Terminal cost φ(x, p).
        constraints: Equality constraints C(x, u, p) = 0, (nc,); may be empty.
        default_params: Parameter values used when a solver is not given any, (np,).
        state_names / input_names: Labels in the seed's order, for logs and figures.
    """

    name: str
    x: tuple[sp.Symbol, ...]
    u: tuple[sp.Symbol, ...]
    p: tuple[sp.Symbol, ...]
    f: tuple[sp.Expr, ...]
    stage_cost: sp.Expr
    terminal_cost: sp.Expr
    constraints: tuple[sp.Expr, ...] = ()
    default_params: tuple[float, ...] = ()
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.f) != len(self.x):
            raise SolverError(f"{self.name}: f has {len(self.f)} rows for {len(self.x)} states")
        if len(self.default_params) != len(self.p):
            raise SolverError(
                f"{self.name}: {len(self.default_params)} default parameters for "
                f"{len(self.p)} parameter symbols"
            )
        allowed = set(self.x) | set(self.u) | set(self.p)
        exprs = [*self.f, self.stage_cost, self.terminal_cost, *self.constraints]
        stray = set().union(*(sp.sympify(e).free_symbols for e in exprs)) - allowed
        if stray:
            raise SolverError(f"{self.name}: free symbols not declared as x, u or p: {stray}")
        terminal_inputs = sp.sympify(self.terminal_cost).free_symbols & set(self.u)
        if terminal_inputs:
            raise SolverError(f"{self.name}: the terminal cost depends on inputs {terminal_inputs}")


@dataclass(frozen=True, eq=False)
class CompiledOcp:
    """A problem with its generated, compiled kernels (see the module docstring)."""

    definition: OcpDefinition
    nx: int
    nu: int
    nc: int
    np: int
    default_params: np.ndarray  # (np,)
    kernels: SimpleNamespace
    source: str = field(repr=False)
    _solver_cache: dict = field(default_factory=dict, repr=False)

    @property
    def name(self) -> str:
        return self.definition.name

    @property
    def dynamics_use_params(self) -> bool:
        """Whether f depends on the stage parameters (the point masses' does not: their
        references enter the costs and the ZMP the constraints), so a prediction of the states
        needs them."""
        d = self.definition
        return bool(set().union(*(sp.sympify(e).free_symbols for e in d.f)) & set(d.p))

    # Python-level conveniences (tests, plants, logging); solvers call the kernels directly.
    def dynamics(self, x, u, p=None) -> np.ndarray:
        """ẋ = f(x, u, p), (nx,)."""
        out = np.empty(self.nx)
        self.kernels.f(*self._xup(x, u, p), out)
        return out

    def stage_cost(self, x, u, p=None) -> float:
        return float(self.kernels.stage_cost(*self._xup(x, u, p)))

    def terminal_cost(self, x, p=None) -> float:
        x, _, p = self._xup(x, np.zeros(self.nu), p)
        return float(self.kernels.terminal_cost(x, p))

    def constraint(self, x, u, p=None) -> np.ndarray:
        out = np.empty(self.nc)
        self.kernels.c(*self._xup(x, u, p), out)
        return out

    def evaluate(self, name: str, *args) -> np.ndarray:
        """Evaluate one generated kernel by name into a fresh array (for tests)."""
        shapes = {
            "f": (self.nx,), "fx": (self.nx, self.nx), "fu": (self.nx, self.nu),
            "hx": (self.nx,), "hu": (self.nu,), "hxx": (self.nx, self.nx),
            "hxu": (self.nx, self.nu), "huu": (self.nu, self.nu), "c": (self.nc,),
            "cx": (self.nc, self.nx), "cu": (self.nc, self.nu), "phix": (self.nx,),
            "phixx": (self.nx, self.nx), "stage": (self.nu + self.nx + self.nc,),
        }  # fmt: skip
        if name not in shapes:
            raise SolverError(f"unknown kernel {name!r}; expected one of {sorted(shapes)}")
        out = np.empty(shapes[name])
        getattr(self.kernels, name)(*(np.asarray(a, dtype=float) for a in args), out)
        return out

    def _xup(self, x, u, p):
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        p = self.default_params if p is None else np.asarray(p, dtype=float)
        if x.shape != (self.nx,) or u.shape != (self.nu,) or p.shape != (self.np,):
            raise SolverError(
                f"{self.name}: expected x ({self.nx},), u ({self.nu},), p ({self.np},); "
                f"got {x.shape}, {u.shape}, {p.shape}"
            )
        return x, u, p


class _ScalarPrinter(PythonCodePrinter):
    """Prints sympy expressions as scalar Python that numba compiles (``math.*`` calls)."""

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 1 < abs(int(exp)) <= 4:
            # Repeated multiplication beats pow() and keeps exact zeros exact.
            n = int(exp)
            product = "*".join([f"({self._print(base)})"] * abs(n))
            return f"({product})" if n > 0 else f"(1.0/({product}))"
        if exp == sp.Rational(1, 2):
            return f"math.sqrt({self._print(base)})"
        return super()._print_Pow(expr, rational=rational)


def _emit_function(
    name: str,
    args: Sequence[tuple[str, Sequence[sp.Symbol]]],
    outputs: sp.Matrix | None,
    scalar: sp.Expr | None = None,
    *,
    vector: bool = True,
) -> str:
    """Source of one kernel: unpack arguments, common subexpressions, write outputs.

    ``outputs`` is written into ``out`` (1-D when ``vector``, else 2-D); with ``outputs=None``
    the kernel returns ``scalar``.
    """
    printer = _ScalarPrinter({"fully_qualified_modules": True, "strict": False})
    arg_names = [a for a, _ in args]
    lines = [f"def {name}({', '.join([*arg_names, *(['out'] if outputs is not None else [])])}):"]
    exprs = list(outputs) if outputs is not None else [scalar]
    used = set().union(*(sp.sympify(e).free_symbols for e in exprs)) if exprs else set()
    for arg, symbols in args:
        for i, s in enumerate(symbols):
            if s in used:
                lines.append(f"    {_local(s)} = {arg}[{i}]")
    replacements, reduced = sp.cse(
        [sp.sympify(e).xreplace({s: sp.Symbol(_local(s)) for s in used}) for e in exprs],
        symbols=sp.numbered_symbols("_t"),
    )
    for sym, expr in replacements:
        lines.append(f"    {sym} = {printer.doprint(expr)}")
    if outputs is not None:
        cols = outputs.shape[1]
        for k, expr in enumerate(reduced):
            index = f"{k}" if vector else f"{k // cols}, {k % cols}"
            lines.append(f"    out[{index}] = {printer.doprint(sp.sympify(expr))}")
        if not reduced:
            lines.append("    pass")
    else:
        lines.append(f"    return {printer.doprint(reduced[0])}")
    return "\n".join(lines) + "\n"


def _local(symbol: sp.Symbol) -> str:
    # Symbol names may hold characters that are not identifiers (θ̇, u_x'): hash them away.
    clean = "".join(ch if ch.isalnum() and ch.isascii() else "_" for ch in symbol.name)
    digest = hashlib.sha1(symbol.name.encode()).hexdigest()[:6]
    return f"_s_{clean}_{digest}"


def _column(exprs: Sequence[sp.Expr]) -> sp.Matrix:
    return sp.Matrix(len(exprs), 1, list(exprs)) if exprs else sp.zeros(0, 1)


_GENERATOR_VERSION = "2"  # bump when the emitted code changes, to invalidate caches


def cache_dir() -> Path:
    """Where generated kernels are cached (:func:`zmpwalk.resources.kernel_cache_dir`)."""
    return resources.kernel_cache_dir()


def compile_ocp(definition: OcpDefinition, *, second_order: bool = True) -> CompiledOcp:
    """Generate and compile every kernel of a problem.

    Generated source is cached on disk, keyed by a hash of the symbolic definition, and
    imported as a module so numba caches the machine code too: a model is differentiated once
    per machine.

    Args:
        definition: The symbolic problem.
        second_order: Also generate H_xx, H_xu, H_uu and φ_xx (needed by the backward sweep).

    Returns:
        The compiled problem. Machine code is generated lazily on each kernel's first call.
    """
    d = definition
    key = hashlib.sha256(
        "|".join(
            [_GENERATOR_VERSION, str(second_order), d.name]
            + [sp.srepr(sp.sympify(e)) for e in (*d.x, *d.u, *d.p, *d.f, *d.constraints)]
            + [sp.srepr(sp.sympify(d.stage_cost)), sp.srepr(sp.sympify(d.terminal_cost))]
        ).encode()
    ).hexdigest()[:20]
    path = cache_dir() / f"ocp_{d.name}_{key}.py"
    if path.is_file():
        source = path.read_text()
    else:
        source = _generate_source(d, second_order=second_order)
        path.parent.mkdir(parents=True, exist_ok=True)
        # Atomic write: concurrent processes (sweeps) never read a half-written module.
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    module_name = f"zmpwalk._generated_{d.name}_{key}"
    module = sys.modules.get(module_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(module_name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[module_name] = module
    if module_name not in _KERNELS:
        names = [*_KERNEL_NAMES, *(_SECOND_ORDER_NAMES if second_order else ())]
        jit = numba.njit(cache=True, error_model="numpy")
        _KERNELS[module_name] = (
            SimpleNamespace(**{n: jit(getattr(module, n)) for n in names}),
            {},
        )
    # one set of kernels (and of the solvers' compiled closures over them, which numba cannot
    # cache on disk) per process and problem: a second run of the same model does not
    # compile again; the default parameters (not part of the key) stay per instance
    kernels, solver_cache = _KERNELS[module_name]
    return CompiledOcp(
        definition=d,
        nx=len(d.x),
        nu=len(d.u),
        nc=len(d.constraints),
        np=len(d.p),
        default_params=np.asarray(d.default_params, dtype=float),
        kernels=kernels,
        source=source,
        _solver_cache=solver_cache,
    )


_KERNELS: dict[str, tuple[SimpleNamespace, dict]] = {}

_KERNEL_NAMES = (
    "f",
    "fx",
    "fu",
    "hx",
    "hu",
    "c",
    "cx",
    "cu",
    "phix",
    "stage",
    "stage_cost",
    "terminal_cost",
)
_SECOND_ORDER_NAMES = ("hxx", "hxu", "huu", "phixx")


def _generate_source(d: OcpDefinition, *, second_order: bool) -> str:
    """Differentiate the problem symbolically and emit the kernels' Python source."""
    x, u, p = list(d.x), list(d.u), list(d.p)
    nx, nu, nc = len(x), len(u), len(d.constraints)
    lmd = list(sp.symbols(f"_lmd0:{nx}")) if nx else []
    rho = list(sp.symbols(f"_rho0:{nc}")) if nc else []
    f = _column(d.f)
    c = _column(d.constraints)
    xm, um = sp.Matrix(x), sp.Matrix(u)
    fx = f.jacobian(xm)
    fu = f.jacobian(um) if nu else sp.zeros(nx, 0)
    cx = c.jacobian(xm) if nc else sp.zeros(0, nx)
    cu = c.jacobian(um) if nc else sp.zeros(0, nu)
    lx = sp.Matrix([sp.diff(d.stage_cost, s) for s in x])
    lu = sp.Matrix([sp.diff(d.stage_cost, s) for s in u])
    lam, mult = sp.Matrix(lmd), sp.Matrix(rho)
    # H_x = L_x + f_xᵀ λ + C_xᵀ ρ, reusing the Jacobians instead of differentiating H again.
    hx = lx + fx.T * lam + (cx.T * mult if nc else sp.zeros(nx, 1))
    hu = lu + fu.T * lam + (cu.T * mult if nc else sp.zeros(nu, 1))
    phix = sp.Matrix([sp.diff(d.terminal_cost, s) for s in x])

    sig_xup = [("x", x), ("u", u), ("p", p)]
    sig_h = [("x", x), ("u", u), ("lmd", lmd), ("rho", rho), ("p", p)]
    sig_phi = [("x", x), ("p", p)]
    pieces = {
        "f": (sig_xup, f),
        "fx": (sig_xup, fx),
        "fu": (sig_xup, fu),
        "hx": (sig_h, hx),
        "hu": (sig_h, hu),
        "c": (sig_xup, c),
        "cx": (sig_xup, cx),
        "cu": (sig_xup, cu),
        "phix": (sig_phi, phix),
        # H_u, H_x and C stacked, their common subexpressions shared (the trigonometry of a
        # leg's angles, most of the swing-leg model's cost): C/GMRES's backward sweep needs
        # all three at each stage's start
        "stage": (sig_h, sp.Matrix.vstack(hu, hx, c)),
    }
    if second_order:
        # H_xx = L_xx + Σ λ_i ∂²f_i/∂x² + Σ ρ_j ∂²C_j/∂x², from the rows of f_x and C_x.
        def second(first_rows, weights, wrt, base):
            out = base
            for i in range(first_rows.shape[0]):
                out = out + weights[i] * first_rows[i, :].T.jacobian(wrt)
            return out

        lxx = lx.jacobian(xm)
        lxu = lx.jacobian(um) if nu else sp.zeros(nx, 0)
        luu = lu.jacobian(um) if nu else sp.zeros(0, 0)
        hxx = second(cx, rho, xm, second(fx, lmd, xm, lxx))
        hxu = second(cx, rho, um, second(fx, lmd, um, lxu)) if nu else lxu
        huu = second(cu, rho, um, second(fu, lmd, um, luu)) if nu else luu
        pieces |= {
            "hxx": (sig_h, hxx),
            "hxu": (sig_h, hxu),
            "huu": (sig_h, huu),
            "phixx": (sig_phi, phix.jacobian(xm)),
        }
    vectors = {"f", "hx", "hu", "c", "phix", "stage"}
    chunks = [
        _emit_function(name, sig, sp.Matrix(matrix), vector=name in vectors)
        for name, (sig, matrix) in pieces.items()
    ]
    chunks.append(_emit_function("stage_cost", sig_xup, None, d.stage_cost))
    chunks.append(_emit_function("terminal_cost", sig_phi, None, d.terminal_cost))
    header = f'"""Generated by zmpwalk.ocp from the problem {d.name!r}. Do not edit."""\n\n'
    return header + "import math\n\n\n" + "\n\n".join(chunks)
