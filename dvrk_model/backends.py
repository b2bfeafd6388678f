"""The evaluators of the PSM's reduced dynamics, behind one small interface, and the choice between them.

Two evaluations of the same equations (SPEC §8, §12, §13), equal to ~1e-12 (``tests/test_batched.py``):

- :class:`NewtonEuler` (``"newton-euler"``): the hand-written recursion of
  :mod:`dvrk_model.newton_euler` on the arm's tree, projected with A (:mod:`dvrk_model.dynamics`).
  The reference: readable against SPEC §7 and §12, and what every other path is tested against.
- :class:`dvrk_model.codegen.GeneratedDynamics` (``"generated"``): the closed forms generated
  from that recursion, evaluated by the compiled extension built from the generated C
  (``"compiled"``: a C loop over the batch, no Python per state) where it was built at install,
  else by the generated numpy/math module; much faster (``scripts/bench_dynamics.py``).

Both implement :class:`Evaluator`: methods that take *validated* q̄-space arrays (..., 3)
(``PSM`` validates once, then calls its evaluator; no per-method branching) and return
the results of :class:`dvrk_model.PSM`'s methods of the same names.

``PSM(backend="auto")`` (the default) takes the generated code when the generated module is
installed and was generated for this arm's tree, else ``"newton-euler"``; a missing module
is said once (a warning), and so is a missing extension. ``PSM.backend`` says which path runs:
``"compiled"``, ``"generated"`` (numpy/math) or ``"newton-euler"``. ``backend="generated"`` raises
when the generated code cannot be had, ``backend="compiled"`` also when the extension is missing. This module
imports numpy only (through its imports).

>>> from dvrk_model import PSM
>>> PSM(backend="newton-euler").backend
'newton-euler'
>>> PSM(backend="fast")
Traceback (most recent call last):
...
ValueError: backend must be one of 'auto', 'compiled', 'generated', 'newton-euler'; got 'fast'
"""

from __future__ import annotations

import importlib.util
import warnings
from typing import Any, Protocol

import numpy as np

from .dynamics import coriolis, gravity, mass_matrix, regressor, rnea, solve
from .psm import actuation_regressor

__all__ = ["BACKENDS", "Evaluator", "NewtonEuler", "generated_available", "select"]

BACKENDS = ("auto", "compiled", "generated", "newton-euler")
_GENERATED = "dvrk_model.generated.psm_dynamics"
_warned: set[str] = set()


class Evaluator(Protocol):
    """What :class:`dvrk_model.PSM` calls. Inputs are validated q̄-space arrays (..., 3) whose
    batch shapes broadcast; outputs as the PSM methods of the same names."""

    name: str

    def rnea(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray: ...
    def gravity(self, qbar: np.ndarray) -> np.ndarray: ...
    def velocity_term(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray: ...
    def mass_matrix(self, qbar: np.ndarray) -> np.ndarray: ...
    def coriolis(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray: ...
    def regressor(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray: ...
    def actuator_forces(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray: ...
    def forward_dynamics(self, qbar: np.ndarray, qbar_d: np.ndarray, tau: np.ndarray) -> np.ndarray: ...


class NewtonEuler:
    """The hand-written Newton–Euler on the arm's tree, reduced with A (SPEC §8, §12)."""

    name = "newton-euler"

    def __init__(self, arm: Any) -> None:
        self.arm = arm
        tree = arm.full.chain
        self._joints, self._parents = tree.joints, tree.parents
        self._table = tree.table
        self._pi, self._g0 = arm.full.parameters, arm.full.g0
        self._A, self._c = arm.A, arm.c
        self._act = arm.actuation

    def _tab(self, qbar: np.ndarray) -> np.ndarray:
        return self._table(qbar @ self._A.T + self._c)

    def _ne(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray, g0: Any) -> np.ndarray:
        return rnea(self._tab(qbar), self._joints, qbar_d @ self._A.T, qbar_dd @ self._A.T, self._pi, g0,
                    self._parents) @ self._A

    def rnea(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        return self._ne(qbar, qbar_d, qbar_dd, self._g0)

    def gravity(self, qbar: np.ndarray) -> np.ndarray:
        return gravity(self._tab(qbar), self._joints, self._pi, self._g0, self._parents, self._A)

    def velocity_term(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return self._ne(qbar, qbar_d, np.zeros_like(qbar_d), np.zeros(3))

    def mass_matrix(self, qbar: np.ndarray) -> np.ndarray:
        return mass_matrix(self._tab(qbar), self._joints, self._pi, self._parents, self._A)

    def coriolis(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return coriolis(self._tab(qbar), self._joints, qbar_d, self._pi, self._parents, self._A)

    def regressor(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        Y = regressor(self._tab(qbar), self._joints, qbar_d @ self._A.T, qbar_dd @ self._A.T, self._g0,
                      self._parents, self._A)
        act = actuation_regressor(qbar_d, qbar_dd)
        batch = np.broadcast_shapes(Y.shape[:-2], act.shape[:-2])
        return np.concatenate([np.broadcast_to(Y, batch + Y.shape[-2:]),
                               np.broadcast_to(act, batch + act.shape[-2:])], axis=-1)

    def actuator_forces(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        return self.rnea(qbar, qbar_d, qbar_dd) + self._act.forces(qbar_d, qbar_dd)

    def forward_dynamics(self, qbar: np.ndarray, qbar_d: np.ndarray, tau: np.ndarray) -> np.ndarray:
        B = self.mass_matrix(qbar) + np.diag(self._act.armature)
        bias = self.rnea(qbar, qbar_d, np.zeros_like(qbar_d)) + self._act.friction(qbar_d)
        return solve(B, tau - bias)


def generated_available() -> bool:
    """True if the generated module :mod:`dvrk_model.generated.psm_dynamics` is installed."""
    try:
        return importlib.util.find_spec(_GENERATED) is not None
    except ModuleNotFoundError:                           # the dvrk_model.generated package itself is absent
        return False


def select(arm: Any, backend: str) -> Evaluator:
    """The evaluator for ``arm`` named by ``backend`` (one of :data:`BACKENDS`).

    ``"generated"`` raises ``ValueError`` if the generated module is missing or was generated
    for another tree; ``"auto"`` then falls back to :class:`NewtonEuler`, saying once (a
    warning) when the module is missing. A stale generated module (generated from another
    definition of the arm) raises, never falls back silently.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}; got {backend!r}")
    if backend == "newton-euler":
        return NewtonEuler(arm)
    if not generated_available():
        if backend in ("generated", "compiled"):
            raise ValueError(f"backend='generated' needs {_GENERATED}, which is not installed; "
                             "regenerate it with `python -m dvrk_model.codegen` or use backend='newton-euler'")
        if "missing" not in _warned:
            _warned.add("missing")
            warnings.warn(f"{_GENERATED} is not installed: PSM dynamics run on the hand-written Newton–Euler "
                          "(~40× slower); regenerate it with `python -m dvrk_model.codegen`", stacklevel=3)
        return NewtonEuler(arm)
    from .codegen import GeneratedDynamics

    reason = GeneratedDynamics.unsupported(arm)
    if reason:
        if backend in ("generated", "compiled"):
            raise ValueError(f"backend={backend!r} cannot evaluate this arm: {reason}; use backend='newton-euler'")
        return NewtonEuler(arm)
    ev = GeneratedDynamics(arm)
    if backend == "compiled" and not ev.compiled:
        from .codegen import compiled_status

        raise ValueError(f"backend='compiled' needs the compiled extension: {compiled_status()[1]}; "
                         "reinstall with a C compiler (pip install .) or use backend='generated'")
    return ev
