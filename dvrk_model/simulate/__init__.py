"""Simulation of the PSM, ``(B̄ + I_a) q̄̈ = τ̄ − f(q̄̇) − C̄ q̄̇ − ḡ``, under a controller ``τ̄ = u(t, q̄, q̄̇)``.

Source: docs/model.md §8–§9 (the notes' "simulation block"), §7 and §10 (the tree of bodies, joint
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
reduced by virtual work (docs/model.md §8), with each actuated joint's rotor inertia ``I_a`` and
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
step and stalls. So the integrator does not step across it. For every joint with ``f_c > 0`` (or
with an extra friction term that steps at zero velocity, ``stribeck``, ``coulomb_position``,
``coulomb_quadratic``: the step is then ``f_c + c_St + c_1 q̄ + c_2 q̄²`` at the joint's position)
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
(``"auto"``, ``"compiled"``, ``"generated"``, ``"newton-euler"``, ``"pinocchio"``: ``PSM(backend=...)``
copies of the plant, one registry, :mod:`dvrk_model.evaluators`) and ``"mujoco"`` (the MJCF of :mod:`dvrk_model.mjcf` in MuJoCo,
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


The package: :mod:`~dvrk_model.simulate.common` (names and constants), :mod:`~dvrk_model.simulate.backends`,
:mod:`~dvrk_model.simulate.controllers`, :mod:`~dvrk_model.simulate.integrate` (:func:`simulate`),
:mod:`~dvrk_model.simulate.plot`, :mod:`~dvrk_model.simulate.cli`; the result: :mod:`dvrk_model.sim_result`.
"""

from ..sim_result import LimitViolation, SimulationResult, result_from_samples
from .common import BACKENDS, CONTROLLERS, MAX_TRANSITIONS, METHODS, N, _ONE_SIDED, STICK_TOL  # noqa: F401
from .backends import BackendUnavailable, Dynamics, dynamics_backend, _mujoco_simulator, _zeros  # noqa: F401
from .controllers import ComputedTorque, Controller, DEFAULT_KD, DEFAULT_KP, _gain, GravityCompensation, PD_GAINS, PDGravity, _per_joint, Quintic, Sinusoid, _static_load, _times, Trajectory, ZeroTorque  # noqa: F401
from .integrate import _check_positive, _check_stiffness, _checked_controller, _ClosedLoop, _integrate, _Piecewise, _position_violations, _Run, _sampled_result, _segment, _sides, simulate, STIFFNESS_SPEED, STIFFNESS_STEP  # noqa: F401
from .plot import _label, plot_result, _SUBSCRIPTS  # noqa: F401
from .cli import _build_controller, CLI_DEFAULTS, _defaults, _fmt, _joint_metavar, main, _parser, _plant, _units  # noqa: F401

__all__ = [
    "BACKENDS",
    "CONTROLLERS",
    "METHODS",
    "MAX_TRANSITIONS",
    "Dynamics",
    "BackendUnavailable",
    "dynamics_backend",
    "Controller",
    "ZeroTorque",
    "GravityCompensation",
    "PDGravity",
    "ComputedTorque",
    "Quintic",
    "Sinusoid",
    "LimitViolation",
    "SimulationResult",
    "simulate",
    "result_from_samples",
    "plot_result",
    "main",
]
