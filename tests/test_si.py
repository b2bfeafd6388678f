"""The dVRK-Si PSM beside the Classic, and every dVRK instrument (issue 19).

Every reference here is written from the public dVRK files (sawIntuitiveResearchKit's share/kinematic/
and share/tool/, the jhu-dvrk Si URDF), not from the package's code:

(a) the Si controller's modified-DH chain (``PSM_Si.json`` rows + an instrument's roll row, exact π/2);
(b) the dVRK's Si gravity-compensation model (``PSM_Si_physical.json``: modified-DH rows with their
    couplings and point masses, τ = −Σ m_k J_k(q)ᵀ g), with the file's rounded constants as written;
(c) Pinocchio on the jhu-dvrk Si URDF (``tests/data/dvrk-si-psm1.urdf``, mimic joints), rnea and crba.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dvrk_model import PSM, dvrk

DATA = Path(__file__).resolve().parent / "data"
SI_URDF = DATA / "dvrk-si-psm1.urdf"

# tolerances (named, tiered)
EXACT = 1e-12          # float64 identities (kinematics, loop closure, same model two ways)
PINOCCHIO = 1e-10      # the same dynamics computed by Pinocchio on a URDF
GC_FILE = 5e-5         # the dVRK's Si gravity model with its rounded constants (ref §2: ~1.3e-5 measured)

# ---- the Si controller, PSM_Si.json (sawIntuitiveResearchKit) -----------------------------------
SI_LOWER = np.array([-2.964, -1.265, 0.0])
SI_UPPER = np.array([2.964, 1.301, 0.29])
SI_EFFORT = np.array([17.0845, 17.0845, 40.9063])
SI_L = 0.4826


def mdh(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """Craig's modified DH: Rx(α) Tx(a) Rz(θ) Tz(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1.0]])


def controller_frame4(q: np.ndarray, roll_d: float, offset: float = -SI_L) -> np.ndarray:
    """Frame 4 (the roll frame at roll = 0) of the controller's chain in its base frame (PSM_Si.json +
    the instrument's first row: α = 0, a = 0, θ = 0, d = roll_d); θ = q + offset, d = q + offset."""
    T = mdh(math.pi / 2, 0.0, q[0] + math.pi / 2, 0.0)
    T = T @ mdh(-math.pi / 2, 0.0, q[1] - math.pi / 2, 0.0)
    T = T @ mdh(math.pi / 2, 0.0, 0.0, q[2] + offset)
    return T @ mdh(0.0, 0.0, 0.0, roll_d)


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(SI_LOWER, SI_UPPER, size=(n, 3))


# ---- the dVRK's Si gravity model, PSM_Si_physical.json (ref §2), rows as written -------------
# α, a, θ, d, (which q, its factor, 'theta' or 'd'), mass, centre of mass in the row's frame
GC_ROWS = (
    (1.570796327, 0.0, 1.570796327, 0.0, (0, 1.0, "theta"), 0.994, (-0.094, 0.082, 0.0)),
    (-1.570796327, -0.0712, 1.570796327, 0.0, None, 0.0, (0.0, 0.0, 0.0)),
    (0.0, 0.2913, -2.04193, 0.0, (1, 1.0, "theta"), 1.005, (0.011, -0.056, 0.0)),
    (0.0, 0.203130, 1.83474, 0.0, (1, -1.0, "theta"), 2.060, (0.004, -0.020, 0.0)),
    (0.0, 0.346122, 0.207187, 0.0, (1, 1.0, "theta"), 2.041, (0.019, 0.013, 0.0)),
    (-1.570796327, 0.0602, 3.14159625, -0.1800, (2, 0.5, "d"), 0.0, (0.0, 0.0, 0.0)),
    (0.0, -0.0320, 0.0, -0.1215, (2, 0.5, "d"), 0.637, (0.018, 0.0, 0.060)),
)


