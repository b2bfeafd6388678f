"""Derive the dVRK-Si PSM's numbers for ``dvrk_model/data/arms/si*.toml`` from the public dVRK files.

Sources (facts and figures): the controller's ``PSM_Si.json``, the dVRK's Si gravity-compensation
model ``PSM_Si_physical.json`` (sawIntuitiveResearchKit share/kinematic/) and the jhu-dvrk Si URDF
(``tests/data/dvrk-si-psm1.urdf``). numpy only; prints the TOML tables it derives::

    python scripts/make_si_arm.py geometry      # b, e, sigma, gamma of the Si parallelogram
    python scripts/make_si_arm.py dvrk-gc       # the gravity model's point masses in the Si bodies' frames
    python scripts/make_si_arm.py cad           # the URDF's CAD inertials in those bodies' frames
    python scripts/make_si_arm.py cad-bodies    # the URDF's bodies as standard-DH rows

How the Si bodies are reconciled with the controller's exact kinematics
----------------------------------------------------------------------
The gravity model's rows are rounded (π/2 as 1.570796327, insertion1's θ = 3.14159625, the
parallelogram's angles to 6 digits), so its chain closes to ~1e-6 m only. Its own comments give
the parallelogram's vertices at q = 0 (from pitch1's origin, in the intermediate frame's axes):
P1 = (0, 0), P2 = (−0.0922, −0.1810), P3 = (0.24652, −0.2522), and the yaw-to-pitch1 offset
(−0.0712, 0, −0.2913). Read as the notes' parallelogram (docs/model.md §2) these are exactly
``b sin γ = 0.0922``, ``b cos γ = 0.181`` (P1P2 = P3P0 = b, the tool-holder triangle P3 P4 P0),
``e sin σ = 0.0712``, ``e cos σ = 0.24652 + 0.0922 = 0.33872`` (P0P1 = P2P3 = e, σ the in-plane
pitch-pivot offset): the Si arm is the notes' chain with these four numbers, its RCM 0.63002 m
(= 0.2913 + 0.33872) along the yaw axis from the gravity model's base, and the two insertion
stages (insertion1 q3/2 on pitch3, insertion2 q3/2 on insertion1: the instrument adaptor moves
q3). With exact π/2, π and these numbers the chain closes to 1e-16 (``tests/test_si.py``). The
tool frame is the controller's (insertion offset 0.4826 m, ``PSM_Si.json``); the masses sit where
the gravity model puts them (its insertion2 origin is q3 − 0.4825 m along the shaft from the RCM,
0.1 mm from the controller's 0.4826: the point mass keeps the file's position).
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "tests" / "data" / "dvrk-si-psm1.urdf"

# ---- the Si parallelogram from the gravity model's vertex comments ---------------------------
B_SIN_G, B_COS_G = 0.0922, 0.181            # |P3P4|, |P4P0| [m]
E_SIN_S, E_COS_S = 0.0712, 0.24652 + 0.0922  # in-plane offset of P1 from the yaw axis, P1 to RCM along it [m]
B = math.hypot(B_SIN_G, B_COS_G)
GAMMA = math.atan2(B_SIN_G, B_COS_G)
E = math.hypot(E_SIN_S, E_COS_S)
SIGMA = math.atan2(E_SIN_S, E_COS_S)
RCM_FROM_GC_BASE = 0.2913 + E_COS_S          # [m] along the gravity model's −z_yaw (= +y_base)

L_RCC_SI = 0.4826        # PSM_Si.json insertion offset [m]
TOOL_SI = 0.467          # LARGE_NEEDLE_DRIVER_420006 roll-row d [m]

# dVRK base ← package frame 0 (the same X as the Classic: dvrk_model/dvrk.py)
X = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)


def sdh(d: float, theta: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH: Rz(θ) Tz(d) Tx(a) Rx(α)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]])


def mdh(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    """Modified DH (Craig): Rx(α) Tx(a) Rz(θ) Tz(d)."""
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1.0]])


# The Si bodies in the package's conventions (standard DH from frame 0 at the RCM, z0 the yaw axis;
# q̄ = (yaw, pitch, insertion of the tip past the RCM)): name, parent, joint, d, θ, a, α, coupling, offset
SI_BODIES = (
    ("yaw_link", -1, "R", -E * math.cos(SIGMA), 0.0, E * math.sin(SIGMA), math.pi / 2, (1, 0, 0), math.pi),
    ("pitch1", 0, "R", 0.0, 0.0, B, 0.0, (0, 1, 0), math.pi + GAMMA),
    ("pitch2", 1, "R", 0.0, 0.0, E, 0.0, (0, -1, 0), SIGMA - GAMMA - math.pi / 2),
    ("pitch3", 2, "R", 0.0, 0.0, B * math.sin(GAMMA), math.pi / 2, (0, 1, 0), -SIGMA),
    ("insertion2", 3, "P", 0.0, 0.0, 0.0, 0.0, (0, 0, 1), B * math.cos(GAMMA)),
    ("insertion1", 3, "P", 0.0, 0.0, 0.0, 0.0, (0, 0, 0.5), -0.18 + (L_RCC_SI - TOOL_SI) / 2),
)


def si_body_frames(qbar: np.ndarray) -> list[np.ndarray]:
    """Each Si body's frame in package frame 0 at q̄."""
    out: list[np.ndarray] = []
    for _, parent, joint, d, th, a, al, coupling, off in SI_BODIES:
        qk = float(np.dot(coupling, qbar)) + off
        T = sdh(d + qk, th, a, al) if joint == "P" else sdh(d, th + qk, a, al)
        out.append(T if parent < 0 else out[parent] @ T)
    return out


