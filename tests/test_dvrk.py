"""The dVRK's joint conventions (dvrk_model.dvrk), checked against the dVRK's own models.

Expected values come from outside dvrk.py: the controller's modified-DH table
(sawIntuitiveResearchKit PSM.json + LARGE_NEEDLE_DRIVER_400006.json),
written out below, and the dVRK Classic URDF (tests/data/dvrk-classic-psm1.urdf), read
here with xml.etree and a small forward-kinematics walk that honours its mimic joints.
"""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _helpers import assert_close, vendored

from dvrk_model import PSM, Geometry, JointLimits, dvrk

SEED = 20261215
N_STATES = 500
N_PIVOT_STATES = 200

EXACT = 1e-12            # exact identities in float64
LITERAL = 3e-5           # the files' 1.5708 for π/2: five angles off by 3.7e-6 each (≤ 1.8e-5); measured 1.2e-5
LITERAL_MIN = 1e-6       # … and that error is really there (not silently rounded away)
URDF_VS_DH = 2e-5        # the URDF's roll link vs the exact controller DH (its 1.5708 literals; measured
                         # 2.0e-6 m on position, 8.9e-6 on rotation entries)
P1_TOL = 3e-3            # pivot P1 vs the Classic URDF [m] (measured 2.5 mm: 0.5185 vs e = 0.516)
P3_TOL = 7e-3            # pivot P3 vs the Classic URDF [m] (measured ≤ 6.77 mm, at the pitch limit: URDF lengths differ)
WRONG_SIDE = 0.05        # a wrong sign choice puts a pivot at least this far off [m] (0.081 or 1.034)
FIT = 1e-9               # a candidate (X, Y, offsets) "fits the tool frame"

URDF = vendored("dvrk-classic-psm1.urdf")

# PSM.json / tool file numbers, independent of dvrk.py
LOWER = np.array([-1.588, -0.925025, 0.0])
UPPER = np.array([1.588, 0.925025, 0.24])
EFFORT = np.array([3.316101, 3.316101, 9.877926])
L_RCC = 0.4318
L_LND = 0.4162

ARM = PSM(geometry=Geometry(sigma=0.0))


def _random_q(rng, n):
    return rng.uniform(LOWER, UPPER, (n, 3))


# ---- the controller's kinematics (modified DH, Craig) ----------------------------------------

def _mdh(alpha, a, theta, d):
    """Craig's T = Rx(α) Tx(a) Rz(θ) Tz(d), batched over θ and d (..., 4, 4)."""
    theta, d = np.broadcast_arrays(np.asarray(theta, float), np.asarray(d, float))
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    T = np.zeros(theta.shape + (4, 4))
    T[..., 0, 0], T[..., 0, 1], T[..., 0, 3] = ct, -st, a
    T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st * ca, ct * ca, -sa, -sa * d
    T[..., 2, 0], T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = st * sa, ct * sa, ca, ca * d
    T[..., 3, 3] = 1.0
    return T


def controller_frame4(q, half_pi=np.pi / 2, l_tool=L_LND):
    """dVRK frame 4 (tool roll frame, roll = 0) in the PSM base frame, from the PSM.json rows:
    yaw (α +π/2, offset +π/2), pitch (α −π/2, offset −π/2), insertion (P, α +π/2, offset −0.4318),
    tool roll (α 0, d = l_tool). ``half_pi`` is π/2 exactly or the files' 1.5708."""
    q = np.asarray(q, float)
    zero = np.zeros(q.shape[:-1])
    return (_mdh(half_pi, 0.0, q[..., 0] + half_pi, zero)
            @ _mdh(-half_pi, 0.0, q[..., 1] - half_pi, zero)
            @ _mdh(half_pi, 0.0, zero, q[..., 2] - L_RCC)
            @ _mdh(0.0, 0.0, zero, zero + l_tool))


# ---- the Classic URDF (xml.etree; mimic joints honoured) -------------------------------------

def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


def _axis_angle(axis, t):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


