"""Simulation of the PSM (dvrk_model.simulate), checked against physics, not against itself.

Independent computations used here:
- conservation laws: kinetic energy with g0 = 0 and no torque, T + U with gravity and no
  torque (energies from PSM.kinetic_energy / potential_energy, not from the integrator);
- the power balance with friction, E − E0 − W + D = 0, and D against the trapezoid rule on
  the sampled PSM.dissipated_power (a separate quadrature);
- closed forms with Coulomb friction: an insertion sliding to a stop under constant
  deceleration f_c/(m + I_a) and then stuck; a hanging insertion held by friction when
  f_c ≥ m_net g, else accelerating at (m_net g − f_c)/(m + I_a), with m and m_net sums of the
  bodies' masses weighted by their couplings (not the package's dynamics);
- the closed-form error of computed torque with a perfect model, ë + 2ω ė + ω² e = 0:
  e(t) = (e0 + (ė0 + ω e0) t) exp(−ω t) (Siciliano §8.5), with and without friction;
- the Lyapunov function of PD + gravity compensation, V = T + ½ eᵀ Kp e, non-increasing
  (also with friction, which only takes energy out);
- trajectories' derivatives by central finite differences;
- limit crossings bracketed by the output samples; the backends against each other.

Arms run on PSM's default evaluator (the fastest installed) except where the backends are
compared with the hand-written Newton–Euler (the reference); both body sets are simulated:
PSM(bodies="notes") (5 bodies) and PSM() (8 bodies, the identified parameters with their
friction and rotor inertia, or without friction where a test needs a lossless arm).
Integrations are short (≤ 3 s simulated).

Tolerances: ENERGY_REL (1e-8) is the bound on the relative power-balance residual at TIGHT
solver tolerances, with or without viscous friction; COULOMB_REL (1e-8 too) the same with
Coulomb friction, whose sign discontinuities the integrator locates as events (measured
~1e-12 either way); INTEGRATION (1e-8) the state error against a closed form at TIGHT.
"""

from __future__ import annotations

import json
import sys
import types

import numpy as np
import pytest
from _helpers import EXACT, FD, FD_STEP, assert_close, random_geometry, random_links

from dvrk_model import PSM, JointLimits
from dvrk_model import backends as B
from dvrk_model.model import ACTUATED, N_ACTUATED
from dvrk_model.psm import DEFAULT_G0, Actuation
from dvrk_model.simulate import (
    BACKENDS,
    BackendUnavailable,
    ComputedTorque,
    GravityCompensation,
    PDGravity,
    Quintic,
    SimulationResult,
    Sinusoid,
    ZeroTorque,
    dynamics_backend,
    main,
    result_from_samples,
    simulate,
)

SEED = 11
TIGHT = {"rtol": 1e-12, "atol": 1e-14}      # DOP853 tolerances for the conservation tests
ENERGY_REL = 1e-8                            # relative power-balance residual, lossless or viscous
COULOMB_REL = 1e-8                           # the same with Coulomb friction (events at q̄̇_j = 0)
INTEGRATION = 1e-8                           # state error allowed against a closed form at TIGHT
HOLD = 1e-9                                  # gravity compensation: pose error
TRAPEZOID = 1e-4                             # W, D integrated with the state vs the trapezoid rule (relative)
BODY_SETS = ("notes", "dvrk")
WIDE = JointLimits(lower=[-50.0] * N_ACTUATED, upper=[50.0] * N_ACTUATED, effort=[1e3] * N_ACTUATED)
FRICTION = Actuation(coulomb=[0.03, 0.05, 0.4], viscous=[0.02, 0.03, 0.5], offset=[0.01, -0.02, 0.1],
                     armature=[0.01, 0.02, 0.2])
LOSSLESS = Actuation()          # PSM() carries the identified friction; lossless tests remove it


def _arm(bodies: str = "dvrk", *, wide: bool = False, **kw) -> PSM:
    """A PSM with the default evaluator (the fastest installed; the backends are compared with the
    hand-written Newton–Euler below); ``wide``: joint limits opened (no violation expected).

    Its parameters are PSM's defaults (for "dvrk" the identified ones, friction included) unless given.
    """
    if wide:
        kw["limits"] = WIDE
    return PSM(bodies=bodies, **kw)


def _random_arm(rng, bodies: str = "dvrk", **kw) -> PSM:
    n = PSM(bodies=bodies, backend="newton-euler").n
    return _arm(bodies, geometry=random_geometry(rng), links=random_links(rng, n), g0=rng.normal(size=3) * 5, **kw)


OTHER_BACKENDS = [b for b in BACKENDS if b not in ("auto", "newton-euler", "mujoco")]


def _masses(arm: PSM, joint: int) -> tuple[float, float]:
    """``(Σ m_k A_kj², Σ m_k A_kj)``: the mass moved by a prismatic joint and its net weight's mass."""
    a = np.array([b.coupling[joint] for b in arm.bodies], dtype=float)
    m = np.array([link.mass for link in arm.links])
    return float(m @ a**2), float(m @ a)


def _trapezoid(t, p):
    return np.concatenate([[0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))])


# ---- the one definition ---------------------------------------------------------------------
def test_backend_names_come_from_the_psm_backends():
    assert BACKENDS[:len(B.BACKENDS)] == B.BACKENDS
    assert set(BACKENDS) - set(B.BACKENDS) == {"mujoco"}           # pinocchio is an evaluator of the registry
    assert len(BACKENDS) == len(set(BACKENDS))


def test_cli_defaults_come_from_the_model():
    from dvrk_model.simulate import _parser

    args = _parser().parse_args([])
    for key in ("qbar0", "qbar_d0", "target", "kp", "kd", "amplitude"):
        assert len(getattr(args, key)) == N_ACTUATED, key
    r = simulate(_arm("notes"), ZeroTorque(), [0, 0, 0.1], duration=0.01, progress=False)
    assert np.array_equal(r.g0, DEFAULT_G0) and r.limits.names == ACTUATED


