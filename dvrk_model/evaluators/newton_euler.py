"""The hand-written Newton–Euler on the arm's tree, reduced with A (docs/model.md §7–§9): the reference evaluator."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._actuated import ActuatedFromRigid
from ..dynamics import coriolis, gravity, mass_matrix, regressor, rnea

__all__ = ["NewtonEuler", "evaluator"]


class NewtonEuler(ActuatedFromRigid):
    """The rigid-body terms of :mod:`dvrk_model.newton_euler` on ``arm``'s tree, projected with A.

    ``arm``: any object with ``tree_model`` (a :class:`dvrk_model.dynamics.TreeModel`), ``A`` and ``c``.
    """

    name = "newton-euler"
    single = None

    def __init__(self, arm: Any) -> None:
        tree = arm.tree_model.tree
        self._joints, self._parents = tree.joints, tree.parents
        self._table = tree.table
        self._pi, self._g0 = arm.tree_model.parameters, arm.tree_model.g0
        self._A, self._c = arm.A, arm.c
        self._zero_g = np.zeros(3)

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
        return self._ne(qbar, qbar_d, np.zeros_like(qbar_d), self._zero_g)

    def mass_matrix(self, qbar: np.ndarray) -> np.ndarray:
        return mass_matrix(self._tab(qbar), self._joints, self._pi, self._parents, self._A)

    def coriolis(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return coriolis(self._tab(qbar), self._joints, qbar_d, self._pi, self._parents, self._A)

    def regressor(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        return regressor(self._tab(qbar), self._joints, qbar_d @ self._A.T, qbar_dd @ self._A.T, self._g0,
                         self._parents, self._A)


def evaluator(arm: Any, backend: str = "newton-euler") -> NewtonEuler:
    return NewtonEuler(arm)