class ClassicURDF:
    """Joint frames of the Classic PSM1 URDF as functions of the dVRK joints (yaw, pitch, insertion).

    ``value(j) = multiplier · value(mimicked) + offset`` for mimic joints (continuous ones included:
    a continuous joint is a revolute joint without limits)."""

    def __init__(self, path=URDF):
        self.joints = {}
        for j in ET.parse(path).getroot().findall("joint"):
            o, ax, m = j.find("origin"), j.find("axis"), j.find("mimic")
            T = np.eye(4)
            if o is not None:
                T[:3, :3] = _rpy(*map(float, o.get("rpy", "0 0 0").split()))
                T[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
            self.joints[j.get("name")] = {
                "type": j.get("type"), "parent": j.find("parent").get("link"), "child": j.find("child").get("link"),
                "origin": T, "axis": np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()]),
                "mimic": None if m is None else (m.get("joint"), float(m.get("multiplier", "1")),
                                                 float(m.get("offset", "0")))}
        self.by_child = {j["child"]: name for name, j in self.joints.items()}

    def value(self, name, q):
        j = self.joints[name]
        if j["mimic"] is not None:
            other, mult, off = j["mimic"]
            return mult * self.value(other, q) + off
        return dict(zip(("yaw", "pitch", "insertion"), q)).get(name, 0.0)

    def link(self, link, q):
        """Pose of ``link`` in the URDF's root (= the dVRK PSM base frame, origin at the RCM)."""
        if link not in self.by_child:
            return np.eye(4)
        name = self.by_child[link]
        j, M = self.joints[name], np.eye(4)
        if j["type"] in ("revolute", "continuous"):
            M[:3, :3] = _axis_angle(j["axis"], self.value(name, q))
        elif j["type"] == "prismatic":
            M[:3, 3] = j["axis"] * self.value(name, q)
        return self.joint_frame(name, q) @ M

    def joint_frame(self, name, q):
        """The frame of joint ``name`` (its origin; its axis is this frame's ``axis``)."""
        return self.link(self.joints[name]["parent"], q) @ self.joints[name]["origin"]

    def pivots(self, q):
        """(P1, P3, n): origins of joints pitch_2 and pitch_6 and the pitch axis n, in the base frame."""
        pitch = self.joint_frame("pitch", q)
        n = pitch[:3, :3] @ self.joints["pitch"]["axis"]
        return self.joint_frame("pitch_2", q)[:3, 3], self.joint_frame("pitch_6", q)[:3, 3], n


@pytest.fixture(scope="module")
def urdf():
    if not URDF.exists():
        pytest.skip(f"dVRK Classic URDF not found at {URDF}")
    return ClassicURDF(URDF)


def _in_plane_distance(p, u, n):
    """Distance between p and u after projecting both on the plane through the RCM normal to n."""
    d = np.asarray(p, float) - np.asarray(u, float)
    return np.linalg.norm(d - (d @ n) * n)


