"""Canonical trigonometric polynomials of the PSM's equations (:func:`canonical`, :func:`is_zero`): an identity
is proved by a zero polynomial. See :mod:`dvrk_model.symbolic`."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import PolyElement, ring

from .derivation import Symbols, make_symbols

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


