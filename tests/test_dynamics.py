"""The partition B q̈ + C q̇ + g = τ (docs/model.md §7–§9) and the PSM's reduced dynamics, by identities,
on the notes' chain, the dVRK tree and random trees (random parents, couplings, bodies).

Independent computations used here:
- B assembled from body Jacobians, Σ m Jvᵀ Jv + Jωᵀ R Ī Rᵀ Jω (Siciliano eq. 7.32), the tree
  Jacobians built here from the frames (column j non-zero for the ancestors of a body);
- for the reduced arm, those Jacobians by finite differences of the DH frames in q̄
  (so the projection with A is not assumed);
- g = ∂U/∂q by finite differences of the potential energy;
- Ḃ by finite differences along q̇ (skew-symmetry of Ḃ − 2C);
- the power balance d(T + U)/dt = τᵀ q̇ − friction power along a motion (finite differences in time).
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import EXACT, FD, FD_STEP, assert_close, random_arms, random_links

from dvrk_model import PSM, TreeModel

SEED = 3
N = 40


def _generated_reason() -> str:
    try:
        PSM(backend="generated")
    except ValueError as exc:
        return str(exc)
    return ""


@pytest.fixture(params=["newton-euler", "generated"])
def backend(request):
    """Every identity is proved for both evaluations of PSM's dynamics (the hand-written
    recursion and the code generated from it); arms the generated code does not cover run on
    the recursion (``random_arms`` asserts which)."""
    if request.param == "generated" and _generated_reason():
        pytest.skip(f"generated backend unavailable: {_generated_reason()}")
    return request.param


def _arms(rng, k, backend, **kw):
    """Random arms; with the generated backend only those it covers (the chain and the dVRK tree)."""
    if backend == "newton-euler":
        return random_arms(rng, k, backend, **kw)
    arms = random_arms(rng, k, "newton-euler", **kw)
    return [a.with_backend("generated") for a in arms if a.body_set != "custom"]


def _state(rng, n=N):
    qb = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-0.9, 0.9, n), rng.uniform(0, 0.24, n)])
    return qb, rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-3, 3, (n, 3))


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _mass_from_jacobians(frames, jac_of_frame, links):
    """Σ m Jv_cᵀ Jv_c + Jωᵀ R Ī Rᵀ Jω, with Jv_c = Jv_i − [R r_c]× Jω_i (CoM of body i; frames[i])."""
    B = 0.0
    for i, link in enumerate(links, start=1):
        J = jac_of_frame(i)
        R = frames[i, :3, :3]
        Jv = J[:3] - _skew(R @ link.com) @ J[3:]
        Jw = J[3:]
        B = B + link.mass * Jv.T @ Jv + Jw.T @ R @ link.inertia @ R.T @ Jw
    return B


def _tree_jacobian(frames, tree, k):
    """Geometric Jacobian (6, n) of body k's frame (frames[k]) w.r.t. the n tree joints: joint j
    (axis z of its parent's frame, through that frame's origin) moves body k iff j is k or an ancestor."""
    n = tree.n
    J = np.zeros((6, n))
    pk = frames[k, :3, 3]
    j = k - 1                                             # body index of frame k
    while j >= 0:
        P = frames[tree.parents[j] + 1]
        z, p = P[:3, 2], P[:3, 3]
        if tree.joints[j] == "R":
            J[:3, j], J[3:, j] = np.cross(z, pk - p), z
        else:
            J[:3, j] = z
        j = tree.parents[j]
    return J


def test_tree_mass_matrix_from_jacobians(backend):
    rng = np.random.default_rng(SEED)
    for arm in _arms(rng, 6, backend):
        tree = arm.tree_model
        for qb in _state(rng, 8)[0]:
            q = arm.joint_map(qb)
            F = tree.tree.frames(q)
            B_jac = _mass_from_jacobians(F, lambda i: _tree_jacobian(F, tree.tree, i), tree.links)
            assert_close(tree.mass_matrix(q), B_jac, atol=EXACT, what=f"B ({arm.n} joints) NE vs Jacobians")
            assert_close(arm.mass_matrix(qb), arm.A.T @ B_jac @ arm.A, atol=EXACT, what="B̄ = Aᵀ B A")


def test_reduced_mass_matrix_from_fd_jacobians(backend):
    """B̄ from Jacobians of every body frame w.r.t. q̄ by central differences of PSM.body_frames."""
    rng = np.random.default_rng(SEED + 1)
    h = FD_STEP
    for arm in _arms(rng, 3, backend):
        for qb in _state(rng, 6)[0]:
            F = arm.body_frames(qb)
            dF = [(arm.body_frames(qb + h * e) - arm.body_frames(qb - h * e)) / (2 * h) for e in np.eye(3)]

            def jac(i):
                cols = []
                for k in range(3):
                    W = dF[k][i, :3, :3] @ F[i, :3, :3].T
                    cols.append(np.concatenate([dF[k][i, :3, 3], [W[2, 1], W[0, 2], W[1, 0]]]))
                return np.column_stack(cols)

            B_fd = _mass_from_jacobians(F, jac, arm.links)
            assert_close(arm.mass_matrix(qb), B_fd, atol=FD, what="B̄ vs finite-difference Jacobians")


def test_mass_matrix_symmetric_positive_definite(backend):
    rng = np.random.default_rng(SEED + 2)
    for arm in _arms(rng, 5, backend):
        B = arm.mass_matrix(_state(rng)[0])
        assert_close(B, np.swapaxes(B, -1, -2), atol=EXACT, what="B̄ symmetry")
        assert np.all(np.linalg.eigvalsh(B) > 0), "B̄ not positive definite"
        Bf = arm.tree_model.mass_matrix(arm.joint_map(_state(rng)[0]))
        assert np.all(np.linalg.eigvalsh(Bf) > -1e-12), "B (tree joints) not positive semidefinite"


def test_gravity_is_gradient_of_potential(backend):
    rng = np.random.default_rng(SEED + 3)
    h = FD_STEP
    for arm in _arms(rng, 5, backend):
        qb = _state(rng, 10)[0]
        g_fd = np.stack([(arm.potential_energy(qb + h * e) - arm.potential_energy(qb - h * e)) / (2 * h)
                         for e in np.eye(3)], axis=-1)
        assert_close(arm.gravity(qb), g_fd, atol=FD, what="ḡ vs ∂U/∂q̄")
        q = arm.joint_map(qb)
        U = arm.tree_model.potential_energy
        g_fd5 = np.stack([(U(q + h * e) - U(q - h * e)) / (2 * h) for e in np.eye(arm.n)], axis=-1)
        assert_close(arm.tree_model.gravity(q), g_fd5, atol=FD, what="g vs ∂U/∂q (tree joints)")


def test_coriolis_times_qd_is_velocity_term(backend):
    rng = np.random.default_rng(SEED + 4)
    for arm in _arms(rng, 5, backend):
        qb, qbd, _ = _state(rng)
        C = arm.coriolis(qb, qbd)
        assert_close(np.einsum("...ij,...j->...i", C, qbd), arm.velocity_term(qb, qbd), atol=EXACT,
                     what="C̄ q̄̇ vs NE velocity term")
        assert_close(arm.velocity_term(qb, qbd), arm.rnea(qb, qbd, 0 * qbd) - arm.gravity(qb), atol=EXACT,
                     what="velocity term = NE(q, q̇, 0) − g")


def test_bdot_minus_2c_is_skew(backend):
    rng = np.random.default_rng(SEED + 5)
    h = FD_STEP
    for arm in _arms(rng, 5, backend):
        qb, qbd, _ = _state(rng, 15)
        Bdot = (arm.mass_matrix(qb + h * qbd) - arm.mass_matrix(qb - h * qbd)) / (2 * h)
        N_ = Bdot - 2 * arm.coriolis(qb, qbd)
        assert_close(N_, -np.swapaxes(N_, -1, -2), atol=FD, what="Ḃ̄ − 2C̄ skew")
        q, qd = arm.joint_map(qb), qbd @ arm.A.T
        Bdot5 = (arm.tree_model.mass_matrix(q + h * qd) - arm.tree_model.mass_matrix(q - h * qd)) / (2 * h)
        N5 = Bdot5 - 2 * arm.tree_model.coriolis(q, qd)
        assert_close(N5, -np.swapaxes(N5, -1, -2), atol=FD, what="Ḃ − 2C skew (tree joints)")


def test_coriolis_is_christoffel_of_fd_mass_matrix(backend):
    """c_ij = Σ_k ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i) q̇_k with ∂B/∂q by finite differences."""
    rng = np.random.default_rng(SEED + 6)
    h = FD_STEP
    for arm in _arms(rng, 2, backend):
        for qb, qbd in zip(*_state(rng, 5)[:2]):
            dB = np.stack([(arm.mass_matrix(qb + h * e) - arm.mass_matrix(qb - h * e)) / (2 * h)
                           for e in np.eye(3)])            # dB[k, i, j] = ∂b_ij/∂q_k
            c = 0.5 * (np.einsum("kij->ijk", dB) + np.einsum("jik->ijk", dB) - np.einsum("ijk->ijk", dB))
            assert_close(arm.coriolis(qb, qbd), c @ qbd, atol=FD, what="C̄ vs Christoffel symbols")


def test_power_balance(backend):
    """d(T + U)/dt = τᵀ q̄̇ − P_friction along q̄(t) = q̄ + q̄̇ t + ½ q̄̈ t², q̄̇(t) = q̄̇ + q̄̈ t (finite
    differences in t), with τ = actuator_forces: the motors' power goes into energy and friction
    (T includes the rotor inertia; P_friction = Σ f_c |q̄̇| + f_v q̄̇² + f_o q̄̇, the offset's work included)."""
    rng = np.random.default_rng(SEED + 7)
    h = 1e-5
    for arm in _arms(rng, 5, backend, actuation=True):
        act = arm.actuation
        for qb, qbd, qbdd in zip(*_state(rng, 10)):
            E = lambda t: (arm.kinetic_energy(qb + qbd * t + qbdd * t**2 / 2, qbd + qbdd * t)  # noqa: E731
                           + arm.potential_energy(qb + qbd * t + qbdd * t**2 / 2))
            dE = (E(h) - E(-h)) / (2 * h)
            p_friction = arm.dissipated_power(qbd) + act.offset @ qbd
            assert_close(arm.actuator_forces(qb, qbd, qbdd) @ qbd - p_friction, dE, atol=FD, what="power balance")
            assert arm.dissipated_power(qbd) >= 0


def test_forward_dynamics_inverts_actuator_forces(backend):
    rng = np.random.default_rng(SEED + 8)
    for arm in _arms(rng, 5, backend, actuation=True):
        qb, qbd, qbdd = _state(rng)
        tau = arm.actuator_forces(qb, qbd, qbdd)
        assert_close(arm.forward_dynamics(qb, qbd, tau), qbdd, atol=1e-9, what="FD(ID(q̈)) = q̈")
        act = arm.actuation
        assert_close(tau - arm.rnea(qb, qbd, qbdd),
                     act.armature * qbdd + act.coulomb * np.sign(qbd) + act.viscous * qbd + act.offset,
                     atol=EXACT, what="actuator forces − rigid body = armature + friction")
        assert_close(arm.rnea(qb, qbd, qbdd),
                     np.einsum("...ij,...j->...i", arm.mass_matrix(qb), qbdd)
                     + arm.velocity_term(qb, qbd) + arm.gravity(qb), atol=EXACT, what="τ = B q̈ + C q̇ + g")


def test_reduced_dynamics_is_projection(backend):
    """docs/model.md §8–§9: τ̄ = Aᵀ τ(φ(q̄), A q̄̇, A q̄̈), B̄ = Aᵀ B A, C̄ = Aᵀ C A, ḡ = Aᵀ g, for random arms."""
    rng = np.random.default_rng(SEED + 9)
    for arm in _arms(rng, 5, backend):
        A = arm.A
        qb, qbd, qbdd = _state(rng)
        q, qd, qdd = arm.joint_map(qb), qbd @ A.T, qbdd @ A.T
        f = arm.tree_model
        assert_close(arm.rnea(qb, qbd, qbdd), f.rnea(q, qd, qdd) @ A, atol=EXACT, what="τ̄")
        assert_close(arm.mass_matrix(qb), A.T @ f.mass_matrix(q) @ A, atol=EXACT, what="B̄")
        assert_close(arm.coriolis(qb, qbd), A.T @ f.coriolis(q, qd) @ A, atol=EXACT, what="C̄")
        assert_close(arm.gravity(qb), f.gravity(q) @ A, atol=EXACT, what="ḡ")


def test_constructor_parameters():
    rng = np.random.default_rng(SEED + 10)
    links = random_links(rng, 8)
    arm = PSM(links=links, g0=[0, 0, -9.81])
    assert arm.links == links
    assert_close(arm.g0, [0, 0, -9.81], atol=0, what="g0")
    # gravity about the vertical yaw axis cannot load the yaw joint
    assert_close(arm.gravity(_state(rng)[0])[:, 0], np.zeros(N), atol=EXACT, what="yaw gravity with g0 ∥ z0")
    with pytest.raises(ValueError, match=r"links must be 8 LinkInertial objects \(one per body: yaw_link, "):
        PSM(links=links[:4])
    with pytest.raises(ValueError, match=r"links must be 5 LinkInertial"):
        PSM(links=links, bodies="notes")
    with pytest.raises(ValueError, match=r"bodies must be one of 'dvrk', 'notes' or a sequence of Body; got 'wpi'"):
        PSM(bodies="wpi")
    with pytest.raises(ValueError, match=r"g0 must have shape \(3,\); got shape \(2,\)"):
        PSM(g0=[0, 1])
    with pytest.raises(ValueError, match=r"g0 must be finite"):
        PSM(g0=[0, np.nan, 0])
    with pytest.raises(ValueError, match=r"links must be 8 LinkInertial objects"):
        TreeModel(PSM().tree_model.tree, links[:3])


@pytest.mark.parametrize("args, match", [
    (([0, 0, 0], [0, 0], [0, 0, 0]), r"qbar_d must have shape \(\.\.\., 3\)"),
    (([0, 0, np.nan], [0, 0, 0], [0, 0, 0]), r"qbar must be finite"),
    ((np.zeros((4, 3)), np.zeros((5, 3)), np.zeros(3)), r"batch shapes do not broadcast"),
])
def test_bad_dynamics_input(args, match, backend):
    with pytest.raises(ValueError, match=match):
        PSM(backend=backend).rnea(*args)


def test_bad_tau(backend):
    with pytest.raises(ValueError, match=r"tau must be finite"):
        PSM(backend=backend).forward_dynamics([0, 0, 0], [0, 0, 0], [0, np.inf, 0])


def test_batches_equal_single_states(backend):
    rng = np.random.default_rng(SEED + 11)
    arm = _arms(rng, 1, backend)[1]
    qb, qbd, qbdd = _state(rng, 6)
    single = np.array([arm.rnea(a, b, c) for a, b, c in zip(qb, qbd, qbdd)])
    assert_close(arm.rnea(qb, qbd, qbdd), single, atol=EXACT, what="batched τ̄")
    assert_close(arm.mass_matrix(qb), np.array([arm.mass_matrix(a) for a in qb]), atol=EXACT, what="batched B̄")
    # broadcasting: one velocity for many configurations
    assert_close(arm.rnea(qb, qbd[0], qbdd[0]), np.array([arm.rnea(a, qbd[0], qbdd[0]) for a in qb]),
                 atol=EXACT, what="broadcast τ̄")


def test_chain_forward_dynamics_broadcasts_tau_over_one_configuration():
    """One configuration, many torques (and the reverse): same as state by state; and FD(ID) = q̈."""
    rng = np.random.default_rng(SEED + 12)
    f = random_arms(rng, 1)[2].tree_model
    n = f.n
    q, qd, tau = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.normal(size=(4, n))
    assert_close(f.forward_dynamics(q, qd, tau), np.array([f.forward_dynamics(q, qd, t) for t in tau]),
                 atol=EXACT, what="broadcast τ")
    Q = rng.uniform(-1, 1, (4, n))
    qdd = f.forward_dynamics(Q, qd, tau[0])
    assert_close(f.rnea(Q, qd, qdd), np.broadcast_to(tau[0], (4, 5)), atol=1e-10, what="ID(FD(τ)) = τ")


@pytest.mark.parametrize("call", [
    lambda arm: arm.rnea([0, 0, 0], [1e200, 0, 0], [0, 0, 0]),
    lambda arm: arm.velocity_term(np.zeros((2, 3)), [0, 1e200, 0]),
    lambda arm: arm.forward_dynamics([0, 0, 0], [1e200, 0, 0], [0, 0, 0]),
    lambda arm: arm.tree_model.rnea(np.zeros(arm.n), [1e200] + [0] * (arm.n - 1), np.zeros(arm.n)),
    lambda arm: arm.regressor([0, 0, 0], [1e200, 0, 0], [0, 0, 0]),
    lambda arm: arm.actuator_forces([0, 0, 0], [1e200, 0, 0], [0, 0, 0]),
    lambda arm: arm.kinetic_energy([0, 0, 0.1], [1e200, 0, 0]),
])
def test_overflow_is_an_error_not_a_nan(call, backend):
    """Finite but absurd inputs overflow float64: a ValueError naming the inputs, never a silent NaN."""
    with np.errstate(all="ignore"), pytest.raises(ValueError, match=r"overflowed float64 .* = 1e\+200"):
        call(PSM(backend=backend))


def test_links_of_the_wrong_type_are_named():
    with pytest.raises(ValueError, match=r"links\[0\] must be a dvrk_model.LinkInertial; got int"):
        PSM(links=[1, 2, 3, 4, 5], bodies="notes")
