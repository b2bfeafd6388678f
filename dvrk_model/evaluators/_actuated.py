"""The two actuated methods that every rigid-body evaluator derives from its rigid terms in the same way."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..dynamics import solve


class ActuatedFromRigid:
    """``actuator_forces`` and ``forward_dynamics`` from ``rnea`` and ``mass_matrix`` (one definition):

    ``τ = rnea(q̄, q̄̇, q̄̈) + actuation.forces(q̄̇, q̄̈)`` and
    ``q̄̈ = (B̄ + diag(I_a))⁻¹ (τ − rnea(q̄, q̄̇, 0) − actuation.friction(q̄̇))``.
    """

    def actuator_forces(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray, actuation: Any) -> np.ndarray:
        return self.rnea(qbar, qbar_d, qbar_dd) + actuation.forces(qbar_d, qbar_dd)  # type: ignore[attr-defined]

    def forward_dynamics(self, qbar: np.ndarray, qbar_d: np.ndarray, tau: np.ndarray, actuation: Any) -> np.ndarray:
        B = self.mass_matrix(qbar) + np.diag(actuation.armature)  # type: ignore[attr-defined]
        bias = self.rnea(qbar, qbar_d, np.zeros_like(qbar_d)) + actuation.friction(qbar_d)  # type: ignore[attr-defined]
        return solve(B, tau - bias)
