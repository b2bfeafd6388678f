"""Symbolic equations of motion of the PSM's tree of bodies, derived from the package's own Newton–Euler.

Source: docs/model.md §8 (Newton–Euler, and the reduction by virtual work), §9 (the partition,
the symbolic derivation and the generated code), §7 (the tree) and §10 (the linear parameters). The arm is
read from its one definition, :func:`dvrk_model.model.psm_bodies`, called with SymPy
symbols for the geometry: nothing here writes down a DH row, a coupling or the arm's
size. SymPy is imported here and in no core module.

The package: :mod:`.derivation` (the symbols, :func:`derive`, :func:`dag_diff`), :mod:`.trig` (the
canonical polynomials, :func:`is_zero`), :mod:`.closed_forms` (:func:`closed_forms`) and :mod:`.cli`
(``python -m dvrk_model.symbolic``); every public name is here.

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

from .cli import main
from .closed_forms import ClosedForms, closed_forms
from .derivation import Equations, Symbols, dag_diff, derive, dh_table, exact, make_symbols, parameter_values
from .trig import canonical, is_zero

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
