"""Reference trajectories and the control laws (their model's :meth:`~dvrk_model.psm.PSM.holding_forces`, computed torque)."""

from __future__ import annotations

import math

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validate import as_finite_scalar, as_float_array
from ..model import ACTUATED, N_ACTUATED, UNITS
from .backends import Dynamics, _zeros


def _times(t: Any) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"t must be finite; got {t!r}")
    return t[..., None]


@dataclass(frozen=True, eq=False)
class Quintic:
    """Rest-to-rest quintic from ``start`` to ``end`` (N_ACTUATED,) over ``[t0, t0 + duration]``, held outside.

    ``q(t) = start + (end − start) s(τ)``, ``τ = (t − t0)/duration``,
    ``s = 10τ³ − 15τ⁴ + 6τ⁵`` (zero velocity and acceleration at both ends).
    Calling it at ``t`` (scalar, or (M,)) returns ``(q, q̇, q̈)``, each (N_ACTUATED,) or (M, N_ACTUATED).

    >>> q, qd, qdd = Quintic([0, 0, 0], [1, 2, 0.1], duration=2.0)(1.0)
    >>> q.tolist(), qd.tolist()          # midpoint: half-way, peak speed 15/8 Δ/T
    ([0.5, 1.0, 0.05], [0.9375, 1.875, 0.09375])
    """

    start: Any
    end: Any
    duration: float = 1.0
    t0: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_float_array("Quintic.start", self.start, (N_ACTUATED,)))
        object.__setattr__(self, "end", as_float_array("Quintic.end", self.end, (N_ACTUATED,)))
        object.__setattr__(self, "t0", as_finite_scalar("Quintic.t0", self.t0))
        T = as_finite_scalar("Quintic.duration", self.duration)
        if T <= 0:
            raise ValueError(f"Quintic.duration must be > 0 s; got {T}")
        object.__setattr__(self, "duration", T)

    def __call__(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.duration
        tau = np.clip((_times(t) - self.t0) / T, 0.0, 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        sd = 30 * tau**2 * (1 - tau) ** 2 / T
        sdd = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        d = self.end - self.start
        return self.start + d * s, d * sd, d * sdd


@dataclass(frozen=True, eq=False)
class Sinusoid:
    """``q(t) = center + amplitude · sin(2π f t + phase)`` per joint (N_ACTUATED,); call returns ``(q, q̇, q̈)``.

    >>> q, qd, qdd = Sinusoid([0, 0, 0.1], [0.2, 0, 0], frequency=0.5)(0.5)
    >>> np.round(q, 12).tolist(), (np.round(qdd, 12) + 0.0).tolist()   # q̈ = −(2πf)² (q − center) = −π² 0.2
    ([0.2, 0.0, 0.1], [-1.973920880218, 0.0, 0.0])
    """

    center: Any
    amplitude: Any
    frequency: Any = 0.5
    phase: Any = 0.0

    def __post_init__(self) -> None:
        for name in ("center", "amplitude", "frequency", "phase"):
            object.__setattr__(self, name, _per_joint(f"Sinusoid.{name}", getattr(self, name)))
        if np.any(self.frequency < 0):
            raise ValueError(f"Sinusoid.frequency must be ≥ 0 Hz; got {self.frequency.tolist()}")

    def __call__(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = 2 * np.pi * self.frequency
        arg = w * _times(t) + self.phase
        s, c = np.sin(arg), np.cos(arg)
        return self.center + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w**2 * s


Trajectory = Callable[[Any], tuple[np.ndarray, np.ndarray, np.ndarray]]


# ---------------------------------------------------------------------------------------------
# Controllers
# ---------------------------------------------------------------------------------------------
def _per_joint(name: str, value: Any) -> np.ndarray:
    """A scalar or (N_ACTUATED,) value as an (N_ACTUATED,) array, one entry per actuated joint."""
    arr = as_float_array(name, value, np.shape(value))
    if arr.shape not in ((), (N_ACTUATED,)):
        raise ValueError(f"{name} must be a scalar or have shape ({N_ACTUATED},) (one per joint {', '.join(ACTUATED)}); "
                         f"got shape {arr.shape}")
    return np.array(np.broadcast_to(arr, (N_ACTUATED,)), dtype=float)


def _gain(name: str, value: Any) -> np.ndarray:
    k = _per_joint(name, value)
    if np.any(k < 0):
        raise ValueError(f"{name} must be ≥ 0 (one gain per joint, or a scalar); got {k.tolist()}")
    return k


#: Default PD gains per joint unit (N·m/rad or N/m; N·m·s/rad or N·s/m).
PD_GAINS = {"rad": (5.0, 0.8), "m": (100.0, 6.0)}
DEFAULT_KP = tuple(PD_GAINS[u][0] for u in UNITS)
DEFAULT_KD = tuple(PD_GAINS[u][1] for u in UNITS)


def _static_load(model: Dynamics, qbar: np.ndarray) -> np.ndarray:
    """What the motors supply to hold ``qbar`` at rest: :meth:`PSM.holding_forces`, ``actuator_forces(q̄, 0, 0)
    = ḡ(q̄) + f_o`` (the model's own definition when it has one)."""
    hold = getattr(model, "holding_forces", None)
    return hold(qbar) if hold is not None else model.actuator_forces(qbar, _zeros(), _zeros())


class Controller:
    """A control law ``τ̄ = u(t, q̄, q̄̇)`` (N_ACTUATED,) in N·m and N; ``reference(t)`` (N_ACTUATED,) or None.

    Subclasses implement ``__call__``; a controller with a reference (set point
    or trajectory) reports it so the simulation can record the tracking error.
    """

    name = "controller"

    def __call__(self, t: float, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reference(self, t: Any) -> np.ndarray | None:
        return None


class ZeroTorque(Controller):
    """``τ̄ = 0``: the arm moves under gravity and its joint friction alone."""

    name = "none"

    def __call__(self, t: float, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return _zeros()


class GravityCompensation(Controller):
    """``τ̄ = holding_forces(q̄) = ḡ(q̄) + f_o`` of ``model`` (:meth:`PSM.holding_forces`, the static load):
    with a perfect model the arm keeps its velocity-free pose; ``ḡ`` alone does not (the identified
    yaw offset f_o ≈ 0.95 N·m)."""

    name = "gravity"

    def __init__(self, model: Dynamics) -> None:
        self.model = model

    def __call__(self, t: float, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return _static_load(self.model, qbar)


class PDGravity(Controller):
    """PD plus gravity compensation to a set point (Siciliano §8.5).

    ``τ̄ = K_p (q̄* − q̄) − K_d q̄̇ + ḡ(q̄) + f_o``, ``K_p, K_d`` diagonal (N_ACTUATED,)
    (N·m/rad, N/m; N·m·s/rad, N·s/m; defaults :data:`PD_GAINS` by joint unit). With a
    perfect model ``V = T + ½ eᵀ K_p e`` decreases as ``V̇ = −q̄̇ᵀ K_d q̄̇ − P_friction`` and q̄ → q̄*
    (to within the Coulomb dead band ``|K_p e| ≤ f_c`` when the plant has Coulomb friction).
    """

    name = "pd"

    def __init__(self, model: Dynamics, setpoint: Any, kp: Any = DEFAULT_KP, kd: Any = DEFAULT_KD) -> None:
        self.model = model
        self.setpoint = as_float_array("setpoint", setpoint, (N_ACTUATED,))
        self.kp, self.kd = _gain("kp", kp), _gain("kd", kd)

    def __call__(self, t: float, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        return self.kp * (self.setpoint - qbar) - self.kd * qbar_d + _static_load(self.model, qbar)

    def reference(self, t: Any) -> np.ndarray:
        return np.broadcast_to(self.setpoint, np.shape(t) + (N_ACTUATED,))


class ComputedTorque(Controller):
    """Computed torque (inverse dynamics) tracking of ``trajectory`` (Siciliano §8.5).

    ``τ̄ = actuator_forces(q̄, q̄̇, v) = (B̄ + I_a) v + C̄ q̄̇ + ḡ + f(q̄̇)`` with
    ``v = q̄̈_r + K_d (q̄̇_r − q̄̇) + K_p (q̄_r − q̄)``: rigid body, rotor inertia and friction
    of ``model``. With a perfect model the error ``e = q̄_r − q̄`` obeys
    ``ë + K_d ė + K_p e = 0``; the defaults ``K_p = ω², K_d = 2ω`` (``omega`` in rad/s)
    make it critically damped, ``e(t) = (e₀ + (ė₀ + ω e₀) t) e^{−ω t}``.
    """

    name = "ctc"

    def __init__(self, model: Dynamics, trajectory: Trajectory, omega: float = 10.0,
                 kp: Any = None, kd: Any = None) -> None:
        omega = as_finite_scalar("omega", omega)
        if omega <= 0:
            raise ValueError(f"omega must be > 0 rad/s; got {omega}")
        if kp is None and not math.isfinite(omega * omega):
            raise ValueError(f"omega must be small enough that the gain kp = omega² is finite; got {omega:g} rad/s")
        if not callable(trajectory):
            raise ValueError(f"trajectory must be callable t -> (q, qd, qdd); got {type(trajectory).__name__}")
        self.model, self.trajectory, self.omega = model, trajectory, omega
        self.kp = _gain("kp", omega**2 if kp is None else kp)
        self.kd = _gain("kd", 2 * omega if kd is None else kd)

    def __call__(self, t: float, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        qr, qrd, qrdd = self.trajectory(t)
        v = qrdd + self.kd * (qrd - qbar_d) + self.kp * (qr - qbar)
        return self.model.actuator_forces(qbar, qbar_d, v)

    def reference(self, t: Any) -> np.ndarray:
        return self.trajectory(t)[0]


# ---------------------------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------------------------