# ---- trajectories -------------------------------------------------------------------------
@pytest.mark.parametrize("traj", [Quintic([0.1, -0.2, 0.05], [0.5, 0.3, 0.2], duration=1.5, t0=0.2),
                                  Sinusoid([0.1, 0.0, 0.1], [0.3, 0.2, 0.05], [0.5, 1.0, 0.7], [0, 1, 2])])
def test_trajectory_derivatives_by_finite_differences(traj):
    t = np.linspace(0.25, 1.6, 17)
    q, qd, qdd = traj(t)
    h = FD_STEP
    assert_close(qd, (traj(t + h)[0] - traj(t - h)[0]) / (2 * h), atol=FD, what="q̇ vs FD of q")
    assert_close(qdd, (traj(t + h)[1] - traj(t - h)[1]) / (2 * h), atol=FD, what="q̈ vs FD of q̇")
    assert q.shape == qd.shape == qdd.shape == (17, N_ACTUATED)
    assert traj(0.3)[0].shape == (N_ACTUATED,)


def test_quintic_rests_at_both_ends():
    traj = Quintic([0.1, -0.2, 0.05], [0.5, 0.3, 0.2], duration=1.5, t0=0.2)
    for t, q in ((0.0, traj.start), (0.2, traj.start), (1.7, traj.end), (3.0, traj.end)):
        q_, qd_, qdd_ = traj(t)
        assert_close(q_, q, atol=EXACT, what=f"q at t={t}")
        assert_close(qd_, np.zeros(3), atol=EXACT, what=f"q̇ at t={t}")
        assert_close(qdd_, np.zeros(3), atol=EXACT, what=f"q̈ at t={t}")


# ---- conservation -------------------------------------------------------------------------
@pytest.mark.parametrize("bodies", BODY_SETS)
def test_no_gravity_no_torque_conserves_kinetic_energy(bodies):
    arm = _arm(bodies, wide=True, g0=(0, 0, 0), actuation=LOSSLESS)
    r = simulate(arm, ZeroTorque(), [0.2, -0.3, 0.1], [0.8, -0.5, 0.1], 1.5, **TIGHT, progress=False)
    T = arm.kinetic_energy(r.qbar, r.qbar_d)
    assert np.ptp(r.qbar[:, 0]) > 0.8, "the arm should have moved"
    assert_close(T, np.full_like(T, T[0]), rtol=ENERGY_REL, atol=0, what=f"kinetic energy ({bodies}), g0 = 0, τ = 0")
    assert_close(r.potential, np.zeros_like(T), atol=0, what="U with g0 = 0")
    assert_close(r.work, np.zeros_like(T), atol=0, what="work of zero torque")
    assert_close(r.dissipated, np.zeros_like(T), atol=0, what="no friction, nothing dissipated")
    assert r.violations == () and r.transitions == 0


@pytest.mark.parametrize("bodies", BODY_SETS)
def test_gravity_no_torque_conserves_total_energy(bodies):
    """The free arm under gravity: the insertion slides out (nothing stops it), the arm swings."""
    arm = _arm(bodies, wide=True, actuation=LOSSLESS)
    r = simulate(arm, ZeroTorque(), [0.2, -0.3, 0.1], [0.3, 0.2, -0.6], 2.0, **TIGHT, progress=False)
    E = arm.kinetic_energy(r.qbar, r.qbar_d) + arm.potential_energy(r.qbar)
    scale = np.ptp(arm.potential_energy(r.qbar))
    assert scale > 0.5, "the motion should exchange energy between T and U"
    assert_close(E - E[0], np.zeros_like(E), atol=ENERGY_REL * scale, what=f"T + U drift ({bodies}), τ = 0")
    assert r.relative_energy_drift < ENERGY_REL


def test_power_balance_under_pd_control_on_a_random_arm():
    """E(t) − E(0) = ∫ τᵀ q̇ dt, and V = T + ½ eᵀ Kp e never increases (V̇ = −q̇ᵀ Kd q̇)."""
    rng = np.random.default_rng(SEED)
    arm = _random_arm(rng, wide=True)
    target = np.array([0.3, -0.2, 0.15])
    ctrl = PDGravity(arm, target, kp=[20, 20, 200], kd=[2, 2, 20])
    r = simulate(arm, ctrl, [0.0, 0.1, 0.05], [0.5, 0.0, 0.0], 2.0, **TIGHT, sample_rate=1000, progress=False)
    # W integrated with the state vs the trapezoid rule on the sampled power τᵀ q̇
    W_trap = _trapezoid(r.t, np.einsum("ij,ij->i", r.tau, r.qbar_d))
    assert_close(r.work, W_trap, atol=TRAPEZOID * np.abs(W_trap).max(), what="W vs trapezoid rule")
    assert r.relative_energy_drift < ENERGY_REL
    e = target - r.qbar
    V = arm.kinetic_energy(r.qbar, r.qbar_d) + 0.5 * np.einsum("ij,j,ij->i", e, ctrl.kp, e)
    assert np.all(np.diff(V) <= 1e-12 * V[0]), f"V increased by up to {np.diff(V).max():.3e} J"
    assert V[-1] < 0.05 * V[0], "PD should have removed most of V in 2 s"


# ---- friction: the power balance counts what it dissipates -----------------------------------
def _assert_balance(arm, r, rel, what):
    """E − E0 − W + D + f_oᵀΔq̄ ≈ 0 (energies recomputed from the plant), D vs the trapezoid rule."""
    E = arm.kinetic_energy(r.qbar, r.qbar_d) + arm.potential_energy(r.qbar)
    offset = (r.qbar - r.qbar[0]) @ arm.actuation.offset
    residual = E - E[0] - r.work + r.dissipated + offset
    assert_close(residual, np.zeros_like(E), atol=rel * r.energy_scale, what=f"{what}: power balance")
    D_trap = _trapezoid(r.t, arm.dissipated_power(r.qbar_d))
    assert_close(r.dissipated, D_trap, atol=TRAPEZOID * D_trap.max(), what=f"{what}: D vs trapezoid rule")
    assert np.all(np.diff(r.dissipated) >= 0), "friction only takes energy out"
    # the test can fail: without D the balance is off by the dissipated energy
    assert np.abs(E - E[0] - r.work + offset).max() > 1e3 * rel * r.energy_scale
    return float(np.abs(residual).max() / r.energy_scale)


