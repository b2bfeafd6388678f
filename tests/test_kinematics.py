"""Kinematics of the PSM (docs/model.md §1–§6) and of generic DH chains, checked against identities.

Every expected value is an identity of docs/model.md, a textbook closed form or a
finite difference — never a number taken from the code's own output.
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import EXACT, FD, FD_STEP, assert_close, random_geometry, random_links

from dvrk_model import PSM, Chain, DHRow, Geometry
from dvrk_model.dh import dh_transforms

SEED = 20261214
N_RANDOM = 200


def _arms(rng, k=8):
    """The default arm plus k arms of random valid geometry."""
    return [PSM()] + [PSM(geometry=random_geometry(rng)) for _ in range(k)]


def _qbars(rng, n=N_RANDOM):
    """Random q̄, wider than the joint limits (kinematics hold everywhere)."""
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-0.1, 0.4, n)])


# ---- generic DH ----------------------------------------------------------------------------

def test_planar_2r_closed_form():
    """Textbook planar 2R: p = (l1 c1 + l2 c12, l1 s1 + l2 s12, 0), orientation Rz(θ1+θ2)."""
    rng = np.random.default_rng(SEED)
    l1, l2 = 0.7, 0.4
    arm = Chain((DHRow(0, 0, l1, 0), DHRow(0, 0, l2, 0)))
    q = rng.uniform(-np.pi, np.pi, (50, 2))
    T = arm.fk(q)
    c1, s1, c12, s12 = np.cos(q[:, 0]), np.sin(q[:, 0]), np.cos(q.sum(1)), np.sin(q.sum(1))
    assert_close(T[:, 0, 3], l1 * c1 + l2 * c12, atol=EXACT, what="x")
    assert_close(T[:, 1, 3], l1 * s1 + l2 * s12, atol=EXACT, what="y")
    assert_close(T[:, :2, :2], np.stack([np.stack([c12, -s12], -1), np.stack([s12, c12], -1)], -2),
                 atol=EXACT, what="rotation")


def test_dh_transform_is_the_product_of_elementary_motions():
    """A = Rot_z(θ) Trans_z(d) Trans_x(a) Rot_x(α) (docs/model.md §1), built here from 4×4 factors."""
    rng = np.random.default_rng(SEED)
    for d, th, a, al in rng.uniform(-2, 2, (20, 4)):
        c, s = np.cos(th), np.sin(th)
        rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        tz = np.eye(4); tz[2, 3] = d
        tx = np.eye(4); tx[0, 3] = a
        ca, sa = np.cos(al), np.sin(al)
        rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1]])
        assert_close(dh_transforms(np.array([[d, th, a, al]]))[0], rz @ tz @ tx @ rx, atol=EXACT, what="A_i")


def test_prismatic_variable_adds_to_d():
    arm = Chain((DHRow(0.1, 0.3, 0.2, 0.4, "P"),))
    tab = arm.table([0.25])
    assert_close(tab, [[0.35, 0.3, 0.2, 0.4]], atol=0, what="table")


# ---- PSM identities --------------------------------------------------------------------------

def test_rcm_identity_random_geometries():
    """docs/model.md §4: p_4 + (b cos γ) z_4 = 0 and p_5 = p_4 + d5 z_4, for every q̄ and geometry."""
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for arm in _arms(rng):
        qb = _qbars(rng)
        F = arm.frames(qb)
        g = arm.geometry
        p4, z4, p5 = F[:, 4, :3, 3], F[:, 4, :3, 2], F[:, 5, :3, 3]
        worst = max(worst, assert_close(p4 + g.b * np.cos(g.gamma) * z4, np.zeros_like(p4), atol=EXACT, what="RCM"))
        d5 = arm.joint_map(qb)[:, 4]
        assert_close(p5, p4 + d5[:, None] * z4, atol=EXACT, what="p5")
        assert_close(arm.rcm(qb), np.zeros_like(p4), atol=EXACT, what="PSM.rcm")
    print(f"max RCM error {worst:.2e}")


def test_fk_equals_polar_fk():
    """docs/model.md §6: T_0^5(full, φ(q̄)) = T_0^3(polar, q̄), position and orientation."""
    rng = np.random.default_rng(SEED + 1)
    worst = 0.0
    for arm in _arms(rng):
        qb = _qbars(rng)
        worst = max(worst, assert_close(arm.fk(qb), arm.polar_fk(qb), atol=EXACT, what="fk vs polar_fk"))
    print(f"max |fk − polar_fk| {worst:.2e}")


def test_polar_fk_closed_form():
    """The polar arm's tool axis is the spherical direction (c1 s2', s1 s2', −c2') … derived by hand:
    with θ1 = q̄1 + π, θ2 = q̄2 + π/2, z_2 = (cθ1 sθ2, sθ1 sθ2, −cθ2) and p = q̄3 z_2."""
    rng = np.random.default_rng(SEED + 2)
    qb = _qbars(rng)
    t1, t2 = qb[:, 0] + np.pi, qb[:, 1] + np.pi / 2
    z = np.column_stack([np.cos(t1) * np.sin(t2), np.sin(t1) * np.sin(t2), -np.cos(t2)])
    T = PSM().polar_fk(qb)
    assert_close(T[:, :3, 2], z, atol=EXACT, what="tool axis")
    assert_close(T[:, :3, 3], qb[:, 2:3] * z, atol=EXACT, what="tool tip")


def test_home_pose():
    """docs/model.md §5: at q̄ = 0 the tool axis is −x0, the tip is at the RCM, and q = c."""
    rng = np.random.default_rng(SEED + 3)
    for arm in _arms(rng):
        g = arm.geometry
        c = np.array([np.pi, np.pi + g.gamma, g.sigma - g.gamma - np.pi / 2, -g.sigma, g.b * np.cos(g.gamma)])
        assert_close(arm.joint_map(np.zeros(3))[:5], c, atol=EXACT, what="joint_map(0)")
        assert_close(arm.c[:5], c, atol=EXACT, what="PSM.c")
        T = arm.fk(np.zeros(3))
        assert_close(T[:3, 2], [-1, 0, 0], atol=EXACT, what="home tool axis")
        assert_close(T[:3, 3], [0, 0, 0], atol=EXACT, what="home tip")
        # insertion moves the tip along the tool axis, past the RCM
        assert_close(arm.fk([0, 0, 0.1])[:3, 3], [-0.1, 0, 0], atol=EXACT, what="tip at 0.1 m")


def test_joint_map_is_affine_with_A():
    """q = A q̄ + c with docs/model.md §5's A for the notes' chain; the dVRK tree's extra bodies move with
    −pitch (pitch_top, translating), +pitch (pitch_front) and −insertion (insertion_stage)."""
    rng = np.random.default_rng(SEED + 4)
    arm = PSM(geometry=random_geometry(rng), links=random_links(rng, 8))
    g = arm.geometry
    A = np.array([[1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 1, 0], [0, 0, 1],
                  [0, -1, 0], [0, 1, 0], [0, 0, -1]])
    assert_close(arm.A, A, atol=0, what="A")
    assert_close(PSM(bodies="notes").A, A[:5], atol=0, what="A of the notes' chain")
    qb = _qbars(rng)
    q = arm.joint_map(qb)
    th2 = qb[:, 1] + np.pi + g.gamma
    assert_close(q[:, 0], qb[:, 0] + np.pi, atol=EXACT, what="θ1")
    assert_close(q[:, 1], th2, atol=EXACT, what="θ2")
    assert_close(q[:, 2], -th2 + g.sigma + np.pi / 2, atol=EXACT, what="θ3 constraint")
    assert_close(q[:, 3], th2 - g.sigma - g.gamma - np.pi, atol=EXACT, what="θ4 constraint")
    assert_close(q[:, 4], qb[:, 2] + g.b * np.cos(g.gamma), atol=EXACT, what="d5")


def test_dh_rows_match_spec_table():
    """docs/model.md §4's reduced table, rows (d, θ, a, α), written out here from docs/model.md."""
    rng = np.random.default_rng(SEED + 5)
    arm = PSM(geometry=random_geometry(rng))
    b, e, s, g = arm.geometry.b, arm.geometry.e, arm.geometry.sigma, arm.geometry.gamma
    for qb in _qbars(rng, 20):
        t1, t2, d5 = qb[0] + np.pi, qb[1] + np.pi + g, qb[2] + b * np.cos(g)
        expected = [[-e * np.cos(s), t1, e * np.sin(s), np.pi / 2],
                    [0, t2, b, 0],
                    [0, -t2 + s + np.pi / 2, e, 0],
                    [0, t2 - s - g - np.pi, b * np.sin(g), np.pi / 2],
                    [d5, 0, 0, 0]]
        assert_close(arm.dh_rows(qb)[:5], expected, atol=EXACT, what="DH table")


