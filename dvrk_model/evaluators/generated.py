"""The generated closed forms (numpy/math module, or its compiled extension) as a rigid-body evaluator.

The generated code covers the Classic tree (or a prefix of it, e.g. the notes' chain) only; any
other arm falls back to :mod:`dvrk_model.evaluators.newton_euler` under ``backend="auto"``.
The runtime class that evaluates the generated module (``GeneratedDynamics``) lives with the
generator (:mod:`dvrk_model.codegen`); it is found by its module path (:data:`RUNTIME`), so
that this layer has no import of the application layer above it.
"""

from __future__ import annotations

import importlib
import importlib.util
import warnings
from typing import Any

import numpy as np

from ..arm import Geometry
from ..dynamics import solve

__all__ = ["Generated", "evaluator", "generated_available", "GENERATED_MODULE", "RUNTIME"]

GENERATED_MODULE = "dvrk_model.generated.psm_dynamics"
#: where the runtime of the generated code may live (the first importable one with GeneratedDynamics)
RUNTIME = ("dvrk_model.codegen.runtime", "dvrk_model.codegen")
_warned: set[str] = set()


def generated_available() -> bool:
    """True if the generated module :mod:`dvrk_model.generated.psm_dynamics` is installed."""
    try:
        return importlib.util.find_spec(GENERATED_MODULE) is not None
    except ModuleNotFoundError:                           # the dvrk_model.generated package itself is absent
        return False


def _runtime() -> Any:
    for path in RUNTIME:
        try:
            module = importlib.import_module(path)
        except ModuleNotFoundError as exc:
            if exc.name is not None and path.startswith(exc.name):
                continue
            raise
        if hasattr(module, "GeneratedDynamics"):
            return module
    raise ImportError(f"none of {RUNTIME} provides GeneratedDynamics")


class Generated:
    """The rigid-body terms of the generated code for ``arm`` (a :class:`dvrk_model.PSM`).

    Wraps the runtime's ``GeneratedDynamics`` (which packs the arm's parameters, actuation
    included, once): the rigid methods pass through; :meth:`regressor` keeps the bodies' columns;
    :meth:`forward_dynamics` uses the generated LDLᵀ solve when asked for the arm's own actuation
    (the one packed), else solves with the given armature and bias.
    """

    def __init__(self, arm: Any, runtime: Any) -> None:
        self._gen = runtime.GeneratedDynamics(arm)
        self._actuation = arm.actuation
        self._nl = 10 * arm.n
        self.name = self._gen.name
        self.compiled = self._gen.compiled
        #: the functions whose batched kernel checks its result (see the runtime's ``finite_checked``)
        self.finite_checked = self._gen.finite_checked
        #: one C pass of finiteness over plain float64 states, or None (see the runtime's ``all_finite``)
        self.all_finite = self._gen.all_finite
        #: the compiled single-state kernels (or None): see :class:`dvrk_model.evaluators.Evaluator`
        self.single = self._gen.single

    def rnea(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        return self._gen.rnea(qbar, qbar_d, qbar_dd)

    def gravity(self, qbar: np.ndarray) -> np.ndarray:
        return self._gen.gravity(qbar)

    def velocity_term(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return self._gen.velocity_term(qbar, qbar_d)

    def mass_matrix(self, qbar: np.ndarray) -> np.ndarray:
        return self._gen.mass_matrix(qbar)

    def coriolis(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return self._gen.coriolis(qbar, qbar_d)

    def regressor(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        """The bodies' columns (..., 3, 10 n) — followed by the actuation columns of the packed terms, which the
        generated kernel computes in the same pass (``PSM.regressor`` then uses them as they are)."""
        return self._gen.regressor(qbar, qbar_d, qbar_dd)

    def actuator_forces(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray, actuation: Any) -> np.ndarray:
        if actuation is self._actuation:                 # the packed one: one pass of the generated kernel
            return self._gen.actuator_forces(qbar, qbar_d, qbar_dd)
        return self.rnea(qbar, qbar_d, qbar_dd) + actuation.forces(qbar_d, qbar_dd)

    def forward_dynamics(self, qbar: np.ndarray, qbar_d: np.ndarray, tau: np.ndarray, actuation: Any) -> np.ndarray:
        if actuation is self._actuation:                 # the packed one: the generated solve
            return self._gen.forward_dynamics(qbar, qbar_d, tau)
        B = self.mass_matrix(qbar) + np.diag(actuation.armature)
        bias = self.rnea(qbar, qbar_d, np.zeros_like(qbar_d)) + actuation.friction(qbar_d)
        return solve(B, tau - bias)


def evaluator(arm: Any, backend: str) -> Generated | None:
    """The generated evaluator for ``arm``; None under ``"auto"`` when it cannot be had (the caller then
    takes the hand-written recursion); ValueError for ``"generated"``/``"compiled"``."""
    explicit = backend in ("generated", "compiled")
    if not generated_available():
        if explicit:
            raise ValueError(f"backend={backend!r} needs {GENERATED_MODULE}, which is not installed; "
                             "regenerate it with `python -m dvrk_model.codegen` or use backend='newton-euler'")
        if "missing" not in _warned:
            _warned.add("missing")
            warnings.warn(f"{GENERATED_MODULE} is not installed: PSM dynamics run on the hand-written Newton–Euler "
                          "(~40× slower); regenerate it with `python -m dvrk_model.codegen`", stacklevel=4)
        return None
    if not isinstance(arm.geometry, Geometry) or arm.arm.n_actuated != 3:
        if explicit:
            raise ValueError(f"backend={backend!r} cannot evaluate this arm: the generated code covers the Classic "
                             f"tree only (arm {arm.arm.name!r}); use backend='newton-euler'")
        return None
    runtime = _runtime()
    reason = runtime.GeneratedDynamics.unsupported(arm)
    if reason:
        if explicit:
            raise ValueError(f"backend={backend!r} cannot evaluate this arm: {reason}; use backend='newton-euler'")
        return None
    ev = Generated(arm, runtime)
    if backend == "compiled" and not ev.compiled:
        raise ValueError(f"backend='compiled' needs the compiled extension: {runtime.compiled_status()[1]}; "
                         "reinstall with a C compiler (pip install .) or use backend='generated'")
    return ev