@pytest.mark.parametrize("bodies", BODY_SETS)
def test_power_balance_with_viscous_friction(bodies):
    rng = np.random.default_rng(SEED + 1)
    act = Actuation(viscous=rng.uniform(0.05, 0.3, N_ACTUATED), armature=rng.uniform(0, 0.05, N_ACTUATED))
    arm = _random_arm(rng, bodies, wide=True, actuation=act)
    r = simulate(arm, ZeroTorque(), [0.2, -0.3, 0.1], [0.5, 0.2, -0.2], 1.5, **TIGHT, progress=False)
    assert r.transitions == 0, "viscous friction is smooth: no events"
    assert r.dissipated[-1] > 0.05 * r.energy_scale
    assert _assert_balance(arm, r, ENERGY_REL, f"viscous ({bodies})") < ENERGY_REL


@pytest.mark.parametrize("bodies", BODY_SETS)
def test_power_balance_with_coulomb_friction(bodies):
    """Coulomb, viscous, offset and rotor inertia under PD control: joints reverse, stick and slip."""
    arm = _arm(bodies, wide=True, actuation=FRICTION)
    ctrl = PDGravity(arm, [0.3, -0.2, 0.12], kp=[2, 2, 40], kd=[0.05, 0.05, 0.5])
    r = simulate(arm, ctrl, [0.0, 0.1, 0.05], [0.8, -0.5, 0.3], 1.3, **TIGHT, progress=False)
    assert r.success, r.message
    assert r.transitions >= 3, "the joints should reverse or stick a few times"
    assert np.any((r.qbar_d[1:] == 0) & (r.qbar_d[:-1] == 0)), "a joint should have stuck for a while"
    assert _assert_balance(arm, r, COULOMB_REL, f"Coulomb ({bodies})") < COULOMB_REL
    # friction only takes energy out: V = T + ½ eᵀ Kp e + f_oᵀ q̄ − f_oᵀ q̄0 … with the offset
    # compensated by the controller, V̇ = −q̇ᵀ Kd q̇ − P_friction ≤ 0
    e = ctrl.setpoint - r.qbar
    V = arm.kinetic_energy(r.qbar, r.qbar_d) + 0.5 * np.einsum("ij,j,ij->i", e, ctrl.kp, e)
    assert np.all(np.diff(V) <= 1e-10 * V[0]), f"V increased by up to {np.diff(V).max():.3e} J"


def test_free_arm_with_coulomb_friction_balances_energy():
    """Zero torque under gravity with Coulomb on every joint of a random arm: it swings, sticks, slides."""
    rng = np.random.default_rng(3)
    act = Actuation(coulomb=rng.uniform(0.0, 0.6, N_ACTUATED), viscous=rng.uniform(0, 0.1, N_ACTUATED))
    arm = _arm("notes", wide=True, actuation=act)
    r = simulate(arm, ZeroTorque(), [0.3, -0.4, 0.1], [0.5, -0.3, 0.05], 1.5, **TIGHT, progress=False)
    assert r.success and r.transitions >= 2
    assert _assert_balance(arm, r, COULOMB_REL, "free arm, Coulomb") < COULOMB_REL


def test_insertion_slides_to_a_stop_under_coulomb_friction():
    """g0 = 0, only the insertion moving: q̈3 = −f_c/(m + I_a) until q̄̇3 = 0, then stuck (closed form)."""
    fc, Ia, v0, q3 = 0.3, 0.05, 0.2, 0.05
    arm = _arm(wide=True, g0=(0, 0, 0), links="representative",      # centres of mass on the tool axis
               actuation=Actuation(coulomb=[0, 0, fc], armature=[0, 0, Ia]))
    m, _ = _masses(arm, 2)
    a = fc / (m + Ia)
    t_stop = v0 / a
    r = simulate(arm, ZeroTorque(), [0.1, -0.2, q3], [0, 0, v0], 2 * t_stop, **TIGHT, progress=False)
    tt = np.minimum(r.t, t_stop)
    assert_close(r.qbar[:, 2], q3 + v0 * tt - 0.5 * a * tt**2, atol=INTEGRATION, what="insertion vs closed form")
    assert_close(r.qbar_d[:, 2], v0 - a * tt, atol=INTEGRATION, what="insertion speed vs closed form")
    assert_close(r.qbar[:, :2], np.broadcast_to(r.qbar[0, :2], (r.t.size, 2)), atol=EXACT, what="yaw, pitch at rest")
    assert r.transitions == 1 and np.all(r.qbar_d[r.t > t_stop + 1e-6, 2] == 0.0), "stuck after the stop"
    assert_close(r.dissipated[-1], 0.5 * (m + Ia) * v0**2, rtol=INTEGRATION, what="D = the kinetic energy lost")


@pytest.mark.parametrize("fc", [1.0, 0.2])
def test_hanging_insertion_is_held_or_slides_under_coulomb_friction(fc):
    """At home the shaft hangs along gravity; yaw and pitch held by their gravity torques. Friction
    f_c ≥ m_net g holds the insertion (stuck); a weaker one lets it accelerate at (m_net g − f_c)/(m + I_a)."""
    Ia, q3 = 0.05, 0.05
    arm = _arm(wide=True, links="representative", actuation=Actuation(coulomb=[0, 0, fc], armature=[0, 0, Ia]))
    m, m_net = _masses(arm, 2)
    weight = m_net * np.linalg.norm(arm.g0)
    assert (fc >= weight) == (fc == 1.0), "the two cases straddle the weight"
    hold_yaw_pitch = np.array([1.0, 1.0, 0.0])
    r = simulate(arm, lambda t, q, qd: arm.gravity(q) * hold_yaw_pitch, [0, 0, q3], duration=0.3, **TIGHT,
                 progress=False)
    acc = max(0.0, weight - fc) / (m + Ia)
    assert_close(r.qbar[:, 2], q3 + 0.5 * acc * r.t**2, atol=INTEGRATION, what=f"insertion, f_c = {fc}")
    assert_close(r.qbar[:, :2], np.zeros((r.t.size, 2)), atol=INTEGRATION, what="yaw, pitch held")