def gc_frames(q: np.ndarray) -> list[np.ndarray]:
    """The gravity model's row frames (yaw, intermediate, pitch1, pitch2, pitch3, insertion1, insertion2)
    in its base frame, with exact π/2, π and the parallelogram recomputed from the vertex comments."""
    q1, q2, q3 = q
    th1 = math.atan2(-B_COS_G, -B_SIN_G)
    th3 = SIGMA
    th2 = -th1 - th3
    rows = [(math.pi / 2, 0, math.pi / 2 + q1, 0), (-math.pi / 2, -E_SIN_S, math.pi / 2, 0),
            (0, 0.2913, th1 + q2, 0), (0, B, th2 - q2, 0), (0, E, th3 + q2, 0),
            (-math.pi / 2, B_SIN_G - 0.032, math.pi, -0.18 + q3 / 2), (0, -0.032, 0, -0.1215 + q3 / 2)]
    T = np.eye(4)
    out = []
    for r in rows:
        T = T @ mdh(*r)
        out.append(T.copy())
    return out


GC_MASSES = {  # row: (mass kg, centre of mass in that row's frame m) — PSM_Si_physical.json (ref §2)
    "yaw": (0.994, (-0.094, 0.082, 0.0)), "pitch1": (1.005, (0.011, -0.056, 0.0)),
    "pitch2": (2.060, (0.004, -0.020, 0.0)), "pitch3": (2.041, (0.019, 0.013, 0.0)),
    "insertion1": (0.0, (0.0, 0.0, 0.0)), "insertion2": (0.637, (0.018, 0.0, 0.060)),
}
# Si body ← gravity-model row (index into gc_frames)
GC_ROW = {"yaw_link": (0, "yaw"), "pitch1": (2, "pitch1"), "pitch2": (3, "pitch2"), "pitch3": (4, "pitch3"),
          "insertion2": (6, "insertion2"), "insertion1": (5, "insertion1")}


def _base4() -> np.ndarray:
    """Gravity-model base frame ← package frame 0: rotation X, the RCM at (0, 0.63002, 0)."""
    T = np.eye(4)
    T[:3, :3] = X
    T[:3, 3] = (0.0, RCM_FROM_GC_BASE, 0.0)
    return T


