"""Dynamics for the simulator: a :class:`~dvrk_model.psm.PSM` with the requested evaluator, or Pinocchio."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from .._validate import as_float_array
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


class PinocchioDynamics:
    """The arm's rigid-body dynamics from Pinocchio, with the plant's rotor inertia and friction added.

    Pinocchio reads the URDF of :func:`dvrk_model.urdf.urdf_string` with mimic joints (every
    coupled body a ``<mimic>`` of its actuated joint; ``nq = nv = N_ACTUATED``, SPEC §10),
    through :class:`dvrk_model._pin.Readings`, which maps q̄ to the URDF's joint values (the
    dVRK's, ``u = S (q̄ − s)``), efforts and matrices back (``τ̄ = S τ_u``, ``B̄ = S M_u S``), and
    sets gravity in the URDF's base link (the dVRK base frame) to ``X g0``. Pinocchio 4.1.0
    workarounds (there): ``aba`` does not support mimic joints, so
    ``q̄̈ = (B̄ + I_a)⁻¹(τ̄ − nle − f(q̄̇))`` with ``nle = nonLinearEffects`` (``= C̄ q̄̇ + ḡ``), and
    ``B̄`` is CRBA in the WORLD convention. The rigid body is Pinocchio's; ``I_a`` and ``f`` are the
    plant's :class:`~dvrk_model.psm.Actuation` (Pinocchio reads the URDF's ``<dynamics>`` but none
    of its algorithms uses it). Single states (N_ACTUATED,) only, no batch axes.
    """

    name = "pinocchio"

    def __init__(self, psm: PSM) -> None:
        try:
            import pinocchio  # noqa: F401

            from .. import _pin
        except ImportError as exc:  # pragma: no cover - depends on the installation
            raise BackendUnavailable(f"backend 'pinocchio' needs pinocchio: {exc}") from None
        try:
            self._pin = _pin.Readings(psm)
        except (ValueError, IndexError, KeyError, RuntimeError) as exc:
            raise BackendUnavailable(f"backend 'pinocchio': the URDF of this arm cannot be written or read "
                                     f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
        self._act = psm.actuation

    @staticmethod
    def _vec(name: str, value: Any) -> np.ndarray:
        return as_float_array(name, value, (N_ACTUATED,))

    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """Rigid body ``τ̄ = B̄ q̄̈ + C̄ q̄̇ + ḡ`` (N_ACTUATED,)."""
        return self._pin.rnea(self._vec("qbar", qbar), self._vec("qbar_d", qbar_d), self._vec("qbar_dd", qbar_dd))

    def gravity(self, qbar: Any) -> np.ndarray:
        """``ḡ`` (N_ACTUATED,)."""
        return self._pin.gravity(self._vec("qbar", qbar))

    def mass_matrix(self, qbar: Any) -> np.ndarray:
        """Rigid-body ``B̄`` (N_ACTUATED, N_ACTUATED), without rotor inertia."""
        return self._pin.mass_matrix(self._vec("qbar", qbar))

    def actuator_forces(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """``τ̄ + I_a q̄̈ + f(q̄̇)`` (N_ACTUATED,): Pinocchio's rigid body plus the plant's actuation."""
        qd, qdd = self._vec("qbar_d", qbar_d), self._vec("qbar_dd", qbar_dd)
        return self.rnea(qbar, qd, qdd) + self._act.forces(qd, qdd)

    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """``q̄̈ = (B̄ + I_a)⁻¹(τ̄ − nle(q̄, q̄̇) − f(q̄̇))`` (N_ACTUATED,)."""
        q, qd, tau = self._vec("qbar", qbar), self._vec("qbar_d", qbar_d), self._vec("tau", tau)
        B = self.mass_matrix(q) + np.diag(self._act.armature)
        return np.linalg.solve(B, tau - self._pin.nle(q, qd) - self._act.friction(qd))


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

    The names of :data:`dvrk_model.backends.BACKENDS` give ``psm.with_backend(name)`` (same
    geometry, bodies, parameters, gravity, limits); ``"pinocchio"`` a :class:`PinocchioDynamics`.
    ``"mujoco"`` integrates in MuJoCo and has no evaluator here (its controllers use the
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
    if backend == "pinocchio":
        return PinocchioDynamics(psm)
    if backend == "mujoco":
        raise ValueError("backend 'mujoco' integrates the MJCF in MuJoCo (simulate(..., backend='mujoco')); it has "
                         "no dynamics evaluator: give the controllers the package's model")
    raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