def test_gravity_compensation_holds_a_pose_against_coulomb_and_offsets():
    arm = _arm(actuation=FRICTION)
    q0 = np.array([0.3, -0.4, 0.1])
    r = simulate(arm, GravityCompensation(arm), q0, duration=1.0, **TIGHT, progress=False)
    assert_close(r.qbar, np.broadcast_to(q0, r.qbar.shape), atol=EXACT, what="pose held (stuck: exact)")
    assert_close(r.tau, arm.gravity(r.qbar) + arm.actuation.offset, atol=EXACT, what="τ = ḡ + f_o")


# ---- controllers --------------------------------------------------------------------------
def test_gravity_compensation_holds_a_pose():
    """PSM() (identified parameters, with friction), PSM() without friction, the notes' chain, a random arm."""
    rng = np.random.default_rng(SEED)
    arms = [_arm(), _arm(actuation=LOSSLESS), _arm("notes"), _random_arm(rng)]
    for arm in arms:
        q0 = np.array([rng.uniform(-1, 1), rng.uniform(-0.8, 0.8), rng.uniform(0.02, 0.2)])
        r = simulate(arm, GravityCompensation(arm), q0, duration=1.5, progress=False)
        assert_close(r.qbar, np.broadcast_to(q0, r.qbar.shape), atol=HOLD, what=f"pose, {arm.body_set}")
        assert_close(r.qbar_d, np.zeros_like(r.qbar_d), atol=HOLD, what="velocity under gravity compensation")
        assert_close(r.tau, arm.gravity(r.qbar) + arm.actuation.offset, atol=EXACT, what="recorded τ = ḡ + f_o")
    # and without compensation the same arm does move (the test can fail)
    r = simulate(arms[1], ZeroTorque(), q0, duration=0.2, progress=False)
    assert np.abs(r.qbar[-1] - q0).max() > 1e-2


@pytest.mark.parametrize("bodies, actuation", [("dvrk", LOSSLESS), ("notes", None), ("dvrk", None)])
def test_computed_torque_error_follows_the_closed_form(bodies, actuation):
    """With a perfect model (rigid body, rotor inertia and friction) the error is the closed form:
    PSM() without friction, the notes' chain, and PSM() with its identified friction and rotor inertia."""
    arm = _arm(bodies, actuation=actuation)
    omega = 8.0
    traj = Sinusoid([0.1, -0.1, 0.12], [0.3, 0.25, 0.04], [0.5, 0.4, 0.6])
    ctrl = ComputedTorque(arm, traj, omega=omega)
    q0 = traj(0.0)[0] + np.array([0.05, -0.04, 0.01])       # start off the reference, at rest
    r = simulate(arm, ctrl, q0, duration=2.5, **TIGHT, progress=False)
    e0 = traj(0.0)[0] - q0
    ed0 = traj(0.0)[1]                                      # ė(0) = q̇_r(0) − 0
    t = r.t[:, None]
    e_exact = (e0 + (ed0 + omega * e0) * t) * np.exp(-omega * t)
    assert_close(r.tracking_error, e_exact, atol=INTEGRATION, what="CTC error vs critically damped closed form")
    assert np.linalg.norm(r.tracking_error[-1]) < 1e-6
    assert np.linalg.norm(r.tracking_error[0]) > 1e-2
    if arm.actuation.coulomb.any():
        assert r.transitions >= 1, "the reference reverses: velocity zeros were located"
        assert r.relative_energy_drift < COULOMB_REL


def test_pd_reaches_the_set_point():
    arm = _arm(actuation=LOSSLESS)          # with Coulomb friction it stops within |Kp e| ≤ f_c
    target = [0.4, 0.3, 0.15]
    r = simulate(arm, PDGravity(arm, target, kd=[2.0, 2.0, 12.0]), [0.0, 0.0, 0.1], duration=4.0, progress=False)
    assert_close(r.qbar[-1], np.array(target), atol=1e-5, what="PD + gravity compensation final pose")
    assert_close(r.tracking_error[-1], np.array(target) - r.qbar[-1], atol=0, what="recorded error")


# ---- backends -----------------------------------------------------------------------------
def _backend_or_skip(arm, name):
    try:
        return dynamics_backend(arm, name)
    except BackendUnavailable as exc:
        pytest.skip(str(exc))


@pytest.mark.parametrize("other", OTHER_BACKENDS)
@pytest.mark.parametrize("bodies", BODY_SETS)
def test_backends_give_the_same_trajectory(other, bodies):
    rng = np.random.default_rng(SEED)
    arm = _random_arm(rng, bodies, actuation=Actuation(viscous=[0.05, 0.05, 0.3], armature=[0.01, 0.02, 0.1]))
    models = {name: _backend_or_skip(arm, name) for name in ("newton-euler", other)}
    runs = {}
    for name, model in models.items():
        traj = Quintic([0.0, 0.1, 0.05], [0.4, -0.3, 0.2], duration=0.6)
        runs[name] = simulate(arm, ComputedTorque(model, traj, omega=12.0), [0.05, 0.1, 0.06], [0.2, 0, 0], 0.8,
                              backend=name, **TIGHT, progress=False)
        assert runs[name].backend == getattr(model, "backend", name), "the result says which path ran"
    a, b = runs["newton-euler"], runs[other]
    assert_close(b.qbar, a.qbar, atol=1e-10, what=f"q̄(t) {other} vs newton-euler")
    assert_close(b.qbar_d, a.qbar_d, atol=1e-9, what=f"q̄̇(t) {other} vs newton-euler")
    assert_close(b.tau, a.tau, atol=1e-8, what=f"τ̄(t) {other} vs newton-euler")
    free = {}
    for name in ("newton-euler", other):
        free[name] = simulate(arm, ZeroTorque(), [0.3, -0.2, 0.1], duration=0.5, backend=name, **TIGHT,
                              progress=False)
    assert_close(free[other].qbar, free["newton-euler"].qbar, atol=1e-10, what=f"free motion {other} vs NE")