def _rotations():
    """The 24 rotations with entries in {−1, 0, 1} (signed permutation matrices, det +1)."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            M = np.zeros((3, 3))
            M[range(3), perm] = signs
            if np.linalg.det(M) > 0:
                out.append(M)
    return np.array(out)


# ---- 1. the tool frame -----------------------------------------------------------------------

def test_tool_pose_is_the_controllers_frame4():
    """X · fk(S q + s) · Y equals the controller's frame 4 for random q within the dVRK limits."""
    rng = np.random.default_rng(SEED)
    q = _random_q(rng, N_STATES)
    T = dvrk.tool_pose(q, ARM)
    assert T.shape == (N_STATES, 4, 4)
    assert_close(T, controller_frame4(q), atol=EXACT, what="tool pose vs modified DH (exact π/2)")
    # the files' literal 1.5708 (1.5708 − π/2 = 3.7e-6 rad): measured max error 1.2e-5 on rotation entries,
    # 2.3e-6 m on position, over these 500 states
    err = np.abs(T - controller_frame4(q, half_pi=1.5708)).max()
    assert LITERAL_MIN < err < LITERAL, f"1.5708 literal error {err:.2e}"
    # independent of the arm's geometry, the default arm included; other tool lengths via tool_length=
    for arm in (None, PSM(geometry=Geometry(sigma=0.0568)), PSM(geometry=Geometry(sigma=0.0, b=0.2, e=0.6))):
        assert_close(dvrk.tool_pose(q[:20], arm), controller_frame4(q[:20]), atol=EXACT, what="other geometry")
    assert_close(dvrk.tool_pose(q[:20], ARM, tool_length=0.40), controller_frame4(q[:20], l_tool=0.40),
                 atol=EXACT, what="tool_length=0.40")
    # single state, and frame 5 of frames() times Y is the same pose
    assert_close(dvrk.tool_pose(q[0], ARM), controller_frame4(q[0]), atol=EXACT, what="single state")
    assert_close(dvrk.frames(q[:20], ARM)[:, 5] @ np.diag([-1.0, -1.0, 1.0, 1.0]), controller_frame4(q[:20]),
                 atol=EXACT, what="frames()[5] · Rot_z(π)")


def test_X_Y_are_exact_integer_rotations_and_the_unique_fit():
    """X and Y are integer rotations, and among the 24×24 axis-aligned (X, Y) they are the only pair that
    fits the controller's frame 4 with S = diag(−1, −1, 1) and no yaw/pitch offsets."""
    for M in (dvrk.X, dvrk.Y):
        assert M.dtype.kind == "i" and M.shape == (3, 3)
        assert np.array_equal(M @ M.T, np.eye(3)) and round(np.linalg.det(M)) == 1
    assert np.array_equal(dvrk.X, [[0, 1, 0], [0, 0, 1], [1, 0, 0]])
    assert np.array_equal(dvrk.Y, [[-1, 0, 0], [0, -1, 0], [0, 0, 1]])          # Rot_z(π)
    assert np.array_equal(dvrk.SIGNS, [-1, -1, 1])
    rng = np.random.default_rng(SEED + 1)
    q = _random_q(rng, 40)
    K, F = ARM.fk(q * [-1, -1, 1] - [0, 0, L_RCC - L_LND]), controller_frame4(q)
    R = _rotations()
    fits = [(a, b) for a, b in itertools.product(range(len(R)), repeat=2)
            if np.abs(R[a] @ K[:, :3, :3] @ R[b] - F[:, :3, :3]).max() < FIT
            and np.abs(K[:, :3, 3] @ R[a].T - F[:, :3, 3]).max() < FIT]
    assert len(fits) == 1
    assert np.array_equal(R[fits[0][0]], dvrk.X) and np.array_equal(R[fits[0][1]], dvrk.Y)


def test_urdf_reader_matches_the_controller(urdf):
    """Sanity check of the URDF walk: its roll link is the controller's frame 4 (up to the URDF's 1.5708)."""
    rng = np.random.default_rng(SEED + 2)
    for q in _random_q(rng, 20):
        assert_close(urdf.link("PSM1_roll_link", q), controller_frame4(q),
                     atol=URDF_VS_DH, what="URDF roll link vs modified DH")
    P1, P3, n = urdf.pivots([0.0, 0.0, 0.0])                 # ref §2 numbers at q = 0
    assert_close(n, [-1, 0, 0], atol=1e-4, what="pitch axis")
    assert_close(P1[1:], [-0.5185, 0.0], atol=1e-4, what="P1 (in the pitch plane)")
    assert_close(P3[1:], [-0.04028, 0.15007], atol=1e-4, what="P3 (in the pitch plane)")


# ---- 2. the signs: the pivots decide ---------------------------------------------------------

