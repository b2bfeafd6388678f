"""Simulation of the PSM, ``(B̄ + I_a) q̄̈ = τ̄ − f(q̄̇) − C̄ q̄̇ − ḡ``, under a controller ``τ̄ = u(t, q̄, q̄̇)``.

Source: SPEC.md §8–§9 (the notes' "simulation block"), §12–§13 (the tree of bodies, joint
friction and rotor inertia); controllers from Siciliano et al., *Robotics: Modelling,
Planning and Control*, §8.5 (centralized control: PD control with gravity compensation;
inverse dynamics, i.e. computed-torque, control); the treatment of Coulomb's discontinuity
is Filippov's (A. F. Filippov, *Differential Equations with Discontinuous Righthand Sides*,
1988, §2.4, sliding on a discontinuity surface).

State and units
---------------
``q̄`` (the actuated joints :data:`~dvrk_model.model.ACTUATED`, units
:data:`~dvrk_model.model.UNITS`: yaw rad, pitch rad, insertion m) in home coordinates,
``q̄̇`` in rad/s and m/s; joint forces ``τ̄`` in N·m and N (:data:`~dvrk_model.model.EFFORT_UNITS`).
Gravity is the plant's ``g0`` (m/s², frame 0, default :data:`dvrk_model.psm.DEFAULT_G0`).

The plant is :meth:`PSM.forward_dynamics` of the arm that is passed, every body of its tree
reduced by virtual work (SPEC §12), with each actuated joint's rotor inertia ``I_a`` and
friction ``f(q̄̇) = f_c sign(q̄̇) + f_v q̄̇ + f_o`` (:class:`dvrk_model.psm.Actuation`, zero
unless given): it inverts :meth:`PSM.actuator_forces`.

Power balance
-------------
The integrated state is ``y = (q̄, q̄̇, W, D)`` with ``Ẇ = τ̄ᵀ q̄̇`` (the work of the
controller) and ``Ḋ = PSM.dissipated_power(q̄̇) = Σ_j (f_c,j |q̄̇_j| + f_v,j q̄̇_j²) ≥ 0`` (the
energy friction takes out), so that on every run

    E(t) − E(0) − W(t) + D(t) + f_oᵀ (q̄(t) − q̄(0)) = 0,     E = T + U

is a check of the integration, not only on unforced or lossless ones. ``T`` is
:meth:`PSM.kinetic_energy` (rotor inertia included), ``U`` :meth:`PSM.potential_energy`
(``U = −Σ m_k g0ᵀ p_Ck`` over all bodies); the last term is the work against the constant
offsets ``f_o``, which are a conservative load (zero unless given). Energies always come from
the plant ``psm``, whatever dynamics backend integrated the motion.

Coulomb friction
----------------
``sign(q̄̇_j)`` makes the right-hand side discontinuous on ``q̄̇_j = 0``; an explicit integrator
stepping across it loses its order, and where the motion should stick it rejects step after
step and stalls. So the integrator does not step across it. For every joint with ``f_c > 0``
a terminal event stops the solver where ``q̄̇_j`` reaches zero and the motion restarts there,
so each smooth piece is integrated at the method's full order. Inside the step that crosses
zero (before the event truncates it) the field is continued smoothly: the plant keeps the
Coulomb force of the side the joint came from (``forward_dynamics`` is affine in the actuator
forces, so the difference is added to them) and the controller sees the velocity held at
``0⁺`` or ``0⁻``. At the zero, the two one-sided vector fields ``q̄̈(q̄̇_j → 0±)`` decide
(Filippov): if both point towards ``q̄̇_j = 0`` the joint *sticks* — it is held at
``q̄̇_j = 0`` and its friction force is the convex combination ``σ_j f_c,j``, ``|σ_j| ≤ 1``, that
keeps ``q̄̈_j = 0``, computed from the closed-loop field itself (so a controller that
compensates friction, e.g. computed torque with the plant's own model, passes through zero
instead) — otherwise it passes through zero. A stuck joint breaks away (another terminal
event) when ``|σ_j|`` reaches 1. Each of these is a *transition*
(:attr:`SimulationResult.transitions`); a run stops unsuccessfully after
:data:`MAX_TRANSITIONS`. This is the Filippov solution of the model's equations, with
``sign(0) = 0`` of :meth:`PSM.forward_dynamics` read as the set ``[−1, 1]`` at rest; a stuck
joint does no work, so the balance above holds (measured: relative residual ~1e-12 at
``rtol = 1e-12``, with or without Coulomb friction; ``tests/test_simulate.py`` bounds it by
1e-8). Coulomb terms only in the *controller's* model (not in the plant) are not located
this way: the adaptive step then shrinks around each discontinuity.

Backends (``backend=``, :data:`BACKENDS`): the names of :data:`dvrk_model.backends.BACKENDS`
(``"auto"``, ``"generated"``, ``"newton-euler"``: ``PSM(backend=...)`` copies of the plant),
``"pinocchio"`` (the URDF of :mod:`dvrk_model.urdf` read with mimic joints,
:class:`PinocchioDynamics`) and ``"mujoco"`` (the MJCF of :mod:`dvrk_model.mjcf` in MuJoCo,
when that module provides ``simulate_mujoco``; else a ``ValueError`` says it is needed).

Joint-limit violations are found with the solver's event location (exact crossing times)
and reported with their largest excess; they do not stop or alter the motion. An excursion
that starts and ends inside a single solver step is caught only if a sample falls in it
(then it is marked ``located="samples"``); bound the step with ``max_step`` if that matters.
Effort limits are checked on the samples. The simulated time and the number of output samples
are bounded (:data:`dvrk_model._limits.LIMITS`, ``DVRK_MODEL_MAX_DURATION``,
``DVRK_MODEL_MAX_OUTPUT_SAMPLES``): a longer request is refused up front with a ``ValueError``.

Command line::

    python -m dvrk_model.simulate --controller ctc --duration 4 --plot sim.png
    python -m dvrk_model.simulate --params arm.toml --controller none    # with the file's friction
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np

from ._limits import check_limit, limit_value
from ._validate import as_finite_scalar, as_float_array
from .backends import BACKENDS as PSM_BACKENDS
from .model import ACTUATED, BODY_SETS, EFFORT_UNITS, N_ACTUATED, UNITS
from .psm import DEFAULT_G0, PSM, JointLimits

__all__ = [
    "BACKENDS", "CONTROLLERS", "METHODS", "MAX_TRANSITIONS", "Dynamics", "BackendUnavailable",
    "dynamics_backend", "PinocchioDynamics", "Controller", "ZeroTorque", "GravityCompensation", "PDGravity",
    "ComputedTorque", "Quintic", "Sinusoid", "LimitViolation", "SimulationResult", "simulate",
    "result_from_samples", "plot_result", "main",
]

#: Dynamics backends: the PSM's own evaluators, then the validation simulators.
BACKENDS = tuple(PSM_BACKENDS) + tuple(b for b in ("pinocchio", "mujoco") if b not in PSM_BACKENDS)
CONTROLLERS = ("none", "gravity", "pd", "ctc")
METHODS = ("DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA")
#: Most stick, slip and velocity-reversal events of one run (then it stops, unsuccessful).
MAX_TRANSITIONS = 10_000
#: Relative slack in the sticking condition |σ_j| ≤ 1 (rounding in the equivalent friction).
STICK_TOL = 1e-9
#: rad/s or m/s: the velocity that stands for 0⁺ / 0⁻ in the one-sided fields (its square
#: and its products with any physical number vanish in float64; its sign does not).
_ONE_SIDED = 1e-100

N = N_ACTUATED
_Q, _V = slice(0, N), slice(N, 2 * N)       # positions and velocities in the state y
_W, _D = 2 * N, 2 * N + 1                   # controller work and dissipated energy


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

            from . import _pin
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
        from . import mjcf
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


# ---------------------------------------------------------------------------------------------
# Reference trajectories
# ---------------------------------------------------------------------------------------------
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
    """What the motors supply to hold ``qbar`` at rest: ``actuator_forces(q̄, 0, 0) = ḡ(q̄) + f_o``."""
    return model.actuator_forces(qbar, _zeros(), _zeros())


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
    """``τ̄ = ḡ(q̄) + f_o`` of ``model`` (its static load, :meth:`PSM.actuator_forces` at rest):
    with a perfect model the arm keeps its velocity-free pose."""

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
@dataclass(frozen=True)
class LimitViolation:
    """One interval during which a joint was outside its position (or effort) limit.

    ``bound`` is ``"lower"``, ``"upper"`` or ``"effort"``; ``limit`` the bound's
    value; ``t_start``/``t_end`` [s] the interval (``ongoing`` if still outside at
    the end); ``max_excess`` how far past the bound it went (rad, m, N·m or N) at
    ``t_max``; ``located`` ``"event"`` (crossings located by the solver) or
    ``"samples"`` (from the output samples only: times to within a sample period).
    """

    joint: int
    name: str
    bound: str
    limit: float
    t_start: float
    t_end: float
    ongoing: bool
    max_excess: float
    t_max: float
    unit: str
    located: str = "event"

    def __str__(self) -> str:
        what = (f"effort limit ±{self.limit:g}" if self.bound == "effort"
                else f"{self.bound} limit {self.limit:g} {self.unit}")
        end = "end of run" if self.ongoing else f"{self.t_end:.4g} s"
        return (f"{self.name} (joint {self.joint + 1}) beyond {what} from t = {self.t_start:.4g} s to {end}, "
                f"by up to {self.max_excess:.3g} {self.unit} at t = {self.t_max:.4g} s"
                + (" (sampled)" if self.located == "samples" else ""))


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Samples of a simulation. Shapes: ``t`` (M,); ``qbar``, ``qbar_d``, ``tau``, ``reference``
    (M, N_ACTUATED); ``kinetic``, ``potential``, ``work``, ``dissipated``, ``offset_work`` (M,) in J.

    ``work`` is ``W(t) = ∫ τ̄ᵀ q̄̇ dt`` and ``dissipated`` ``D(t) = ∫ PSM.dissipated_power(q̄̇) dt``
    (both integrated with the state by :func:`simulate`); ``offset_work`` is
    ``f_oᵀ (q̄(t) − q̄(0))``, the work against the constant friction offsets. ``reference`` is
    None for controllers without one. ``g0`` and ``limits`` are the plant's; ``transitions``
    counts the Coulomb events (velocity reversals, sticking, breakaway; see the module docstring).
    """

    t: np.ndarray
    qbar: np.ndarray
    qbar_d: np.ndarray
    tau: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    work: np.ndarray
    dissipated: np.ndarray
    offset_work: np.ndarray
    reference: np.ndarray | None
    violations: tuple[LimitViolation, ...]
    controller: str
    backend: str
    method: str
    rtol: float
    atol: float
    nfev: int
    wall_time: float
    success: bool
    message: str
    g0: np.ndarray
    limits: JointLimits
    transitions: int = 0

    @property
    def energy(self) -> np.ndarray:
        """``E = T + U`` (M,) [J]."""
        return self.kinetic + self.potential

    @property
    def energy_residual(self) -> np.ndarray:
        """Power-balance residual ``E(t) − E(0) − W(t) + D(t) + f_oᵀ(q̄(t) − q̄(0))`` (M,) [J]; zero for
        exact integration."""
        return self.energy - self.energy[0] - self.work + self.dissipated + self.offset_work

    @property
    def energy_drift(self) -> float:
        """``max_t |energy_residual|`` [J]."""
        return float(np.max(np.abs(self.energy_residual)))

    @property
    def energy_scale(self) -> float:
        """The energy exchanged in the run, ``max(max T, max |U − U(0)|, max |W|, max D)`` [J].

        The zero of U is arbitrary (CoMs at the RCM), so drift is relative to this,
        not to E itself.
        """
        return float(max(self.kinetic.max(), np.abs(self.potential - self.potential[0]).max(),
                         np.abs(self.work).max(), np.abs(self.dissipated).max(), np.abs(self.offset_work).max()))

    @property
    def relative_energy_drift(self) -> float:
        """``energy_drift / energy_scale`` (0 if nothing moved)."""
        drift, scale = self.energy_drift, self.energy_scale
        return 0.0 if drift == 0 else (drift / scale if scale > 0 else math.inf)

    @property
    def tracking_error(self) -> np.ndarray | None:
        """``q̄_r − q̄`` (M, N_ACTUATED), or None without a reference."""
        return None if self.reference is None else self.reference - self.qbar

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary of the run."""
        err = self.tracking_error
        return {
            "controller": self.controller, "backend": self.backend, "method": self.method,
            "rtol": self.rtol, "atol": self.atol, "duration": float(self.t[-1] - self.t[0]),
            "samples": int(self.t.size), "nfev": self.nfev, "wall_time": self.wall_time,
            "success": self.success, "message": self.message, "g0": self.g0.tolist(),
            "joints": list(self.limits.names),
            "qbar0": self.qbar[0].tolist(), "qbar_final": self.qbar[-1].tolist(),
            "qbar_d_final": self.qbar_d[-1].tolist(),
            "energy_initial": float(self.energy[0]), "energy_final": float(self.energy[-1]),
            "work_final": float(self.work[-1]), "dissipated_final": float(self.dissipated[-1]),
            "offset_work_final": float(self.offset_work[-1]), "energy_drift": self.energy_drift,
            "energy_scale": self.energy_scale, "relative_energy_drift": self.relative_energy_drift,
            "transitions": self.transitions,
            "final_error": None if err is None else err[-1].tolist(),
            "final_error_norm": None if err is None else float(np.linalg.norm(err[-1])),
            "max_error_norm": None if err is None else float(np.linalg.norm(err, axis=1).max()),
            "violations": [asdict(v) for v in self.violations],
        }

    def format_summary(self) -> str:
        """A few human-readable lines: solver, energy balance, final error, limit violations."""
        s = self.summary()
        units = ", ".join(UNITS)
        lines = [
            f"PSM simulation: controller {self.controller}, backend {self.backend}, {s['duration']:g} s, "
            f"{self.method} rtol {self.rtol:g} atol {self.atol:g}, g0 = {self.g0.tolist()} m/s²",
            f"solver: {'success' if self.success else 'FAILED: ' + self.message}, {self.nfev} dynamics evaluations, "
            f"{self.transitions} Coulomb transitions, {self.wall_time:.2f} s wall",
            f"energy: E(0) = {s['energy_initial']:.6g} J, E(end) = {s['energy_final']:.6g} J, "
            f"controller work W = {s['work_final']:.6g} J, dissipated by friction D = {s['dissipated_final']:.6g} J",
            f"energy balance: max |E − E(0) − W + D + f_o·Δq̄| = {self.energy_drift:.3e} J "
            f"(relative {self.relative_energy_drift:.2e} of {self.energy_scale:.4g} J exchanged)",
            f"final q̄ = [{', '.join(f'{x:.6g}' for x in self.qbar[-1])}] ({units})",
        ]
        if s["final_error"] is not None:
            lines.append(f"tracking error: final |e| = {s['final_error_norm']:.3e}, "
                         f"max |e| = {s['max_error_norm']:.3e} "
                         f"(e = [{', '.join(f'{x:.3e}' for x in s['final_error'])}])")
        if self.violations:
            lines.append(f"limit violations: {len(self.violations)}")
            lines += [f"  {v}" for v in self.violations]
        else:
            lines.append("limit violations: none")
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Limits
# ---------------------------------------------------------------------------------------------
def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i, j] (inclusive) of consecutive True entries."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _bounds(psm: PSM) -> list[tuple[int, str, float]]:
    """``(joint, "lower" | "upper", value)`` of every position limit, in event order."""
    return [(j, b, float(psm.limits.lower[j] if b == "lower" else psm.limits.upper[j]))
            for j in range(N_ACTUATED) for b in ("lower", "upper")]


def _sampled_violations(psm: PSM, t: np.ndarray, qbar: np.ndarray, j: int, bound: str, limit: float,
                        covered: np.ndarray) -> list[LimitViolation]:
    sign = -1.0 if bound == "lower" else 1.0
    ex_s = sign * (qbar[:, j] - limit)
    out = []
    for i, k2 in _runs((ex_s > 0) & ~covered):
        m = i + int(np.argmax(ex_s[i:k2 + 1]))
        out.append(LimitViolation(j, psm.limits.names[j], bound, limit, float(t[i]), float(t[k2]),
                                  bool(k2 == t.size - 1), float(ex_s[m]), float(t[m]), UNITS[j], "samples"))
    return out


def _position_violations(psm: PSM, sol: Any, t: np.ndarray, qbar: np.ndarray,
                         t_events: Sequence[Any]) -> list[LimitViolation]:
    """Intervals outside ``psm.limits`` from the located crossings, the dense output and the samples."""
    from scipy.optimize import minimize_scalar

    t0, t1 = float(t[0]), float(t[-1])
    out = []
    for k, (j, bound, limit) in enumerate(_bounds(psm)):
        sign = -1.0 if bound == "lower" else 1.0

        def excess(tt, j=j, sign=sign, limit=limit):
            return sign * (sol(tt)[j] - limit)

        cuts = np.unique(np.concatenate([[t0], np.asarray(t_events[k], dtype=float), [t1]]))
        intervals = []
        for a, b in zip(cuts[:-1], cuts[1:]):          # between two crossings the side is constant
            if b > a and excess(0.5 * (a + b)) > 0:
                if intervals and intervals[-1][1] == a:
                    intervals[-1][1] = b
                else:
                    intervals.append([a, b])
        for a, b in intervals:
            grid = np.linspace(a, b, 129)
            ex = excess(grid)
            i = int(np.argmax(ex))
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
            tm, em = grid[i], ex[i]
            if hi > lo:
                r = minimize_scalar(lambda s: -excess(s), bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-9 * max(1.0, abs(t1))})
                if -r.fun > em:
                    tm, em = float(r.x), float(-r.fun)
            out.append(LimitViolation(j, psm.limits.names[j], bound, limit, float(a), float(b), bool(b == t1),
                                      float(em), float(tm), UNITS[j]))
        # excursions inside one solver step (no sign change at step ends): from the samples
        covered = np.zeros(t.size, dtype=bool)
        for a, b in intervals:
            covered |= (t >= a) & (t <= b)
        out += _sampled_violations(psm, t, qbar, j, bound, limit, covered)
    return out


def _effort_violations(psm: PSM, t: np.ndarray, tau: np.ndarray) -> list[LimitViolation]:
    out = []
    for j in range(N_ACTUATED):
        limit = float(psm.limits.effort[j])
        ex = np.abs(tau[:, j]) - limit
        for i, k in _runs(ex > 0):
            m = i + int(np.argmax(ex[i:k + 1]))
            out.append(LimitViolation(j, psm.limits.names[j], "effort", limit, float(t[i]), float(t[k]),
                                      bool(k == t.size - 1), float(ex[m]), float(t[m]), EFFORT_UNITS[j], "samples"))
    return out


# ---------------------------------------------------------------------------------------------
# The closed loop, its Coulomb discontinuities, and the integration
# ---------------------------------------------------------------------------------------------
class _ClosedLoop:
    """The closed-loop vector field ``q̄̈ = FD(q̄, q̄̇, u(t, q̄, q̄̇))`` and its sticking modes.

    ``held`` (sorted joint indices) are joints stuck at ``q̄̇_j = 0``. The field is affine in
    the Coulomb sign values ``σ`` of those joints (plant and controller alike), so with
    ``f0`` the field at ``q̄̇_held = 0`` (``sign(0) = 0``) and ``G`` its one-sided differences,
    ``f(σ) = f0 + G σ``; Filippov's sliding field takes the σ that makes ``q̄̈_held = 0``.

    ``sides`` maps each moving joint with Coulomb friction to the sign of its velocity in the
    current piece. Past ``q̄̇_j = 0`` (inside the solver step that the event then truncates)
    the field is continued smoothly: the plant's Coulomb force keeps ``f_c,j · side_j`` (the
    difference is added to the actuator forces given to ``forward_dynamics``, which is
    affine in them) and the controller sees ``q̄̇_j`` held at ``side_j · 0⁺``. Without this the
    solver would reject every step that crosses the discontinuity and stall in front of it.
    """

    def __init__(self, psm: PSM, dyn: Any, control: Callable[[float, np.ndarray, np.ndarray], np.ndarray]) -> None:
        self.dyn, self.control = dyn, control
        self.coulomb = np.array(psm.actuation.coulomb, dtype=float)
        self.sticky = tuple(int(j) for j in np.flatnonzero(self.coulomb > 0))
        self.sides: dict[int, float] = {}
        self.evaluations = 0
        self._cache: dict[tuple, tuple] = {}

    def accel(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q̄̈, τ̄)`` of the unconstrained closed loop (continued past zero for :attr:`sides`)."""
        seen, push = qd, None
        for j, side in self.sides.items():
            if qd[j] * side <= 0:                               # past the zero the event will locate
                if push is None:
                    seen, push = qd.copy(), np.zeros(N_ACTUATED)
                seen[j] = side * _ONE_SIDED
                push[j] = self.coulomb[j] * (np.sign(qd[j]) - side)
        tau = self.control(t, q, seen)
        qdd = np.asarray(self.dyn.forward_dynamics(q, qd, tau if push is None else tau + push), dtype=float)
        self.evaluations += 1
        if qdd.shape != (N_ACTUATED,) or not np.all(np.isfinite(qdd)):
            raise FloatingPointError(f"forward dynamics gave non-finite accelerations {qdd} at t = {t:g} s, q̄ = {q}")
        return qdd, tau

    def excess_dissipation(self, qd: np.ndarray) -> float:
        """Friction power of the continuation minus :meth:`PSM.dissipated_power` (zero before a zero)."""
        return float(sum(self.coulomb[j] * (side * qd[j] - abs(qd[j])) for j, side in self.sides.items()))

    def _one_sided(self, t: float, q: np.ndarray, qd: np.ndarray, j: int, side: float,
                   held: Sequence[int]) -> np.ndarray:
        v = qd.copy()
        v[j] = side * _ONE_SIDED
        return self.sliding(t, q, v, held)[0] if held else self.accel(t, q, v)[0]

    def sliding(self, t: float, q: np.ndarray, qd: np.ndarray,
                held: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """``(q̄̈, τ̄, σ, G_held)`` with the joints ``held`` at zero velocity; σ None if it has no solution.

        Results are cached per point: the solver's right-hand side and the breakaway events are
        evaluated at the same step ends.
        """
        held = list(held)
        qd = qd.copy()
        qd[held] = 0.0
        key = (t, q.tobytes(), qd.tobytes(), tuple(held), tuple(sorted(self.sides.items())))
        if key in self._cache:
            return self._cache[key]
        if len(self._cache) > 16:
            self._cache.clear()
        out = self._sliding(t, q, qd, held)
        self._cache[key] = out
        return out

    def _sliding(self, t: float, q: np.ndarray, qd: np.ndarray,
                 held: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        f0, tau = self.accel(t, q, qd)
        G = np.zeros((N_ACTUATED, len(held)))
        if not held:
            return f0, tau, np.zeros(0), G
        for i, j in enumerate(held):
            up, dn = qd.copy(), qd.copy()
            up[j], dn[j] = _ONE_SIDED, -_ONE_SIDED
            G[:, i] = 0.5 * (self.accel(t, q, up)[0] - self.accel(t, q, dn)[0])
        try:
            sigma = np.linalg.solve(G[held, :], -f0[held])
        except np.linalg.LinAlgError:
            return f0, tau, None, G
        if not np.all(np.isfinite(sigma)):
            return f0, tau, None, G
        qdd = f0 + G @ sigma
        qdd[held] = 0.0
        return qdd, tau, sigma, G

    def classify(self, t: float, q: np.ndarray, qd: np.ndarray, candidates: Sequence[int]) -> list[int]:
        """The joints among ``candidates`` (at zero velocity) that stick: the largest set whose sliding
        field exists with attracting sides (``G_jj < 0``) and ``|σ_j| ≤ 1``; the others slip."""
        held = sorted(candidates)
        while held:
            _, _, sigma, G = self.sliding(t, q, qd, held)
            diag = G[held, np.arange(len(held))]
            if sigma is None:
                score = diag                                     # drop the least attracting
            else:
                score = np.where(diag < 0, np.abs(sigma) - (1.0 + STICK_TOL), np.inf)
            if sigma is not None and np.all(score <= 0):
                break
            held.pop(int(np.argmax(score)))
        return held

    def direction(self, t: float, q: np.ndarray, qd: np.ndarray, j: int, held: Sequence[int]) -> float:
        """+1 or −1: the side to which joint ``j`` (at zero velocity, not held) moves off."""
        a_up = self._one_sided(t, q, qd, j, +1.0, held)[j]
        a_dn = self._one_sided(t, q, qd, j, -1.0, held)[j]
        if a_up > 0 and a_dn >= 0:
            return 1.0
        if a_dn < 0 and a_up <= 0:
            return -1.0
        if a_up > 0 and a_dn < 0:                            # repelling: the stronger side
            return 1.0 if a_up >= -a_dn else -1.0
        return 1.0 if a_up + a_dn >= 0 else -1.0             # both sides attract (borderline sticking)


class _Piecewise:
    """Dense output of consecutive solver segments: ``sol(t)`` (dim,) or (dim, M)."""

    def __init__(self, pieces: Sequence[tuple[float, Any]]) -> None:
        self.starts = np.array([p[0] for p in pieces])
        self.fns = [p[1] for p in pieces]

    def __call__(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t)
        k = np.clip(np.searchsorted(self.starts, tt, side="right") - 1, 0, len(self.fns) - 1)
        out = None
        for i in np.unique(k):
            m = k == i
            part = np.asarray(self.fns[i](tt[m]))
            if out is None:
                out = np.empty((part.shape[0], tt.size))
            out[:, m] = part
        return out[:, 0] if t.ndim == 0 else out


def _check_positive(name: str, value: Any) -> float:
    x = as_finite_scalar(name, value)
    if x <= 0:
        raise ValueError(f"{name} must be > 0; got {x}")
    return x


STIFFNESS_STEP = 1e-7      # relative step of the finite-difference Jacobian of the closed loop
STIFFNESS_SPEED = 1e-3     # rad/s, m/s: |q̄̇| below which the Jacobian is taken at this speed (off Coulomb's step)


def _check_stiffness(loop: Any, q0: np.ndarray, qd0: np.ndarray, duration: float, method: str) -> None:
    """Refuse, up front, a run that would not finish: the closed loop's fastest rate
    λ = max |eig ∂(q̄̇, q̄̈)/∂(q̄, q̄̇)| at the start (central differences, at a velocity off
    Coulomb friction's step) needs about ``duration · λ / 4`` steps of an explicit Runge–Kutta method
    (its stability limit; the implicit ones, which scipy drives from Python, are no faster here),
    e.g. PD gains of 1e12. The limit is ``integration_steps`` (README "Input limits")."""
    n = len(q0)
    qd = np.where(np.abs(qd0) < STIFFNESS_SPEED, STIFFNESS_SPEED, qd0)
    y = np.concatenate([q0, qd])

    def f(v: np.ndarray) -> np.ndarray:
        return np.concatenate([v[n:], loop.accel(0.0, v[:n], v[n:])[0]])

    J = np.empty((2 * n, 2 * n))
    for i in range(2 * n):
        h = STIFFNESS_STEP * max(1.0, abs(y[i]))
        e = np.zeros(2 * n)
        e[i] = h
        J[:, i] = (f(y + e) - f(y - e)) / (2 * h)
    if not np.all(np.isfinite(J)):
        return
    rate = float(np.max(np.abs(np.linalg.eigvals(J))))
    steps = duration * rate / 4
    if steps > limit_value("integration_steps"):
        check_limit("integration_steps", math.ceil(steps),
                    f"the closed loop is stiff (fastest rate {rate:.3g} 1/s; lower the gains): {method} needs "
                    "a number of steps")


def simulate(psm: PSM, controller: Callable[[float, np.ndarray, np.ndarray], Any], qbar0: Any,
             qbar_d0: Any = None, duration: float = 1.0, *, backend: str | Dynamics | None = None,
             method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12, max_step: float = math.inf,
             sample_rate: float = 200.0, progress: bool | None = None) -> SimulationResult:
    """Integrate ``(B̄ + I_a) q̄̈ = τ̄ − f(q̄̇) − C̄ q̄̇ − ḡ`` (``psm``'s forward dynamics) with ``τ̄ = controller(t, q̄, q̄̇)``.

    Parameters
    ----------
    psm : the plant (geometry, bodies, inertials, actuation, gravity ``g0`` in frame 0, limits).
    controller : callable ``(t [s], q̄ (N_ACTUATED,), q̄̇ (N_ACTUATED,)) -> τ̄ (N_ACTUATED,)``
        [N·m, N]; a :class:`Controller` also provides the reference for the tracking error.
    qbar0, qbar_d0 : initial state (N_ACTUATED,) [rad, m] and [rad/s, m/s] (default at rest).
    duration : simulated time [s] (> 0).
    backend : None (default: ``psm`` itself, its own evaluator, :attr:`PSM.backend`), a name in
        :data:`BACKENDS`, or an object with ``forward_dynamics``. ``"mujoco"``
        hands the run to ``dvrk_model.mjcf.simulate_mujoco(psm, controller, qbar0, qbar_d0,
        duration, sample_rate=, progress=)``, which returns a :class:`SimulationResult`
        (``method``, ``rtol``, ``atol``, ``max_step`` do not apply to it).
    method, rtol, atol, max_step : passed to :func:`scipy.integrate.solve_ivp`
        (``method`` in :data:`METHODS`; the default DOP853 is 8th-order explicit,
        apt for this non-stiff system at tight tolerances).
    sample_rate : output samples per second [Hz] (from the solver's dense output).
    progress : show a tqdm bar on stderr (None: only on a terminal, after 2 s).

    Returns a :class:`SimulationResult`. Joint-limit violations are reported in
    it; they do not change the motion. Coulomb friction: see the module docstring
    (velocity zeros located as events, sticking by Filippov's sliding field).

    >>> arm = PSM(g0=(0, 0, 0))
    >>> r = simulate(arm, ZeroTorque(), [0, 0, 0.1], [0.5, 0, 0], duration=0.2, progress=False)
    >>> bool(r.energy_drift < 1e-10), r.violations
    (True, ())
    """
    from scipy.integrate import solve_ivp

    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    if not callable(controller):
        raise ValueError(f"controller must be callable (t, qbar, qbar_d) -> tau; got {type(controller).__name__}")
    q0 = as_float_array("qbar0", qbar0, (N_ACTUATED,))
    qd0 = _zeros() if qbar_d0 is None else as_float_array("qbar_d0", qbar_d0, (N_ACTUATED,))
    duration = _check_positive("duration", duration)
    rtol, atol = _check_positive("rtol", rtol), _check_positive("atol", atol)
    sample_rate = _check_positive("sample_rate", sample_rate)
    check_limit("duration", duration, "duration")
    check_limit("output_samples", math.ceil(duration * sample_rate) + 1, "output samples (duration × sample_rate + 1)")
    if not (isinstance(max_step, (int, float)) and max_step > 0):
        raise ValueError(f"max_step must be > 0 s; got {max_step!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if backend is None:
        backend_name, dyn = psm.backend, psm
    elif isinstance(backend, str):
        if backend == "mujoco":
            return _mujoco_simulator()(psm, controller, q0, qd0, duration, sample_rate=sample_rate, progress=progress)
        dyn = dynamics_backend(psm, backend)
        backend_name = dyn.backend if isinstance(dyn, PSM) else backend
    elif hasattr(backend, "forward_dynamics"):
        backend_name, dyn = type(backend).__name__, backend
    else:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)} or have forward_dynamics; got {backend!r}")

    from tqdm import tqdm

    bar = tqdm(total=duration, unit="s", desc="simulating", file=sys.stderr, leave=False,
               disable=(None if progress is None else not progress), delay=2.0 if progress is None else 0.0,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]")
    reached = [0.0]

    def control(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        tau = np.asarray(controller(t, q, qd), dtype=float)
        if tau.shape != (N_ACTUATED,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"controller must return {N_ACTUATED} finite joint forces; got {tau!r} at t = {t:g} s")
        return tau

    loop = _ClosedLoop(psm, dyn, control)
    bounds = _bounds(psm)

    def segment(held: list[int], moving: dict[int, float]) -> tuple[Callable, list, list]:
        """RHS and events of one smooth piece: ``held`` joints stuck, ``moving`` sticky joints → their side."""

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            q, qd = y[_Q], y[_V].copy()
            if held:
                qd[held] = 0.0
                qdd, tau, _, _ = loop.sliding(t, q, qd, held)
            else:
                qdd, tau = loop.accel(t, q, qd)
            if t > reached[0]:
                bar.update(min(t, duration) - reached[0])
                reached[0] = min(t, duration)
            power = float(psm.dissipated_power(qd)) + loop.excess_dissipation(qd)
            return np.concatenate([qd, qdd, [tau @ qd, power]])

        events: list[Callable] = [lambda t, y, j=j, lim=lim: y[j] - lim for j, _, lim in bounds]
        kinds: list[tuple[str, int]] = []
        for j, side in moving.items():                   # a sliding joint's velocity reaches zero
            def stop(t: float, y: np.ndarray, j: int = j) -> float:
                return y[N + j]

            stop.terminal, stop.direction = True, -side
            events.append(stop)
            kinds.append(("stop", j))
        for i, j in enumerate(held):                     # a stuck joint's friction saturates

            def slip(t: float, y: np.ndarray, i: int = i) -> float:
                sigma = loop.sliding(t, y[_Q], y[_V], held)[2]
                return 1.0 if sigma is None else abs(sigma[i]) - (1.0 + STICK_TOL)

            slip.terminal, slip.direction = True, 1.0
            events.append(slip)
            kinds.append(("slip", j))
        return rhs, events, kinds

    def sides(t: float, y: np.ndarray, held: list[int]) -> dict[int, float]:
        qd = y[_V]
        return {j: (float(np.sign(qd[j])) if qd[j] != 0 else loop.direction(t, y[_Q], qd, j, held))
                for j in loop.sticky if j not in held}

    _check_stiffness(loop, q0, qd0, duration, method)
    start = time.perf_counter()
    y0 = np.concatenate([q0, qd0, [0.0, 0.0]])
    t0, y_first = 0.0, y0.copy()
    pieces: list[tuple[float, Any]] = []
    limit_times: list[list[float]] = [[] for _ in bounds]
    transitions, status, message = 0, 0, ""
    try:
        held = loop.classify(t0, y0[_Q], y0[_V], [j for j in loop.sticky if y0[N + j] == 0])
        while True:
            loop.sides = {}
            moving = sides(t0, y0, held)
            rhs, events, kinds = segment(held, moving)
            loop.sides = moving
            sol = solve_ivp(rhs, (t0, duration), y0, method=method, rtol=rtol, atol=atol, max_step=max_step,
                            dense_output=True, events=events)
            if sol.t.size >= 2 and sol.t[-1] > sol.t[0]:
                pieces.append((float(sol.t[0]), sol.sol))
            for k in range(len(bounds)):
                limit_times[k] += [float(x) for x in sol.t_events[k]]
            status, message = int(sol.status), str(sol.message)
            t0, y0 = float(sol.t[-1]), sol.y[:, -1].copy()
            loop.sides = {}
            if status != 1:                                  # end reached (0) or the solver failed (−1)
                break
            transitions += 1
            candidates, forced = set(held), set()
            for (kind, j), te in zip(kinds, sol.t_events[len(bounds):]):
                if len(te):
                    if kind == "stop":
                        candidates.add(j)
                    else:                                    # breakaway: it slips, whatever rounding says
                        candidates.discard(j)
                        forced.add(j)
            y0[[N + j for j in sorted(candidates | forced)]] = 0.0
            if t0 >= duration:
                status, message = 0, "The solver successfully reached the end of the integration interval."
                break
            if transitions >= MAX_TRANSITIONS:
                status, message = -1, (f"more than {MAX_TRANSITIONS} Coulomb transitions (stick-slip chatter) by "
                                       f"t = {t0:.6g} s")
                break
            held = loop.classify(t0, y0[_Q], y0[_V], sorted(candidates))
    finally:
        bar.close()
    wall = time.perf_counter() - start
    if not pieces:
        raise FloatingPointError(f"the solver made no step from t = 0: {message}")

    dense = _Piecewise(pieces)
    n = max(2, int(math.ceil(t0 * sample_rate)) + 1)
    t = np.linspace(0.0, t0, n)
    y = dense(t).T
    y[0], y[-1] = y_first, y0                              # exact end points, not interpolated
    q, qd = y[:, _Q], y[:, _V]
    tau = np.array([control(ti, qi, qdi) for ti, qi, qdi in zip(t, q, qd)])
    ref_fn = getattr(controller, "reference", None)
    ref = None if ref_fn is None else ref_fn(t)
    ref = None if ref is None else np.array(np.broadcast_to(ref, q.shape), dtype=float)
    violations = _position_violations(psm, dense, t, q, limit_times) + _effort_violations(psm, t, tau)
    violations.sort(key=lambda v: (v.t_start, v.joint))
    return SimulationResult(
        t=t, qbar=q, qbar_d=qd, tau=tau, kinetic=psm.kinetic_energy(q, qd), potential=psm.potential_energy(q),
        work=y[:, _W], dissipated=y[:, _D], offset_work=(q - q[0]) @ psm.actuation.offset, reference=ref,
        violations=tuple(violations), controller=getattr(controller, "name", type(controller).__name__),
        backend=backend_name, method=method, rtol=rtol, atol=atol, nfev=loop.evaluations, wall_time=wall,
        success=status == 0, message=message, g0=np.array(psm.g0, dtype=float), limits=psm.limits,
        transitions=transitions)


def result_from_samples(psm: PSM, controller: Callable[[float, np.ndarray, np.ndarray], Any], t: Any, qbar: Any,
                        qbar_d: Any, *, backend: str, method: str = "", work: Any = None, dissipated: Any = None,
                        nfev: int = 0, wall_time: float = 0.0, success: bool = True, message: str = "",
                        rtol: float = math.nan, atol: float = math.nan, transitions: int = 0) -> SimulationResult:
    """A :class:`SimulationResult` from sampled states of another integrator (e.g. MuJoCo).

    ``t`` (M,) increasing [s], ``qbar``, ``qbar_d`` (M, N_ACTUATED). ``τ̄`` is the controller at
    the samples; ``work`` and ``dissipated`` (M,), if not given, are the trapezoid rule on the
    sampled ``τ̄ᵀ q̄̇`` and ``PSM.dissipated_power(q̄̇)`` (second order in the sample period, so
    the power balance then measures the sampling as well as the integration). Limit
    violations come from the samples only (``located="samples"``).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"t must be a 1-d array of at least 2 finite increasing times [s]; got shape {t.shape}")
    q = as_float_array("qbar", qbar, (t.size, N_ACTUATED))
    qd = as_float_array("qbar_d", qbar_d, (t.size, N_ACTUATED))
    tau = np.array([np.asarray(controller(ti, qi, qdi), dtype=float) for ti, qi, qdi in zip(t, q, qd)])
    tau = as_float_array("controller output", tau, (t.size, N_ACTUATED))

    def trapezoid(p: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))])

    W = trapezoid(np.einsum("ij,ij->i", tau, qd)) if work is None else as_float_array("work", work, (t.size,))
    D = (trapezoid(np.asarray(psm.dissipated_power(qd))) if dissipated is None
         else as_float_array("dissipated", dissipated, (t.size,)))
    ref_fn = getattr(controller, "reference", None)
    ref = None if ref_fn is None else ref_fn(t)
    ref = None if ref is None else np.array(np.broadcast_to(ref, q.shape), dtype=float)
    none = np.zeros(t.size, dtype=bool)
    violations = [v for j, b, lim in _bounds(psm) for v in _sampled_violations(psm, t, q, j, b, lim, none)]
    violations += _effort_violations(psm, t, tau)
    violations.sort(key=lambda v: (v.t_start, v.joint))
    return SimulationResult(
        t=t, qbar=q, qbar_d=qd, tau=tau, kinetic=psm.kinetic_energy(q, qd), potential=psm.potential_energy(q),
        work=W, dissipated=D, offset_work=(q - q[0]) @ psm.actuation.offset, reference=ref,
        violations=tuple(violations), controller=getattr(controller, "name", type(controller).__name__),
        backend=backend, method=method, rtol=rtol, atol=atol, nfev=int(nfev), wall_time=float(wall_time),
        success=bool(success), message=message, g0=np.array(psm.g0, dtype=float), limits=psm.limits,
        transitions=int(transitions))


# ---------------------------------------------------------------------------------------------
# Plot
# ---------------------------------------------------------------------------------------------
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def _label(j: int) -> str:
    return f"q̄{str(j + 1).translate(_SUBSCRIPTS)} {ACTUATED[j]}"


def plot_result(result: SimulationResult, path: str, *, title: str | None = None) -> str:
    """Panels: the joints (one panel per joint unit, with reference and limits), tracking error, joint
    forces, energies, power-balance residual. Written atomically (PNG, or any format matplotlib knows
    by suffix)."""
    from .draw import new_figure, save_figure

    r, limits = result, result.limits
    groups: dict[str, list[int]] = {}
    for j, u in enumerate(UNITS):
        groups.setdefault(u, []).append(j)
    G = len(groups)
    fig = new_figure(figsize=(12, 10.5))
    grid = fig.add_gridspec(3, 2 * G)
    top = [fig.add_subplot(grid[0, 2 * g:2 * g + 2]) for g in range(G)]
    mid = [fig.add_subplot(grid[1, :G], sharex=top[0]), fig.add_subplot(grid[1, G:], sharex=top[0])]
    low = [fig.add_subplot(grid[2, :G], sharex=top[0]), fig.add_subplot(grid[2, G:], sharex=top[0])]
    color = [f"C{j}" for j in range(N_ACTUATED)]

    for ax, (unit, joints) in zip(top, groups.items()):
        for j in joints:
            ax.plot(r.t, r.qbar[:, j], color=color[j], label=_label(j))
            if r.reference is not None:
                ax.plot(r.t, r.reference[:, j], color=color[j], ls="--", lw=1, label=f"{_label(j)} reference")
            for lim in (limits.lower[j], limits.upper[j]):
                ax.axhline(lim, color=color[j], ls=":", lw=0.8)
        ax.set_ylabel(f"[{unit}]")
        ax.set_title(f"{' and '.join(ACTUATED[j] for j in joints)} (dotted: joint limits)")
        ax.legend(fontsize=8, loc="best")

    ax = mid[0]
    if r.tracking_error is not None:
        err = np.abs(r.tracking_error)
        for j in range(N_ACTUATED):
            ax.semilogy(r.t, np.maximum(err[:, j], 1e-17), color=color[j], label=f"|e{j + 1}| [{UNITS[j]}]")
        ax.set_title("tracking error |q̄_ref − q̄|")
    else:
        dev = np.abs(r.qbar - r.qbar[0])
        for j in range(N_ACTUATED):
            ax.semilogy(r.t, np.maximum(dev[:, j], 1e-17), color=color[j], label=f"|Δq̄{j + 1}| [{UNITS[j]}]")
        ax.set_title("deviation from the initial pose |q̄ − q̄(0)|")
    ax.legend(fontsize=8, loc="best")

    ax = mid[1]
    for j in range(N_ACTUATED):
        ax.plot(r.t, r.tau[:, j], color=color[j], label=f"τ̄{j + 1} [{EFFORT_UNITS[j]}]")
    ax.set_title("joint forces of the controller")
    ax.legend(fontsize=8, loc="best")

    ax = low[0]
    ax.plot(r.t, r.kinetic, label="kinetic T")
    ax.plot(r.t, r.potential - r.potential[0], label="potential U − U(0)")
    ax.plot(r.t, r.work, ls="--", label="controller work W")
    if np.any(r.dissipated) or np.any(r.offset_work):
        ax.plot(r.t, r.dissipated, ls="-.", label="dissipated by friction D")
    ax.plot(r.t, r.energy - r.energy[0], color="k", lw=0.8, label="E − E(0)")
    ax.set_ylabel("energy [J]")
    ax.set_xlabel("t [s]")
    ax.set_title("energy")
    ax.legend(fontsize=8, loc="best")

    ax = low[1]
    ax.plot(r.t, r.energy_residual, color="k")
    ax.set_ylabel("[J]")
    ax.set_xlabel("t [s]")
    ax.set_title(f"power balance E − E(0) − W + D  (max {r.energy_drift:.1e} J, "
                 f"relative {r.relative_energy_drift:.1e})")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))

    for a in fig.axes:
        a.grid(True, alpha=0.3)
    head = title or (f"PSM simulation — controller {r.controller}, backend {r.backend}, "
                     f"{r.method} rtol {r.rtol:g}, g0 = {np.round(r.g0, 3).tolist()} m/s²")
    if r.violations:
        head += f"\n{len(r.violations)} limit violation(s), first: {r.violations[0]}"
    fig.suptitle(head, fontsize=10)
    return save_figure(fig, path)


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
#: Command-line defaults per actuated joint (rad or m; sine amplitudes likewise).
CLI_DEFAULTS = {
    "qbar0": {"yaw": 0.0, "pitch": 0.0, "insertion": 0.1},
    "target": {"yaw": 0.4, "pitch": 0.3, "insertion": 0.15},
    "amplitude": {"yaw": 0.4, "pitch": 0.3, "insertion": 0.05},
}


def _defaults(key: str) -> list[float]:
    return [CLI_DEFAULTS[key][name] for name in ACTUATED]


def _build_controller(args: argparse.Namespace, model: Dynamics) -> Controller:
    if args.controller == "none":
        return ZeroTorque()
    if args.controller == "gravity":
        return GravityCompensation(model)
    target = np.array(args.target)
    if args.controller == "pd":
        return PDGravity(model, target, kp=args.kp, kd=args.kd)
    if args.trajectory == "sine":
        traj: Trajectory = Sinusoid(args.qbar0, args.amplitude, args.frequency)
    else:
        traj = Quintic(args.qbar0, target, duration=args.duration / 2 if args.move_time is None else args.move_time)
    return ComputedTorque(model, traj, omega=args.omega)


def _joint_metavar(prefix: str) -> tuple[str, ...]:
    return tuple(f"{prefix}{j + 1}" for j in range(N_ACTUATED))


def _units(per_unit: str) -> str:
    return ", ".join(per_unit.format(u) for u in UNITS)


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{x:g}" for x in values)


def _parser() -> argparse.ArgumentParser:
    from ._cli import OneLineParser, finite_float, positive_float

    joints = ", ".join(f"{n} [{u}]" for n, u in zip(ACTUATED, UNITS))
    p = OneLineParser(prog="python -m dvrk_model.simulate",
                      description="Simulate the PSM (without wrist) under a controller; print a summary, "
                                  "optionally plot it. Joint-limit violations are reported, not prevented.")
    p.add_argument("--controller", choices=CONTROLLERS, default="none",
                   help="none: zero torque; gravity: gravity compensation; pd: PD + gravity compensation to "
                        "--target; ctc: computed torque tracking --trajectory (default: none)")
    p.add_argument("--duration", type=positive_float, default=2.0, help="simulated time [s] (default 2)")
    p.add_argument("--qbar0", type=finite_float, nargs=N_ACTUATED, default=_defaults("qbar0"),
                   metavar=_joint_metavar("Q"), help=f"initial q̄: {joints} (default {_fmt(_defaults('qbar0'))})")
    p.add_argument("--qbar-d0", type=finite_float, nargs=N_ACTUATED, default=[0.0] * N_ACTUATED,
                   metavar=_joint_metavar("V"), help=f"initial q̄̇ [{_units('{}/s')}] (default 0)")
    p.add_argument("--target", type=finite_float, nargs=N_ACTUATED, default=_defaults("target"),
                   metavar=_joint_metavar("Q"),
                   help=f"pd set point, or end of the ctc quintic (default {_fmt(_defaults('target'))})")
    p.add_argument("--kp", type=finite_float, nargs=N_ACTUATED, default=list(DEFAULT_KP), metavar=_joint_metavar("K"),
                   help=f"pd stiffness [{', '.join(f'N·m/{u}' if u == 'rad' else f'N/{u}' for u in UNITS)}] "
                        f"(default {_fmt(DEFAULT_KP)})")
    p.add_argument("--kd", type=finite_float, nargs=N_ACTUATED, default=list(DEFAULT_KD), metavar=_joint_metavar("D"),
                   help=f"pd damping (default {_fmt(DEFAULT_KD)})")
    p.add_argument("--trajectory", choices=("sine", "quintic"), default="sine",
                   help="ctc reference: sine about --qbar0, or quintic from --qbar0 to --target (default sine)")
    p.add_argument("--amplitude", type=finite_float, nargs=N_ACTUATED, default=_defaults("amplitude"),
                   metavar=_joint_metavar("A"),
                   help=f"sine amplitudes [{', '.join(UNITS)}] (default {_fmt(_defaults('amplitude'))})")
    p.add_argument("--frequency", type=positive_float, default=0.5, help="sine frequency [Hz] (default 0.5)")
    p.add_argument("--move-time", type=positive_float, default=None, help="quintic duration [s] (default duration/2)")
    p.add_argument("--omega", type=positive_float, default=10.0,
                   help="ctc error bandwidth: Kp = ω², Kd = 2ω (default 10 rad/s)")
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="dynamics backend (default auto: the fastest the installation has, PSM(backend='auto'))")
    p.add_argument("--bodies", choices=BODY_SETS, default=None,
                   help="the arm's bodies: dvrk (the real mechanism, default) or notes (the notes' 5-link chain)")
    p.add_argument("--params", metavar="FILE", default=None,
                   help="parameter file (TOML/JSON, dvrk_model.params): geometry, bodies, inertials, friction, "
                        "limits, g0")
    p.add_argument("--no-gravity", action="store_true", help="g0 = 0")
    p.add_argument("--g0", type=finite_float, nargs=3, default=None, metavar=("GX", "GY", "GZ"),
                   help=f"gravity in frame 0 [m/s²] (default: the parameter file's, else {_fmt(DEFAULT_G0)})")
    p.add_argument("--method", choices=METHODS, default="DOP853", help="solve_ivp method (default DOP853)")
    p.add_argument("--rtol", type=positive_float, default=1e-10, help="relative tolerance (default 1e-10)")
    p.add_argument("--atol", type=positive_float, default=1e-12, help="absolute tolerance (default 1e-12)")
    p.add_argument("--tight", action="store_true", help="rtol 1e-12, atol 1e-14")
    p.add_argument("--sample-rate", type=positive_float, default=200.0, help="output samples per second (default 200)")
    p.add_argument("--plot", metavar="PNG", help="write the plot there")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _plant(args: argparse.Namespace) -> PSM:
    """The simulated arm from ``--params``, ``--bodies``, ``--g0``, ``--no-gravity``."""
    backend = args.backend if args.backend in PSM_BACKENDS else "auto"
    if args.params is not None:
        from .params import load_params

        arm = load_params(args.params)
    else:
        arm = PSM(bodies=args.bodies or "dvrk", backend=backend)
    if args.no_gravity or args.g0 is not None:
        g0 = (0.0, 0.0, 0.0) if args.no_gravity else args.g0
        arm = PSM(arm.geometry, arm.links, g0, arm.limits, bodies=arm.body_set, actuation=arm.actuation,
                  backend=backend)
    return arm


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; exit 0 on a completed run, 2 on bad arguments, 1 if the solver failed."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.tight:
        args.rtol, args.atol = 1e-12, 1e-14
    if args.no_gravity and args.g0 is not None:
        parser.error("--no-gravity and --g0 exclude each other")
    if args.params is not None and args.bodies is not None:
        parser.error("--params and --bodies exclude each other (the file has a bodies key)")
    try:
        if args.plot:
            from ._io import check_output_path

            check_output_path(args.plot, inputs=[args.params] if args.params else [])
        psm = _plant(args)
        # the controllers get a perfect model: the plant in the same backend (MuJoCo: the package's own)
        model = psm if args.backend == "mujoco" else dynamics_backend(psm, args.backend)
        controller = _build_controller(args, model)
        result = simulate(psm, controller, args.qbar0, args.qbar_d0, args.duration, backend=args.backend,
                          method=args.method, rtol=args.rtol, atol=args.atol, sample_rate=args.sample_rate,
                          progress=False if args.quiet else None)
        if args.plot:
            plot_result(result, args.plot)
    except (ValueError, BackendUnavailable, OSError) as exc:
        parser.error(str(exc).splitlines()[0])
    except FloatingPointError as exc:          # the motion itself broke down (e.g. a singular B̄)
        print(f"{parser.prog}: simulation failed: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result.summary(), indent=2))
    else:
        print(result.format_summary())
        if args.plot:
            print(f"plot written to {args.plot}")
    return 0 if result.success else 1


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
