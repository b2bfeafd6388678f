"""Symbolic equations of motion of the PSM's tree of bodies, derived from the package's own Newton–Euler.

Source: docs/model.md §8 (Newton–Euler, and the reduction by virtual work), §9 (the partition,
the symbolic derivation and the generated code), §7 (the tree) and §10 (the linear parameters). The arm is
read from its one definition, :func:`dvrk_model.model.psm_bodies`, called with SymPy
symbols for the geometry: nothing here writes down a DH row, a coupling or the arm's
size. SymPy is imported here and in no core module.

What is derived, in home coordinates q̄ (docs/model.md §5), for a body set (``"dvrk"``: the
real mechanism's tree, default; ``"notes"``: the notes' chain)
----------------------------------------------------------------------------------
``τ̄(q̄, q̄̇, q̄̈) = Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)``  :func:`dvrk_model.newton_euler.rnea` run on
                                            numpy object arrays of SymPy symbols, the DH
                                            table built from the bodies (q_k = A_k q̄ + c_k
                                            added to θ_k or d_k);
``B̄ = ∂τ̄/∂q̄̈``                            exact derivatives (column j is ∂τ̄/∂q̄̈_j);
``ḡ = τ̄(q̄, 0, 0)``                         gravity on;
``h̄ = C̄ q̄̇ = τ̄(q̄, q̄̇, 0)``                 gravity off (the velocity term);
``C̄_ij = Σ_k ½(∂b̄_ij/∂q̄_k + ∂b̄_ik/∂q̄_j − ∂b̄_jk/∂q̄_i) q̄̇_k``   Christoffel, exact derivatives;
``Ȳ = Aᵀ Y``                               the rigid-body regressor, ``τ̄ = Ȳ π``:
                                            :func:`dvrk_model.newton_euler.regressor` on symbols.

Parameters stay symbolic, in the order of :func:`dvrk_model.parameter_layout.parameter_names`:
the geometry ``b, e, σ, γ`` [m, m, rad, rad]; the arm's p = 10 n + 12 linear parameters
in :attr:`dvrk_model.PSM.parameter_names` order (per body the 10 standard parameters
about the body frame's origin in its DH frame, docs/model.md §10 — ``yaw_link.m`` is the symbol
``yaw_link_m`` —, then per actuated joint ``coulomb, viscous, offset, armature``); the
gravity acceleration ``g0 = (g0x, g0y, g0z)`` [m/s²] in frame 0 (p̈_0 = −g0). Or they are
substituted from a :class:`~dvrk_model.PSM` (:func:`parameter_values`). The rigid-body
equations do not contain the actuation parameters (they sit beside them, docs/model.md §10).

Two representations
-------------------
*Trees* (:class:`Equations`): the expressions exactly as the recursion builds
them, unexpanded, with derivatives taken on the shared expression graph
(:func:`dag_diff`, linear in its size; ``sympy.diff`` takes seconds here). They
feed :mod:`dvrk_model.codegen`, whose ``sympy.cse`` turns them into short code.

*Canonical trigonometric polynomials* (:func:`canonical`): every ``cos``/``sin``
of a sum of the angles (the actuated revolute coordinates and ``σ, γ``) is expanded
by the addition formulas into a polynomial over ℚ in ``C_a = cos a``, ``S_a = sin a``,
the other symbols, then reduced with ``S_a² = 1 − C_a²``. The result is unique, so an
identity (``B̄ = B̄ᵀ``, ``Ḃ − 2C̄`` skew, ``C̄ q̄̇ = h̄``) is *proved* by a zero
polynomial, with fully symbolic parameters. The readable closed forms
(:func:`closed_forms`) are built on it; simplification beyond it (``factor``,
``trigsimp``) runs per coefficient under a time budget.

>>> eq = derive("notes")
>>> eq.mass_matrix[2, 2]                      # insertion: only the shaft moves along z_4
insertion_m
>>> derive().mass_matrix[2, 2]                # the real tree: the stage moves opposite to it
insertion_m + insertion_stage_m
>>> is_zero(eq.mass_matrix[0, 1] - eq.mass_matrix[1, 0])    # symmetric, proved exactly
True
"""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import PolyElement, ring

from ._cli import OneLineParser, positive_float
from ._io import atomic_write_text
from .model import ACTUATED, BODY_SETS, N_ACTUATED, Body, psm_bodies
from .newton_euler import N_BODY_PARAMETERS, regressor, rnea
from .parameter_layout import G0_NAMES, GEOMETRY_NAMES, parameter_names, symbol_name

__all__ = [
    "ClosedForms",
    "Equations",
    "Symbols",
    "canonical",
    "closed_forms",
    "dag_diff",
    "derive",
    "dh_table",
    "exact",
    "is_zero",
    "main",
    "make_symbols",
    "parameter_values",
]


# ---- symbols --------------------------------------------------------------------------------

@dataclass(frozen=True)
class _SymbolicGeometry:
    """The four geometry parameters as SymPy symbols (what :func:`psm_bodies` reads)."""

    b: sp.Symbol
    e: sp.Symbol
    sigma: sp.Symbol
    gamma: sp.Symbol


