"""Holding and feed-forward efforts in the dVRK's own joint values (``measured_js`` in, effort command out).

The definitions are :meth:`dvrk_model.psm.PSM.holding_forces` (``actuator_forces(q̄, 0, 0)``: gravity, the
joints' offsets and any other static term) and :meth:`dvrk_model.psm.PSM.feedforward` (smooth Coulomb);
these functions pass the dVRK's values through :mod:`dvrk_model.dvrk`'s joint map of ``arm`` (its tool
sets the insertion offset) and return the efforts with the dVRK's signs [N·m, N·m, N].

>>> from dvrk_model import PSM
>>> tau = holding_efforts([0.3, -0.2, 0.12], PSM())      # yaw, pitch [rad], insertion [m] as measured
>>> tau.shape
(3,)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import dvrk
from .psm import PSM

__all__ = ["holding_efforts", "feedforward_efforts"]


def _arm(arm: Any) -> PSM:
    if arm is None:
        return PSM()
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    return arm


def holding_efforts(q: Any, arm: PSM | None = None) -> np.ndarray:
    """The effort command (..., 3) that holds the arm still at the dVRK joint values ``q`` (..., 3)."""
    arm = _arm(arm)
    qbar = dvrk.joints_from_dvrk(q, arm=arm)[0]
    return dvrk.efforts_to_dvrk(arm.holding_forces(qbar), arm=arm)


def feedforward_efforts(q: Any, qd: Any, qdd: Any, arm: PSM | None = None, *, velocity_scale: Any = None
                        ) -> np.ndarray:
    """The feed-forward effort command (..., 3) of a commanded trajectory in dVRK values (positions,
    velocities, accelerations; rad, m, /s, /s²); ``velocity_scale`` in the package's joint order (> 0)."""
    arm = _arm(arm)
    qbar, qbar_d, qbar_dd = dvrk.joints_from_dvrk(q, qd, qdd, arm=arm)
    return dvrk.efforts_to_dvrk(arm.feedforward(qbar, qbar_d, qbar_dd, velocity_scale=velocity_scale), arm=arm)
