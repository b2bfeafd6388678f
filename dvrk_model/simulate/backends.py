"""Dynamics for the simulator: the plant as a :class:`~dvrk_model.psm.PSM` with the requested evaluator
(``PSM.with_backend``: the one registry, :mod:`dvrk_model.evaluators`, Pinocchio included), or MuJoCo."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from ..backends import BACKENDS as PSM_BACKENDS
from ..model import N_ACTUATED
from ..psm import PSM
from ..sim_result import SimulationResult
from .common import BACKENDS


def _zeros() -> np.ndarray:
    return np.zeros(N_ACTUATED)


# ---------------------------------------------------------------------------------------------
# Dynamics backends
# ---------------------------------------------------------------------------------------------
class Dynamics(Protocol):
    """What the simulator and the controllers need from a model of the arm (arrays (N_ACTUATED,)).

    ``rnea``, ``gravity``, ``mass_matrix`` are the rigid-body terms; ``actuator_forces`` adds
    rotor inertia and friction; ``forward_dynamics`` inverts ``actuator_forces``.
    """

    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray: ...
    def gravity(self, qbar: Any) -> np.ndarray: ...
    def mass_matrix(self, qbar: Any) -> np.ndarray: ...
    def actuator_forces(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray: ...
    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray: ...


class BackendUnavailable(RuntimeError):
    """A dynamics backend whose module or dependency is not available, or that cannot evaluate this arm."""


def _mujoco_simulator() -> Callable[..., "SimulationResult"]:
    """``dvrk_model.mjcf.simulate_mujoco``, or ValueError saying it is needed."""
    try:
        from .. import mjcf
    except ImportError as exc:
        raise ValueError(f"backend 'mujoco' needs dvrk_model.mjcf (and mujoco) providing simulate_mujoco; "
                         f"cannot import it: {exc}") from None
    run = getattr(mjcf, "simulate_mujoco", None)
    if not callable(run):
        raise ValueError("backend 'mujoco' needs dvrk_model.mjcf.simulate_mujoco, which this dvrk_model.mjcf "
                         "does not provide")
    return run


def dynamics_backend(psm: PSM, backend: str = "newton-euler") -> Dynamics:
    """The dynamics of ``psm`` evaluated by ``backend`` (one of :data:`BACKENDS` except ``"mujoco"``).

    The names of :data:`dvrk_model.backends.BACKENDS` (Pinocchio included) give
    ``psm.with_backend(name)`` (same geometry, bodies, parameters, gravity, limits; the PSM adds
    the actuation once, whatever evaluates the rigid body). ``"mujoco"`` integrates in MuJoCo and has no evaluator here (its controllers use the
    package's model). Raises ``ValueError`` for an unknown name and :class:`BackendUnavailable`
    when the backend cannot be had for this arm.

    >>> dynamics_backend(PSM(), "newton-euler").backend
    'newton-euler'
    >>> dynamics_backend(PSM(), "fortran")
    Traceback (most recent call last):
    ...
    ValueError: backend must be one of auto, ..., pinocchio, mujoco; got 'fortran'
    """
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    if backend in PSM_BACKENDS:
        try:
            return psm.with_backend(backend)
        except (ValueError, ImportError) as exc:
            raise BackendUnavailable(f"backend {backend!r} is not available for this arm: "
                                     f"{str(exc).splitlines()[0]}") from None
    if backend == "mujoco":
        raise ValueError("backend 'mujoco' integrates the MJCF in MuJoCo (simulate(..., backend='mujoco')); it has "
                         "no dynamics evaluator: give the controllers the package's model")
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