def _sign_fits(q, signs):
    """Every (offsets, X, Y) with offsets in {0, ±π/2, π} and X, Y axis-aligned such that
    X · fk(S q + offsets) · Y is the controller's frame 4 (insertion offset −(L_RCC − l_tool))."""
    F, R, out = controller_frame4(q), _rotations(), []
    for o1, o2 in itertools.product((0.0, np.pi / 2, np.pi, -np.pi / 2), repeat=2):
        off = np.array([o1, o2, -(L_RCC - L_LND)])
        K = ARM.fk(q * [signs[0], signs[1], 1] + off)
        rot = np.abs(np.einsum("aij,njk,bkl->abnil", R, K[:, :3, :3], R) - F[None, None, :, :3, :3]).max(axis=(2, 3, 4))
        pos = np.abs(np.einsum("aij,nj->ani", R, K[:, :3, 3]) - F[None, :, :3, 3]).max(axis=(1, 2))
        for a, b in zip(*np.nonzero(np.maximum(rot, pos[:, None]) < FIT)):
            out.append((off, R[a], R[b]))
    return out


def _pivot_distances(urdf, q, X, off, signs):
    """Max over q of the in-plane distances of the package's P1, P3 (frames 1, 3, σ = 0) from the URDF's."""
    Fr = ARM.frames(q * [signs[0], signs[1], 1] + off)
    d1, d3 = [], []
    for k, qk in enumerate(q):
        u1, u3, n = urdf.pivots(qk)
        d1.append(_in_plane_distance(X @ Fr[k, 1, :3, 3], u1, n))
        d3.append(_in_plane_distance(X @ Fr[k, 3, :3, 3], u3, n))
    return max(d1), max(d3)


def test_pivots_of_the_chosen_signs_sit_on_the_urdfs(urdf):
    """dvrk.frames(): P1 within 3 mm, P3 within 7 mm of the Classic URDF's pivots (pitch plane), σ = 0."""
    rng = np.random.default_rng(SEED + 3)
    q = _random_q(rng, N_PIVOT_STATES)
    Fr = dvrk.frames(q, ARM)
    assert Fr.shape == (N_PIVOT_STATES, 6, 4, 4)
    d1, d3 = [], []
    for k, qk in enumerate(q):
        u1, u3, n = urdf.pivots(qk)
        d1.append(_in_plane_distance(Fr[k, 1, :3, 3], u1, n))
        d3.append(_in_plane_distance(Fr[k, 3, :3, 3], u3, n))
    # measured: P1 2.50 mm (= 0.5185 − e), P3 ≤ 6.77 mm (its maximum, at pitch = ±0.925)
    assert max(d1) < P1_TOL, f"P1 off by {max(d1):.4f} m"
    assert max(d3) < P3_TOL, f"P3 off by {max(d3):.4f} m"
    assert_close(Fr[:, 0, :3, 3], np.zeros((N_PIVOT_STATES, 3)), atol=EXACT, what="frame 0 at the RCM")


def test_only_the_chosen_signs_put_both_pivots_in_place(urdf):
    """Every sign choice fits the tool frame once X, Y and offsets are refitted; only (−, −) also puts
    P1 and P3 where the URDF has them. Measured (max over states, m):
    (+,+) 1.0345 / 0.0813; (+,−) 1.0345 / 0.0068; (−,+) 0.0025 / 0.0813; (−,−) 0.0025 / 0.0068."""
    rng = np.random.default_rng(SEED + 4)
    q_fit, q = _random_q(rng, 30), _random_q(rng, 60)
    good = []
    for signs in itertools.product((1, -1), repeat=2):
        fits = _sign_fits(q_fit, signs)
        assert fits, f"no tool-frame fit for signs {signs}"        # the tool frame alone cannot decide
        for off, X, Y in fits:
            d1, d3 = _pivot_distances(urdf, q, X, off, signs)
            if d1 < P1_TOL and d3 < P3_TOL:
                good.append((signs, off, X, Y))
            else:
                assert max(d1, d3) > WRONG_SIDE, (signs, d1, d3)     # clearly wrong, not marginal
    assert {g[0] for g in good} == {(-1, -1)}
    # the module's choice is among the good ones: no pitch offset, zero yaw offset, its X and Y
    assert any(np.array_equal(X, dvrk.X) and np.array_equal(Y, dvrk.Y) and np.allclose(off[:2], 0)
               for _, off, X, Y in good)