def exact_gc_rows() -> tuple:
    """The same model with exact π/2, π and the parallelogram recomputed from the file's vertex
    comments (P2 − P1 = (−0.0922, −0.1810), P3 − P1 = (0.24652, −0.2522) in the intermediate axes)."""
    p2, p3 = np.array([-0.0922, -0.1810]), np.array([0.24652, -0.2522])
    th1 = math.atan2(p2[1], p2[0])
    th12 = math.atan2(*(p3 - p2)[::-1])
    rows = list(GC_ROWS)
    h = math.pi / 2
    rows[0] = (h, 0.0, h) + rows[0][3:]
    rows[1] = (-h, -0.0712, h) + rows[1][3:]
    rows[2] = (0.0, 0.2913, th1) + rows[2][3:]
    rows[3] = (0.0, float(np.linalg.norm(p2)), th12 - th1) + rows[3][3:]
    rows[4] = (0.0, float(np.linalg.norm(p3 - p2)), -th12) + rows[4][3:]
    rows[5] = (-h, 0.0602, math.pi) + rows[5][3:]
    return tuple(rows)


def gc_chain(q: np.ndarray, rows: tuple = GC_ROWS) -> list[np.ndarray]:
    """The row frames in the model's base frame at controller joint values q."""
    T, out = np.eye(4), []
    for al, a, th, d, var, *_ in rows:
        if var is not None:
            j, f, where = var
            if where == "theta":
                th = th + f * q[j]
            else:
                d = d + f * q[j]
        T = T @ mdh(al, a, th, d)
        out.append(T.copy())
    return out


def gc_gravity(q: np.ndarray, g: np.ndarray, rows: tuple = GC_ROWS) -> np.ndarray:
    """τ = −Σ_k m_k J_k(q)ᵀ g: the torques [N·m, N·m, N] that hold the point masses against g (m/s², base frame).

    J_k, the Jacobian of mass k's position w.r.t. q, from each row's joint: a revolute row i turning by
    f·q_j about z_i through o_i moves p by f (z_i × (p − o_i)) per unit q_j; a prismatic one by f z_i.
    """
    F = gc_chain(q, rows)
    tau = np.zeros(3)
    for k, (*_, m, c) in enumerate(rows):
        if m == 0.0:
            continue
        p = F[k][:3, :3] @ np.array(c) + F[k][:3, 3]
        J = np.zeros((3, 3))
        for i in range(k + 1):
            var = rows[i][4]
            if var is None:
                continue
            j, f, where = var
            z, o = F[i][:3, 2], F[i][:3, 3]
            J[:, j] += f * (np.cross(z, p - o) if where == "theta" else z)
        tau -= m * J.T @ g
    return tau