@pytest.mark.parametrize("bodies", BODY_SETS)
def test_pinocchio_backend_matches_the_model_pointwise(bodies):
    rng = np.random.default_rng(SEED)
    arm = _random_arm(rng, bodies, actuation=FRICTION).with_backend("newton-euler")
    pin_dyn = _backend_or_skip(arm, "pinocchio")
    for _ in range(5):     # repeated calls on one Data: the pin 4.1.0 LOCAL-crba bug would show here
        q, qd, tau = rng.normal(size=(3, N_ACTUATED))
        assert_close(pin_dyn.mass_matrix(q), arm.mass_matrix(q), atol=EXACT, what="B̄ pinocchio vs NE")
        assert_close(pin_dyn.gravity(q), arm.gravity(q), atol=EXACT_PIN, what="ḡ pinocchio vs NE")
        assert_close(pin_dyn.actuator_forces(q, qd, tau), arm.actuator_forces(q, qd, tau), atol=EXACT_PIN,
                     what="actuator forces pinocchio vs NE")
        assert_close(pin_dyn.forward_dynamics(q, qd, tau), arm.forward_dynamics(q, qd, tau), atol=1e-10,
                     what="q̄̈ pinocchio vs NE")


EXACT_PIN = 1e-11          # two exact algorithms on random arms with |g0| ~ 9 m/s², masses ~ 3 kg


def test_mujoco_backend_is_handed_to_dvrk_model_mjcf(monkeypatch):
    """Without dvrk_model.mjcf.simulate_mujoco: a ValueError that says so; with it: the run is its."""
    import dvrk_model

    arm = _arm("notes")
    monkeypatch.delattr(dvrk_model, "mjcf", raising=False)
    monkeypatch.setitem(sys.modules, "dvrk_model.mjcf", None)            # not importable
    with pytest.raises(ValueError, match="needs dvrk_model.mjcf"):
        simulate(arm, ZeroTorque(), [0, 0, 0.1], duration=0.01, backend="mujoco", progress=False)
    monkeypatch.setitem(sys.modules, "dvrk_model.mjcf", types.SimpleNamespace())   # without simulate_mujoco
    with pytest.raises(ValueError, match="needs dvrk_model.mjcf.simulate_mujoco"):
        simulate(arm, ZeroTorque(), [0, 0, 0.1], duration=0.01, backend="mujoco", progress=False)
    calls = []

    def fake(psm, controller, qbar0, qbar_d0, duration, *, sample_rate, progress):
        calls.append((psm, qbar0.tolist(), qbar_d0.tolist(), duration, sample_rate))
        t = np.linspace(0, duration, 3)
        return result_from_samples(psm, controller, t, np.tile(qbar0, (3, 1)), np.zeros((3, N_ACTUATED)),
                                   backend="mujoco")

    monkeypatch.setitem(sys.modules, "dvrk_model.mjcf", types.SimpleNamespace(simulate_mujoco=fake))
    r = simulate(arm, ZeroTorque(), [0, 0, 0.1], duration=0.5, backend="mujoco", sample_rate=7, progress=False)
    assert calls == [(arm, [0.0, 0.0, 0.1], [0.0, 0.0, 0.0], 0.5, 7.0)]
    assert isinstance(r, SimulationResult) and r.backend == "mujoco"
    with pytest.raises(ValueError, match="no dynamics evaluator"):
        dynamics_backend(arm, "mujoco")


def test_result_from_samples_matches_the_integrated_run():
    """The sampled result (trapezoid W and D) of a run agrees with the run's own integrals."""
    arm = _arm("notes", actuation=Actuation(viscous=[0.1, 0.1, 0.5]))
    ctrl = PDGravity(arm, [0.3, -0.2, 0.12])
    r = simulate(arm, ctrl, [0.0, 0.1, 0.05], duration=1.0, sample_rate=2000, **TIGHT, progress=False)
    s = result_from_samples(arm, ctrl, r.t, r.qbar, r.qbar_d, backend="samples")
    assert_close(s.tau, r.tau, atol=0, what="τ at the samples")
    assert_close(s.work, r.work, atol=TRAPEZOID * np.abs(r.work).max(), what="W trapezoid vs integrated")
    assert_close(s.dissipated, r.dissipated, atol=TRAPEZOID * r.dissipated.max(), what="D trapezoid vs integrated")
    assert s.relative_energy_drift < TRAPEZOID
    with pytest.raises(ValueError, match="increasing times"):
        result_from_samples(arm, ctrl, r.t[::-1], r.qbar, r.qbar_d, backend="x")


# ---- limits -------------------------------------------------------------------------------
def test_falling_out_of_the_insertion_limit_is_reported():
    arm = _arm(links="representative")      # no friction holds the insertion
    r = simulate(arm, ZeroTorque(), [0.0, 0.2, 0.2], duration=0.5, sample_rate=400, progress=False)
    ins = [v for v in r.violations if v.name == "insertion" and v.bound == "upper"]
    assert len(ins) == 1, r.violations
    v = ins[0]
    upper = arm.limits.upper[2]
    # the crossing is bracketed by the samples
    k = np.searchsorted(r.t, v.t_start)
    assert r.qbar[k - 1, 2] <= upper < r.qbar[k, 2], (v, r.qbar[k - 1:k + 1, 2])
    # it is still out at the end, and the largest excess is at least the largest sampled one
    assert v.ongoing and v.t_end == r.t[-1]
    sampled = (r.qbar[:, 2] - upper).max()
    assert sampled <= v.max_excess <= sampled + np.abs(r.qbar_d[:, 2]).max() / 400
    assert v.unit == "m" and "insertion" in str(v)
    s = r.format_summary()
    assert "limit violations: " in s and "insertion" in s
    assert json.loads(json.dumps(r.summary()))["violations"][0]["name"]