# ---- 3. joints and efforts: round trips, power, batches, errors ------------------------------

def test_joint_round_trips():
    rng = np.random.default_rng(SEED + 5)
    q, qd, qdd = _random_q(rng, 50), rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    qbar, qbar_d, qbar_dd = dvrk.joints_from_dvrk(q, qd, qdd)
    assert_close(qbar, q * [-1, -1, 1] - [0, 0, L_RCC - L_LND], atol=EXACT, what="q̄ = S q + s")
    back = dvrk.joints_to_dvrk(qbar, qbar_d, qbar_dd)
    for a, b, what in zip(back, (q, qd, qdd), ("q", "qd", "qdd")):
        assert_close(a, b, atol=EXACT, what=what)
    back = dvrk.joints_from_dvrk(*dvrk.joints_to_dvrk(q, qd, qdd))
    for a, b, what in zip(back, (q, qd, qdd), ("q̄", "q̄̇", "q̄̈")):
        assert_close(a, b, atol=EXACT, what=what)
    # None stays None; other tools shift insertion only
    assert dvrk.joints_from_dvrk(q)[1:] == (None, None)
    assert dvrk.joints_to_dvrk(qbar, None, qbar_dd)[1] is None
    q40 = dvrk.joints_from_dvrk(q, tool_length=0.40)[0]
    assert_close(q40 - qbar, np.tile([0, 0, 0.40 - L_LND], (50, 1)), atol=EXACT, what="tool_length shift")
    assert_close(dvrk.joints_to_dvrk(q40, tool_length=0.40)[0], q, atol=EXACT, what="round trip, tool_length")
    # velocities by S: consistent with a finite difference of the position map
    h = 1e-3
    assert_close((dvrk.joints_from_dvrk(q + h * qd)[0] - qbar) / h, qbar_d, atol=1e-9, what="q̄̇ = d q̄/dt")


def test_efforts_are_the_transpose_of_the_velocity_map():
    """τ = Vᵀ τ̄ with q̄̇ = V q̇, so the power τᵀ q̇ = τ̄ᵀ q̄̇ is the same in both coordinates."""
    eye = np.eye(3)
    V = dvrk.joints_from_dvrk(np.zeros((3, 3)), eye)[1].T            # column j: image of e_j
    E_to = dvrk.efforts_to_dvrk(eye).T
    assert_close(E_to, V.T, atol=EXACT, what="efforts_to_dvrk = Vᵀ")
    assert_close(dvrk.efforts_from_dvrk(eye).T @ E_to, eye, atol=EXACT, what="efforts_from_dvrk = inverse")
    rng = np.random.default_rng(SEED + 6)
    q, qd, tau = _random_q(rng, 100), rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    qbar_d = dvrk.joints_from_dvrk(q, qd)[1]
    tau_bar = dvrk.efforts_from_dvrk(tau)
    assert_close(np.sum(tau_bar * qbar_d, -1), np.sum(tau * qd, -1), atol=EXACT, what="power")
    assert_close(dvrk.efforts_to_dvrk(tau_bar), tau, atol=EXACT, what="effort round trip")


def test_batches_and_broadcasting():
    rng = np.random.default_rng(SEED + 7)
    q = _random_q(rng, 20).reshape(4, 5, 3)
    qd = rng.normal(size=3)                                           # broadcasts against the batch
    qbar, qbar_d, _ = dvrk.joints_from_dvrk(q, qd)
    assert qbar.shape == (4, 5, 3) and qbar_d.shape == (3,)
    for i, j in itertools.product(range(4), range(5)):
        assert_close(qbar[i, j], dvrk.joints_from_dvrk(q[i, j])[0], atol=EXACT, what="batch element")
    assert dvrk.tool_pose(q, ARM).shape == (4, 5, 4, 4)
    assert dvrk.frames(q, ARM).shape == (4, 5, 6, 4, 4)
    assert_close(dvrk.tool_pose(q, ARM)[2, 3], dvrk.tool_pose(q[2, 3], ARM), atol=EXACT, what="batched pose")
    assert dvrk.efforts_to_dvrk(np.ones((2, 7, 3))).shape == (2, 7, 3)
    assert dvrk.joints_from_dvrk([0.1, 0.2, 0.3])[0].shape == (3,)