def random_gravity(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return 9.81 * v / np.linalg.norm(v)


# ---- the instruments of sawIntuitiveResearchKit share/tool/: name → roll-row D [m] --------------------------------
TOOLS_MD = {
    "BOWEL_GRASPER_400127": 0.4162, "CADIERE_FORCEPS_400049": 0.4162, "CADIERE_FORCEPS_420049": 0.467,
    "CURVED_SCISSORS_400178": 0.4162, "CURVED_SCISSORS_420178": 0.467, "DEBAKEY_FORCEPS_400036": 0.4162,
    "DEBAKEY_FORCEPS_420036": 0.467, "DOUBLE_FENESTRATED_GRASPER_400189": 0.4162,
    "FENESTRATED_BIPOLAR_FORCEPS_400205": 0.4162, "FENESTRATED_BIPOLAR_FORCEPS_420205": 0.467,
    "LARGE_CLIP_APPLIER_400230": 0.4162, "LARGE_CLIP_APPLIER_420230": 0.467,
    "LARGE_NEEDLE_DRIVER_400006": 0.4162, "LARGE_NEEDLE_DRIVER_420006": 0.467,
    "LARGE_NEEDLE_DRIVER_420006_GEARED": 0.467, "LARGE_SUTURECUT_NEEDLEDRIVER_420296": 0.467,
    "LONG_TIP_FORCEPS_400048": 0.4162, "LONG_TIP_FORCEPS_420048": 0.467,
    "LRG_SUTURECUT_NEEDLE_DRIVER_400296": 0.4162, "MARYLAND_BIPOLAR_FORCEPS_400172": 0.4162,
    "MARYLAND_BIPOLAR_FORCEPS_420172": 0.467, "MARYLAND_DISSECTOR_400143": 0.4024,
    "MEDIUM-LARGE_CLIP_APPLIER_420327": 0.467, "MEGA_NEEDLE_DRIVER_400194": 0.4162,
    "MEGA_NEEDLE_DRIVER_420194": 0.467, "MEGA_NEEDLE_DRIVER_420194_GEARED": 0.467,
    "MEGA_SUTURECUT_NEEDLE_DRIVER_400309": 0.4162, "MEGA_SUTURECUT_NEEDLE_DRIVER_420309": 0.467,
    "MEGA_SUTURECUT_NEEDLE_DRIVER_420309_GEARED": 0.467, "MICRO_FORCEPS_400033": 0.4162,
    "MICRO_FORCEPS_420033": 0.467, "MONOPOLAR_CURVED_SCISSORS_400179": 0.4162,
    "MONOPOLAR_CURVED_SCISSORS_420179": 0.467, "NEEDLE_DRIVER_400117": 0.4024, "NEEDLE_DRIVER_420117": 0.4532,
    "PERMANENT_CAUTERY_HOOK_400183": 0.4162, "PERMANENT_CAUTERY_HOOK_420183": 0.467,
    "PERMANENT_CAUTERY_HOOK_420183_GEARED": 0.467, "PERMANENT_CAUTERY_SPATULA_400184": 0.4162,
    "PERMANENT_CAUTERY_SPATULA_420184": 0.467, "POTTS_SCISSORS_400001": 0.4162, "POTTS_SCISSORS_420001": 0.467,
    "PROGRASP_FORCEPS_400093": 0.4162, "PROGRASP_FORCEPS_420093": 0.467, "PROGRASP_FORCEPS_420093_GEARED": 0.467,
    "RESANO_FORCEPS_400181": 0.4162, "RESANO_FORCEPS_420181": 0.467, "ROUND_TIP_SCISSORS_400007": 0.4162,
    "ROUND_TIP_SCISSORS_420007": 0.467, "ROUND_TOOTH_FORCEPS_400035": 0.4162, "SMALL_CLIP_APPLIER_400003": 0.4162,
    "STAPLER_45_410298": 0.41557, "TENACULUM_FORCEPS_400207": 0.4162, "THORACIC_GRASPER_400208": 0.4162,
}


def generation_of(name: str) -> str:
    """The tool files: model numbers 420xxx are Si instruments, the others (400xxx, 410298) Classic."""
    return "si" if "_420" in name else "classic"


# =============================================================================================
# kinematics vs the Si controller
# =============================================================================================
def test_tool_pose_equals_si_controller_frame4():
    rng = np.random.default_rng(19)
    q = random_q(rng, 300)
    T = dvrk.tool_pose(q, arm="si")
    ref = np.array([controller_frame4(qi, 0.467) for qi in q])
    assert np.max(np.abs(T - ref)) < EXACT


def test_tool_pose_with_needle_driver_420117_roll_row():
    rng = np.random.default_rng(20)
    q = random_q(rng, 200)
    T = dvrk.tool_pose(q, arm="si", tool="NEEDLE_DRIVER_420117")
    ref = np.array([controller_frame4(qi, 0.4532) for qi in q])
    assert np.max(np.abs(T - ref)) < EXACT
    # the Si map is not the Classic one: the Classic's insertion offset with this roll row is another frame
    classic = np.array([controller_frame4(qi, 0.4532, offset=-0.4318) for qi in q])
    assert np.min(np.linalg.norm(T[:, :3, 3] - classic[:, :3, 3], axis=-1)) > 0.05 - 1e-12


def test_a_psm_carries_its_tool_and_joint_map():
    rng = np.random.default_rng(32)
    q = random_q(rng, 50)
    arm = PSM(arm="si", tool="NEEDLE_DRIVER_420117")
    ref = np.array([controller_frame4(qi, 0.4532) for qi in q])
    assert np.max(np.abs(dvrk.tool_pose(q, arm=arm) - ref)) < EXACT
    # frames: the package's frames in the controller's base; the last (the tool tip) is frame 4 turned by Y
    F = dvrk.frames(q, arm=arm)
    assert np.max(np.abs(F[:, -1] @ np.diag([-1.0, -1.0, 1.0, 1.0]) - ref)) < EXACT
    assert abs(dvrk.limits(arm=arm).lower[2] - (0.4532 - SI_L)) < EXACT


def test_si_and_classic_default_instruments_give_the_same_tip():
    """0.4826 − 0.467 = 0.4318 − 0.4162 = 0.0156 m: the two arms' default instruments put the tip at the
    same place for the same controller values (the maps differ in their insertion offsets)."""
    rng = np.random.default_rng(21)
    q = rng.uniform([-1.5, -0.9, 0.0], [1.5, 0.9, 0.24], size=(100, 3))
    Ts, Tc = dvrk.tool_pose(q, arm="si"), dvrk.tool_pose(q, arm="classic")
    assert np.max(np.abs(Ts - Tc)) < EXACT
    assert np.max(np.abs(Tc - np.array([controller_frame4(qi, 0.4162, -0.4318) for qi in q]))) < EXACT


def test_si_limits_and_efforts():
    lim = dvrk.limits(arm="si")
    qbar_lo = dvrk.joints_from_dvrk(SI_LOWER, arm="si")[0]
    qbar_hi = dvrk.joints_from_dvrk(SI_UPPER, arm="si")[0]
    assert np.allclose(lim.lower, np.minimum(qbar_lo, qbar_hi), atol=EXACT, rtol=0)
    assert np.allclose(lim.upper, np.maximum(qbar_lo, qbar_hi), atol=EXACT, rtol=0)
    assert np.array_equal(lim.effort, SI_EFFORT)
    assert np.allclose(PSM(arm="si").limits.lower, lim.lower, atol=EXACT, rtol=0)
    # insertion [0, 0.29] m of the controller is [−0.0156, 0.2744] m of the tip past the RCM (0.467 m tools)
    assert abs(lim.lower[2] - (0.467 - SI_L)) < EXACT and abs(lim.upper[2] - (0.29 + 0.467 - SI_L)) < EXACT


def test_joint_map_round_trip_and_power():
    rng = np.random.default_rng(22)
    q, qd, tau = random_q(rng, 50), rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    for arm in ("si", PSM(arm="si"), PSM(arm="si", parameters="cad")):
        qbar, qbar_d, _ = dvrk.joints_from_dvrk(q, qd, arm=arm)
        back = dvrk.joints_to_dvrk(qbar, qbar_d, arm=arm)
        assert np.max(np.abs(back[0] - q)) < EXACT and np.max(np.abs(back[1] - qd)) < EXACT
        tau_bar = dvrk.efforts_from_dvrk(tau, arm=arm)
        assert np.max(np.abs(np.sum(tau * qd, -1) - np.sum(tau_bar * qbar_d, -1))) < EXACT
        assert np.max(np.abs(dvrk.efforts_to_dvrk(tau_bar, arm=arm) - tau)) < EXACT


# =============================================================================================
# the bodies: parallelogram, RCM, and where the gravity model puts the pivots
# =============================================================================================
def _body_frames(arm: PSM, qbar: np.ndarray) -> dict[str, np.ndarray]:
    F = arm.body_frames(qbar)
    return {b.name: F[..., k + 1, :, :] for k, b in enumerate(arm.bodies)}


def test_parallelogram_closes_and_rcm_is_fixed():
    rng = np.random.default_rng(23)
    arm = PSM(arm="si")
    qbar = dvrk.joints_from_dvrk(random_q(rng, 300), arm="si")[0]
    F = _body_frames(arm, qbar)
    P1, P2, P3 = (F[n][:, :3, 3] for n in ("yaw_link", "pitch1", "pitch2"))
    # P1 P2 P3 P0 (P0 the RCM, frame 0's origin) is a parallelogram: P2 − P1 = P3 − P0, P3 − P2 = P0 − P1
    assert np.max(np.abs((P2 - P1) - P3)) < EXACT
    assert np.max(np.abs((P3 - P2) + P1)) < EXACT
    # pitch2 translates (its orientation is the yaw link's times a constant); pitch3 turns with pitch1
    R = {n: F[n][:, :3, :3] for n in F}
    rel2 = np.swapaxes(R["yaw_link"], -1, -2) @ R["pitch2"]
    assert np.max(np.abs(rel2 - rel2[0])) < EXACT
    rel3 = np.swapaxes(R["pitch1"], -1, -2) @ R["pitch3"]
    assert np.max(np.abs(rel3 - rel3[0])) < EXACT
    # the tool axis (z of pitch3 and of both insertion stages) passes through the RCM; the tip is q̄3 past it
    for name in ("pitch3", "insertion1", "insertion2"):
        p, z = F[name][:, :3, 3], F[name][:, :3, 2]
        miss = p - np.sum(p * z, -1)[:, None] * z
        assert np.max(np.linalg.norm(miss, axis=-1)) < EXACT, name
    tip = F["insertion2"][:, :3, 3]
    assert np.max(np.abs(np.sum(tip * F["insertion2"][:, :3, 2], -1) - qbar[:, 2])) < EXACT
    assert np.max(np.abs(arm.rcm(qbar))) < EXACT
    # the two stages telescope: insertion1 moves half of insertion2's travel along the same axis
    d1 = np.sum(F["insertion1"][:, :3, 3] * F["insertion1"][:, :3, 2], -1)
    assert np.max(np.abs((d1 - d1[0]) - (qbar[:, 2] - qbar[0, 2]) / 2)) < EXACT


def test_pivots_where_the_gravity_model_puts_them():
    """P1, P2, P3 and the stage axis of the arm = those of the gravity model's chain with exact constants
    (its base 0.63002 m = 0.2913 + 0.33872 from the RCM along the yaw axis, axes of the controller's base)."""
    rng = np.random.default_rng(24)
    arm = PSM(arm="si")
    X = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)     # the controller's base frame (PSM.json)
    rcm = np.array([0.0, 0.2913 + 0.24652 + 0.0922, 0.0])
    worst = 0.0
    for q in random_q(rng, 100):
        F = _body_frames(arm, dvrk.joints_from_dvrk(q, arm="si")[0])
        G = gc_chain(q, exact_gc_rows())
        for name, row in (("yaw_link", 2), ("pitch1", 3), ("pitch2", 4)):   # P1, P2, P3: origins of pitch1..3
            worst = max(worst, float(np.linalg.norm(X @ F[name][:3, 3] + rcm - G[row][:3, 3])))
        worst = max(worst, float(np.linalg.norm(X @ F["insertion2"][:3, 2] - G[6][:3, 2])))
    assert worst < EXACT


