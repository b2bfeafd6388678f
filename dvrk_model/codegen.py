"""Generated code for the reduced PSM's dynamics: a numpy module and C99 source, from the symbolic equations.

Source: SPEC.md §8–§9 (the notes "generate efficient functions from the
partition"). ``python -m dvrk_model.codegen`` takes the trees of
:func:`dvrk_model.symbolic.derive` (the package's own Newton–Euler run on
symbols), eliminates common subexpressions (``sympy.cse``) and writes

- ``dvrk_model/generated/psm_dynamics.py``: plain functions ``rnea``,
  ``mass_matrix``, ``coriolis``, ``gravity``, ``velocity_term``,
  ``forward_dynamics`` of ``(state..., params)``: pure arithmetic plus cos/sin,
  run with ``math`` on one state and with numpy on a batch;
- ``dvrk_model/generated/psm_dynamics.c`` / ``.h``: the same functions in C99
  (``psm_rnea`` …) for embedding in a controller.

The physical parameters are an argument — a flat vector of the 57 numbers
:data:`PARAM_NAMES` (SI units; :func:`params_of` packs a :class:`~dvrk_model.PSM`)
— so one generated file serves any arm. Output is deterministic; the files
are committed and a test regenerates them and compares bytes.

This module imports numpy only at import time (SymPy is loaded by the
generation functions), so :class:`GeneratedDynamics`, the validated, batched
wrapper with :class:`dvrk_model.PSM`'s signatures, is cheap to use.

>>> import numpy as np
>>> from dvrk_model import PSM
>>> arm = PSM()
>>> gen = GeneratedDynamics(arm)
>>> q, qd, qdd = np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.1, -0.2]), np.array([1.0, 2.0, 3.0])
>>> A = arm.A                                   # the hand-written Newton–Euler on the 5-joint chain:
>>> ne = arm.full.rnea(arm.joint_map(q), A @ qd, A @ qdd) @ A
>>> bool(np.allclose(gen.rnea(q, qd, qdd), ne, rtol=1e-12, atol=1e-12))
True
>>> gen.mass_matrix(np.zeros((4, 2, 3))).shape
(4, 2, 3, 3)
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ._cli import OneLineParser
from ._io import atomic_write_text
from ._validate import as_float_array, batch_shape

__all__ = ["PARAM_NAMES", "PARAM_UNITS", "N_PARAMS", "params_of", "GeneratedDynamics", "generate", "main",
           "GENERATED_DIR", "GENERATED_FILES"]

_INERTIA_KEYS = ("xx", "xy", "xz", "yy", "yz", "zz")
#: The parameter vector, in the order of the generated code.
PARAM_NAMES: tuple[str, ...] = (
    ("b", "e", "sigma", "gamma")
    + tuple(n for i in range(1, 6) for n in (f"m{i}", f"r{i}x", f"r{i}y", f"r{i}z",
                                            *(f"I{i}{k}" for k in _INERTIA_KEYS)))
    + ("g0x", "g0y", "g0z"))
N_PARAMS = len(PARAM_NAMES)
#: Unit and meaning of each parameter (same order).
PARAM_UNITS: tuple[str, ...] = (
    ("m, parallelogram short side", "m, parallelogram long side", "rad, pitch-pivot offset angle",
     "rad, tool-holder triangle angle")
    + tuple(u for i in range(1, 6) for u in (
        f"kg, mass of link {i}", *(f"m, centre of mass of link {i} ({a}, DH frame {i})" for a in "xyz"),
        *(f"kg m^2, inertia I_{k} of link {i} about its CoM, DH frame {i}" for k in _INERTIA_KEYS)))
    + tuple(f"m/s^2, gravity acceleration {a} in frame 0" for a in "xyz"))

GENERATED_DIR = Path(__file__).resolve().parent / "generated"
GENERATED_FILES = ("psm_dynamics.py", "psm_dynamics.c", "psm_dynamics.h")


def params_of(psm: Any) -> np.ndarray:
    """The 57 parameters of a :class:`dvrk_model.PSM` (geometry, links, g0) in :data:`PARAM_NAMES` order.

    ``(b, e, σ, γ)``, then per DH link i = 1…5 ``(m_i, r_i (3), I_ixx, I_ixy,
    I_ixz, I_iyy, I_iyz, I_izz)`` (centre of mass and inertia about it, in DH
    frame i), then ``g0 (3)`` (frame 0, p̈_0 = −g0). SI units.

    >>> p = params_of(__import__("dvrk_model").PSM())
    >>> p.shape, float(p[0]), float(p[-3])
    ((57,), 0.15, -9.81)
    """
    from .psm import PSM
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    g = psm.geometry
    out = [g.b, g.e, g.sigma, g.gamma]
    for link in psm.links:
        I = link.inertia
        out += [link.mass, *link.com.tolist(), I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]]
    out += psm.g0.tolist()
    return np.array(out, dtype=float)


# ---- the validated wrapper --------------------------------------------------------------------

class GeneratedDynamics:
    """The reduced PSM's dynamics evaluated by the generated code, with :class:`dvrk_model.PSM`'s interface.

    Parameters: ``psm`` (default ``PSM()``) supplies geometry, links and g0,
    packed once by :func:`params_of`. States ``qbar`` [rad, rad, m], ``qbar_d``,
    ``qbar_dd``, ``tau`` [N·m, N·m, N] have shape ``(3,)`` or ``(..., 3)``; leading
    axes broadcast. A single state runs on Python floats with ``math`` (a few
    µs); a batch runs on numpy arrays. Wrong shapes, NaN or infinities raise
    ``ValueError`` naming the argument.
    """

    @staticmethod
    def unsupported(arm: Any) -> str:
        """Why the generated module cannot evaluate ``arm`` ("" if it can)."""
        return "the generated module predates the tree model; regenerate it with `python -m dvrk_model.codegen`"

    def __init__(self, psm: Any = None) -> None:
        from .generated import psm_dynamics
        from .psm import PSM
        self.psm = PSM() if psm is None else psm
        self.params = params_of(self.psm)
        self.params.flags.writeable = False
        self._p = self.params.tolist()
        self._gen = psm_dynamics
        if tuple(psm_dynamics.PARAM_NAMES) != PARAM_NAMES:
            raise RuntimeError("dvrk_model/generated/psm_dynamics.py is stale: regenerate with "
                               "`python -m dvrk_model.codegen`")

    def __repr__(self) -> str:
        return f"GeneratedDynamics({self.psm!r})"

    def _run(self, kernel: Callable[..., tuple[Any, ...]], shape: tuple[int, ...],
             names: tuple[str, ...], values: tuple[Any, ...]) -> np.ndarray:
        fast = []
        for v in values:                                  # one finite state (3,): Python floats, math
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                break
            if a.shape != (3,):
                break
            x = a.tolist()
            if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])):
                break
            fast.append(x)
        else:
            return np.array(kernel(math.cos, math.sin, *fast, self._p), dtype=float).reshape(shape)
        arrays = [as_float_array(n, v, (3,), batch=True) for n, v in zip(names, values)]
        batch_shape(**{n: (a, 1) for n, a in zip(names, arrays)})
        return self._gen._evaluate(kernel, shape, self._p, *arrays)

    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """Reduced inverse dynamics ``τ̄ = B̄ q̄̈ + C̄ q̄̇ + ḡ`` (..., 3): N·m, N·m, N."""
        return self._run(self._gen._rnea, (3,), ("qbar", "qbar_d", "qbar_dd"), (qbar, qbar_d, qbar_dd))

    def mass_matrix(self, qbar: Any) -> np.ndarray:
        """Reduced inertia ``B̄(q̄)`` (..., 3, 3), symmetric positive definite."""
        return self._run(self._gen._mass_matrix, (3, 3), ("qbar",), (qbar,))

    def coriolis(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Christoffel matrix ``C̄(q̄, q̄̇)`` (..., 3, 3): ``C̄ q̄̇`` is the velocity term, ``Ḃ − 2C̄`` is skew."""
        return self._run(self._gen._coriolis, (3, 3), ("qbar", "qbar_d"), (qbar, qbar_d))

    def gravity(self, qbar: Any) -> np.ndarray:
        """Reduced gravity term ``ḡ(q̄)`` (..., 3) for g0 in frame 0."""
        return self._run(self._gen._gravity, (3,), ("qbar",), (qbar,))

    def velocity_term(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Coriolis and centrifugal term ``C̄(q̄, q̄̇) q̄̇`` (..., 3)."""
        return self._run(self._gen._velocity_term, (3,), ("qbar", "qbar_d"), (qbar, qbar_d))

    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """Accelerations ``q̄̈ = B̄⁻¹ (τ̄ − C̄ q̄̇ − ḡ)`` (..., 3), by an LDLᵀ solve in the generated code."""
        return self._run(self._gen._forward_dynamics, (3,), ("qbar", "qbar_d", "tau"), (qbar, qbar_d, tau))


# ---- generation ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Kernel:
    """One generated function: its state arguments, output shape and expressions.

    ``outputs`` are the unique expressions; the flat output (row-major over
    ``shape``) is ``outputs[layout[k]]``. With ``solve``, outputs are the upper
    triangle of B̄ (6) and τ̄(q̄, q̄̇, 0) (3), followed by an LDLᵀ solve against ``tau``.
    """

    name: str
    args: tuple[str, ...]
    shape: tuple[int, ...]
    outputs: tuple[Any, ...]
    layout: tuple[int, ...]
    doc: str
    solve: bool = False


_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
_SYM_LAYOUT = (0, 1, 2, 1, 3, 4, 2, 4, 5)      # row-major 3×3 from the upper triangle


def _kernels(eq: Any) -> list[_Kernel]:
    B, C = eq.mass_matrix, eq.coriolis
    return [
        _Kernel("rnea", ("qbar", "qbar_d", "qbar_dd"), (3,), tuple(eq.tau), (0, 1, 2),
                "Reduced inverse dynamics τ̄ = B̄ q̄̈ + C̄ q̄̇ + ḡ (..., 3) [N·m, N·m, N]."),
        _Kernel("mass_matrix", ("qbar",), (3, 3), tuple(B[i, j] for i, j in _UPPER), _SYM_LAYOUT,
                "Reduced inertia B̄(q̄) = ∂τ̄/∂q̄̈ (..., 3, 3), from its upper triangle."),
        _Kernel("coriolis", ("qbar", "qbar_d"), (3, 3), tuple(C), tuple(range(9)),
                "Christoffel matrix C̄(q̄, q̄̇) (..., 3, 3) from exact derivatives of B̄."),
        _Kernel("gravity", ("qbar",), (3,), tuple(eq.gravity), (0, 1, 2),
                "Reduced gravity term ḡ(q̄) = τ̄(q̄, 0, 0) (..., 3)."),
        _Kernel("velocity_term", ("qbar", "qbar_d"), (3,), tuple(eq.velocity_term), (0, 1, 2),
                "Velocity term C̄(q̄, q̄̇) q̄̇ = τ̄(q̄, q̄̇, 0) with gravity off (..., 3)."),
        _Kernel("forward_dynamics", ("qbar", "qbar_d", "tau"), (3,),
                tuple(B[i, j] for i, j in _UPPER) + tuple(eq.bias), (0, 1, 2),
                "Accelerations q̄̈ = B̄⁻¹ (τ̄ − C̄ q̄̇ − ḡ) (..., 3), LDLᵀ solve of the 3×3 B̄.", solve=True),
    ]


def _ldl_steps() -> tuple[list[tuple[Any, Any]], tuple[Any, ...], tuple[Any, ...]]:
    """LDLᵀ solve ``B̄ a = rhs`` for a symmetric positive definite 3×3 (upper-triangle symbols given).

    Returns ``(steps, inputs, outputs)``: assignments ``(symbol, expr)`` in order, the
    input symbols ``(B11, B12, B13, B22, B23, B33, rhs1, rhs2, rhs3)`` and ``(a1, a2, a3)``.
    """
    import sympy as sp
    B11, B12, B13, B22, B23, B33, r1, r2, r3 = sp.symbols("B11 B12 B13 B22 B23 B33 rhs1 rhs2 rhs3", real=True)
    d1, d2, d3, l21, l31, l32, w1, w2, w3, a1, a2, a3 = sp.symbols(
        "d1 d2 d3 l21 l31 l32 w1 w2 w3 a1 a2 a3", real=True)
    steps = [(d1, B11), (l21, B12 / d1), (l31, B13 / d1), (d2, B22 - l21 * B12),
             (l32, (B23 - l31 * B12) / d2), (d3, B33 - l31 * B13 - l32 ** 2 * d2),
             (w1, r1), (w2, r2 - l21 * w1), (w3, r3 - l31 * w1 - l32 * w2),
             (a3, w3 / d3), (a2, w2 / d2 - l32 * a3), (a1, w1 / d1 - l21 * a2 - l31 * a3)]
    return steps, (B11, B12, B13, B22, B23, B33, r1, r2, r3), (a1, a2, a3)


def _state_symbols(s: Any) -> dict[str, tuple[Any, ...]]:
    import sympy as sp
    return {"qbar": s.qbar, "qbar_d": s.qbar_d, "qbar_dd": s.qbar_dd,
            "tau": tuple(sp.Symbol(f"tau{k}", real=True) for k in (1, 2, 3))}


@dataclass(frozen=True)
class _Body:
    """A kernel after cse: unpacking, assignments, returned expressions (all SymPy)."""

    kernel: _Kernel
    used: frozenset[Any]
    assignments: list[tuple[Any, Any]]
    results: list[Any]               # flat, row-major, one per output entry


def _cse_body(k: _Kernel, s: Any) -> _Body:
    import sympy as sp
    repl, reduced = sp.cse(list(k.outputs), symbols=sp.numbered_symbols("x"), order="canonical")
    assignments = list(repl)
    if k.solve:
        steps, inputs, outs = _ldl_steps()
        tau = _state_symbols(s)["tau"]
        rhs = [tau[i] - reduced[6 + i] for i in range(3)]
        assignments += list(zip(inputs, list(reduced[:6]) + rhs)) + steps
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
                results.append(ex)
    used: set[Any] = set()
    for _, ex in assignments:
        used |= ex.free_symbols
    for ex in results:
        if isinstance(ex, sp.Basic):
            used |= ex.free_symbols
    _check_atoms(k.name, [ex for _, ex in assignments] + results)
    return _Body(k, frozenset(used), assignments, results)


def _check_atoms(name: str, exprs: Sequence[Any]) -> None:
    """Generated code may contain only + − × ÷, integer powers, cos, sin, symbols and rationals."""
    import sympy as sp
    for ex in exprs:
        for node in sp.preorder_traversal(sp.sympify(ex)):
            ok = (node.is_Symbol or node.is_Rational or node.is_Add or node.is_Mul
                  or (node.is_Pow and node.exp.is_Integer) or isinstance(node, (sp.cos, sp.sin)))
            if not ok:
                raise RuntimeError(f"codegen: kernel {name} contains unsupported {type(node).__name__}: {node}")


def _count_ops(body: _Body) -> int:
    import sympy as sp
    return int(sum(sp.count_ops(ex) for _, ex in body.assignments)
               + sum(sp.count_ops(ex) for ex in body.results if isinstance(ex, sp.Basic)))


# ---- Python printer -----------------------------------------------------------------------------

_PY_HEADER = '''\
"""Reduced PSM dynamics, GENERATED by `python -m dvrk_model.codegen` — do not edit by hand.

Derived by dvrk_model.symbolic from the package's own Newton–Euler (SPEC.md §7–§9),
common subexpressions eliminated with sympy.cse. Regenerate, never edit; a test
checks that regenerating changes nothing.

Every function takes the state(s) and ``params``, the 57 physical parameters in
the order PARAM_NAMES (SI units; see dvrk_model.codegen.PARAM_UNITS and
dvrk_model.codegen.params_of): geometry b, e, sigma, gamma; per DH link i the
mass m_i, centre of mass r_i and inertia about it (I_ixx, I_ixy, I_ixz, I_iyy,
I_iyz, I_izz), both in DH frame i; gravity acceleration g0 in frame 0
(p̈_0 = −g0). States qbar [rad, rad, m], qbar_d, qbar_dd, tau [N·m, N·m, N]
have shape (3,) or (..., 3), params (57,) or (..., 57); leading axes broadcast.
One state with one parameter vector runs on Python floats (math.cos); anything
batched runs on numpy arrays (np.cos). Inputs are NOT validated here: use
dvrk_model.codegen.GeneratedDynamics for checked calls.
"""

import math

import numpy as np

__all__ = {all_names}

PARAM_NAMES = {param_names}
N_PARAMS = {n_params}


_CHUNK = 4096   # states per numpy pass: keeps the temporaries in cache for large batches
_SMALL = 16     # batches up to this size are evaluated state by state with math


def _evaluate(kernel, shape, params, *states):
    """Run ``kernel`` on one state (math, Python floats) or a batch (numpy); output (..., *shape)."""
    p = np.asarray(params, dtype=float)
    xs = [np.asarray(x, dtype=float) for x in states]
    if p.ndim == 1 and all(x.ndim == 1 for x in xs):
        values = kernel(math.cos, math.sin, *[x.tolist() for x in xs], p.tolist())
        return np.array(values, dtype=float).reshape(shape)
    batch = np.broadcast_shapes(p.shape[:-1], *[x.shape[:-1] for x in xs])
    size, n_out = math.prod(batch), math.prod(shape)
    # flatten the batch: every batched argument becomes (size, k); unbatched ones stay (k,)
    args = [a if a.ndim == 1 else np.broadcast_to(a, batch + a.shape[-1:]).reshape(size, a.shape[-1])
            for a in xs + [p]]
    out = np.empty((size, n_out))
    if size <= _SMALL:   # a few states: one math pass each beats numpy's per-call overhead
        rows = [[a.tolist()] * size if a.ndim == 1 else a.tolist() for a in args]
        for i in range(size):
            out[i] = kernel(math.cos, math.sin, *[r[i] for r in rows])
        return out.reshape(batch + tuple(shape))
    for start in range(0, size, _CHUNK):
        chunk = [a if a.ndim == 1 else a[start:start + _CHUNK].T.copy() for a in args]
        values = kernel(np.cos, np.sin, *chunk)
        for k, v in enumerate(values):
            out[start:start + _CHUNK, k] = v
    return out.reshape(batch + tuple(shape))
'''


def _py_expr(ex: Any) -> str:
    from sympy.printing.pycode import pycode
    return pycode(ex, fully_qualified_modules=False)


def _unpack(names: Sequence[Any], used: frozenset[Any]) -> str:
    return ", ".join(str(n) if n in used else "_" for n in names)


def _python_kernel(body: _Body, s: Any) -> str:
    k = body.kernel
    states = _state_symbols(s)
    lines = [f"def _{k.name}(cos, sin, {', '.join(k.args)}, p):",
             f'    """{k.doc} Kernel: {k.args} unpack on axis 0."""']
    for a in k.args:
        if any(x in body.used for x in states[a]):
            lines.append(f"    {_unpack(states[a], body.used)} = {a}")
    lines.append(f"    ({_unpack(s.params, body.used)}) = p")
    for sym, ex in body.assignments:
        lines.append(f"    {sym} = {_py_expr(ex)}")
    lines.append("    return (" + ", ".join(_py_expr(ex) for ex in body.results) + ",)")
    return "\n".join(lines) + "\n"


def _python_public(k: _Kernel) -> str:
    sig = ", ".join(k.args)
    return (f"def {k.name}({sig}, params):\n"
            f'    """{k.doc}"""\n'
            f"    return _evaluate(_{k.name}, {k.shape!r}, params, {sig})\n")


def _python_module(bodies: Sequence[_Body], s: Any) -> str:
    names = [b.kernel.name for b in bodies]
    text = _PY_HEADER.format(all_names=repr(["PARAM_NAMES", "N_PARAMS", *names]),
                             param_names=repr(tuple(p.name for p in s.params)), n_params=len(s.params))
    parts = [text]
    for b in bodies:
        parts.append(_python_kernel(b, s))
        parts.append(_python_public(b.kernel))
    return "\n\n".join(parts)


# ---- C printer ----------------------------------------------------------------------------------

_C_RENAME = {"gamma": "gamma_"}    # glibc's math.h declares gamma(); avoid shadowing it


def _c_printer() -> Any:
    from sympy.printing.c import C99CodePrinter

    class _Printer(C99CodePrinter):
        """C99 with small integer powers as products and exact-ratio constants."""

        def _print_Pow(self, expr: Any) -> str:
            n = expr.exp
            if n.is_Integer and 2 <= int(n) <= 4:
                base = self.parenthesize(expr.base, 100)
                return "(" + "*".join([base] * int(n)) + ")"
            if n.is_Integer and int(n) == -1:
                return f"(1.0/{self.parenthesize(expr.base, 100)})"
            return super()._print_Pow(expr)

        def _print_Symbol(self, expr: Any) -> str:
            return _C_RENAME.get(expr.name, expr.name)

    return _Printer()


_C_OUT = {"rnea": "tau", "mass_matrix": "B", "coriolis": "C", "gravity": "g",
          "velocity_term": "h", "forward_dynamics": "qbar_dd"}


def _c_signature(k: _Kernel) -> str:
    n_out = int(np.prod(k.shape))
    args = [f"const double {a}[3]" for a in k.args] + ["const double p[PSM_N_PARAMS]",
                                                        f"double {_C_OUT[k.name]}[{n_out}]"]
    ret = "int" if k.solve else "void"
    return f"{ret} psm_{k.name}({', '.join(args)})"


def _c_function(body: _Body, s: Any) -> str:
    k, pr = body.kernel, _c_printer()
    states = _state_symbols(s)
    lines = [_c_signature(k), "{"]
    for a in k.args:
        for i, x in enumerate(states[a]):
            if x in body.used:
                lines.append(f"    const double {pr.doprint(x)} = {a}[{i}];")
    for i, x in enumerate(s.params):
        if x in body.used:
            lines.append(f"    const double {pr.doprint(x)} = p[{i}];")
    for sym, ex in body.assignments:
        lines.append(f"    const double {pr.doprint(sym)} = {pr.doprint(ex)};")
        if k.solve and str(sym) in ("d1", "d2", "d3"):
            lines.append(f"    if (!({sym} > 0.0)) return -1;")
    out = _C_OUT[k.name]
    for i, ex in enumerate(body.results):
        lines.append(f"    {out}[{i}] = {pr.doprint(ex)};")
    if k.solve:
        lines.append("    return 0;")
    lines.append("}")
    return "\n".join(lines) + "\n"


def _c_sources(bodies: Sequence[_Body], s: Any) -> tuple[str, str]:
    params = "\n".join(f" *   p[{i:2d}] {n:<6s} {u}" for i, (n, u) in enumerate(zip(PARAM_NAMES, PARAM_UNITS)))
    header = (
        "/* Reduced PSM dynamics, GENERATED by `python -m dvrk_model.codegen` -- do not edit by hand.\n"
        " * Derived by dvrk_model.symbolic from the package's Newton-Euler (SPEC.md sections 7-9),\n"
        " * common subexpressions eliminated with sympy.cse. C99, no allocation, no global state.\n"
        " *\n"
        " * States: qbar = (yaw [rad], pitch [rad], insertion [m]) in home coordinates, qbar_d, qbar_dd;\n"
        " * tau = (N m, N m, N). Matrices (B, C) are row-major 3x3. Gravity g0 is the gravity\n"
        " * acceleration in frame 0 (base acceleration -g0).\n"
        " * Parameter vector p[PSM_N_PARAMS] (SI units; CoM and inertia in DH frame i):\n"
        f"{params}\n"
        " */\n")
    decls = []
    for b in bodies:
        decls.append(f"/* {_ascii(b.kernel.doc)} */\n{_c_signature(b.kernel)};")
    h = (header + "#ifndef DVRK_PSM_DYNAMICS_H\n#define DVRK_PSM_DYNAMICS_H\n\n"
         "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
         f"#define PSM_N_PARAMS {len(PARAM_NAMES)}\n\n"
         + "\n\n".join(decls)
         + "\n/* psm_forward_dynamics returns 0, or -1 (output untouched) if B is not positive definite. */\n"
         "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* DVRK_PSM_DYNAMICS_H */\n")
    c = (header + "#include <math.h>\n\n#include \"psm_dynamics.h\"\n\n"
         + "\n".join(_c_function(b, s) for b in bodies))
    return c, h


_ASCII = {"τ̄": "tau", "B̄": "B", "C̄": "C", "ḡ": "g", "q̄̈": "qbar_dd", "q̄̇": "qbar_d", "q̄": "qbar",
          "∂": "d", "⁻¹": "^-1", "ᵀ": "^T", "×": "x", "·": " ", "…": "...", "−": "-",
          " (..., 3, 3)": "", " (..., 3)": ""}


def _ascii(text: str) -> str:
    for k, v in _ASCII.items():
        text = text.replace(k, v)
    return text.encode("ascii", "replace").decode()


# ---- driver -------------------------------------------------------------------------------------

def generate(*, progress: bool = False) -> tuple[dict[str, str], dict[str, Any]]:
    """Generate the three files' text: ``({file name: text}, stats)``.

    ``stats`` holds the timings [s] of the derivation, of each kernel's cse and
    of printing, and the operation count of each kernel after cse.
    """
    from tqdm import tqdm

    from . import symbolic
    stats: dict[str, Any] = {"timings": {}, "ops": {}}
    steps = ["derive"] + [f"cse {name}" for name in _C_OUT] + ["print"]
    with tqdm(total=len(steps), desc="codegen", unit="step", disable=not progress, file=sys.stderr) as bar:
        bar.set_postfix_str("derive")
        t = time.perf_counter()
        eq = symbolic.derive()
        s = eq.symbols
        stats["timings"]["derive"] = time.perf_counter() - t
        bar.update()
        bodies = []
        for k in _kernels(eq):
            bar.set_postfix_str(f"cse {k.name}")
            t = time.perf_counter()
            bodies.append(_cse_body(k, s))
            stats["timings"][f"cse {k.name}"] = time.perf_counter() - t
            stats["ops"][k.name] = _count_ops(bodies[-1])
            bar.update()
        bar.set_postfix_str("print")
        t = time.perf_counter()
        py = _python_module(bodies, s)
        c, h = _c_sources(bodies, s)
        stats["timings"]["print"] = time.perf_counter() - t
        bar.update()
    return dict(zip(GENERATED_FILES, (py, c, h))), stats


def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.codegen [--out-dir DIR] [--check] [--quiet]``."""
    ap = OneLineParser(prog="python -m dvrk_model.codegen", description=(
        "Generate the reduced PSM's dynamics as a numpy module and C99 source "
        f"({', '.join(GENERATED_FILES)})."))
    ap.add_argument("--out-dir", default=str(GENERATED_DIR),
                    help="folder to write into (default: the package's dvrk_model/generated)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the files in --out-dir differ from a fresh generation")
    ap.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    if not out.is_dir():
        print(f"error: --out-dir {str(out)!r} is not an existing folder", file=sys.stderr)
        return 2
    t = time.perf_counter()
    files, stats = generate(progress=not args.quiet and sys.stderr.isatty())
    total = time.perf_counter() - t
    if args.check:
        stale = [n for n, text in files.items()
                 if not (out / n).is_file() or (out / n).read_bytes() != text.encode("utf-8")]
        if stale:
            print(f"stale generated files in {out}: {', '.join(stale)} "
                  "(regenerate with `python -m dvrk_model.codegen`)", file=sys.stderr)
            return 1
    else:
        try:
            for name, text in files.items():
                atomic_write_text(out / name, text)
        except (OSError, ValueError) as exc:
            print(f"error: cannot write into {str(out)!r}: {exc}", file=sys.stderr)
            return 2
    if not args.quiet:
        for k, v in stats["timings"].items():
            print(f"{k:>24s}: {v:7.3f} s", file=sys.stderr)
        print(f"{'total':>24s}: {total:7.3f} s", file=sys.stderr)
        for k, v in stats["ops"].items():
            print(f"{'ops ' + k:>24s}: {v}", file=sys.stderr)
        for name, text in files.items():
            print(f"{name:>24s}: {text.count(chr(10))} lines, {len(text.encode('utf-8'))} bytes"
                  + ("" if args.check else f" -> {out / name}"), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