def dvrk_gc() -> dict[str, tuple[float, np.ndarray]]:
    """mass and centre of mass of each Si body in its own frame (the gravity model's point masses)."""
    rng = np.random.default_rng(1)
    out = {}
    base = _base4()
    for trial in range(3):   # the body-fixed transform is the same at every state (checked)
        q = rng.uniform([-2.9, -1.2, 0.0], [2.9, 1.3, 0.29])
        qbar = np.array([-q[0], -q[1], q[2] - (L_RCC_SI - TOOL_SI)])
        Fp = si_body_frames(qbar)
        Fg = gc_frames(q)
        for k, (name, *_rest) in enumerate(SI_BODIES):
            row, key = GC_ROW[name]
            m, c = GC_MASSES[key]
            T = np.linalg.inv(base @ Fp[k]) @ Fg[row]
            ck = T[:3, :3] @ np.array(c) + T[:3, 3]
            if trial and np.max(np.abs(ck - out[name][1])) > 1e-12:
                raise SystemExit(f"{name}: body frame and gravity-model frame are not rigidly attached")
            out[name] = (m, ck)
    return out


# ---- the URDF's bodies as standard-DH rows (the cad arm) ----------------------------------------
def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = _rpy(*map(float, el.get("rpy", "0 0 0").split()))
        T[:3, 3] = list(map(float, el.get("xyz", "0 0 0").split()))
    return T


def read_urdf(path: Path = URDF) -> tuple[dict, dict]:
    root = ET.parse(path).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {link.get("name"): link for link in root.findall("link")}
    return joints, links


def _dh_row(Fp: np.ndarray, point: np.ndarray, direction: np.ndarray, x_hint: np.ndarray | None = None
            ) -> tuple[float, float, float, float, np.ndarray]:
    """The standard-DH row ``(d, θ, a, α)`` from frame ``Fp`` (its z the joint axis) to the frame whose z is
    the line (``point``, ``direction``) (both in frame 0), and that frame. For a line parallel to z_p the
    common normal is taken through ``x_hint``'s foot (or through Fp's origin)."""
    R, o = Fp[:3, :3], Fp[:3, 3]
    zp = R[:, 2]
    u = direction / np.linalg.norm(direction)
    n = np.cross(zp, u)
    if np.linalg.norm(n) < 1e-12:                       # parallel: normal from z_p towards the line
        w = point - o
        w = w - np.dot(w, zp) * zp
        d = 0.0 if x_hint is None else float(np.dot(x_hint - o, zp))
        a = float(np.linalg.norm(w))
        x = w / a if a > 1e-12 else R[:, 0]
        alpha = 0.0 if np.dot(u, zp) > 0 else math.pi
    else:
        if np.linalg.norm(n) < 0.05:
            raise ValueError("nearly parallel axes: insert an auxiliary frame")
        x = n / np.linalg.norm(n)
        # feet of the common normal: o + t zp and point + s u
        M = np.array([zp, -u]).T
        t, s = np.linalg.lstsq(M, point - o, rcond=None)[0]
        foot_p = o + t * zp
        foot = point + s * u
        d = float(t)
        a = float(np.dot(foot - foot_p, x))
        alpha = math.atan2(float(np.dot(np.cross(zp, u), x)), float(np.dot(zp, u)))   # z = Rot_x(α) z_p
    theta = math.atan2(float(np.dot(x, R[:, 1])), float(np.dot(x, R[:, 0])))
    F = Fp @ sdh(d, theta, a, alpha)
    return d, theta, a, alpha, F


