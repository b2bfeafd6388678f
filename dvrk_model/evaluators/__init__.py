"""The evaluators of an arm's reduced RIGID-BODY dynamics, behind one interface, in one registry.

Layer: above the algorithms (:mod:`dvrk_model.newton_euler`, :mod:`dvrk_model.dynamics`), below
:class:`dvrk_model.PSM`, which adds the actuation (friction, rotor inertia, offsets;
:mod:`dvrk_model.actuation`) once, on top of what an evaluator returns. Every evaluator takes
*validated* q̄-space arrays (..., m) whose batch shapes broadcast (``PSM`` validates) and
implements :class:`Evaluator`. The registry :data:`REGISTRY` maps each backend name to the
module (a dotted path string, imported when selected) that provides it:

- ``"newton-euler"``: the hand-written recursion on the arm's tree, projected with A
  (:mod:`dvrk_model.evaluators.newton_euler`): the reference, every other path is tested
  against it; works for any arm.
- ``"generated"`` / ``"compiled"``: the closed forms generated from that recursion for the
  Classic tree (:mod:`dvrk_model.evaluators.generated`, wrapping the generated module
  :mod:`dvrk_model.generated.psm_dynamics` and its compiled extension); other arms cannot use it.
- ``"pinocchio"``: Pinocchio's RNEA/CRBA on the arm's tree built from its description
  (:mod:`dvrk_model.evaluators.pinocchio`; needs ``pin``).

``"auto"`` (the default) takes the generated code when it is installed and covers the arm's
tree, else ``"newton-euler"`` (a missing module is said once, by a warning).

>>> from dvrk_model import PSM
>>> PSM(backend="newton-euler").backend
'newton-euler'
>>> PSM(backend="fast")
Traceback (most recent call last):
...
ValueError: backend must be one of 'auto', 'compiled', 'generated', 'newton-euler', 'pinocchio'; got 'fast'
"""

from __future__ import annotations

import importlib
from typing import Any, Protocol

import numpy as np

from .generated import generated_available

__all__ = ["BACKENDS", "REGISTRY", "Evaluator", "select", "generated_available"]

#: backend name → the module (dotted path) whose ``evaluator(arm, backend)`` builds it
REGISTRY: dict[str, str] = {
    "newton-euler": "dvrk_model.evaluators.newton_euler",
    "generated": "dvrk_model.evaluators.generated",
    "compiled": "dvrk_model.evaluators.generated",
    "pinocchio": "dvrk_model.evaluators.pinocchio",
}
BACKENDS = ("auto",) + tuple(sorted(REGISTRY))


class Evaluator(Protocol):
    """The rigid-body terms of an arm's reduced dynamics (what :class:`dvrk_model.PSM` calls).

    Inputs are validated q̄-space arrays (..., m); outputs: (..., m) forces (N·m or N),
    (..., m, m) matrices, ``regressor`` (..., m, 10 n): the bodies' columns (an evaluator that computes the
    actuation columns in the same pass, the generated code, may return all p columns). ``forward_dynamics``
    solves ``(B̄ + diag(armature)) q̄̈ = τ − bias(q̄̇) − C̄ q̄̇ − ḡ`` with the armature diagonal and the
    non-rigid bias (friction) of ``actuation`` (a :class:`dvrk_model.actuation.Actuation`);
    ``actuator_forces`` is ``rnea + actuation.forces`` (the generated code fuses the two in one pass
    when ``actuation`` is the one it packed).
    ``single``: an object with single-state kernels (``single.rnea(qbar, qbar_d, qbar_dd)`` … returning
    None when it cannot vouch for the result), or None.
    """

    name: str
    single: Any

    def rnea(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray: ...
    def gravity(self, qbar: np.ndarray) -> np.ndarray: ...
    def velocity_term(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray: ...
    def mass_matrix(self, qbar: np.ndarray) -> np.ndarray: ...
    def coriolis(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray: ...
    def regressor(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray: ...
    def actuator_forces(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray, actuation: Any) -> np.ndarray: ...
    def forward_dynamics(self, qbar: np.ndarray, qbar_d: np.ndarray, tau: np.ndarray, actuation: Any) -> np.ndarray: ...


def select(arm: Any, backend: str) -> Evaluator:
    """The evaluator for ``arm`` (a :class:`dvrk_model.PSM` under construction) named by ``backend``
    (one of :data:`BACKENDS`). ``"auto"`` tries the generated code, then ``"newton-euler"``."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}; got {backend!r}")
    name = "generated" if backend == "auto" else backend
    module = importlib.import_module(REGISTRY[name])
    ev = module.evaluator(arm, backend)
    if ev is None:                                     # "auto" and the generated code cannot evaluate this arm
        ev = importlib.import_module(REGISTRY["newton-euler"]).evaluator(arm, "newton-euler")
    return ev