def test_parallelogram_is_one():
    """|P0P1| = |P2P3| = e, |P1P2| = |P3P0| = b, P1P2 ∥ P3P0 (docs/model.md §2), and the tool-holder triangle."""
    rng = np.random.default_rng(SEED + 6)
    for arm in _arms(rng):
        g = arm.geometry
        F = arm.frames(_qbars(rng))
        P = F[:, :5, :3, 3]
        P0, P1, P2, P3, P4 = (P[:, k] for k in range(5))
        dist = lambda u, v: np.linalg.norm(u - v, axis=-1)  # noqa: E731
        n = len(P0)
        assert_close(dist(P0, P1), np.full(n, g.e), atol=EXACT, what="|P0P1|")
        assert_close(dist(P2, P3), np.full(n, g.e), atol=EXACT, what="|P2P3|")
        assert_close(dist(P1, P2), np.full(n, g.b), atol=EXACT, what="|P1P2|")
        assert_close(dist(P3, P0), np.full(n, g.b), atol=EXACT, what="|P3P0|")
        # opposite sides of the quadrilateral P0 P1 P2 P3 are equal vectors: P1P2 ∥ P3P0
        assert_close(P2 - P1, P3 - P0, atol=EXACT, what="P1→P2 = P0→P3")
        assert_close(P1 - P0, P2 - P3, atol=EXACT, what="P0→P1 = P3→P2")
        assert_close(dist(P3, P4), np.full(n, g.b * np.sin(g.gamma)), atol=EXACT, what="|P3P4|")
        assert_close(dist(P4, P0), np.full(n, g.b * np.cos(g.gamma)), atol=EXACT, what="|P4P0|")