def cad_arm() -> dict:
    """The Si URDF as package bodies: frame 0 at PSM1_RCM_link's origin with X (z0 = +y, the yaw axis
    −y reversed), q̄ = S u + s with u the URDF's (yaw, pitch, insertion), S = diag(−1, −1, +1)."""
    joints, links = read_urdf()

    def T_of(name: str, value: float = 0.0) -> np.ndarray:
        j = joints[name]
        T = _origin(j.find("origin"))
        if j.get("type") in ("revolute", "continuous"):
            ax = np.array(list(map(float, j.find("axis").get("xyz").split())))
            K = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
            Rv = np.eye(3) + math.sin(value) * K + (1 - math.cos(value)) * K @ K
            M = np.eye(4)
            M[:3, :3] = Rv
            T = T @ M
        elif j.get("type") == "prismatic":
            ax = np.array(list(map(float, j.find("axis").get("xyz").split())))
            M = np.eye(4)
            M[:3, 3] = ax * value
            T = T @ M
        return T

    def axis(name: str) -> np.ndarray:
        return np.array(list(map(float, joints[name].find("axis").get("xyz").split())))

    F0 = np.eye(4)
    F0[:3, :3] = X                                  # package frame 0 in PSM1_RCM_link
    W_base = T_of("PSM1_rcm_fixed") @ T_of("PSM1_base_fixed")

    def urdf_links(u: np.ndarray) -> dict[str, np.ndarray]:
        """Link frames in package frame 0 at URDF values u = (yaw, pitch, insertion)."""
        inv0 = np.linalg.inv(F0)
        yaw = W_base @ T_of("yaw", u[0])
        pitch = yaw @ T_of("pitch", u[1])
        p2 = pitch @ T_of("pitch_2", -u[1])
        p3 = p2 @ T_of("pitch_3", u[1])
        ad = p3 @ T_of("insertion", u[2])
        roll = ad @ T_of("roll", 0.0)
        return {k: inv0 @ v for k, v in dict(yaw_link=yaw, pitch_link=pitch, pitch_2_link=p2, pitch_3_link=p3,
                                               adaptor_link=ad, roll_link=roll).items()}

    L = urdf_links(np.zeros(3))

    def line(link: str, joint: str, sign: float) -> tuple[np.ndarray, np.ndarray]:
        T = L[link] @ _origin(joints[joint].find("origin"))
        return T[:3, 3], sign * (T[:3, :3] @ axis(joint))

    rows = []
    # yaw body: its frame's z is the pitch axis reversed (q̄2 = −u2 turns positively about it)
    p, u = line("yaw_link", "pitch", -1.0)
    d, th, a, al, F_yaw = _dh_row(np.eye(4), p, u)
    # offsets: at u = 0 every body's q_k = its constant offset c_k (θ measured at q = 0)
    rows.append(["yaw_link", "base", "R", d, 0.0, a, al, (1, 0, 0), th])
    # pitch body: an auxiliary line M from the pitch axis towards the pitch_2 joint (the pitch and
    # pitch_2 axes are 7e-6 rad from parallel: one DH row between them is ill-conditioned)
    p2_point, p2_dir = line("pitch_link", "pitch_2", -1.0)
    zp, op = F_yaw[:3, 2], F_yaw[:3, 3]
    w = p2_point - op
    foot = op + np.dot(w, zp) * zp
    m_dir = p2_point - foot
    d, th, a, al, F_pitch = _dh_row(F_yaw, foot, m_dir)
    rows.append(["pitch_link", "yaw_link", "R", d, 0.0, a, al, (0, 1, 0), th])
    d, th, a, al, F_aux = _dh_row(F_pitch, p2_point, p2_dir)
    rows.append(["pitch_link_axis", "pitch_link", "R", d, th, a, al, (0, 0, 0), 0.0])
    # pitch_2 body (mimic −1: turns −u2 = +q̄2 about +y_p2, i.e. −q̄2 about the reversed axis)
    p3_point, p3_dir = line("pitch_2_link", "pitch_3", -1.0)
    d, th, a, al, F_p2 = _dh_row(F_aux, p3_point, p3_dir)
    rows.append(["pitch_2_link", "pitch_link_axis", "R", d, 0.0, a, al, (0, -1, 0), th])
    # pitch_3 body (mimic +1: +u2 about +y_p3 = +q̄2 about the reversed axis); its frame's z: the
    # insertion direction through the adaptor's origin (a prismatic axis has no location)
    ins_T = L["pitch_3_link"] @ _origin(joints["insertion"].find("origin"))
    ins_point, ins_dir = ins_T[:3, 3], ins_T[:3, :3] @ axis("insertion")
    d, th, a, al, F_p3 = _dh_row(F_p2, ins_point, ins_dir)
    rows.append(["pitch_3_link", "pitch_2_link", "R", d, 0.0, a, al, (0, 1, 0), th])
    # the tool body: the adaptor, its frame the roll link's frame (at roll = 0) turned by Yᵀ (so that the
    # controller-style tool pose X·fk·Y is the URDF's roll frame); q̄3 = u3 − (0.4826 − l_tool)
    Y = np.diag([-1.0, -1.0, 1.0, 1.0])
    tool = L["roll_link"] @ Y
    R3, o3 = F_p3[:3, :3], F_p3[:3, 3]
    assert np.allclose(R3[:, 2], tool[:3, 2], atol=1e-12), "tool axis must be the insertion axis"
    dz = float(np.dot(tool[:3, 3] - o3, R3[:, 2]))
    assert np.linalg.norm(tool[:3, 3] - o3 - dz * R3[:, 2]) < 1e-12
    th = math.atan2(float(np.dot(tool[:3, 0], R3[:, 1])), float(np.dot(tool[:3, 0], R3[:, 0])))
    s3 = -(L_RCC_SI - TOOL_SI)
    rows.append(["adaptor_link", "pitch_3_link", "P", 0.0, th, 0.0, 0.0, (0, 0, 1), dz - s3])

    # check the rows reproduce the URDF's link frames at random values (rigid body-fixed transforms)
    names = [r[0] for r in rows]

    def frames(qbar: np.ndarray, s2: float) -> list[np.ndarray]:
        out: list[np.ndarray] = []
        for name, parent, joint, d, th, a, al, coupling, off in rows:
            if coupling == (0, 1, 0) or coupling == (0, -1, 0):
                qk = coupling[1] * (qbar[1] - s2) + off        # offsets were read at u = 0, q̄2 = s2
            else:
                qk = float(np.dot(coupling, qbar)) + off
            T = sdh(d + qk, th, a, al) if joint == "P" else sdh(d, th + qk, a, al)
            out.append(T if parent == "base" else out[names.index(parent)] @ T)
        return out

    # s2: the pitch offset putting the tool axis along −x0 at q̄2 = 0 (the package's home)
    def tool_axis(u2: float) -> np.ndarray:
        return urdf_links(np.array([0.0, u2, 0.0]))["roll_link"][:3, 2]

    u2 = 0.0
    for _ in range(50):   # solve z_tool(u2) · x0 = −1: the tool axis turns in the x0 z0 plane
        z = tool_axis(u2)
        f = math.atan2(z[2], -z[0])
        h = 1e-7
        zf = tool_axis(u2 + h)
        df = (math.atan2(zf[2], -zf[0]) - f) / h
        u2 -= f / df
        if abs(f) < 1e-15:
            break
    s2 = u2       # q̄2 = −u2 + s2 is 0 where the tool axis is −x0
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(50):
        uu = rng.uniform([-3, -1.3, 0], [3, 1.3, 0.29])
        qbar = np.array([-uu[0], -uu[1] + s2, uu[2] + s3])
        Fp = frames(qbar, s2)
        Lu = urdf_links(uu)
        for k, nm in enumerate(names):
            link = nm if nm in Lu else None
            if link is None:
                continue
            rel = np.linalg.inv(Lu[link]) @ Fp[k]
            rel0 = np.linalg.inv(L[link]) @ frames(np.array([0.0, s2, s3]), s2)[k]
            worst = max(worst, float(np.max(np.abs(rel - rel0))))
        worst = max(worst, float(np.max(np.abs(Fp[names.index("adaptor_link")] - Lu["roll_link"] @ Y))))
    # final offsets in q̄ (q_k = A_k q̄ + c_k): pitch bodies' c_k = off − A_k s2
    final = []
    for r in rows:
        name, parent, joint, d, th, a, al, coupling, off = r
        if coupling[1] != 0:
            off = off - coupling[1] * s2
        final.append((name, parent, joint, d, th, a, al, coupling, off))
    inertials = {}
    F_home = frames(np.array([0.0, s2, s3]), s2)
    for k, nm in enumerate(names):
        link = links.get(f"PSM1_{nm}")
        inert = None if link is None else link.find("inertial")
        if inert is None:
            inertials[nm] = None
            continue
        m = float(inert.find("mass").get("value"))
        To = _origin(inert.find("origin"))
        i = inert.find("inertia").attrib
        Ic = np.array([[float(i["ixx"]), float(i["ixy"]), float(i["ixz"])],
                       [float(i["ixy"]), float(i["iyy"]), float(i["iyz"])],
                       [float(i["ixz"]), float(i["iyz"]), float(i["izz"])]])
        Ic = To[:3, :3] @ Ic @ To[:3, :3].T
        rel = np.linalg.inv(F_home[k]) @ L[nm]                 # link frame in the body's DH frame
        com = rel[:3, :3] @ To[:3, 3] + rel[:3, 3]
        inertials[nm] = (m, com, rel[:3, :3] @ Ic @ rel[:3, :3].T)
    return {"rows": final, "s2": s2, "s3_formula": "-(L_rcc - tool_length)", "check": worst,
            "inertials": inertials}