# =============================================================================================
# gravity vs the dVRK's own Si model
# =============================================================================================
def _package_gc_gravity(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    arm = PSM(arm="si", parameters="dvrk-gc", g0=dvrk.g0_from_dvrk(g, arm="si"))
    return dvrk.efforts_to_dvrk(arm.gravity(dvrk.joints_from_dvrk(q, arm="si")[0]), arm="si")


def test_gravity_equals_the_dvrk_si_gravity_model():
    rng = np.random.default_rng(25)
    worst = 0.0
    for q in random_q(rng, 200):
        g = random_gravity(rng)
        ref = gc_gravity(q, g)
        worst = max(worst, float(np.linalg.norm(_package_gc_gravity(q, g) - ref) / np.linalg.norm(ref)))
    assert worst < GC_FILE, worst


def test_gravity_equals_the_reconciled_model_exactly():
    """With exact π/2, π and the parallelogram from the vertex comments the two agree to round-off: the
    residual of the test above is the file's rounding alone."""
    rng = np.random.default_rng(26)
    rows = exact_gc_rows()
    for q in random_q(rng, 100):
        g = random_gravity(rng)
        ref = gc_gravity(q, g, rows)
        assert np.linalg.norm(_package_gc_gravity(q, g) - ref) < EXACT * max(1.0, np.linalg.norm(ref))


def test_gc_gravity_reference_against_finite_differences_of_its_potential():
    """The reference itself: τ = ∂U/∂q with U = −Σ m_k gᵀ p_k (central differences, h = 1e-6)."""
    rng = np.random.default_rng(27)

    def U(q: np.ndarray, g: np.ndarray) -> float:
        F = gc_chain(q)
        return -sum(m * g @ (F[k][:3, :3] @ np.array(c) + F[k][:3, 3]) for k, (*_, m, c) in enumerate(GC_ROWS))

    h = 1e-6
    for q in random_q(rng, 20):
        g = random_gravity(rng)
        fd = np.array([(U(q + h * e, g) - U(q - h * e, g)) / (2 * h) for e in np.eye(3)])
        assert np.allclose(gc_gravity(q, g), fd, atol=math.sqrt(h) * 1e-2, rtol=0)


def test_gc_set_is_point_masses():
    arm = PSM(arm="si", parameters="dvrk-gc")
    masses = {b.name: link.mass for b, link in zip(arm.bodies, arm.links)}
    assert masses == pytest.approx({"yaw_link": 0.994, "pitch1": 1.005, "pitch2": 2.060, "pitch3": 2.041,
                                    "insertion2": 0.637, "insertion1": 0.0}, abs=1e-15)
    for link in arm.links:
        assert np.array_equal(link.inertia, np.zeros((3, 3)))


def test_default_parameters_are_the_dvrk_gc_set():
    a, b = PSM(arm="si"), PSM(arm="si", parameters="dvrk-gc")
    assert np.array_equal(a.parameters, b.parameters)


# =============================================================================================
# the cad set vs Pinocchio on the jhu Si URDF
# =============================================================================================
pin = pytest.importorskip("pinocchio")


def _pin_model(urdf: str | Path, from_text: bool = False):
    model = pin.buildModelFromXML(urdf, mimic=True) if from_text else pin.buildModelFromUrdf(str(urdf), mimic=True)
    names = list(model.names)
    idx_q = [model.joints[names.index(n)].idx_q for n in ("yaw", "pitch", "insertion")]
    idx_v = [model.joints[names.index(n)].idx_v for n in ("yaw", "pitch", "insertion")]
    return model, model.createData(), idx_q, idx_v


def _pin_dynamics(model, data, idx_q, idx_v, u, ud, udd, g):
    model.gravity.linear = np.asarray(g, dtype=float)
    q, v, a = pin.neutral(model), np.zeros(model.nv), np.zeros(model.nv)
    q[idx_q], v[idx_v], a[idx_v] = u, ud, udd
    tau = pin.rnea(model, data, q, v, a)[idx_v]
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    return tau, M[np.ix_(idx_v, idx_v)]


def _package_dynamics(arm: PSM, u, ud, udd):
    qbar, qbar_d, qbar_dd = dvrk.joints_from_dvrk(u, ud, udd, arm=arm)
    tau = dvrk.efforts_to_dvrk(arm.rnea(qbar, qbar_d, qbar_dd), arm=arm)
    S = np.diag(dvrk.efforts_to_dvrk(np.ones(3), arm=arm))
    return tau, S @ arm.mass_matrix(qbar) @ S


def _random_state(rng):
    return (rng.uniform([-2.9, -1.2, 0.0], [2.9, 1.2, 0.29]), rng.normal(size=3), rng.normal(size=3))


def test_cad_set_equals_pinocchio_on_the_si_urdf():
    rng = np.random.default_rng(28)
    model, data, iq, iv = _pin_model(SI_URDF)
    assert model.nq == 7                      # yaw, pitch, insertion + the instrument's four (ref §3)
    worst_tau = worst_M = 0.0
    for _ in range(100):
        u, ud, udd = _random_state(rng)
        g = random_gravity(rng)
        arm = PSM(arm="si", parameters="cad", g0=dvrk.g0_from_dvrk(g, arm="si"))
        tau_p, M_p = _pin_dynamics(model, data, iq, iv, u, ud, udd, g)
        tau, M = _package_dynamics(arm, u, ud, udd)
        worst_tau = max(worst_tau, float(np.max(np.abs(tau - tau_p)) / max(1.0, np.max(np.abs(tau_p)))))
        worst_M = max(worst_M, float(np.max(np.abs(M - M_p)) / max(1.0, np.max(np.abs(M_p)))))
    assert worst_tau < PINOCCHIO and worst_M < PINOCCHIO, (worst_tau, worst_M)


def test_cad_set_through_the_package_urdf_export():
    from dvrk_model.urdf import urdf_string

    rng = np.random.default_rng(29)
    arm = PSM(arm="si", parameters="cad")
    model, data, iq, iv = _pin_model(urdf_string(arm), from_text=True)
    ref_model, ref_data, riq, riv = _pin_model(SI_URDF)
    for _ in range(50):
        u, ud, udd = _random_state(rng)
        g = np.array([0.0, 0.0, -9.81])
        tau_e, M_e = _pin_dynamics(model, data, iq, iv, u, ud, udd, g)
        tau_r, M_r = _pin_dynamics(ref_model, ref_data, riq, riv, u, ud, udd, g)
        tau, M = _package_dynamics(arm, u, ud, udd)
        scale = max(1.0, np.max(np.abs(tau_r)))
        assert np.max(np.abs(tau_e - tau)) < PINOCCHIO * scale
        assert np.max(np.abs(tau_e - tau_r)) < PINOCCHIO * scale
        assert np.max(np.abs(M_e - M_r)) < PINOCCHIO * max(1.0, np.max(np.abs(M_r)))


def test_cad_arm_reads_urdf_joint_values():
    """The cad arm's joint values are the URDF's: its tool frame is the URDF's roll link (at roll = 0)
    for the same values, turned by the controller's Y = Rot_z(π) as for every arm."""
    rng = np.random.default_rng(30)
    model, data, iq, iv = _pin_model(SI_URDF)
    fid = model.getFrameId("PSM1_roll_link")
    arm = PSM(arm="si", parameters="cad")
    for _ in range(30):
        u = _random_state(rng)[0]
        q = pin.neutral(model)
        q[iq] = u
        pin.framesForwardKinematics(model, data, q)
        ref = data.oMf[fid].homogeneous
        assert np.max(np.abs(dvrk.tool_pose(u, arm=arm) - ref)) < EXACT


def test_parameter_sets_differ_as_reported():
    gc, cad = PSM(arm="si", parameters="dvrk-gc"), PSM(arm="si", parameters="cad")
    assert sum(link.mass for link in gc.links) == pytest.approx(0.994 + 1.005 + 2.060 + 2.041 + 0.637, abs=1e-12)
    assert sum(link.mass for link in cad.links) == pytest.approx(1.7571 + 4.017 + 2.1982 + 0.75206, abs=1e-12)


def test_strict_check_stays_for_with_parameters():
    arm = PSM(arm="si", parameters="dvrk-gc")
    with pytest.raises(ValueError, match="physically consistent"):
        arm.with_parameters(arm.parameters)


# =============================================================================================
# instruments
# =============================================================================================
def test_instrument_table_is_dvrk_tools_md():
    from dvrk_model.arm import load_arm

    assert dict(dvrk.TOOLS) == TOOLS_MD
    for arm in ("classic", "si"):
        table = load_arm(arm).instruments
        assert {n: (i.tool_length, i.generation) for n, i in table.items()} == {
            n: (length, generation_of(n)) for n, length in TOOLS_MD.items()}


@pytest.mark.parametrize("name", sorted(TOOLS_MD))
def test_every_instrument_accepted_for_its_generation(name):
    gen = generation_of(name)
    other = "classic" if gen == "si" else "si"
    assert dvrk.tool_length_of(name, arm=gen) == TOOLS_MD[name]
    L = SI_L if gen == "si" else 0.4318
    q = np.array([0.3, -0.2, 0.1])
    assert np.max(np.abs(dvrk.tool_pose(q, arm=gen, tool=name) - controller_frame4(q, TOOLS_MD[name], -L))) < EXACT
    with pytest.raises(ValueError) as err:
        dvrk.tool_pose(q, arm=other, tool=name)
    assert "\n" not in str(err.value) and name in str(err.value)
    # an explicit length overrides the generation check
    T = dvrk.tool_pose(q, arm=other, tool_length=TOOLS_MD[name])
    L_other = 0.4318 if gen == "si" else SI_L
    assert np.max(np.abs(T - controller_frame4(q, TOOLS_MD[name], -L_other))) < EXACT


def test_default_instruments():
    assert dvrk.tool_length_of(arm="classic") == 0.4162
    assert dvrk.tool_length_of(arm="si") == 0.467
    assert PSM(arm="si").tool_length == 0.467


def test_wrong_generation_refused_in_one_line():
    with pytest.raises(ValueError) as err:
        PSM(arm="si", tool="LARGE_NEEDLE_DRIVER_400006")
    msg = str(err.value)
    assert "\n" not in msg and "LARGE_NEEDLE_DRIVER_400006" in msg and "tool_length" in msg


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvrk_model", *args], capture_output=True, text=True, timeout=300)


def test_cli_refuses_a_wrong_generation_tool(tmp_path):
    out = tmp_path / "x.urdf"
    r = _cli("urdf", "--arm", "si", "--tool", "LARGE_NEEDLE_DRIVER_400006", "-o", str(out))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_tool_length_sets_the_insertion_offset(tmp_path):
    """--tool-length L: the exported URDF's tool tip at the controller's values is tool_pose's with that length
    (the controller's chain with a roll row of d = L)."""
    out = tmp_path / "si.urdf"
    r = _cli("urdf", "--arm", "si", "--tool-length", "0.45", "-o", str(out))
    assert r.returncode == 0, r.stderr
    model, data, iq, iv = _pin_model(out)
    fid = model.getFrameId("tool_tip")
    rng = np.random.default_rng(31)
    base = model.getFrameId("base_link")
    for q in random_q(rng, 20):
        x = pin.neutral(model)
        x[iq] = q
        pin.framesForwardKinematics(model, data, x)
        T = data.oMf[base].actInv(data.oMf[fid]).homogeneous
        ref = dvrk.tool_pose(q, arm="si", tool_length=0.45)
        assert np.max(np.abs(T[:3, 3] - ref[:3, 3])) < EXACT
        assert np.max(np.abs(ref - controller_frame4(q, 0.45))) < EXACT


# =============================================================================================
# the check's rows for the Si arm
# =============================================================================================
def test_check_rows_pass_for_the_si_arm():
    """Every row of ``python -m dvrk_model check --arm si`` (the identities of docs/model.md, Pinocchio with and without
    mimic joints, yourdfpy, MuJoCo) on the default (dvrk-gc) set; few samples here, the CLI runs 100."""
    pytest.importorskip("yourdfpy")
    pytest.importorskip("mujoco")
    from dvrk_model.check import run_checks

    rows = run_checks(PSM(arm="si", backend="newton-euler"), None, 4, 0, False)
    names = " ".join(r.name for r in rows)
    assert all(r.passed for r in rows), [r.name for r in rows if not r.passed]
    assert "pin mimic" in names and "pin tree" in names and "yourdfpy" in names and "MuJoCo" in names
    assert len(rows) == 39


def test_identify_fit_and_predict_for_the_si_arm(tmp_path):
    """``identify fit --arm si`` on a synthetic Si recording (controller values, efforts of the Si model with
    known friction) recovers the friction and writes a parameter file of the Si arm; ``identify predict``
    with it reproduces the efforts. (No public Si recording exists: this is how a lab gets its set.)"""
    pytest.importorskip("cvxpy")
    from dvrk_model.actuation import Actuation
    from dvrk_model.params import load_params

    t = np.arange(0.0, 8.0, 1 / 200)
    w = 2 * np.pi * 0.25
    amp, harm, ph, mid = np.array([0.6, 0.5, 0.1]), np.array([1, 2, 3]), np.array([0.0, 0.3, 0.5]), np.array([0, 0, 0.15])
    q = mid + amp * np.sin(np.outer(t, harm * w) + ph)
    qd = amp * harm * w * np.cos(np.outer(t, harm * w) + ph)
    qdd = -amp * (harm * w) ** 2 * np.sin(np.outer(t, harm * w) + ph)
    act = Actuation(coulomb=[0.1, 0.1, 0.5], viscous=[0.05, 0.05, 1.0], offset=[0, 0, 0], armature=[0.01, 0.01, 0.1])
    truth = PSM(arm="si", actuation=act, g0=dvrk.g0_from_dvrk(arm="si"))
    qb, qbd, qbdd = dvrk.joints_from_dvrk(q, qd, qdd, arm=truth)
    tau = dvrk.efforts_to_dvrk(truth.actuator_forces(qb, qbd, qbdd), arm=truth)
    rec, fit, pred = tmp_path / "si.csv", tmp_path / "si_fit.toml", tmp_path / "pred.csv"
    np.savetxt(rec, np.column_stack([t, q, qd, tau]), delimiter=",", comments="",
               header="t,q_yaw,q_pitch,q_insertion,qd_yaw,qd_pitch,qd_insertion,tau_yaw,tau_pitch,tau_insertion")
    common = ["--data", str(rec), "--format", "csv", "--cutoff", "0"]
    r = _cli("identify", "fit", "--arm", "si", *common, "--method", "ols", "--friction", "classic", "--saturation", "0", "-o", str(fit))
    assert r.returncode == 0, r.stderr
    model = load_params(fit)
    assert model.arm.name == "si"
    # the file holds the physically consistent parameters nearest the least-squares fit (identify's rule):
    # Coulomb and viscous friction come back to ~1e-2 (the armature lumps with the bodies' inertia)
    for term in ("coulomb", "viscous"):
        assert np.allclose(getattr(model.actuation, term), getattr(act, term), rtol=3e-2, atol=0), term
    r = _cli("identify", "predict", "--params", str(fit), *common, "-o", str(pred))
    assert r.returncode == 0, r.stderr
    p = np.genfromtxt(pred, delimiter=",", skip_header=1)
    ok = ~np.isnan(p).any(axis=1)
    assert ok.sum() > 1000 and np.max(np.abs(p[ok] - tau[ok])) < 1e-2 * np.max(np.abs(tau))