def _fd_twist(f, qb, k, h=FD_STEP):
    """Central differences of the pose T(q̄) along q̄_k: (ṗ, ω) with ω̂ = Ṙ Rᵀ."""
    dq = np.zeros(3); dq[k] = h
    Tp, Tm, T = f(qb + dq), f(qb - dq), f(qb)
    pd = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
    W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ T[:3, :3].T
    return np.concatenate([pd, [W[2, 1], W[0, 2], W[1, 0]]])


def test_jacobian_against_finite_differences():
    rng = np.random.default_rng(SEED + 7)
    for arm in _arms(rng, 4):
        for qb in _qbars(rng, 15):
            J = arm.jacobian(qb)
            J_fd = np.column_stack([_fd_twist(arm.fk, qb, k) for k in range(3)])
            assert_close(J, J_fd, atol=FD, what="tool Jacobian vs finite differences")
    # batch of Jacobians equals the single ones
    qb = _qbars(rng, 5)
    assert_close(arm.jacobian(qb), np.array([arm.jacobian(x) for x in qb]), atol=EXACT, what="batched J")


def test_within_limits():
    arm = PSM()
    assert arm.within_limits([0, 0, 0.1]) is True
    assert arm.within_limits(arm.limits.upper) is True
    assert arm.within_limits([1.6, 0, 0.1]) is False
    assert arm.within_limits([0, 0, -0.01]) is True          # the dVRK's insertion zero is 15.6 mm before the RCM
    assert arm.within_limits([0, 0, -0.02]) is False
    assert list(arm.within_limits([[0, 0, 0.1], [0, 1.0, 0.1]])) == [True, False]
    # kinematics stay defined outside the limits
    assert np.all(np.isfinite(arm.fk([3.0, 2.0, 0.5])))
    assert "pitch: [-0.925025, 0.925025] rad" in str(arm.limits) and "N·m" in str(arm.limits)