@dataclass(frozen=True)
class Symbols:
    """The SymPy symbols (all real) of one body set, and its bodies with symbolic geometry.

    ``bodies``: :func:`dvrk_model.model.psm_bodies` of the symbolic geometry (rows are
    SymPy expressions with exact π). ``qbar = (q1, …)`` [rad, rad, m], ``qbar_d = (qd1, …)``,
    ``qbar_dd = (qdd1, …)``: one per actuated joint. ``params``: every parameter, named
    ``names`` (:func:`dvrk_model.parameter_layout.parameter_names`; a symbol's name is the parameter's
    with ``.`` replaced by ``_``). Arranged as the Newton–Euler arguments: :attr:`pi` (n, 10),
    :attr:`g0` (3,), both numpy object arrays.
    """

    body_set: str
    bodies: tuple[Body, ...]
    names: tuple[str, ...]
    qbar: tuple[sp.Symbol, ...]
    qbar_d: tuple[sp.Symbol, ...]
    qbar_dd: tuple[sp.Symbol, ...]
    params: tuple[sp.Symbol, ...]

    def __getitem__(self, name: str) -> sp.Symbol:
        """The parameter symbol called ``name`` (one of :attr:`names`, e.g. ``"yaw_link.m"``, ``"b"``)."""
        try:
            return self.params[self.names.index(name)]
        except ValueError:
            raise KeyError(f"no parameter {name!r} in body set {self.body_set!r}") from None

    @property
    def n(self) -> int:
        """Number of bodies."""
        return len(self.bodies)

    @property
    def joints(self) -> str:
        return "".join(b.joint for b in self.bodies)

    @property
    def parents(self) -> tuple[int, ...]:
        return tuple(b.parent for b in self.bodies)

    @property
    def A(self) -> np.ndarray:
        """The n×N_ACTUATED coupling matrix of ``q = A q̄ + c``, exact integers (object array)."""
        return np.array([[int(c) for c in b.coupling] for b in self.bodies], dtype=object).reshape(self.n, N_ACTUATED)

    @property
    def geometry(self) -> tuple[sp.Symbol, ...]:
        """``(b, e, σ, γ)``."""
        return tuple(self[k] for k in GEOMETRY_NAMES)

    @property
    def linear(self) -> tuple[sp.Symbol, ...]:
        """The p linear parameters, :attr:`dvrk_model.PSM.parameter_names` order."""
        return self.params[len(GEOMETRY_NAMES):len(self.params) - len(G0_NAMES)]

    @property
    def pi(self) -> np.ndarray:
        """The bodies' standard parameters (n, 10) (docs/model.md §10), object array."""
        return np.array(self.linear[:N_BODY_PARAMETERS * self.n], dtype=object).reshape(self.n, N_BODY_PARAMETERS)

    def actuation(self, term: str) -> tuple[sp.Symbol, ...]:
        """The symbols ``joint.term`` of every actuated joint (term: coulomb, viscous, offset, armature)."""
        return tuple(self[f"{j}.{term}"] for j in ACTUATED)

    @property
    def g0(self) -> np.ndarray:
        return np.array([self[k] for k in G0_NAMES], dtype=object)

    @property
    def angles(self) -> tuple[sp.Symbol, ...]:
        """The symbols that occur inside cos/sin of the dynamics: those of the DH angles θ, α and those
        inside cos/sin of the lengths d, a (state angles first)."""
        inside: set[sp.Symbol] = set()
        tab = dh_table(self)
        for ex in tab[:, 1::2].ravel():
            inside |= ex.free_symbols
        for ex in tab[:, 0::2].ravel():
            for f in ex.atoms(sp.cos, sp.sin):
                inside |= f.free_symbols
        order = (*self.qbar, *self.geometry)
        return tuple(x for x in order if x in inside)


def make_symbols(bodies: str = "dvrk") -> Symbols:
    """The symbols of a body set (``"dvrk"`` or ``"notes"``), its bodies read from :func:`psm_bodies`.

    Equal (and hashable) for equal definitions, so results derived from them can be cached
    and are re-derived when the definition changes.
    """
    if bodies not in BODY_SETS:
        raise ValueError(f"bodies must be one of {', '.join(map(repr, BODY_SETS))}; got {bodies!r}")
    names = parameter_names(bodies)

    def real(seq: Iterable[str]) -> tuple[sp.Symbol, ...]:
        return tuple(sp.Symbol(n, real=True) for n in seq)
    params = real(symbol_name(n) for n in names)
    geometry = _SymbolicGeometry(*params[:len(GEOMETRY_NAMES)])
    k = range(1, N_ACTUATED + 1)
    return Symbols(bodies, psm_bodies(geometry, bodies), names, real(f"q{i}" for i in k),
                   real(f"qd{i}" for i in k), real(f"qdd{i}" for i in k), params)


def dh_table(s: Symbols) -> np.ndarray:
    """The DH table (n, 4) of ``(d, θ, a, α)`` at the symbolic q̄, read from the bodies.

    Row k is body k's constant row with its joint variable ``q_k = A_k q̄ + c_k`` (exact
    integer couplings, SymPy offsets) added to θ (revolute) or d (prismatic) — what
    :meth:`dvrk_model.PSM.dh_rows` computes numerically.
    """
    rows = []
    for b in s.bodies:
        qk = sp.Add(*[int(c) * x for c, x in zip(b.coupling, s.qbar)]) + exact(b.offset)
        d, th = (exact(b.d), exact(b.theta) + qk) if b.joint == "R" else (exact(b.d) + qk, exact(b.theta))
        rows.append([d, th, exact(b.a), exact(b.alpha)])
    return np.array(rows, dtype=object).reshape(s.n, 4)