def test_excursion_and_return_is_one_closed_interval():
    """Pitch pushed past its upper limit by its velocity, pulled back by a spring: one interval, closed."""
    arm = _arm(g0=(0, 0, 0), actuation=LOSSLESS)
    upper = arm.limits.upper[1]
    ctrl = PDGravity(arm, [0.0, upper - 0.1, 0.1], kp=[5, 5, 100], kd=[0, 0, 0])
    r = simulate(arm, ctrl, [0.0, upper - 0.1, 0.1], [0, 1.0, 0], duration=0.8, sample_rate=500, progress=False)
    pitch = [v for v in r.violations if v.joint == 1]
    assert len(pitch) >= 1
    v = pitch[0]
    assert not v.ongoing and v.t_end < r.t[-1]
    inside = (r.t > v.t_start + 2e-3) & (r.t < v.t_end - 2e-3)
    assert np.all(r.qbar[inside, 1] > upper)
    outside_before = r.t < v.t_start - 2e-3
    assert np.all(r.qbar[outside_before, 1] < upper)
    assert_close(v.max_excess, (r.qbar[:, 1] - upper).max(), atol=1e-6, what="largest excess vs samples")


def test_limit_crossings_are_located_across_coulomb_segments():
    """With Coulomb friction the run is integrated in pieces; a crossing in a later piece is still located."""
    arm = _arm(g0=(0, 0, 0), actuation=Actuation(coulomb=[0.02, 0.0, 0.0]))
    upper = arm.limits.upper[1]
    ctrl = PDGravity(arm, [0.0, upper - 0.1, 0.1], kp=[5, 5, 100], kd=[0, 0, 0])
    r = simulate(arm, ctrl, [0.0, upper - 0.1, 0.1], [0.3, 1.0, 0], duration=0.8, sample_rate=500, progress=False)
    assert r.transitions >= 1
    pitch = [v for v in r.violations if v.joint == 1]
    assert pitch and pitch[0].located == "event"
    k = np.searchsorted(r.t, pitch[0].t_start)
    assert r.qbar[k - 1, 1] <= upper < r.qbar[k, 1]


def test_start_outside_and_effort_limits_are_reported():
    arm = _arm()
    r = simulate(arm, GravityCompensation(arm), [0.0, 0.0, -0.05], duration=0.1, progress=False)
    low = [v for v in r.violations if v.bound == "lower"]
    assert len(low) == 1 and low[0].t_start == 0.0 and low[0].ongoing
    assert_close(low[0].max_excess, arm.limits.lower[2] + 0.05, atol=HOLD, what="excess below the insertion's limit")
    stiff = PDGravity(arm, [1.0, 0.0, 0.1], kp=[100, 5, 100])
    r = simulate(arm, stiff, [0.0, 0.0, 0.1], duration=0.05, progress=False)
    eff = [v for v in r.violations if v.bound == "effort" and v.joint == 0]
    assert eff and eff[0].t_start == 0.0
    assert_close(eff[0].max_excess, np.abs(r.tau[:, 0]).max() - arm.limits.effort[0], atol=EXACT,
                 what="effort excess")


def test_no_violation_reported_when_within_limits():
    arm = _arm()
    r = simulate(arm, GravityCompensation(arm), [0.3, -0.2, 0.1], duration=0.2, progress=False)
    assert r.violations == ()
    assert "limit violations: none" in r.format_summary()


# ---- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"qbar0": [0, 0]}, "qbar0 must have shape"),
    ({"qbar0": [0, np.nan, 0]}, "qbar0 must be finite"),
    ({"qbar_d0": [[0, 0, 0]]}, "qbar_d0 must have shape"),
    ({"duration": 0.0}, "duration must be > 0"),
    ({"duration": np.inf}, "duration must be finite"),
    ({"rtol": -1.0}, "rtol must be > 0"),
    ({"method": "Euler"}, "method must be one of"),
    ({"backend": "fortran"}, "backend must be one of"),
    ({"sample_rate": 0}, "sample_rate must be > 0"),
    ({"duration": 1e5}, "duration = 100000 exceeds the limit of 3600"),
    ({"duration": 3000, "sample_rate": 1e4}, "output samples .* exceeds the limit"),
])
def test_simulate_rejects_bad_input(kwargs, match):
    args = {"qbar0": [0, 0, 0.1], "duration": 0.01} | kwargs
    with pytest.raises(ValueError, match=match):
        simulate(_arm("notes"), ZeroTorque(), progress=False, **args)


def test_bad_controllers_and_parameters():
    arm = _arm("notes")
    with pytest.raises(ValueError, match="controller must return 3 finite"):
        simulate(arm, lambda t, q, qd: np.full(3, np.nan), [0, 0, 0.1], duration=0.01, progress=False)
    with pytest.raises(ValueError, match="controller must return 3 finite"):
        simulate(arm, lambda t, q, qd: np.zeros(2), [0, 0, 0.1], duration=0.01, progress=False)
    with pytest.raises(ValueError, match="controller must be callable"):
        simulate(arm, "pd", [0, 0, 0.1], duration=0.01, progress=False)
    with pytest.raises(ValueError, match="kp must be ≥ 0"):
        PDGravity(arm, [0, 0, 0], kp=[-1, 1, 1])
    with pytest.raises(ValueError, match=r"kd must be a scalar or have shape \(3,\)"):
        PDGravity(arm, [0, 0, 0], kd=[1, 1])
    with pytest.raises(ValueError, match="omega must be > 0"):
        ComputedTorque(arm, Quintic([0, 0, 0], [1, 1, 1]), omega=0)
    with pytest.raises(ValueError, match="Quintic.duration must be > 0"):
        Quintic([0, 0, 0], [1, 1, 1], duration=0)
    with pytest.raises(ValueError, match="psm must be a dvrk_model.PSM"):
        simulate(object(), ZeroTorque(), [0, 0, 0.1], duration=0.01)


def test_progress_bar_goes_to_stderr(capsys):
    simulate(_arm("notes"), ZeroTorque(), [0, 0, 0.1], duration=0.05, progress=True)
    out, err = capsys.readouterr()
    assert "simulating" in err and out == ""


