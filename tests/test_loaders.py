"""The generated URDF in the loaders people use: urdfdom's check_urdf, yourdfpy, Robotics Toolbox, PyBullet.

For each: does it read the ``<mimic>`` joints, do its frames match the package's kinematics, and
what its user must do where it cannot represent the coupling (the README's table). A loader that
is not installed is skipped with the reason — never a silent pass.

Independent references: the package's DH frames (``PSM.body_frames``, ``PSM.fk``) mapped into the
dVRK base frame by X and into URDF link frames by ``N_k = Trans_x(a_k) Rot_x(α_k)``, both written
out here; the dVRK joint map of docs/model.md §12; Pinocchio for the Robotics Toolbox bug.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _helpers import reference_psm

from dvrk_model.urdf import urdf_string

SEED = 20261215
FRAME_EXACT = 1e-12       # m and rotation entries: float64 loaders
FRAME_FLOAT32 = 1e-6      # PyBullet returns link poses through single-precision storage (measured 1e-7)
DYN_EXACT = 1e-12         # kg·m², N·m
# kg·m²: PyBullet diagonalises each non-diagonal <inertia> (btMatrix3x3::diagonalize, Jacobi rotations
# stopped once the off-diagonal falls below 1e-6 of the trace, then one more sweep) and keeps the
# principal moments only, dropping what remains off the diagonal. Measured on the default arm's
# identified tensors: 6.3e-12 (insertion); the representative cylinders are diagonal: exact.
BULLET_INERTIA = 1e-10
SIGNS = np.array([-1.0, -1.0, 1.0])
SHIFT = np.array([0.0, 0.0, -(0.4318 - 0.4162)])        # q̄ = S u + s (Large Needle Driver)
X_BASE = np.eye(4)
X_BASE[:3, :3] = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
FRAMES = ("dh_frame_0", "tool_tip", "rcm")              # links without inertia


@pytest.fixture(scope="module")
def arm():
    return reference_psm()


@pytest.fixture(scope="module")
def urdf_file(tmp_path_factory, arm):
    path = tmp_path_factory.mktemp("urdf") / "psm.urdf"
    path.write_text(urdf_string(arm), encoding="utf-8")
    return path


def _u(qbar):
    return SIGNS * (np.asarray(qbar) - SHIFT)


def _mimic(path):
    """``{joint: (mimicked joint, multiplier)}`` and the joints in the file, read with the standard library."""
    joints = ET.parse(path).getroot().findall("joint")
    mimic = {j.get("name"): (j.find("mimic").get("joint"), float(j.find("mimic").get("multiplier")))
             for j in joints if j.find("mimic") is not None}
    return mimic, {j.get("name"): j for j in joints}


def _all_values(arm, path, qbar):
    """The value of every moving joint of the URDF read *without* mimic, by child link name: the actuated
    joints' dVRK values, each mimic joint ``multiplier · value`` of the joint it mimics."""
    mimic, joints = _mimic(path)
    u = dict(zip(("yaw", "pitch", "insertion"), _u(qbar)))
    out = {}
    for name, j in joints.items():
        if j.get("type") == "fixed":
            continue
        child = j.find("child").get("link")
        out[child] = u[name] if name in u else mimic[name][1] * u[mimic[name][0]]
    return out


def _link_frames(arm, qbar):
    """Expected pose of every URDF link in base_link: ``X T_0^k N_k⁻¹`` (link frame = DH frame · N_k⁻¹)."""
    F = arm.body_frames(qbar)
    out = {}
    for k, b in enumerate(arm.bodies):
        ca, sa = np.cos(b.alpha), np.sin(b.alpha)
        N = np.array([[1, 0, 0, b.a], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1.0]])
        out[b.name] = X_BASE @ F[k + 1] @ np.linalg.inv(N)
    out["tool_tip"] = X_BASE @ arm.fk(qbar)
    return out


def _poses(arm, n=10):
    return np.random.default_rng(SEED).uniform(arm.limits.lower, arm.limits.upper, (n, 3))