def exact(value: Any) -> sp.Expr:
    """``value`` as a SymPy expression with every float replaced by the rational of its shortest
    decimal form (``0.0295`` → ``59/2000``: evaluated in float64 it is the same number again)."""
    ex = sp.sympify(value)
    floats = ex.atoms(sp.Float)
    return ex.xreplace({f: sp.Rational(repr(float(f))) for f in floats}) if floats else ex


# ---- exact derivatives on the expression graph -----------------------------------------------

def dag_diff(expr: sp.Expr, x: sp.Symbol, memo: dict[sp.Basic, sp.Expr] | None = None) -> sp.Expr:
    """Exact ``∂expr/∂x``, memoised over shared subexpressions (pass one ``memo`` per ``x``).

    Handles what the Newton–Euler trees contain: symbols, numbers, ``+``, ``×``,
    integer powers, ``cos``, ``sin``; anything else raises ``TypeError``. The
    result is not expanded, so its size stays proportional to the input's graph.

    >>> x, y = sp.symbols("x y")
    >>> d = dag_diff(x**3 * sp.sin(x * y), x)
    >>> sp.expand(d - (3 * x**2 * sp.sin(x * y) + x**3 * y * sp.cos(x * y)))
    0
    """
    memo = {} if memo is None else memo
    return _diff(sp.sympify(expr), x, memo)


def _diff(expr: sp.Basic, x: sp.Symbol, memo: dict[sp.Basic, sp.Expr]) -> sp.Expr:
    hit = memo.get(expr)
    if hit is not None:
        return hit
    zero = sp.S.Zero
    if expr.is_Symbol:
        r = sp.S.One if expr == x else zero
    elif expr.is_Number or expr is sp.pi:
        r = zero
    elif expr.is_Add:
        r = sp.Add(*[_diff(a, x, memo) for a in expr.args])
    elif expr.is_Mul:
        args, terms = expr.args, []
        for i, a in enumerate(args):
            da = _diff(a, x, memo)
            if da != 0:
                terms.append(sp.Mul(*args[:i], da, *args[i + 1:]))
        r = sp.Add(*terms)
    elif expr.is_Pow and expr.exp.is_Integer:
        db = _diff(expr.base, x, memo)
        r = zero if db == 0 else expr.exp * expr.base ** (expr.exp - 1) * db
    elif isinstance(expr, (sp.cos, sp.sin)):
        u = expr.args[0]
        du = _diff(u, x, memo)
        r = zero if du == 0 else (-sp.sin(u) if isinstance(expr, sp.cos) else sp.cos(u)) * du
    else:
        raise TypeError(f"dag_diff: cannot differentiate {type(expr).__name__} ({expr})")
    memo[expr] = r
    return r


# ---- derivation -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Equations:
    """The reduced rigid-body equations ``B̄(q̄) q̄̈ + C̄(q̄, q̄̇) q̄̇ + ḡ(q̄) = τ̄ = Ȳ π`` as SymPy trees.

    ``tau (m,)`` τ̄(q̄, q̄̇, q̄̈) [N·m, N·m, N] (m = N_ACTUATED); ``mass_matrix (m, m)``
    B̄ = ∂τ̄/∂q̄̈ (entry [i, j] = ∂τ̄_i/∂q̄̈_j, not symmetrised by hand); ``gravity (m,)`` ḡ;
    ``velocity_term (m,)`` h̄ = C̄ q̄̇; ``bias (m,)`` τ̄(q̄, q̄̇, 0) = h̄ + ḡ;
    ``coriolis (m, m)`` C̄ from the Christoffel symbols of B̄; ``regressor (m, 10 n)``
    Ȳ = ∂τ̄/∂π of the bodies' standard parameters (no π in it). Gravity enters as
    ``g0`` (frame 0, p̈_0 = −g0). ``timings`` [s] of each derivation step.
    """

    symbols: Symbols
    tau: sp.Matrix
    mass_matrix: sp.Matrix
    gravity: sp.Matrix
    velocity_term: sp.Matrix
    bias: sp.Matrix
    coriolis: sp.Matrix
    regressor: sp.Matrix
    timings: dict[str, float] = field(default_factory=dict, compare=False)

    def subs(self, values: dict[sp.Symbol, Any]) -> Equations:
        """The same equations with ``values`` substituted (e.g. :func:`parameter_values`)."""
        memo: dict[sp.Basic, sp.Basic] = {}
        vals = {k: sp.sympify(v) for k, v in values.items()}

        def sub(M: sp.Matrix) -> sp.Matrix:
            return M.applyfunc(lambda x: _subs(x, vals, memo))
        return Equations(self.symbols, sub(self.tau), sub(self.mass_matrix), sub(self.gravity),
                         sub(self.velocity_term), sub(self.bias), sub(self.coriolis), sub(self.regressor),
                         dict(self.timings))


def _subs(expr: sp.Basic, vals: dict[sp.Basic, sp.Basic], memo: dict[sp.Basic, sp.Basic]) -> sp.Basic:
    """Memoised substitution of symbols on the expression graph (``xreplace`` without the blow-up)."""
    hit = memo.get(expr)
    if hit is not None:
        return hit
    if expr.is_Atom:
        r = vals.get(expr, expr)
    else:
        r = expr.func(*[_subs(a, vals, memo) for a in expr.args])
    memo[expr] = r
    return r


