"""Newton–Euler (docs/model.md §8) against closed forms derived by hand with Lagrange's equations.

The polar (R-R-P) manipulator of the notes' problem set, with DH rows
(0, θ1, 0, π/2), (0, θ2, 0, π/2), (d3, 0, 0, 0) and a simple mass distribution:

- link 1: centre of mass on the yaw axis at O_1, isotropic inertia j1;
- link 2: mass m2 at distance l2 along z_2 (``r_{2,C2} = (0, 0, l2)``), isotropic j2;
- link 3: mass m3 at O_3 (the tip, at distance d3 along z_2), isotropic j3;
- gravity g0 = (0, 0, −g).

By hand: z_1 ⊥ z_0, so |ω_2|² = |ω_3|² = θ̇1² + θ̇2²; the shaft direction
u = (c1 s2, s1 s2, −c2) has |∂u/∂θ1| = s2, |∂u/∂θ2| = 1, orthogonal, so a
point at distance r along u moves with |v|² = ṙ² + r² (s2² θ̇1² + θ̇2²).
With K = m2 l2² + m3 d3²:

    T = ½ (j1 + j2 + j3 + K s2²) θ̇1² + ½ (j2 + j3 + K) θ̇2² + ½ m3 ḋ3²
    U = −(m2 l2 + m3 d3) g c2

and Lagrange's equations give

    τ1 = (j1+j2+j3 + K s2²) θ̈1 + 2 K s2 c2 θ̇1 θ̇2 + 2 m3 d3 s2² ḋ3 θ̇1
    τ2 = (j2+j3+K) θ̈2 + 2 m3 d3 ḋ3 θ̇2 − K s2 c2 θ̇1² + (m2 l2 + m3 d3) g s2
    τ3 = m3 d̈3 − m3 d3 (s2² θ̇1² + θ̇2²) − m3 g c2
"""

from __future__ import annotations

import numpy as np
from _helpers import EXACT, assert_close

from dvrk_model import Chain, TreeModel, DHRow, LinkInertial
from dvrk_model.newton_euler import rnea

SEED = 7
J1, J2, J3, M1, M2, M3, L2, G = 0.03, 0.02, 0.001, 1.5, 0.8, 0.4, 0.12, 9.81


def _polar() -> TreeModel:
    chain = Chain((DHRow(0, 0, 0, np.pi / 2, "R"), DHRow(0, 0, 0, np.pi / 2, "R"), DHRow(0, 0, 0, 0, "P")))
    links = (LinkInertial(M1, [0, 0, 0], J1 * np.eye(3)),
             LinkInertial(M2, [0, 0, L2], J2 * np.eye(3)),
             LinkInertial(M3, [0, 0, 0], J3 * np.eye(3)))
    return TreeModel(chain, links, g0=[0, 0, -G])


def _lagrange(q, qd, qdd):
    t2, d3 = q[..., 1], q[..., 2]
    w1, w2, v3 = qd[..., 0], qd[..., 1], qd[..., 2]
    s2, c2 = np.sin(t2), np.cos(t2)
    K = M2 * L2**2 + M3 * d3**2
    tau1 = (J1 + J2 + J3 + K * s2**2) * qdd[..., 0] + 2 * K * s2 * c2 * w1 * w2 + 2 * M3 * d3 * s2**2 * v3 * w1
    tau2 = (J2 + J3 + K) * qdd[..., 1] + 2 * M3 * d3 * v3 * w2 - K * s2 * c2 * w1**2 + (M2 * L2 + M3 * d3) * G * s2
    tau3 = M3 * qdd[..., 2] - M3 * d3 * (s2**2 * w1**2 + w2**2) - M3 * G * c2
    return np.stack([tau1, tau2, tau3], axis=-1)


def test_polar_manipulator_matches_lagrange():
    rng = np.random.default_rng(SEED)
    q = np.column_stack([rng.uniform(-np.pi, np.pi, 500), rng.uniform(-np.pi, np.pi, 500), rng.uniform(-0.3, 0.3, 500)])
    qd, qdd = rng.uniform(-2, 2, (500, 3)), rng.uniform(-5, 5, (500, 3))
    arm = _polar()
    err = assert_close(arm.rnea(q, qd, qdd), _lagrange(q, qd, qdd), atol=EXACT, what="NE vs Lagrange")
    print(f"polar arm: max |τ_NE − τ_Lagrange| = {err:.2e}")
    # and state by state (the unbatched path)
    for k in range(10):
        assert_close(arm.rnea(q[k], qd[k], qdd[k]), _lagrange(q[k], qd[k], qdd[k]), atol=EXACT, what="single state")


def test_polar_partition_closed_forms():
    """B, g and C q̇ of the polar arm against the closed forms of the Lagrangian above."""
    rng = np.random.default_rng(SEED + 1)
    arm = _polar()
    q = rng.uniform(-1, 1, (50, 3))
    s2, d3 = np.sin(q[:, 1]), q[:, 2]
    K = M2 * L2**2 + M3 * d3**2
    B = np.zeros((50, 3, 3))
    B[:, 0, 0], B[:, 1, 1], B[:, 2, 2] = J1 + J2 + J3 + K * s2**2, J2 + J3 + K, M3
    assert_close(arm.mass_matrix(q), B, atol=EXACT, what="B")
    z = np.zeros_like(q)
    assert_close(arm.gravity(q), _lagrange(q, z, z), atol=EXACT, what="g")
    qd = rng.uniform(-2, 2, (50, 3))
    h = _lagrange(q, qd, z) - _lagrange(q, z, z)
    assert_close(arm.velocity_term(q, qd), h, atol=EXACT, what="C q̇")


def test_single_pendulum_textbook():
    """A rod of mass m, length l pivoting about z0 under gravity −g y0:
    τ = (m l²/3) θ̈ + m g (l/2) cos θ (uniform rod, inertia m l²/12 about its centre)."""
    m, l, g = 2.0, 0.5, 9.81
    rod = LinkInertial(m, [-l / 2, 0, 0], np.diag([1e-9 + m * 1e-6, m * l**2 / 12, m * l**2 / 12]))
    arm = TreeModel(Chain((DHRow(0, 0, l, 0),)), (rod,), g0=[0, -g, 0])
    rng = np.random.default_rng(SEED + 2)
    th, thd, thdd = rng.uniform(-3, 3, (3, 100, 1))
    expected = (m * l**2 / 3) * thdd + m * g * (l / 2) * np.cos(th)
    assert_close(arm.rnea(th, thd, thdd), expected, atol=EXACT, what="pendulum τ")


def test_rnea_runs_on_sympy_objects_and_agrees():
    """The recursion evaluated on SymPy numbers (object arrays) gives the float result."""
    sympy = __import__("pytest").importorskip("sympy")
    arm = _polar()
    q, qd, qdd = np.array([0.3, -0.7, 0.12]), np.array([0.5, 1.1, -0.2]), np.array([1.0, -2.0, 0.3])
    tab = arm.tree.table(q)
    obj = lambda x: np.array(np.asarray(x, dtype=float).tolist(), dtype=object)  # noqa: E731
    tau = rnea(np.vectorize(sympy.Float, otypes=[object])(tab), arm.tree.joints, obj(qd), obj(qdd),
               obj(arm.parameters), obj(arm.g0))
    assert tau.dtype == object
    assert_close(np.array(tau, dtype=float), arm.rnea(q, qd, qdd), atol=EXACT, what="sympy vs float NE")