# ---- bad input ---------------------------------------------------------------------------------

@pytest.mark.parametrize("qbar, match", [
    ([0.0, 0.0], r"qbar must have shape \(\.\.\., 3\); got shape \(2,\)"),
    ([[0.0, 0.0, 0.0, 0.0]], r"qbar must have shape \(\.\.\., 3\); got shape \(1, 4\)"),
    ([0.0, np.nan, 0.0], r"qbar must be finite; got nan at index \(1,\)"),
    ([0.0, 0.0, np.inf], r"qbar must be finite; got inf"),
    ("abc", r"qbar must be a real array"),
])
def test_bad_qbar(qbar, match):
    with pytest.raises(ValueError, match=match):
        PSM().fk(qbar)


@pytest.mark.parametrize("kw, match", [
    ({"b": 0.0}, r"Geometry.b must be > 0 m"),
    ({"e": -0.5}, r"Geometry.e must be > 0 m"),
    ({"gamma": np.pi / 2}, r"Geometry.gamma must be in \(0, π/2\)"),
    ({"gamma": 0.0}, r"Geometry.gamma must be in \(0, π/2\)"),
    ({"sigma": np.nan}, r"Geometry.sigma must be finite"),
    ({"b": "x"}, r"Geometry.b must be a real number"),
])
def test_bad_geometry(kw, match):
    with pytest.raises(ValueError, match=match):
        Geometry(**kw)


def test_bad_chain_and_rows():
    with pytest.raises(ValueError, match=r"DHRow.joint must be 'R' .* got 'X'"):
        DHRow(0, 0, 0, 0, "X")
    with pytest.raises(ValueError, match=r"DHRow.a must be finite"):
        DHRow(0, 0, np.inf, 0)
    with pytest.raises(ValueError, match=r"Chain.rows must be a non-empty sequence of DHRow"):
        Chain(())
    with pytest.raises(ValueError, match=r"q must have shape \(\.\.\., 2\)"):
        Chain((DHRow(0, 0, 1, 0), DHRow(0, 0, 1, 0))).fk([0.0])
    with pytest.raises(ValueError, match=r"frame must be in 0…2; got 3"):
        Chain((DHRow(0, 0, 1, 0), DHRow(0, 0, 1, 0))).jacobian([0.0, 0.0], frame=3)


def test_extra_bodies_move_as_named():
    """The dVRK tree's extra bodies (model.py): pitch_top keeps the orientation of pitch_bottom (both
    translate) at PITCH_AXIS_OFFSET along the pitch axis from it; pitch_front rotates with pitch (antiparallel
    to pitch_back) and ends on the RCM's pitch-axis line; insertion_stage sits at RCM − q̄3 z_4."""
    from dvrk_model.model import PITCH_AXIS_OFFSET
    rng = np.random.default_rng(SEED + 9)
    for arm in _arms(rng):
        if arm.body_set != "dvrk":
            continue
        names = [b.name for b in arm.bodies]
        k = {n: names.index(n) + 1 for n in names}                     # frame index of each body
        qb = _qbars(rng)
        F = arm.body_frames(qb)
        z1 = F[:, 1, :3, 2]
        assert_close(F[:, k["pitch_top"], :3, :3], F[:, k["pitch_bottom"], :3, :3], atol=EXACT, what="pitch_top ∥")
        assert_close(F[:, k["pitch_top"], :3, 3] - F[:, k["pitch_bottom"], :3, 3], PITCH_AXIS_OFFSET * z1,
                     atol=EXACT, what="pitch_top offset along the pitch axis")
        assert_close(F[:, k["pitch_front"], :3, 0], -F[:, k["pitch_back"], :3, 0], atol=EXACT, what="pitch_front")
        assert_close(F[:, k["pitch_front"], :3, 3], PITCH_AXIS_OFFSET * z1, atol=EXACT, what="pitch_front end")
        T4 = F[:, 4]
        assert_close(F[:, k["insertion_stage"], :3, 3], -qb[:, 2:3] * T4[:, :3, 2], atol=EXACT,
                     what="insertion stage moves opposite to insertion")