# ---- command line -------------------------------------------------------------------------
def test_cli_json_and_plot(tmp_path, capsys):
    import matplotlib.image as mpimg

    png = tmp_path / "sim.png"
    code = main(["--controller", "ctc", "--duration", "0.6", "--sample-rate", "100", "--plot", str(png), "--json",
                 "--quiet"])
    out = capsys.readouterr().out
    assert code == 0
    s = json.loads(out)
    assert s["controller"] == "ctc" and s["backend"] == PSM().backend and s["success"]
    assert s["relative_energy_drift"] < 1e-8 and s["joints"] == list(ACTUATED)
    img = mpimg.imread(png)
    assert img.ndim == 3 and img.shape[0] > 500 and img.shape[1] > 500
    assert img[..., :3].std() > 0.05, "the plot looks blank"
    assert png.stat().st_size > 50_000


def test_cli_text_summary(capsys):
    assert main(["--controller", "none", "--duration", "0.3", "--qbar0", "0", "0.2", "0.2", "--quiet",
                 "--bodies", "notes"]) == 0
    out = capsys.readouterr().out
    assert "energy balance" in out and "insertion" in out
    assert main(["--controller", "gravity", "--no-gravity", "--duration", "0.1", "--quiet", "--bodies", "notes"]) == 0
    assert "g0 = [0.0, 0.0, 0.0]" in capsys.readouterr().out