def _reduced_rnea(s: Symbols, table: np.ndarray, qd: Sequence[Any], qdd: Sequence[Any], g0: Any) -> sp.Matrix:
    """``Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)`` with the package's Newton–Euler on object arrays."""
    A = s.A
    tau = rnea(table, s.joints, A.dot(np.array(qd, dtype=object)), A.dot(np.array(qdd, dtype=object)),
               s.pi, g0, s.parents)
    return sp.Matrix(A.T.dot(tau))


def derive(bodies: str = "dvrk") -> Equations:
    """Derive the reduced equations of a body set with symbolic parameters (cached per definition).

    Steps, each timed in ``Equations.timings``: Newton–Euler for τ̄, ḡ, h̄ and
    τ̄(q̄, q̄̇, 0); the regressor; ``B̄ = ∂τ̄/∂q̄̈`` by :func:`dag_diff`; the Christoffel
    matrix C̄ from exact ``∂B̄/∂q̄_k``. The cache is keyed by the bodies: a changed
    definition (:mod:`dvrk_model.model`) is derived afresh.
    """
    return _derive(make_symbols(bodies))


@functools.lru_cache(maxsize=4)
def _derive(s: Symbols) -> Equations:
    m = N_ACTUATED
    zero, no_g = (0,) * m, np.zeros(3, dtype=object)
    times: dict[str, float] = {}
    t = time.perf_counter()
    table = dh_table(s)
    tau = _reduced_rnea(s, table, s.qbar_d, s.qbar_dd, s.g0)
    grav = _reduced_rnea(s, table, zero, zero, s.g0)
    vel = _reduced_rnea(s, table, s.qbar_d, zero, no_g)
    bias = _reduced_rnea(s, table, s.qbar_d, zero, s.g0)
    times["newton_euler"] = time.perf_counter() - t

    t = time.perf_counter()
    A = s.A
    Y = regressor(table, s.joints, A.dot(np.array(s.qbar_d, dtype=object)),
                  A.dot(np.array(s.qbar_dd, dtype=object)), s.g0, s.parents)
    Yb = sp.Matrix(A.T.dot(Y))
    times["regressor"] = time.perf_counter() - t

    t = time.perf_counter()
    memos: list[dict[sp.Basic, sp.Expr]] = [{} for _ in range(m)]
    B = sp.Matrix(m, m, lambda i, j: _diff(tau[i], s.qbar_dd[j], memos[j]))
    times["mass_matrix"] = time.perf_counter() - t

    t = time.perf_counter()
    qm: list[dict[sp.Basic, sp.Expr]] = [{} for _ in range(m)]
    dB = [B.applyfunc(lambda x, k=k: _diff(x, s.qbar[k], qm[k])) for k in range(m)]   # dB[k] = ∂B̄/∂q̄_k
    half = sp.Rational(1, 2)
    C = sp.Matrix(m, m, lambda i, j: sp.Add(*[
        half * (dB[k][i, j] + dB[j][i, k] - dB[i][j, k]) * s.qbar_d[k] for k in range(m)]))
    times["coriolis"] = time.perf_counter() - t
    return Equations(s, tau, B, grav, vel, bias, C, Yb, times)


def parameter_values(psm: Any) -> dict[sp.Symbol, float]:
    """``{symbol: value}`` of every parameter of a :class:`dvrk_model.PSM` (SI units), for its body set."""
    from .psm import PSM
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    if psm.body_set not in BODY_SETS:
        raise ValueError(f"parameter_values: the arm's bodies must be one of {BODY_SETS}; got a custom tree")
    s = make_symbols(psm.body_set)
    g = psm.geometry
    values = [g.b, g.e, g.sigma, g.gamma, *psm.parameters.tolist(), *psm.g0.tolist()]
    return dict(zip(s.params, (float(v) for v in values)))


# ---- canonical trigonometric polynomials ----------------------------------------------------