# ---- urdfdom ---------------------------------------------------------------------------------------------
def _check_urdf() -> str:
    exe = shutil.which("check_urdf") or str(Path(sys.executable).with_name("check_urdf"))
    if not Path(exe).exists():
        pytest.skip("urdfdom's check_urdf is not installed (pip install cmeel-urdfdom: it ships the binary)")
    return exe


def test_urdfdom_check_urdf_parses_the_tree_and_the_mimic_tags(arm, urdf_file, tmp_path):
    exe = _check_urdf()
    p = subprocess.run([exe, str(urdf_file)], capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 0 and "Successfully Parsed XML" in p.stdout, p.stdout + p.stderr
    printed = [line.split(":", 1)[1].strip() for line in p.stdout.splitlines() if line.strip().startswith("child(")]
    expected = {b.name for b in arm.bodies} | set(FRAMES)
    assert sorted(printed) == sorted(expected)
    # it parses <mimic> (a bad multiplier is an error) …
    bad = tmp_path / "bad.urdf"
    bad.write_text(urdf_file.read_text().replace('multiplier="1.0"', 'multiplier="one"', 1))
    p = subprocess.run([exe, str(bad)], capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode != 0 and "mimic" in (p.stdout + p.stderr)
    # … but does not check that the mimicked joint exists (stated: check_urdf is a parser, not a validator)
    bad.write_text(urdf_file.read_text().replace('<mimic joint="pitch"', '<mimic joint="no_such_joint"', 1))
    assert subprocess.run([exe, str(bad)], capture_output=True, text=True, timeout=60, check=False).returncode == 0


# ---- yourdfpy ---------------------------------------------------------------------------------------------
def test_yourdfpy_reads_the_mimic_joints_and_its_frames_equal_fk(arm, urdf_file):
    yourdfpy = pytest.importorskip("yourdfpy", reason="yourdfpy is not installed (pip install yourdfpy)")
    import logging

    logging.getLogger("yourdfpy").setLevel(logging.ERROR)
    robot = yourdfpy.URDF.load(str(urdf_file), build_scene_graph=True, load_meshes=False,
                               build_collision_scene_graph=False)
    assert tuple(robot.actuated_joint_names) == ("yaw", "pitch", "insertion")       # mimic joints are not actuated
    mimic, _ = _mimic(urdf_file)
    assert {j.name: (j.mimic.joint, j.mimic.multiplier) for j in robot.robot.joints if j.mimic} == mimic
    worst = 0.0
    for qbar in _poses(arm):
        robot.update_cfg(_u(qbar))                                     # three values; it sets the mimics
        for link, T in _link_frames(arm, qbar).items():
            worst = max(worst, np.abs(robot.get_transform(link, "base_link") - T).max())
        assert np.abs(robot.get_transform("rcm", "base_link")[:3, 3]).max() <= FRAME_EXACT
    assert worst <= FRAME_EXACT, worst


# ---- Robotics Toolbox ------------------------------------------------------------------------------------
def _rtb():
    rtb = pytest.importorskip("roboticstoolbox", reason="Robotics Toolbox is not installed "
                                                        "(pip install roboticstoolbox-python)")
    return rtb


def _rtb_load(rtb, path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)       # Robot.URDF is deprecated in 1.5 but works
        return rtb.Robot.URDF(str(path))


def test_robotics_toolbox_ignores_mimic_but_its_frames_equal_fk_with_every_joint_driven(arm, urdf_file):
    rtb = _rtb()
    robot = _rtb_load(rtb, urdf_file)
    moving = [b.name for b in arm.bodies if any(b.coupling)]
    assert robot.n == len(moving)                      # one variable per moving joint: <mimic> does not couple
    worst = 0.0
    for qbar in _poses(arm):
        values = _all_values(arm, urdf_file, qbar)
        q = np.zeros(robot.n)
        for name, v in values.items():
            q[robot.link_dict[name].jindex] = v
        for link, T in _link_frames(arm, qbar).items():
            worst = max(worst, np.abs(robot.fkine(q, end=link).A - T).max())
    assert worst <= FRAME_EXACT, worst


PLANAR_2R = """<robot name="planar"><link name="base"/>
<link name="l1"><inertial><origin xyz="0.5 0 0" rpy="0 0 0"/><mass value="2"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
<link name="l2"><inertial><origin xyz="0.3 0 0" rpy="0 0 0"/><mass value="1"/>
<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 -1"/>
<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="1 0 0" rpy="0 0 0"/>
<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>"""


def test_robotics_toolbox_dynamics_ignore_a_negative_joint_axis_known_bug(tmp_path):
    """KNOWN BUG (roboticstoolbox-python 1.5.0): ``inertia``/``rne`` treat ``<axis xyz="0 0 -1"/>`` as +z
    while ``fkine`` honours it. The PSM's yaw and pitch turn about −z (the dVRK's signs), so the
    toolbox's dynamics of this URDF are wrong (its kinematics are right). A planar 2R arm whose
    first axis is −z: M₁₂ = −(m₂ l₁ c₂ cos q₂ + I₂ + m₂ c₂²) exactly (the two joints turn in
    opposite senses). If this test fails, the toolbox has fixed it."""
    rtb = _rtb()
    path = tmp_path / "planar.urdf"
    path.write_text(PLANAR_2R)
    robot = _rtb_load(rtb, path)
    q = np.array([0.3, 0.4])
    m2, l1, c2, I2 = 1.0, 1.0, 0.3, 0.03
    m12 = -(m2 * l1 * c2 * np.cos(q[1]) + I2 + m2 * c2**2)          # closed form
    M = robot.inertia(q)
    assert abs(M[1, 1] - (I2 + m2 * c2**2)) <= DYN_EXACT               # the diagonal is right …
    assert abs(M[0, 1] + m12) <= DYN_EXACT                             # … the coupling has the wrong sign


# ---- PyBullet --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bullet(urdf_file):
    p = pytest.importorskip("pybullet", reason="PyBullet is not installed (pip install pybullet)")
    client = p.connect(p.DIRECT)
    body = p.loadURDF(str(urdf_file), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=client)
    info = [p.getJointInfo(body, i, physicsClientId=client) for i in range(p.getNumJoints(body, physicsClientId=client))]
    yield p, client, body, info
    p.disconnect(client)


def _bullet_state(p, client, body, info, arm, urdf_file, qbar):
    values = _all_values(arm, urdf_file, qbar)
    moving = [i for i in info if i[2] != p.JOINT_FIXED]
    for i in moving:
        p.resetJointState(body, i[0], values[i[12].decode()], physicsClientId=client)
    return moving, [values[i[12].decode()] for i in moving]


def test_pybullet_ignores_mimic_but_its_frames_equal_fk_with_every_joint_driven(arm, urdf_file, bullet):
    p, client, body, info = bullet
    moving = [i for i in info if i[2] != p.JOINT_FIXED]
    assert len(moving) == sum(1 for b in arm.bodies if any(b.coupling))        # no coupling: 8 free joints
    links = {i[12].decode(): i[0] for i in info}
    worst = 0.0
    for qbar in _poses(arm):
        _bullet_state(p, client, body, info, arm, urdf_file, qbar)
        for link, T in _link_frames(arm, qbar).items():
            s = p.getLinkState(body, links[link], computeForwardKinematics=True, physicsClientId=client)
            R = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
            worst = max(worst, np.abs(np.asarray(s[4]) - T[:3, 3]).max(), np.abs(R - T[:3, :3]).max())
    assert worst <= FRAME_FLOAT32, worst


def _bullet_inertia_error(p, client, body, links, urdf_file):
    """Largest entry of (inertia PyBullet stores − the URDF's ``<inertia>``), kg·m², over the links with
    an ``<inertial>``, both in the link frame (the URDF's inertial origins have rpy = 0)."""
    worst = 0.0
    for link in ET.parse(urdf_file).getroot().findall("link"):
        inertial = link.find("inertial")
        if inertial is None or link.get("name") not in links:
            continue
        assert [float(x) for x in inertial.find("origin").get("rpy").split()] == [0.0, 0.0, 0.0]
        e = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        I_file = np.array([[e["ixx"], e["ixy"], e["ixz"]], [e["ixy"], e["iyy"], e["iyz"]],
                           [e["ixz"], e["iyz"], e["izz"]]])
        dyn = p.getDynamicsInfo(body, links[link.get("name")], physicsClientId=client)
        R = np.array(p.getMatrixFromQuaternion(dyn[4])).reshape(3, 3)
        worst = max(worst, np.abs(R @ np.diag(dyn[2]) @ R.T - I_file).max())
    return worst


def test_pybullet_dynamics_need_the_massless_frames_zeroed(arm, urdf_file, bullet):
    """PyBullet gives a link without ``<inertial>`` 1 kg and unit inertia; with the three frame links
    zeroed (``changeDynamics(mass=0)``, before the first dynamics call: PyBullet builds its dynamics
    model then and keeps it) its mass matrix and gravity, projected on q̄, equal the model's — the mass
    matrix to within what PyBullet's diagonalisation of the inertia tensors leaves: each body's
    tensor enters B̄ᵢⱼ as ``zᵢᵀ δI zⱼ`` (unit axes, coupling coefficients 0 or ±1), so
    ``|ΔB̄| ≤ 3 · n · max|δI|`` (measured on the default arm: 6.6e-12 kg·m², δI 6.3e-12)."""
    p, client, body, info = bullet
    links = {i[12].decode(): i[0] for i in info}
    d_inertia = _bullet_inertia_error(p, client, body, links, urdf_file)
    assert d_inertia <= BULLET_INERTIA, d_inertia
    p.setGravity(*(X_BASE[:3, :3] @ arm.g0), physicsClientId=client)
    S = np.diag(SIGNS)
    mimic, _ = _mimic(urdf_file)

    def errors(body_id):
        em = eg = 0.0
        for qbar in _poses(arm, 5):
            moving, q = _bullet_state(p, client, body_id, info, arm, urdf_file, qbar)
            A = np.zeros((len(moving), 3))                 # ∂(joint values)/∂u, from the URDF's multipliers
            for r, i in enumerate(moving):
                name = i[1].decode()
                src, mult = mimic.get(name, (name, 1.0))
                A[r, ("yaw", "pitch", "insertion").index(src)] = mult
            M = np.array(p.calculateMassMatrix(body_id, q, physicsClientId=client))
            tau = np.array(p.calculateInverseDynamics(body_id, q, [0.0] * len(q), [0.0] * len(q),
                                                      physicsClientId=client))
            em = max(em, np.abs(S @ A.T @ M @ A @ S - arm.mass_matrix(qbar)).max())
            eg = max(eg, np.abs(S @ A.T @ tau - arm.gravity(qbar)).max())
        return em, eg

    em, eg = errors(body)
    assert em > 0.1 and eg > 0.1, (em, eg)             # the default 1 kg on dh_frame_0, tool_tip, rcm
    for f in FRAMES:                                   # too late for this body: its model is built
        p.changeDynamics(body, links[f], mass=0.0, localInertiaDiagonal=[0.0, 0.0, 0.0], physicsClientId=client)
    assert errors(body)[0] > 0.1
    fresh = p.loadURDF(str(urdf_file), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    for f in FRAMES:
        p.changeDynamics(fresh, links[f], mass=0.0, localInertiaDiagonal=[0.0, 0.0, 0.0], physicsClientId=client)
    em, eg = errors(fresh)
    assert em <= DYN_EXACT + 3 * arm.n * d_inertia and eg <= 10 * DYN_EXACT, (em, eg, d_inertia)
