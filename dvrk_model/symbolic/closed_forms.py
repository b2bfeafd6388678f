"""Readable closed forms of the PSM's equations of motion (:func:`closed_forms`), built on the canonical
trigonometric polynomials, simplified per coefficient under a time budget. See :mod:`dvrk_model.symbolic`."""

from __future__ import annotations

import contextlib
import functools
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp
from sympy.polys.domains import QQ
from sympy.polys.rings import PolyElement

from ..model import N_ACTUATED
from ..parameter_layout import G0_NAMES
from .derivation import Symbols, derive, make_symbols, parameter_values
from .trig import _ring_of, _TrigRing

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