class _TrigRing:
    """Polynomials over ℚ in ``C_a, S_a`` (a ∈ q1, q2, σ, γ) and every other symbol, mod ``S_a² + C_a² − 1``."""

    def __init__(self, s: Symbols) -> None:
        self.angles = s.angles
        self.cs = {a: (sp.Symbol(f"C_{a}"), sp.Symbol(f"S_{a}")) for a in self.angles}
        others = [x for x in (*s.qbar, *s.qbar_d, *s.qbar_dd, *s.params) if x not in self.angles]
        gens = [g for a in self.angles for g in self.cs[a]] + others
        self.gens = gens
        self.R, *G = ring(gens, QQ)
        self.g = dict(zip(gens, G))
        self.sym = {a: (self.g[self.cs[a][0]], self.g[self.cs[a][1]]) for a in self.angles}
        self._idx = [(gens.index(self.cs[a][0]), gens.index(self.cs[a][1])) for a in self.angles]
        self.back = {self.cs[a][0]: sp.cos(a) for a in self.angles} | {self.cs[a][1]: sp.sin(a) for a in self.angles}

    def _trig(self, arg: sp.Expr) -> tuple[PolyElement, PolyElement]:
        """(cos arg, sin arg) for arg = Σ n_a a + k π/2 (integers n_a, k)."""
        arg = sp.expand(arg)
        R = self.R
        c, s = R.one, R.zero
        rest = arg
        for a in self.angles:
            n = arg.coeff(a)
            if not n.is_Integer:
                raise TypeError(f"canonical: angle {arg} is not an integer combination of {self.angles}")
            rest -= n * a
            ca, sa = self.sym[a]
            if n < 0:
                sa, n = -sa, -n
            for _ in range(int(n)):
                c, s = c * ca - s * sa, s * ca + c * sa
        rest = sp.expand(rest)
        k = rest / (sp.pi / 2)
        if not k.is_Integer:
            raise TypeError(f"canonical: constant angle {rest} is not a multiple of π/2")
        cr, sr = [(1, 0), (0, 1), (-1, 0), (0, -1)][int(k) % 4]
        return c * cr - s * sr, s * cr + c * sr

    def to_ring(self, expr: sp.Basic, memo: dict[sp.Basic, PolyElement]) -> PolyElement:
        hit = memo.get(expr)
        if hit is not None:
            return hit
        R = self.R
        if expr.is_Symbol:
            if expr in self.angles:
                raise TypeError(f"canonical: angle {expr} occurs outside cos/sin")
            r = self.g[expr]
        elif expr.is_Rational:
            r = R(QQ(int(expr.p), int(expr.q)))
        elif expr.is_Add:
            r = R.zero
            for a in expr.args:
                r += self.to_ring(a, memo)
        elif expr.is_Mul:
            r = R.one
            for a in expr.args:
                r *= self.to_ring(a, memo)
        elif expr.is_Pow and expr.exp.is_Integer and expr.exp >= 0:
            r = self.to_ring(expr.base, memo) ** int(expr.exp)
        elif isinstance(expr, sp.cos):
            r = self._trig(expr.args[0])[0]
        elif isinstance(expr, sp.sin):
            r = self._trig(expr.args[0])[1]
        else:
            raise TypeError(f"canonical: unsupported {type(expr).__name__} ({expr})")
        memo[expr] = r
        return r

    def reduce(self, p: PolyElement) -> PolyElement:
        """Replace ``S_a^k`` (k ≥ 2) by ``S_a^(k mod 2) (1 − C_a²)^(k // 2)``."""
        out: dict[tuple[int, ...], Any] = {}
        for mon, coef in p.terms():
            parts = [(mon, coef)]
            for ic, is_ in self._idx:
                new = []
                for mm, cc in parts:
                    k = mm[is_]
                    if k < 2:
                        new.append((mm, cc))
                        continue
                    h, base = k // 2, list(mm)
                    base[is_] = k % 2
                    for j in range(h + 1):
                        m2 = list(base)
                        m2[ic] += 2 * j
                        new.append((tuple(m2), cc * QQ(int(sp.binomial(h, j)) * (-1) ** j)))
                parts = new
            for mm, cc in parts:
                out[mm] = out.get(mm, QQ(0)) + cc
        return self.R.from_dict({k: v for k, v in out.items() if v != 0})

    def canonical(self, exprs: Sequence[sp.Basic]) -> list[PolyElement]:
        memo: dict[sp.Basic, PolyElement] = {}
        return [self.reduce(self.to_ring(sp.sympify(x), memo)) for x in exprs]

    def to_expr(self, p: PolyElement) -> sp.Expr:
        return p.as_expr().xreplace(self.back)


@functools.lru_cache(maxsize=4)
def _ring_of(s: Symbols) -> _TrigRing:
    return _TrigRing(s)


def _trig_ring(bodies: str = "dvrk") -> _TrigRing:
    return _ring_of(make_symbols(bodies))


def canonical(expr: sp.Basic, bodies: str = "dvrk") -> sp.Expr:
    """The unique expanded form of a trigonometric polynomial of the arm's symbols.

    ``cos``/``sin`` of integer combinations of the angles (:attr:`Symbols.angles`: the
    revolute actuated coordinates, ``σ``, ``γ``; plus multiples of π/2) are expanded by
    the addition formulas, ``sin² a`` is replaced by ``1 − cos² a``; two expressions are
    equal iff their canonical forms are. Symbols other than those of
    :func:`make_symbols` (``bodies``; the notes' symbols are among the dvrk tree's) are
    not supported.

    >>> s = make_symbols(); q2 = s.qbar[1]
    >>> canonical(sp.sin(q2)**2 + sp.cos(q2 + sp.pi))
    -cos(q2)**2 - cos(q2) + 1
    """
    tr = _trig_ring(bodies)
    return tr.to_expr(tr.canonical([expr])[0])


def is_zero(expr: sp.Basic, bodies: str = "dvrk") -> bool:
    """True iff ``expr`` is identically zero (exact, via the canonical form)."""
    return _trig_ring(bodies).canonical([expr])[0] == 0


# ---- readable closed forms -------------------------------------------------------------------

class _Timeout(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: float | None) -> Iterator[bool]:
    """Raise :class:`_Timeout` after ``seconds`` (SIGALRM). Yields False where no limit can be set
    (no SIGALRM, or not the main thread); the caller then skips the unbounded step."""
    usable = (seconds is not None and seconds > 0 and hasattr(signal, "setitimer")
              and threading.current_thread() is threading.main_thread())
    if not usable:
        yield False
        return

    active = [True]

    def _raise(signum: int, frame: Any) -> None:
        if not active[0]:
            return
        if _in_finalizer(frame):      # raised there it would be "ignored" (unraisable): retry in 5 ms
            signal.setitimer(signal.ITIMER_REAL, 0.005)
            return
        raise _Timeout
    old = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield True
    finally:
        active[0] = False
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _in_finalizer(frame: Any) -> bool:
    """Whether ``frame`` runs inside a ``__del__`` or a weakref callback (run by the garbage collector),
    where an exception is printed as "Exception ignored" instead of propagating."""
    depth = 0
    while frame is not None and depth < 200:
        code = frame.f_code
        if code.co_name == "__del__" or code.co_filename.endswith(("weakref.py", "_weakrefset.py")):
            return True
        frame = frame.f_back
        depth += 1
    return False


