"""Linear parameters, the regressor and joint friction (docs/model.md §10) on the chain, the dVRK tree and random trees.

Independent computations used here:
- the regressor's columns by Newton–Euler run with unit parameter vectors (``newton_euler.rnea`` with
  π = e_i: the dynamics are linear in π, so that is column i; the regressor itself never does this);
- actuation terms written out here from docs/model.md §10 (Coulomb sign, viscous, offset, armature);
- parallel-axis theorem and the pseudo-inertia of docs/model.md §10, written out here;
- the numerical rank of the stacked regressor (SVD).
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import EXACT, assert_close, random_actuation, random_arms, random_inertial

from dvrk_model import PSM, LinkInertial
from dvrk_model.links import is_physical, pseudo_inertia
from dvrk_model.newton_euler import rnea

SEED = 11
N = 30
RANK_TOL = 1e-9     # relative singular value below which a stacked-regressor direction counts as zero


def _states(rng, n=N):
    qb = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-0.9, 0.9, n), rng.uniform(0, 0.22, n)])
    return qb, rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-3, 3, (n, 3))


def test_regressor_times_parameters_is_actuator_forces():
    rng = np.random.default_rng(SEED)
    for arm in random_arms(rng, 6, actuation=True):
        qb, qbd, qbdd = _states(rng)
        Y = arm.regressor(qb, qbd, qbdd)
        assert Y.shape == (N, 3, len(arm.parameters))
        assert_close(Y @ arm.parameters, arm.actuator_forces(qb, qbd, qbdd), atol=EXACT, what="Y π = τ_act")


def test_regressor_columns_are_newton_euler_of_unit_parameters():
    """Column block k of the rigid-body regressor = Aᵀ NE(q, q̇, q̈; π_k = e_i, other bodies 0)."""
    rng = np.random.default_rng(SEED + 1)
    for arm in random_arms(rng, 3):
        qb, qbd, qbdd = _states(rng, 4)
        tree = arm.tree_model.tree
        tab, qd, qdd = tree.table(arm.joint_map(qb)), qbd @ arm.A.T, qbdd @ arm.A.T
        Y = arm.regressor(qb, qbd, qbdd)
        for col in range(10 * arm.n):
            pi = np.zeros((arm.n, 10))
            pi.flat[col] = 1.0
            tau = rnea(tab, tree.joints, qd, qdd, pi, arm.g0, tree.parents) @ arm.A
            assert_close(Y[..., col], tau, atol=EXACT, what=f"regressor column {arm.parameter_names[col]}")


def test_actuation_columns_and_terms_written_out():
    rng = np.random.default_rng(SEED + 2)
    act = random_actuation(rng)
    arm = PSM(actuation=act, backend="newton-euler")
    qb, qbd, qbdd = _states(rng)
    qbd[0] = 0.0                                                          # sign(0) = 0: no Coulomb force
    expected = act.armature * qbdd + act.coulomb * np.sign(qbd) + act.viscous * qbd + act.offset
    assert_close(arm.actuator_forces(qb, qbd, qbdd) - arm.rnea(qb, qbd, qbdd), expected, atol=EXACT,
                 what="actuation forces")
    Y = arm.regressor(qb, qbd, qbdd)[..., 10 * arm.n:]
    for j, name in enumerate(("yaw", "pitch", "insertion")):
        block = Y[:, :, 4 * j:4 * j + 4]
        assert arm.parameter_names[10 * arm.n + 4 * j:10 * arm.n + 4 * j + 4] == tuple(
            f"{name}.{t}" for t in ("coulomb", "viscous", "offset", "armature"))
        assert_close(block[:, j], np.column_stack([np.sign(qbd[:, j]), qbd[:, j], np.ones(N), qbdd[:, j]]),
                     atol=0, what=f"{name} actuation columns")
        assert_close(np.delete(block, j, axis=1), np.zeros((N, 2, 4)), atol=0, what="other joints' columns")


def test_linearity_sum_of_parameter_vectors():
    """For two physically consistent parameter vectors, the forces of π₁ + π₂ are the sum of theirs;
    the regressor does not depend on π."""
    rng = np.random.default_rng(SEED + 3)
    for arm in random_arms(rng, 3, actuation=True):
        other = PSM(arm.geometry, [random_inertial(rng, b.name) for b in arm.bodies], arm.g0,
                    bodies=arm.bodies if arm.body_set == "custom" else arm.body_set,
                    actuation=random_actuation(rng), backend="newton-euler")
        both = arm.with_parameters(arm.parameters + other.parameters)
        qb, qbd, qbdd = _states(rng)
        assert_close(both.actuator_forces(qb, qbd, qbdd),
                     arm.actuator_forces(qb, qbd, qbdd) + other.actuator_forces(qb, qbd, qbdd),
                     atol=EXACT, what="τ(π₁ + π₂) = τ(π₁) + τ(π₂)")
        assert_close(other.regressor(qb, qbd, qbdd), arm.regressor(qb, qbd, qbdd), atol=0,
                     what="regressor independent of π")


def test_without_actuation_actuator_forces_equal_rnea():
    rng = np.random.default_rng(SEED + 4)
    for arm in random_arms(rng, 3) + [PSM(links="representative")]:
        if arm.parameter_set == "identified":            # the default arm has its identified friction
            assert not arm.actuation.is_zero
            continue
        assert arm.actuation.is_zero
        qb, qbd, qbdd = _states(rng)
        assert_close(arm.actuator_forces(qb, qbd, qbdd), arm.rnea(qb, qbd, qbdd), atol=0, what="no actuation")


def test_parameter_names_and_round_trip():
    for arm in (PSM(), PSM(bodies="notes")):
        names = arm.parameter_names
        assert len(names) == len(set(names)) == len(arm.parameters) == 10 * arm.n + 12
        assert names[:10] == tuple(f"yaw_link.{k}" for k in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz",
                                                              "Iyy", "Iyz", "Izz"))
        assert [n.split(".")[1] for n in names[-12:]] == ["coulomb", "viscous", "offset", "armature"] * 3
        back = arm.with_parameters(arm.parameters)
        assert_close(back.parameters, arm.parameters, rtol=EXACT, atol=EXACT, what="with_parameters round trip")


def test_standard_parameters_written_out():
    """π = (m, m c, I_O) with I_O = I_C + m (cᵀc 𝟙 − c cᵀ) (parallel axes), and back."""
    rng = np.random.default_rng(SEED + 5)
    for _ in range(20):
        link = random_inertial(rng)
        m, c, Ic = link.mass, link.com, link.inertia
        IO = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
        expected = [m, *(m * c), IO[0, 0], IO[0, 1], IO[0, 2], IO[1, 1], IO[1, 2], IO[2, 2]]
        assert_close(link.parameters, expected, atol=EXACT, what="π")
        back = LinkInertial.from_parameters(link.parameters)
        assert_close(back.com, c, atol=EXACT, what="com round trip")
        assert_close(back.inertia, Ic, atol=EXACT, what="inertia round trip")
        assert is_physical(link.parameters)


def test_pseudo_inertia_decides_physical_consistency():
    """J = [[½ tr(I) 𝟙 − I, h], [hᵀ, m]] ≻ 0 iff realisable: true for point masses spread in space
    (J = Σ m_i [p_i; 1][p_i; 1]ᵀ), false for a negative mass or moments violating the triangle inequality."""
    rng = np.random.default_rng(SEED + 6)
    pts, ms = rng.uniform(-0.2, 0.2, (6, 3)), rng.uniform(0.1, 1.0, 6)
    J = sum(m * np.outer(np.append(p, 1), np.append(p, 1)) for m, p in zip(ms, pts))
    I = sum(m * (p @ p * np.eye(3) - np.outer(p, p)) for m, p in zip(ms, pts))
    pi = np.array([ms.sum(), *(ms @ pts), I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]])
    assert_close(pseudo_inertia(pi), J, atol=EXACT, what="pseudo-inertia of point masses")
    assert is_physical(pi)
    assert not is_physical(np.array([-1.0, 0, 0, 0, 1, 0, 0, 1, 0, 1]))
    assert not is_physical(np.array([1.0, 0, 0, 0, 1, 0, 0, 1, 0, 3]))      # moments (1, 1, 3)
    arm = PSM(backend="newton-euler")
    bad = arm.parameters.copy()
    bad[0] = -1.0
    with pytest.raises(ValueError, match=r"bodies \['yaw_link'\] are not physically consistent"):
        arm.with_parameters(bad)
    bad = arm.parameters.copy()
    bad[-12] = -0.1
    with pytest.raises(ValueError, match=r"parameters: yaw.coulomb must be >= 0; got -0.1"):   # the user's name
        arm.with_parameters(bad)
    with pytest.raises(ValueError, match=r"parameters must have shape \(92,\); got shape \(3,\)"):
        arm.with_parameters([1, 2, 3])


def _rank(arm, rng, n=400):
    qb, qbd, qbdd = _states(rng, n)
    W = arm.regressor(qb, qbd, qbdd).reshape(-1, len(arm.parameters))
    s = np.linalg.svd(W, compute_uv=False)
    return int(np.sum(s > RANK_TOL * s[0]))


def test_stacked_regressor_rank_grows_with_the_mechanism():
    """The dVRK tree (extra bodies, friction, armature) has a higher rank than the notes' chain;
    the rank never exceeds the parameter count."""
    rng = np.random.default_rng(SEED + 7)
    notes, dvrk = _rank(PSM(bodies="notes"), rng), _rank(PSM(), rng)
    assert dvrk > notes
    assert dvrk <= len(PSM().parameters)