def _f(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return "[" + ", ".join(_f(x) for x in v) + "]"


GC_HEADER = """# dVRK-Si PSM parameter set 'dvrk-gc': the point masses of the dVRK's own Si gravity-compensation model
# (sawIntuitiveResearchKit share/kinematic/PSM_Si_physical.json), zero inertia,
# each centre of mass moved from its row's frame into the Si body's DH frame (dvrk_model/data/arms/si.toml)
# through the model's chain with exact π/2, π and the parallelogram of its vertex comments.
# Generated by scripts/make_si_arm.py dvrk-gc. Units: kg, m, kg·m² (about the com, in the body's DH frame).
description = "dVRK-Si PSM: the dVRK's Si gravity-compensation point masses (PSM_Si_physical.json), zero inertia"
"""

CAD_HEADER = """# dVRK-Si PSM parameter set 'cad': the CAD inertials of the jhu-dvrk Si URDF (dvrk_model 70998aa
# urdf/Si/PSM_base.urdf.xacro, MIT licence; tests/data/dvrk-si-psm1.urdf), each link's mass, centre of mass
# and inertia moved from its URDF link frame into its body's DH frame (dvrk_model/data/arms/si_cad.toml).
# The URDF's base link (fixed) does not move and is left out; the adaptor (insertion stage) and the
# instrument carry no inertial in the URDF. Generated by scripts/make_si_arm.py cad.
# Units: kg, m, kg·m² (about the com, in the body's DH frame).
description = "dVRK-Si PSM: the jhu-dvrk Si URDF's CAD inertials, in the URDF's own geometry"
"""


def gc_file() -> str:
    out = [GC_HEADER]
    for name, (m, c) in dvrk_gc().items():
        out.append(f"\n[links.{name}]\nmass = {_f(m)}\ncom = {_vec(c)}\n"
                   "inertia = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\n")
    return "".join(out)


def cad_bodies(cad: dict) -> str:
    out = [f"# URDF link frames reproduced to {cad['check']:.1e}; pitch offset s2 = {_f(cad['s2'])} rad\n"]
    for name, parent, joint, d, th, a, al, coupling, off in cad["rows"]:
        cp = ", ".join('"1/2"' if c == 0.5 else str(c) for c in coupling)
        out.append(f'\n[[bodies]]\nname = "{name}"\nparent = "{parent}"\njoint = "{joint}"\nd = {_f(d)}\n'
                   f"theta = {_f(th)}\na = {_f(a)}\nalpha = {_f(al)}\ncoupling = [{cp}]\noffset = {_f(off)}\n")
    return "".join(out)


def cad_file(cad: dict) -> str:
    out = [CAD_HEADER]
    for name, v in cad["inertials"].items():
        if v is None:
            out.append(f"\n[links.{name}]    # no inertial in the URDF: massless\nmass = 0.0\ncom = [0.0, 0.0, 0.0]\n"
                       "inertia = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]\n")
            continue
        m, c, I = v
        out.append(f"\n[links.{name}]\nmass = {_f(m)}\ncom = {_vec(c)}\n"
                   f"inertia = [{_vec(I[0])}, {_vec(I[1])}, {_vec(I[2])}]\n")
    return "".join(out)


def main(argv: list[str]) -> int:
    what = argv[0] if argv else "geometry"
    if what == "geometry":
        print(f"b = {_f(B)}\ne = {_f(E)}\nsigma = {_f(SIGMA)}\ngamma = {_f(GAMMA)}")
    elif what == "dvrk-gc":
        print(gc_file(), end="")
    elif what == "cad":
        print(cad_file(cad_arm()), end="")
    elif what == "cad-bodies":
        print(cad_bodies(cad_arm()), end="")
    else:
        print("usage: make_si_arm.py geometry|dvrk-gc|cad|cad-bodies", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