def _bounded(fn: Callable[[sp.Expr], sp.Expr], expr: sp.Expr, seconds: float | None) -> tuple[sp.Expr, bool]:
    """``(fn(expr), True)`` if it finishes within ``seconds`` (None: no limit), else ``(expr, False)``."""
    if seconds is None:
        return fn(expr), True
    try:
        with _time_limit(seconds) as limited:
            if not limited:
                return expr, False
            return fn(expr), True
    except _Timeout:
        return expr, False


_QUANTITIES = {
    "mass_matrix": ("B̄", "\\bar{B}"), "gravity": ("ḡ", "\\bar{g}"),
    "velocity_term": ("h̄", "\\bar{h}"), "coriolis": ("C̄", "\\bar{C}"),
}


@dataclass(frozen=True)
class ClosedForms:
    """Readable closed forms of the reduced arm, entry by entry.

    ``terms`` maps a label such as ``"mass_matrix[0, 1]"`` to the entry's terms
    (coefficient × state basis function, in display order; numbers in full
    float64 precision when parameters were substituted); :attr:`entries` gives
    their sums. ``simplified`` says, per entry, whether every budgeted
    simplification finished (else the canonical form was kept for the rest);
    ``timings`` [s]. Symbols: ``q1, q2, q3`` are q̄ (home coordinates),
    ``qd*`` q̄̇, ``qdd*`` q̄̈; parameters as in :attr:`Symbols.names` (``.`` → ``_``).
    ``bodies``: the body set the forms are of.
    """

    terms: dict[str, tuple[sp.Expr, ...]]
    simplified: dict[str, bool]
    timings: dict[str, float]
    digits: int = 6
    bodies: str = "dvrk"

    @property
    def entries(self) -> dict[str, sp.Expr]:
        """``{label: expression}``."""
        return {k: sp.Add(*v) for k, v in self.terms.items()}

    def _display(self, expr: sp.Expr) -> sp.Expr:
        floats = {f: sp.Float(f, self.digits) for f in expr.atoms(sp.Float)}
        return expr.xreplace(floats) if floats else expr

    def pretty(self) -> str:
        """Unicode rendering, one term per line (floats shown with ``digits`` significant digits)."""
        from sympy.printing.pretty.pretty import PrettyPrinter
        pp = PrettyPrinter({"use_unicode": True, "wrap_line": False})
        out = ["(q1, q2, q3 = q̄ in home coordinates; qd = q̄̇, qdd = q̄̈; SI units)\n"]
        for label, terms in self.terms.items():
            name, idx = _label(label)
            lines = [f"{name}{idx} ="]
            if not terms:
                lines.append("    0")
            for k, t in enumerate(terms):
                t = self._display(t)
                neg = t.could_extract_minus_sign()
                sign = "-" if neg else ("+" if k else " ")
                form = pp._print(-t if neg else t)
                rows = form.render(wrap_line=False).split("\n")
                lines += [("  " + sign + " " if r == form.baseline else "    ") + row for r, row in enumerate(rows)]
            out.append("\n".join(lines) + "\n")
        return "\n".join(out)

    def latex(self, per_line: int = 3) -> str:
        """LaTeX ``align*``, ``per_line`` terms per line (floats shown with ``digits`` digits)."""
        names = _latex_names(make_symbols(self.bodies))
        blocks = []
        for label, terms in self.terms.items():
            quantity, idx = label.split("[")
            sub = ",".join(str(int(k) + 1) for k in idx.rstrip("]").split(","))
            parts = []
            for k, t in enumerate(terms):
                t = self._display(t)
                neg = t.could_extract_minus_sign()
                body = sp.latex(-t if neg else t, symbol_names=names)
                parts.append(("- " if neg else ("+ " if k else "")) + body)
            rows = [" ".join(parts[i:i + per_line]) for i in range(0, len(parts), per_line)] or ["0"]
            blocks.append(f"{_QUANTITIES[quantity][1]}_{{{sub}}} &= " + " \\\\\n  &\\quad ".join(rows))
        return "\\begin{align*}\n" + " \\\\\n".join(blocks) + "\n\\end{align*}\n"


def _label(label: str) -> tuple[str, str]:
    quantity, idx = label.split("[")
    return _QUANTITIES[quantity][0], "[" + ", ".join(str(int(k) + 1) for k in idx.rstrip("]").split(",")) + "]"


def _latex_names(s: Symbols) -> dict[sp.Symbol, str]:
    names = {}
    for k in range(N_ACTUATED):
        names[s.qbar[k]] = f"\\bar{{q}}_{{{k + 1}}}"
        names[s.qbar_d[k]] = f"\\dot{{\\bar{{q}}}}_{{{k + 1}}}"
        names[s.qbar_dd[k]] = f"\\ddot{{\\bar{{q}}}}_{{{k + 1}}}"
    for p, n in zip(s.params, s.names):
        if n in ("sigma", "gamma"):
            names[p] = "\\" + n
        elif n in G0_NAMES:
            names[p] = f"g_{{0{n[2]}}}"
        elif "." in n:                               # body.m, body.mx, ..., joint.coulomb: m^{body}
            owner, term = n.split(".")
            base = {"m": "m", "mx": "h_x", "my": "h_y", "mz": "h_z"}.get(term, None)
            if base is None:
                base = f"I_{{{term[1:]}}}" if term.startswith("I") else f"f_{{\\mathrm{{{term}}}}}"
            names[p] = f"{base}^{{\\mathrm{{{owner.replace('_', chr(92) + '_')}}}}}"
    return names