def test_cli_params_file_with_friction(tmp_path, capsys):
    """A parameter file's friction reaches the plant: the run dissipates and still balances."""
    from dvrk_model.params import save_params

    path = save_params(tmp_path / "arm.toml", _arm("notes", actuation=FRICTION))
    assert main(["--params", str(path), "--duration", "0.5", "--qbar-d0", "0.5", "0", "0.1", "--json",
                 "--quiet", "--tight"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["dissipated_final"] > 0.01 and s["relative_energy_drift"] < COULOMB_REL


def test_cli_writes_the_trajectory_csv(tmp_path, capsys):
    """--csv (with --json too) writes every output sample: the columns read back are the summary's final
    state, the time axis is the sample grid, and the header names each column with its unit."""
    csv = tmp_path / "run.csv"
    assert main(["--controller", "pd", "--duration", "0.2", "--sample-rate", "50", "--json", "--csv", str(csv),
                 "--quiet"]) == 0
    s = json.loads(capsys.readouterr().out)
    header = csv.read_text(encoding="utf-8").splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert header[:4] == ["t [s]", "qbar_yaw [rad]", "qbar_pitch [rad]", "qbar_insertion [m]"]
    assert "tau_insertion [N]" in header and "qbar_d_pitch [rad/s]" in header
    assert data.shape == (11, len(header))
    assert_close(data[:, 0], np.linspace(0.0, 0.2, 11), atol=1e-12, what="sample times")
    assert_close(data[-1, 1:4], s["qbar_final"], atol=1e-12, what="last row = the summary's final q̄")


def test_cli_reference_starts_where_q0_starts_the_arm(tmp_path, capsys):
    """Found in review: --q0 moved the arm but the ctc reference still started at the default --qbar0. The
    reference's first row is the arm's first row, for the sine and the quintic."""
    for traj in ("sine", "quintic"):
        csv = tmp_path / f"{traj}.csv"
        assert main(["--controller", "ctc", "--trajectory", traj, "--q0", "0.3", "-0.2", "0.12", "--qd0", "0.1", "0.1",
                     "0.01", "--duration", "0.05", "--move-time", "2", "--csv", str(csv), "--quiet", "--json"]) == 0
        capsys.readouterr()
        header = csv.read_text(encoding="utf-8").splitlines()[0].split(",")
        row0 = np.loadtxt(csv, delimiter=",", skiprows=1)[0]
        ref = [row0[header.index(f"reference_{j} [{u}]")] for j, u in zip(ACTUATED, ("rad", "rad", "m"))]
        assert_close(ref, row0[1:4], atol=1e-12, what=f"{traj}: reference(0) vs q̄(0)")


def test_cli_initial_state_in_dvrk_joint_values(capsys):
    """--q0/--qd0 are the controller's values: q̄0 = S q0 + s, q̄̇0 = S q̇0 with the Classic's S = diag(−1, −1, +1)
    and s3 = −(0.4318 − 0.4162) m of its default instrument (PSM.json, LARGE_NEEDLE_DRIVER_400006.json, written
    out here): the run starts where --qbar0/--qbar-d0 of those values start it."""
    q0, qd0 = (0.1, 0.2, 0.12), (0.05, -0.1, 0.01)
    qbar0 = (-0.1, -0.2, 0.12 - (0.4318 - 0.4162))
    qbar_d0 = (-0.05, 0.1, 0.01)
    args = ["--duration", "0.05", "--sample-rate", "100", "--json", "--quiet"]
    assert main(args + ["--q0", *map(str, q0), "--qd0", *map(str, qd0)]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(args + ["--qbar0", *map(str, qbar0), "--qbar-d0", *map(str, qbar_d0)]) == 0
    b = json.loads(capsys.readouterr().out)
    assert_close(a["qbar0"], qbar0, atol=1e-15, what="q̄0 of --q0")
    assert_close(a["qbar_final"], b["qbar_final"], atol=1e-12, what="final q̄ of --q0 vs --qbar0")


@pytest.mark.parametrize("argv, match", [
    (["--qbar0", "0", "0", "0.1", "--q0", "0", "0", "0.1"], "not allowed with argument"),
    (["--q0", "1e308", "0", "0.1"], "qbar0 must have entries of magnitude <= 10000"),
    (["--qbar0", "-1e308", "0", "0.1"], "qbar0 must have entries of magnitude <= 10000"),
    (["--controller", "ctc", "--omega", "1e308"], "omega must be small enough"),   # was an internal error
    (["--duration", "0.01", "--csv", "out.txt"], "expected a file name ending in .csv"),
    (["--controller", "lqr"], "invalid choice"),
    (["--duration", "-1"], "--duration: must be > 0"),
    (["--qbar0", "0", "0"], "expected 3 argument"),
    (["--duration", "abc"], "must be a real number"),
    (["--no-gravity", "--g0", "0", "0", "-9.81"], "exclude each other"),
    (["--bodies", "notes", "--params", "x.toml"], "--params and --bodies exclude each other"),
    (["--bodies", "wpi"], "invalid choice"),
    (["--params", "/nonexistent-folder/x.toml"], "cannot read parameter file"),
    (["--duration", "0.01", "--plot", "/nonexistent-folder/x.png"], "does not exist"),
    (["--duration", "0.01", "--plot", "out.unknown"], "expected a file name ending in .png"),
    (["--controller", "pd", "--kp", "-1", "1", "1"], "kp must be ≥ 0"),
])
def test_cli_bad_arguments_exit_2_with_one_line(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1, err


# ---- the committed picture ----------------------------------------------------------------
DOCS = __import__("pathlib").Path(__file__).resolve().parents[1] / "docs"
SIMULATION_PICTURE_ARGS = ["--controller", "ctc", "--duration", "4"]     # README: docs/simulation.png
TITLE_ROWS = 44                                                            # pixel rows of the two-line title


def test_committed_simulation_plot_is_what_the_documented_command_draws(tmp_path, capsys):
    """``python -m dvrk_model.simulate --controller ctc --duration 4 --plot docs/simulation.png`` changes nothing."""
    import matplotlib.image as mpimg

    committed = DOCS / "simulation.png"
    if not committed.exists():
        pytest.skip("docs/simulation.png is not in this checkout")
    fresh = tmp_path / "simulation.png"
    assert main(SIMULATION_PICTURE_ARGS + ["--plot", str(fresh), "--quiet"]) == 0
    a, b = mpimg.imread(committed), mpimg.imread(fresh)
    assert a.shape == b.shape, f"plot size changed: {a.shape} -> {b.shape}"
    # the title names the evaluator that ran ("compiled", or "generated" without the C extension):
    # compare the panels, below it
    top = TITLE_ROWS
    changed = np.mean(np.any(np.abs(a[top:] - b[top:]) > 0.02, axis=-1))      # fraction of pixels that differ
    assert changed < 1e-4, (f"{changed:.2%} of the pixels differ: docs/simulation.png is stale; "
                            "regenerate it with the README command")


# ---- the extra friction terms (dvrk_model.friction): the plant, its steps at zero velocity, the balance -----
EXTRA = {"coulomb_smooth": [0.02, 0.03, 0.2], "stribeck": [0.01, 0.01, 0.1], "spring": [0.3, -0.2, 4.0],
         "spring_quartic": [0.1, 0.2, 50.0], "coulomb_position": [0.02, 0.03, 0.5],
         "coulomb_quadratic": [0.05, 0.02, 3.0]}


def test_power_balance_with_every_kind_of_extra_friction_term():
    """PD control of an arm with smooth and stepped velocity terms, springs and position-dependent Coulomb:
    the balance by hand — D from the velocity law plus ∫ Σ c q̄^k |q̄̇| dt of the position-Coulomb terms (the
    trapezoid rule on the samples), the work against the springs c q̄^{k+1}/(k+1) in closed form."""
    arm = _arm("dvrk", wide=True, actuation=FRICTION.replace(extra=EXTRA))
    ctrl = PDGravity(arm, [0.3, -0.2, 0.12], kp=[2, 2, 40], kd=[0.05, 0.05, 0.5])
    r = simulate(arm, ctrl, [0.0, 0.1, 0.05], [0.8, -0.5, 0.3], 1.3, **TIGHT, progress=False)
    assert r.success and r.transitions >= 3, r.message
    q, v = r.qbar, r.qbar_d
    smooth = np.sum(v * (np.array(EXTRA["coulomb_smooth"]) * np.tanh(v / np.array([0.02, 0.02, 0.005]))
                         + np.array(EXTRA["stribeck"]) * np.sign(v) * np.exp(-(v / np.array([0.05, 0.05, 0.01])) ** 2)),
                    axis=1)
    basic = np.sum(np.abs(v) * FRICTION.coulomb + v * v * FRICTION.viscous, axis=1)
    assert_close(arm.dissipated_power(v), basic + smooth, atol=EXACT, what="dissipated power (each term once)")
    pos = np.sum(np.abs(v) * (np.array(EXTRA["coulomb_position"]) * q + np.array(EXTRA["coulomb_quadratic"]) * q**2), axis=1)
    D = _trapezoid(r.t, basic + smooth + pos)
    springs = np.sum(np.array(EXTRA["spring"]) * (q**2 - q[0] ** 2) / 2
                     + np.array(EXTRA["spring_quartic"]) * (q**5 - q[0] ** 5) / 5, axis=1)
    E = arm.kinetic_energy(q, v) + arm.potential_energy(q)
    residual = E - E[0] - r.work + D + (q - q[0]) @ FRICTION.offset + springs
    assert_close(residual, np.zeros_like(E), atol=TRAPEZOID_BALANCE * r.energy_scale, what="balance by hand")
    assert r.relative_energy_drift < COULOMB_REL                           # the simulator's own, integrated
    assert np.abs(E - E[0] - r.work + D + (q - q[0]) @ FRICTION.offset).max() > 10 * TRAPEZOID_BALANCE * r.energy_scale


#: the balance by hand integrates D by the trapezoid rule on the samples (second order; measured ~1e-5)
TRAPEZOID_BALANCE = 1e-3


def test_a_crawling_solver_is_stopped_in_one_line(monkeypatch, capsys):
    """Found in review: computed torque on a quintic from rest slides on the Coulomb discontinuity and the solver
    crawled for minutes (2 ms simulated in > 2 min). The run stops after ``evaluations_per_second`` × max(duration,
    1 s) evaluations of the dynamics (its environment variable lowers it here) with exit 1 and one line."""
    monkeypatch.setenv("DVRK_MODEL_MAX_EVALUATIONS_PER_SECOND", "2000")
    assert main(["--controller", "ctc", "--trajectory", "quintic", "--duration", "0.002", "--move-time", "2",
                 "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "more than 2000 evaluations of the dynamics" in err and len(err.strip().splitlines()) == 1, err
    monkeypatch.setenv("DVRK_MODEL_MAX_EVALUATIONS_PER_SECOND", "2000")      # a normal run stays well below it
    assert main(["--controller", "pd", "--duration", "0.5", "--quiet", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nfev"] < 2000