@pytest.mark.parametrize("call, name", [
    (lambda: dvrk.joints_from_dvrk([0.0, 0.0]), "q"),
    (lambda: dvrk.joints_from_dvrk([0.0, np.nan, 0.0]), "q"),
    (lambda: dvrk.joints_from_dvrk([0.0, 0.0, 0.0], [0.0, np.inf, 0.0]), "qd"),
    (lambda: dvrk.joints_from_dvrk([0.0, 0.0, 0.0], None, np.zeros((2, 2))), "qdd"),
    (lambda: dvrk.joints_from_dvrk(np.zeros((2, 3)), np.zeros((3, 3))), "batch shapes"),
    (lambda: dvrk.joints_to_dvrk("abc"), "qbar"),
    (lambda: dvrk.joints_to_dvrk([0, 0, 0], [0, 0]), "qbar_d"),
    (lambda: dvrk.efforts_to_dvrk([1.0, np.nan, 0.0]), "tau_bar"),
    (lambda: dvrk.efforts_from_dvrk(np.zeros(4)), "tau"),
    (lambda: dvrk.tool_pose(np.zeros((5, 2)), ARM), "q"),
    (lambda: dvrk.frames([0, 0, np.nan], ARM), "q"),
    (lambda: dvrk.tool_pose([0, 0, 0], arm="PSM"), "arm"),
    (lambda: dvrk.joints_from_dvrk([0, 0, 0], tool="SCISSORS_400007"), "SCISSORS_400007"),
    (lambda: dvrk.limits(tool="nope"), "LARGE_NEEDLE_DRIVER_400006"),       # lists the known tools
    (lambda: dvrk.tool_pose([0, 0, 0], ARM, tool_length=-0.4), "tool_length"),
    (lambda: dvrk.joints_to_dvrk([0, 0, 0], tool_length=np.nan), "tool_length"),
    (lambda: dvrk.g0_from_dvrk([0.0, -9.81]), "g_dvrk"),
    (lambda: dvrk.g0_to_dvrk([0.0, np.nan, 0.0]), "g0"),
])
def test_bad_input_raises_value_error_naming_it(call, name):
    with pytest.raises(ValueError, match=name):
        call()


# ---- 4. limits -------------------------------------------------------------------------------

def test_limits_in_home_coordinates():
    assert np.array_equal(dvrk.DVRK_LOWER, LOWER) and np.array_equal(dvrk.DVRK_UPPER, UPPER)
    assert np.array_equal(dvrk.DVRK_EFFORT, EFFORT)
    lim = dvrk.limits()
    assert isinstance(lim, JointLimits)
    assert tuple(lim.names) == ("yaw", "pitch", "insertion")
    assert_close([lim.lower[2], lim.upper[2]], [-0.0156, 0.2244], atol=EXACT, what="LND insertion range")
    assert_close(lim.lower[:2], -UPPER[:2], atol=EXACT, what="yaw/pitch lower (symmetric)")
    assert_close(lim.upper[:2], UPPER[:2], atol=EXACT, what="yaw/pitch upper")
    assert_close(lim.effort, EFFORT, atol=EXACT, what="effort magnitudes")
    # every corner of the dVRK box maps into limits(), and the bounds are attained
    corners = np.array(list(itertools.product(*zip(LOWER, UPPER))))
    qbar = dvrk.joints_from_dvrk(corners)[0]
    assert np.all(qbar >= lim.lower - EXACT) and np.all(qbar <= lim.upper + EXACT)
    assert_close(qbar.min(0), lim.lower, atol=EXACT, what="lower attained")
    assert_close(qbar.max(0), lim.upper, atol=EXACT, what="upper attained")
    # and back: the q̄ box corners are the dVRK corners
    back = dvrk.joints_to_dvrk(np.array(list(itertools.product(*zip(lim.lower, lim.upper)))))[0]
    assert np.all(back >= LOWER - EXACT) and np.all(back <= UPPER + EXACT)
    lim40 = dvrk.limits(tool_length=0.40)
    assert_close([lim40.lower[2], lim40.upper[2]], [0.40 - L_RCC, 0.24 + 0.40 - L_RCC], atol=EXACT, what="l=0.40")