@functools.cache
def _fourier(angle: sp.Symbol, i: int, j: int) -> tuple[tuple[sp.Expr, sp.Rational], ...]:
    """``cos^i a · sin^j a`` as ``Σ r_k · basis_k`` with bases ``cos(n a)``, ``sin(n a)``, 1."""
    from sympy.simplify.fu import TR8
    expr = sp.expand(TR8(sp.cos(angle) ** i * sp.sin(angle) ** j))
    out = []
    for term in sp.Add.make_args(expr):
        coef, basis = term.as_coeff_Mul()
        out.append((basis, sp.Rational(coef)))
    return tuple(out)


def closed_forms(psm: Any = None, *, bodies: str | None = None,
                 quantities: Sequence[str] = ("mass_matrix", "gravity", "velocity_term"),
                 budget: float | None = 2.0, fourier: bool = True, digits: int = 6,
                 progress: bool = False) -> ClosedForms:
    """Readable closed forms of B̄, ḡ, h̄ = C̄ q̄̇ (and C̄ on request), in bounded time.

    The canonical polynomial of each entry is grouped by monomials of the state
    (``cos``/``sin`` of q̄1, q̄2, powers of q̄3, q̄̇, q̄̈); with ``fourier`` the
    trigonometric part is written with multiple angles (``cos 2q̄2`` rather
    than ``cos² q̄2``). Each group's coefficient is a polynomial in the
    parameters (with cos/sin of σ, γ):

    - ``psm`` given: the coefficients are evaluated with its parameters
      (numbers, no further simplification needed);
    - ``psm=None``: symbolic coefficients, each passed through ``factor`` then
      ``trigsimp`` within ``budget`` seconds per step and coefficient (SIGALRM; on
      timeout, with ``budget=0``, or off the main thread where no alarm can be
      set, the last finished form is kept; ``budget=None``: no limit).

    ``bodies``: the body set (default: the arm's, or ``"dvrk"`` with ``psm=None``).
    B̄ entries are given for i ≤ j (it is symmetric), C̄ in full. ``progress``
    shows a tqdm bar on stderr. Returns a :class:`ClosedForms`.
    """
    unknown = set(quantities) - set(_QUANTITIES)
    if unknown:
        raise ValueError(f"quantities must be among {sorted(_QUANTITIES)}; got {sorted(unknown)}")
    if bodies is None:
        bodies = "dvrk" if psm is None else psm.body_set
    if psm is not None and psm.body_set != bodies:
        raise ValueError(f"bodies must be the arm's body set {psm.body_set!r}; got {bodies!r}")
    t0 = time.perf_counter()
    eq = derive(bodies)
    t_derive = time.perf_counter() - t0
    s = eq.symbols
    tr = _ring_of(s)
    labels, exprs = [], []
    for qn in quantities:
        M = getattr(eq, qn)
        for i in range(M.rows):
            for j in range(M.cols):
                if qn == "mass_matrix" and j < i:
                    continue
                labels.append(f"{qn}[{i}, {j}]" if M.cols > 1 else f"{qn}[{i}]")
                exprs.append(M[i, j])
    t = time.perf_counter()
    polys = tr.canonical(exprs)
    t_canon = time.perf_counter() - t

    values = None if psm is None else _gen_values(tr, psm)
    trig_state = tuple(a for a in s.angles if a in s.qbar)
    state_gens = set()
    for a in trig_state:
        state_gens |= {tr.gens.index(tr.cs[a][0]), tr.gens.index(tr.cs[a][1])}
    poly_vars = (*(x for x in s.qbar if x not in trig_state), *s.qbar_d, *s.qbar_dd)
    for x in poly_vars:
        state_gens.add(tr.gens.index(x))
    t = time.perf_counter()
    entries, done = {}, {}
    from tqdm import tqdm
    for label, p in tqdm(list(zip(labels, polys)), desc="closed forms", unit="entry", disable=not progress,
                         file=sys.stderr, leave=False):
        groups: dict[tuple[int, ...], PolyElement] = {}
        for mon, coef in p.terms():
            smon = tuple(e if k in state_gens else 0 for k, e in enumerate(mon))
            pmon = tuple(0 if k in state_gens else e for k, e in enumerate(mon))
            groups[smon] = groups.get(smon, tr.R.zero) + tr.R({pmon: coef})
        acc: dict[sp.Expr, Any] = {}
        for smon, coef in groups.items():
            for basis, r in _state_basis(tr, smon, trig_state, fourier):
                acc[basis] = acc.get(basis, tr.R.zero) + coef * tr.R(QQ(int(r.p), int(r.q)))
        terms, finished = [], True
        for basis in sorted(acc, key=lambda x: (sp.total_degree(x, *poly_vars), sp.default_sort_key(x))):
            coef = acc[basis]
            if coef == 0:
                continue
            if values is not None:
                num = sum(float(c) * float(np.prod([values[k] ** e for k, e in enumerate(mon) if e]))
                          for mon, c in coef.terms())
                if num != 0.0:
                    terms.append(sp.Float(num) * basis)
                continue
            cexpr = tr.to_expr(coef)
            for step in (sp.factor, sp.trigsimp):
                cexpr, ok = _bounded(step, cexpr, budget)
                finished &= ok
                if not ok:
                    break
            terms.append(cexpr * basis)
        entries[label] = tuple(terms)
        done[label] = finished if values is None else True
    t_simp = time.perf_counter() - t
    timings = {"derive (cached after the first call)": t_derive, "canonical forms": t_canon,
               ("evaluate coefficients" if values is not None else "simplify coefficients"): t_simp}
    return ClosedForms(entries, done, timings, digits, bodies)


