"""The generator: the PSM's dynamics derived on symbols, turned into kernels, cse'd and counted.

:func:`generate` runs :func:`dvrk_model.symbolic.derive` on the arm's tree, builds one
:class:`_Kernel` per function (:func:`_kernels`), splits each after ``sympy.cse`` into what
depends on the parameters only (once per arm) and the per-state code (:func:`_cse`), counts
its floating-point operations (:func:`_flops`) and hands the result to the printers
(:mod:`dvrk_model.codegen.printers`: Python, C, the vectorised C, the extension).
SymPy is imported inside the functions (it is slow to import).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..model import ACTUATED, N_ACTUATED
from ..parameter_layout import ACTUATION_TERMS

__all__ = ["Code", "Kernel", "cse_kernel", "definition", "flops", "kernels", "ops_of"]


@dataclass(frozen=True)
class _Kernel:
    """One generated function: its state arguments, output shape and expressions.

    ``outputs`` are the unique expressions; the flat output (row-major over ``shape``) is
    ``outputs[layout[k]]``. With ``solve``, outputs are the upper triangle of the matrix
    ``M = B̄ + ∂f/∂q̄̈`` and the bias ``τ̄(q̄, q̄̇, 0) + f(q̄̇, 0)``, followed by an LDLᵀ solve of
    ``M q̄̈ = tau − bias``.
    """

    name: str
    args: tuple[str, ...]
    shape: tuple[int, ...]
    outputs: tuple[Any, ...]
    layout: tuple[int, ...]
    doc: str
    solve: bool = False


def _upper(m: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(m) for j in range(i, m)]


def _sym_layout(m: int) -> tuple[int, ...]:
    up = _upper(m)
    return tuple(up.index((min(i, j), max(i, j))) for i in range(m) for j in range(m))


def _actuation_basis(term: str, qd: Any, qdd: Any) -> Any:
    """The function of the state that actuation parameter ``term`` multiplies (docs/model.md §10; sign(0) = 0)."""
    import sympy as sp
    return {"coulomb": sp.sign(qd), "viscous": qd, "offset": sp.S.One, "armature": qdd}[term]


def _actuation(s: Any, qd: Sequence[Any], qdd: Sequence[Any]) -> list[Any]:
    """``I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` per actuated joint, from the parameter names."""
    import sympy as sp
    forces = [sp.S.Zero] * N_ACTUATED
    for name, sym in _actuation_parameters(s):
        owner, term = name.split(".")
        j = ACTUATED.index(owner)
        forces[j] += sym * _actuation_basis(term, qd[j], qdd[j])
    return forces


def _actuation_parameters(s: Any) -> list[tuple[str, Any]]:
    """``(name, symbol)`` of the actuation parameters (the linear ones after the bodies')."""
    return [(n, p) for n, p in zip(s.names, s.params) if n.partition(".")[2] in ACTUATION_TERMS]


def _kernels(eq: Any) -> list[_Kernel]:
    import sympy as sp
    s, m = eq.symbols, N_ACTUATED
    B, C = eq.mass_matrix, eq.coriolis
    f = _actuation(s, s.qbar_d, s.qbar_dd)
    act_params = [p for _, p in _actuation_parameters(s)]
    # regressor: the rigid-body columns Ȳ, then ∂(actuation forces)/∂(actuation parameter), exact
    Y = [list(eq.regressor.row(i)) + [sp.diff(f[i], p) for p in act_params] for i in range(m)]
    f0 = _actuation(s, s.qbar_d, (0,) * m)                           # f(q̄̇, 0): friction and offset
    M = [[B[i, j] + (sp.diff(f[i], s.qbar_dd[j]) if i == j else 0) for j in range(m)] for i in range(m)]
    up = _upper(m)
    flat = tuple(range(m))
    return [
        _Kernel("rnea", ("qbar", "qbar_d", "qbar_dd"), (m,), tuple(eq.tau), flat,
                "Reduced rigid-body inverse dynamics tau = B(q) qdd + C(q, qd) qd + g(q)."),
        _Kernel("gravity", ("qbar",), (m,), tuple(eq.gravity), flat,
                "Reduced gravity term g(q) = tau(q, 0, 0)."),
        _Kernel("velocity_term", ("qbar", "qbar_d"), (m,), tuple(eq.velocity_term), flat,
                "Velocity term C(q, qd) qd = tau(q, qd, 0) with gravity off."),
        _Kernel("mass_matrix", ("qbar",), (m, m), tuple(B[i, j] for i, j in up), _sym_layout(m),
                "Reduced rigid-body inertia B(q) = d tau / d qdd (row-major, from its upper triangle)."),
        _Kernel("coriolis", ("qbar", "qbar_d"), (m, m), tuple(C), tuple(range(m * m)),
                "Christoffel matrix C(q, qd) (row-major) from exact derivatives of B."),
        _Kernel("regressor", ("qbar", "qbar_d", "qbar_dd"), (m, len(Y[0])), tuple(x for row in Y for x in row),
                tuple(range(m * len(Y[0]))),
                "Regressor Y (row-major, PSM_NQ x PSM_N_LINEAR): actuator_forces = Y p_linear."),
        _Kernel("actuator_forces", ("qbar", "qbar_d", "qbar_dd"), (m,), tuple(eq.tau[i] + f[i] for i in range(m)),
                flat, "What the motors supply: tau + armature qdd + coulomb sign(qd) + viscous qd + offset."),
        _Kernel("forward_dynamics", ("qbar", "qbar_d", "tau"), (m,),
                tuple(M[i][j] for i, j in up) + tuple(eq.bias[i] + f0[i] for i in range(m)), flat,
                "Accelerations qdd = (B + armature)^-1 (tau - friction - C qd - g), LDL^T solve.", solve=True),
    ]


def _ldl_steps(m: int) -> tuple[list[tuple[Any, Any]], list[Any], list[Any]]:
    """LDLᵀ solve ``M a = rhs`` of a symmetric positive definite m×m matrix (upper triangle given).

    Returns ``(steps, inputs, outputs)``: assignments ``(symbol, expr)`` in order, the input
    symbols (the upper triangle ``M{i}_{j}`` row by row, then ``rhs{i}``) and the solution ``a{i}``.
    ``d{j}`` are the pivots (positive iff M is positive definite).
    """
    import sympy as sp

    def S(name: str) -> Any:
        return sp.Symbol(name, real=True)
    Mu = {(i, j): S(f"M{i + 1}_{j + 1}") for i, j in _upper(m)}
    r = [S(f"rhs{i + 1}") for i in range(m)]
    d = [S(f"d{i + 1}") for i in range(m)]
    L = {(i, j): S(f"L{i + 1}_{j + 1}") for i in range(m) for j in range(i)}
    w = [S(f"w{i + 1}") for i in range(m)]
    a = [S(f"a{i + 1}") for i in range(m)]
    steps: list[tuple[Any, Any]] = []
    for j in range(m):
        steps.append((d[j], Mu[j, j] - sp.Add(*[L[j, k] ** 2 * d[k] for k in range(j)])))
        for i in range(j + 1, m):
            steps.append((L[i, j], (Mu[j, i] - sp.Add(*[L[i, k] * L[j, k] * d[k] for k in range(j)])) / d[j]))
    for i in range(m):
        steps.append((w[i], r[i] - sp.Add(*[L[i, k] * w[k] for k in range(i)])))
    for i in reversed(range(m)):
        steps.append((a[i], w[i] / d[i] - sp.Add(*[L[k, i] * a[k] for k in range(i + 1, m)])))
    return steps, [Mu[ij] for ij in _upper(m)] + r, a


def _state_symbols(s: Any) -> dict[str, tuple[Any, ...]]:
    import sympy as sp
    return {"qbar": s.qbar, "qbar_d": s.qbar_d, "qbar_dd": s.qbar_dd,
            "tau": tuple(sp.Symbol(f"tau{k}", real=True) for k in range(1, N_ACTUATED + 1))}


def _expand_trig(exprs: Sequence[Any], state: set[Any]) -> list[Any]:
    """cos/sin of (state angle + constant) → addition formulas, so that the per-state code calls
    cos/sin of the state angles only (the constant angle's cos/sin are computed once per arm)."""
    import sympy as sp
    memo: dict[Any, Any] = {}

    def trig(fn: Any, u: Any) -> Any:
        terms = sp.Add.make_args(u)
        var = [t for t in terms if t.free_symbols & state]
        if not var or len(var) == len(terms):
            if len(var) > 1:                                   # a sum of state angles: split off the first
                a, rest = var[0], sp.Add(*var[1:])
                return _pair(fn, a, rest)
            return fn(u)
        return _pair(fn, sp.Add(*var), sp.Add(*[t for t in terms if t not in var]))

    def _pair(fn: Any, a: Any, c: Any) -> Any:
        ca, sa = trig(sp.cos, a), trig(sp.sin, a)
        cc, sc = trig(sp.cos, c), trig(sp.sin, c)
        return ca * cc - sa * sc if fn is sp.cos else sa * cc + ca * sc

    def walk(ex: Any) -> Any:
        hit = memo.get(ex)
        if hit is not None:
            return hit
        if ex.is_Atom:
            r = ex
        elif isinstance(ex, (sp.cos, sp.sin)):
            r = trig(type(ex), walk(ex.args[0]))
        else:
            r = ex.func(*[walk(a) for a in ex.args])
        memo[ex] = r
        return r
    return [walk(sp.sympify(ex)) for ex in exprs]


@dataclass(frozen=True)
class _Code:
    """A kernel after cse: assignments computed once per arm (``pre``: parameters only), the values
    handed to the per-state code (``consts``), the per-state assignments and the flat results."""

    kernel: _Kernel
    pre: list[tuple[Any, Any]]
    consts: list[Any]
    body: list[tuple[Any, Any]]
    results: list[Any]
    used: frozenset[Any]


def _cse(k: _Kernel, s: Any) -> _Code:
    import sympy as sp
    states = _state_symbols(s)
    state = {x for a in k.args for x in states[a]}
    outputs = _expand_trig(k.outputs, set(s.qbar))
    repl, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"), order="canonical")
    assignments = list(repl)
    if k.solve:
        steps, inputs, outs = _ldl_steps(N_ACTUATED)
        nu = len(_upper(N_ACTUATED))
        tau = states["tau"]
        rhs = [tau[i] - reduced[nu + i] for i in range(N_ACTUATED)]
        assignments += list(zip(inputs, list(reduced[:nu]) + rhs)) + steps
        results = list(outs)
    else:
        results = []
        named: dict[int, Any] = {}
        for idx in k.layout:                         # name an expression used more than once
            ex = reduced[idx]
            if k.layout.count(idx) > 1 and not ex.is_Atom:
                if idx not in named:
                    named[idx] = sp.Symbol(f"y{idx}")
                    assignments.append((named[idx], ex))
                results.append(named[idx])
            else:
                results.append(sp.sympify(ex))
    _check_atoms(k.name, [ex for _, ex in assignments] + results)
    # split: what depends on parameters only is computed once per arm, the rest per state
    params = set(s.params)
    const_syms: set[Any] = set()
    pre, body = [], []
    for sym, ex in assignments:
        if ex.free_symbols <= params | const_syms:
            pre.append((sym, ex))
            const_syms.add(sym)
        else:
            body.append((sym, ex))
    used_late: set[Any] = set()
    for _, ex in body:
        used_late |= ex.free_symbols
    for ex in results:
        used_late |= ex.free_symbols
    consts = [p for p in s.params if p in used_late] + [sym for sym, _ in pre if sym in used_late]
    used: set[Any] = set(used_late)
    for _, ex in pre:
        used |= ex.free_symbols
    unknown = used - params - const_syms - state - {sym for sym, _ in body}
    if unknown:
        raise RuntimeError(f"codegen: kernel {k.name} uses undefined symbols {sorted(map(str, unknown))}")
    return _Code(k, pre, consts, body, results, frozenset(used))


def _check_atoms(name: str, exprs: Sequence[Any]) -> None:
    """Generated code may contain only + − × ÷, integer powers, cos, sin, sign, symbols and rationals."""
    import sympy as sp
    for ex in exprs:
        for node in sp.preorder_traversal(sp.sympify(ex)):
            ok = (node.is_Symbol or node.is_Rational or node.is_Add or node.is_Mul
                  or (node.is_Pow and node.exp.is_Integer) or isinstance(node, (sp.cos, sp.sin, sp.sign)))
            if not ok:
                raise RuntimeError(f"codegen: kernel {name} contains unsupported {type(node).__name__}: {node}")


def _flops(exprs: Sequence[Any]) -> dict[str, int]:
    """Floating-point operations of the printed code: adds (incl. subtractions), multiplications
    (incl. the products of small powers), divisions, negations (a sign flip, or folded into a
    subtraction: not a flop), and cos/sin/sign calls. ``x * y**-1`` is one division, no product."""
    import sympy as sp
    out = {"add": 0, "mul": 0, "div": 0, "neg": 0, "trig": 0, "sign": 0}

    def walk(ex: Any) -> None:                         # the tree as printed (cse left no repeats in it)
        if ex.is_Atom:
            return
        if ex.is_Add:
            out["add"] += len(ex.args) - 1
        elif ex.is_Mul:
            factors = [a for a in ex.args if a is not sp.S.NegativeOne]
            out["neg"] += len(factors) < len(ex.args)
            recips = sum(1 for a in factors if a.is_Pow and a.exp == -1)
            out["mul"] += max(0, len(factors) - 1 - (recips if recips < len(factors) else recips - 1))
        elif ex.is_Pow:
            n = int(ex.exp)
            if n < 0:
                out["div"] += 1
                out["mul"] += -n - 1
            else:
                out["mul"] += n - 1
        elif isinstance(ex, (sp.cos, sp.sin)):
            out["trig"] += 1
        elif isinstance(ex, sp.sign):
            out["sign"] += 1
        for a in ex.args:
            walk(a)
    for ex in exprs:
        walk(sp.sympify(ex))
    return out


def _ops_of(code: _Code) -> dict[str, Any]:
    per_state = _flops([ex for _, ex in code.body] + list(code.results))
    per_arm = _flops([ex for _, ex in code.pre])
    return {"per_state": per_state, "per_arm": per_arm,
            "flops_per_state": per_state["add"] + per_state["mul"] + per_state["div"]}


def _definition(s: Any) -> tuple[list[str], str]:
    """The printed rows of the symbolic bodies (one line per body) and their digest."""
    import sympy as sp

    from ..symbolic import exact
    lines = []
    for k, b in enumerate(s.bodies):
        lines.append(f"{k} {b.name}: parent {b.parent}, joint {b.joint}, coupling {tuple(int(c) for c in b.coupling)}, "
                     + ", ".join(f"{f} = {sp.sstr(exact(getattr(b, f)))}"
                                 for f in ("d", "theta", "a", "alpha", "offset")))
    digest = hashlib.sha256("\n".join(lines).encode("utf-8")).hexdigest()[:16]
    return lines, digest