# ---- 5. gravity ------------------------------------------------------------------------------

def test_gravity_round_trip():
    g0 = dvrk.g0_from_dvrk()
    assert np.array_equal(dvrk.DVRK_GRAVITY, [0.0, 0.0, -9.81])
    assert_close(np.linalg.norm(g0), 9.81, atol=EXACT, what="|g0|")
    assert_close(g0, [-9.81, 0.0, 0.0], atol=EXACT, what="g0 = Xᵀ (0, 0, −9.81)")
    assert_close(dvrk.g0_to_dvrk(g0), [0.0, 0.0, -9.81], atol=EXACT, what="round trip")
    rng = np.random.default_rng(SEED + 8)
    for g in rng.normal(size=(10, 3)) * 5:
        assert_close(dvrk.g0_to_dvrk(dvrk.g0_from_dvrk(g)), g, atol=EXACT, what="round trip (random g)")
        assert_close(np.linalg.norm(dvrk.g0_from_dvrk(g)), np.linalg.norm(g), atol=EXACT, what="norm")


def test_tool_shaft_hangs_along_gravity_at_zero_pitch_and_yaw():
    """From the controller's DH (independently of dvrk.py): at q = (0, 0, ·) the tool's z axis is the
    base's −z, i.e. along DVRK_GRAVITY, tip 15.6 mm short of the RCM at q3 = 0. The package, with
    g0 = g0_from_dvrk(), sees its own shaft z_5 along its own g0 at the same joint values."""
    down = np.array([0.0, 0.0, -1.0])
    F0 = controller_frame4([0.0, 0.0, 0.0])
    assert_close(F0[:3, 2], down, atol=EXACT, what="controller: shaft at q = 0")
    assert_close(F0[:3, 3], [0.0, 0.0, L_RCC - L_LND], atol=EXACT, what="controller: tip at q = 0")
    q = np.array([0.0, 0.0, 0.1])
    F = controller_frame4(q)
    g_dir = dvrk.DVRK_GRAVITY / np.linalg.norm(dvrk.DVRK_GRAVITY)
    assert_close(F[:3, 2], g_dir, atol=EXACT, what="controller: shaft along gravity at q = (0, 0, 0.1)")
    assert_close(F[:3, 3], (0.1 - (L_RCC - L_LND)) * g_dir, atol=EXACT, what="controller: tip below the RCM")
    arm = PSM(geometry=Geometry(sigma=0.0), g0=dvrk.g0_from_dvrk())
    qbar = dvrk.joints_from_dvrk(q)[0]
    z5 = arm.fk(qbar)[:3, 2]
    assert_close(np.asarray(dvrk.X) @ z5, g_dir, atol=EXACT, what="package shaft, mapped to the dVRK base")
    assert_close(z5, dvrk.g0_from_dvrk() / 9.81, atol=EXACT, what="package shaft along its own g0")
    # tilting pitch by +0.3 rad (dVRK) moves the tip towards the base's −y (controller DH), and the package agrees
    Ft = controller_frame4([0.0, 0.3, 0.1])
    assert Ft[1, 3] < 0
    assert_close(dvrk.tool_pose([0.0, 0.3, 0.1], arm)[:3, 3], Ft[:3, 3], atol=EXACT, what="tilted tip")