def _gen_values(tr: _TrigRing, psm: Any) -> dict[int, float]:
    """Float value of every parameter generator of the ring (``C_σ = cos σ`` etc.) for ``psm``."""
    vals = parameter_values(psm)
    out = {}
    for k, g in enumerate(tr.gens):
        if g in tr.back:
            f = tr.back[g]
            if f.args[0] in vals:
                out[k] = float((np.cos if isinstance(f, sp.cos) else np.sin)(vals[f.args[0]]))
        elif g in vals:
            out[k] = vals[g]
    return out


def _state_basis(tr: _TrigRing, smon: tuple[int, ...], trig_state: tuple[sp.Symbol, ...],
                 fourier: bool) -> list[tuple[sp.Expr, sp.Rational]]:
    """A state monomial as ``[(basis, rational), ...]`` (multiple angles if ``fourier``)."""
    poly_part = sp.Integer(1)
    trig_parts = []
    for k, e in enumerate(smon):
        g = tr.gens[k]
        if e == 0 or g in tr.back:
            continue
        poly_part *= g ** e
    for a in trig_state:
        i, j = smon[tr.gens.index(tr.cs[a][0])], smon[tr.gens.index(tr.cs[a][1])]
        if fourier:
            trig_parts.append(_fourier(a, i, j))
        else:
            trig_parts.append(((sp.cos(a) ** i * sp.sin(a) ** j, sp.Integer(1)),))
    out = [(poly_part, sp.Integer(1))]
    for part in trig_parts:
        out = [(b1 * b2, r1 * r2) for b1, r1 in out for b2, r2 in part]
    return out


# ---- command line ---------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.symbolic``: print the closed forms and how long they took."""
    ap = OneLineParser(prog="python -m dvrk_model.symbolic", description=(
        "Derive the reduced PSM's equations of motion from the package's Newton–Euler and print "
        "readable closed forms (default parameters substituted unless --symbolic)."))
    ap.add_argument("--bodies", choices=BODY_SETS, default="dvrk",
                    help="the real mechanism's tree (dvrk, default) or the notes' chain (notes)")
    ap.add_argument("--symbolic", action="store_true", help="keep the parameters symbolic")
    ap.add_argument("--quantities", default="mass_matrix,gravity,velocity_term",
                    help="comma-separated subset of mass_matrix,gravity,velocity_term,coriolis")
    ap.add_argument("--latex", action="store_true", help="LaTeX instead of Unicode pretty printing")
    ap.add_argument("--budget", type=positive_float, default=2.0,
                    help="seconds per coefficient for factor/trigsimp with --symbolic (default 2)")
    ap.add_argument("--power", action="store_true", help="powers of cos/sin instead of multiple angles")
    ap.add_argument("--digits", type=int, default=6, help="significant digits shown for numbers (default 6)")
    ap.add_argument("-o", "--output", help="write the forms to this file instead of stdout")
    ap.add_argument("--quiet", action="store_true", help="do not print the timings")
    args = ap.parse_args(argv)
    quantities = [q.strip() for q in args.quantities.split(",") if q.strip()]
    if not set(quantities) <= set(_QUANTITIES) or not quantities:
        print(f"error: --quantities must be among {','.join(_QUANTITIES)}; got {args.quantities!r}", file=sys.stderr)
        return 2
    if args.digits < 1 or args.budget < 0:
        print("error: --digits must be >= 1 and --budget >= 0", file=sys.stderr)
        return 2
    if args.output:
        from ._io import check_output_path
        try:
            check_output_path(args.output)
        except ValueError as exc:
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            return 2
    from .psm import PSM
    t = time.perf_counter()
    forms = closed_forms(None if args.symbolic else PSM(bodies=args.bodies, backend="newton-euler"),
                         bodies=args.bodies, quantities=quantities, budget=args.budget,
                         fourier=not args.power, digits=args.digits,
                         progress=not args.quiet and sys.stderr.isatty())
    total = time.perf_counter() - t
    text = forms.latex() if args.latex else forms.pretty()
    if args.output:
        try:
            atomic_write_text(args.output, text)
        except (OSError, ValueError) as exc:
            print(f"error: cannot write {args.output!r}: {exc}", file=sys.stderr)
            return 2
    else:
        print(text)
    if not args.quiet:
        eq = derive(args.bodies)
        for k, v in {**{f"derive: {k}": v for k, v in eq.timings.items()}, **forms.timings,
                     "total": total}.items():
            print(f"{k:>40s}: {v:8.3f} s", file=sys.stderr)
        unfinished = [k for k, ok in forms.simplified.items() if not ok]
        if unfinished:
            print(f"budget of {args.budget:g} s per coefficient exceeded (canonical form kept) in: "
                  + ", ".join(unfinished), file=sys.stderr)
    return 0


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
