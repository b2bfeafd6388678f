"""The symbols of the PSM's tree and its equations of motion, derived from the package's own Newton–Euler
(docs/model.md §8–§10): :func:`make_symbols`, :func:`derive`, exact derivatives on the expression graph
(:func:`dag_diff`). See :mod:`dvrk_model.symbolic`."""

from __future__ import annotations

import functools
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from ..model import ACTUATED, BODY_SETS, N_ACTUATED, Body, psm_bodies
from ..newton_euler import N_BODY_PARAMETERS, regressor, rnea
from ..parameter_layout import G0_NAMES, GEOMETRY_NAMES, parameter_names, symbol_name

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
    from ..psm import PSM
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    if psm.body_set not in BODY_SETS:
        raise ValueError(f"parameter_values: the arm's bodies must be one of {BODY_SETS}; got a custom tree")
    s = make_symbols(psm.body_set)
    g = psm.geometry
    values = [g.b, g.e, g.sigma, g.gamma, *psm.parameters.tolist(), *psm.g0.tolist()]
    return dict(zip(s.params, (float(v) for v in values)))


