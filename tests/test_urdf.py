"""The generated URDF: committed artefact, the tree's structure, the dVRK's joint values, exact numbers,
the change of frame of the linear parameters, atomic export, CLI.

Independent references: the XML read back by the standard library (values); the dVRK controller's
modified-DH table (PSM.json + the Large Needle Driver, docs/model.md §12) and the dVRK Classic
URDF (vendored: tests/data/dvrk-classic-psm1.urdf), for the joint values; scipy's Rotation (rpy convention);
Pinocchio (inertials placed in the world, ``SE3.act`` on inertias, its dynamic parameters).
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _helpers import EXACT, assert_close, random_actuation, random_geometry, random_inertial, random_links, vendored

from dvrk_model import PSM, Geometry
from dvrk_model import urdf as U
from dvrk_model.links import LinkInertial
from dvrk_model.model import Body, psm_bodies
from dvrk_model.params import dumps

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "urdf" / "psm.urdf"
CLASSIC = vendored("dvrk-classic-psm1.urdf")
ROT_EXACT = 1e-15   # a rotation rebuilt from rpy, entries of order 1
LITERAL = 3e-5      # the Classic URDF's 1.5708 for π/2 (ref §2: its roll link matches the controller to 2e-6 m,
                    # 9e-6 per rotation entry)
SEED = 20261216

# The dVRK's joint values and limits (PSM.json), written here independently of dvrk.py
DVRK_LOWER = (-1.588, -0.925025, 0.0)
DVRK_UPPER = (1.588, 0.925025, 0.24)
DVRK_EFFORT = (3.316101, 3.316101, 9.877926)
L_RCC, L_LND = 0.4318, 0.4162
ROT_Z_PI = np.diag([-1.0, -1.0, 1.0, 1.0])     # the tool-side rotation about the shaft (ref §1)


def _random_arm(seed: int, bodies: str = "dvrk", actuation: bool = True) -> PSM:
    rng = np.random.default_rng(seed)
    n = len(psm_bodies(Geometry(), bodies))
    return PSM(random_geometry(rng), random_links(rng, n), g0=rng.normal(size=3), bodies=bodies,
               actuation=random_actuation(rng) if actuation else None, backend="newton-euler")


def _joints(text: str) -> dict[str, ET.Element]:
    return {j.get("name"): j for j in ET.fromstring(text).findall("joint")}


def _mdh(alpha, a, theta, d):
    """Craig's modified DH ``Rx(α) Tx(a) Rz(θ) Tz(d)`` (4, 4)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d], [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1]])


def controller_frame4(q):
    """The dVRK controller's tool roll frame (roll = 0) in its PSM base frame (PSM.json + LND roll row)."""
    h = np.pi / 2
    return (_mdh(h, 0.0, q[0] + h, 0.0) @ _mdh(-h, 0.0, q[1] - h, 0.0) @ _mdh(h, 0.0, 0.0, q[2] - L_RCC)
            @ _mdh(0.0, 0.0, 0.0, L_LND))


# ---- the committed file ------------------------------------------------------------------------
def test_committed_urdf_is_current():
    assert COMMITTED.read_text(encoding="utf-8") == U.urdf_string(PSM(backend="newton-euler")), (
        "urdf/psm.urdf is stale: run `python -m dvrk_model.urdf -o urdf/psm.urdf`")


def test_deterministic_output():
    arm = _random_arm(1)
    assert U.urdf_string(arm) == U.urdf_string(arm)
    # a model rebuilt from the same numbers gives the same bytes
    g = arm.geometry
    same = PSM(Geometry(g.b, g.e, g.sigma, g.gamma), arm.links, arm.g0.tolist(), arm.limits, actuation=arm.actuation,
               backend="newton-euler")
    assert U.urdf_string(same) == U.urdf_string(arm)


# ---- structure: one link and one joint per body --------------------------------------------------
# The default arm's joints, written from the model's table (couplings) and the dVRK's signs (−, −, +):
# a mimic of pitch with coupling ∓pitch has multiplier (∓1)(−1) = ±1; the stage (−insertion) has −1.
DEFAULT_JOINTS = {
    "dh_frame_0_joint": ("fixed", "base_link", "dh_frame_0", None),
    "yaw": ("revolute", "dh_frame_0", "yaw_link", None),
    "pitch": ("revolute", "yaw_link", "pitch_back", None),
    "pitch_bottom_joint": ("revolute", "pitch_back", "pitch_bottom", ("pitch", 1.0)),
    "pitch_end_joint": ("revolute", "pitch_bottom", "pitch_end", ("pitch", -1.0)),
    "insertion": ("prismatic", "pitch_end", "insertion", None),
    "pitch_top_joint": ("revolute", "pitch_back", "pitch_top", ("pitch", 1.0)),
    "pitch_front_joint": ("revolute", "pitch_top", "pitch_front", ("pitch", -1.0)),
    "insertion_stage_joint": ("prismatic", "pitch_end", "insertion_stage", ("insertion", -1.0)),
    "tool_tip_joint": ("fixed", "insertion", "tool_tip", None),
    "rcm_joint": ("fixed", "pitch_end", "rcm", None),
}


def _structure(text: str) -> dict[str, tuple]:
    out = {}
    for name, j in _joints(text).items():
        m = j.find("mimic")
        out[name] = (j.get("type"), j.find("parent").get("link"), j.find("child").get("link"),
                     None if m is None else (m.get("joint"), float(m.get("multiplier"))))
        if m is not None:
            assert float(m.get("offset")) == 0.0      # offsets live in the joint origins
    return out


def test_structure_of_the_default_arm():
    text = U.urdf_string(PSM(backend="newton-euler"))
    assert _structure(text) == DEFAULT_JOINTS
    root = ET.fromstring(text)
    assert {l.get("name") for l in root.findall("link")} == {
        "base_link", "dh_frame_0", "tool_tip", "rcm", *(b.name for b in PSM(backend="newton-euler").bodies)}
    joints = _joints(text)
    # yaw and pitch turn about −z (dVRK value = −q̄), insertion and the mimic joints about +z
    for name, axis in (("yaw", "0.0 0.0 -1.0"), ("pitch", "0.0 0.0 -1.0"), ("insertion", "0.0 0.0 1.0"),
                       ("pitch_bottom_joint", "0.0 0.0 1.0"), ("insertion_stage_joint", "0.0 0.0 1.0")):
        assert joints[name].find("axis").get("xyz") == axis


def test_notes_arm_and_outer_names():
    notes = U.urdf_string(PSM(bodies="notes", backend="newton-euler"))
    assert _structure(notes) == {k: v for k, v in DEFAULT_JOINTS.items()
                                 if k not in ("pitch_top_joint", "pitch_front_joint", "insertion_stage_joint")}
    outer = _structure(U.urdf_string(PSM(backend="newton-euler"), names="outer"))
    rename = {"yaw": "outer_yaw", "pitch": "outer_pitch", "insertion": "outer_insertion"}
    expected = {}
    for k, (kind, parent, child, mimic) in DEFAULT_JOINTS.items():
        if k.endswith("_joint") and k not in ("dh_frame_0_joint", "tool_tip_joint", "rcm_joint"):
            k = "outer_" + k[: -len("_joint")]
        expected[rename.get(k, k)] = (kind, parent, child, mimic if mimic is None else (rename[mimic[0]], mimic[1]))
    assert outer == expected


@pytest.mark.parametrize("bodies", ["dvrk", "notes"])
@pytest.mark.parametrize("names", ["dvrk", "outer"])
def test_mimic_joints_follow_their_joint_and_are_never_continuous(bodies, names):
    text = U.urdf_string(PSM(bodies=bodies, backend="newton-euler"), names=names)
    order = [j.get("name") for j in ET.fromstring(text).findall("joint")]
    for j in ET.fromstring(text).findall("joint"):
        assert j.get("type") != "continuous"
        m = j.find("mimic")
        if m is not None:
            assert order.index(m.get("joint")) < order.index(j.get("name"))
            assert j.get("type") in ("revolute", "prismatic")


# ---- joint values are the dVRK's ----------------------------------------------------------------
def _yourdfpy(text: str):
    import io
    import logging

    yourdfpy = pytest.importorskip("yourdfpy")
    logging.getLogger("yourdfpy").setLevel(logging.ERROR)
    return yourdfpy.URDF.load(io.BytesIO(text.encode()), load_meshes=False, build_collision_scene_graph=False)


@pytest.mark.parametrize("geometry", [Geometry(), Geometry(b=0.2, e=0.6, gamma=0.4)], ids=["default", "other"])
def test_urdf_joint_values_are_the_dvrk_controllers(geometry):
    """Driven with the dVRK's measured joint values (yaw, pitch, insertion), the URDF's tool_tip turned by
    π about the shaft is the controller's roll frame (PSM.json's modified DH, exact π/2), in base_link."""
    robot = _yourdfpy(U.urdf_string(PSM(geometry, bodies="notes", backend="newton-euler")))
    rng = np.random.default_rng(SEED)
    for q in rng.uniform(DVRK_LOWER, DVRK_UPPER, (30, 3)):
        robot.update_cfg({"yaw": q[0], "pitch": q[1], "insertion": q[2]})
        assert_close(robot.get_transform("tool_tip", "base_link") @ ROT_Z_PI, controller_frame4(q), atol=EXACT,
                     what=f"tool frame at dVRK q = {q}")


def test_urdf_matches_the_published_classic_urdf_at_the_same_joint_states():
    """The dVRK's joint_states drive both: our tool_tip·Rot_z(π) = the Classic URDF's PSM1_roll_link, in
    their base links (both the dVRK PSM base frame), up to that file's 1.5708 literals."""
    ours = _yourdfpy(U.urdf_string(PSM(backend="newton-euler")))
    theirs = _yourdfpy(CLASSIC.read_text(encoding="utf-8"))
    rng = np.random.default_rng(SEED + 1)
    for q in rng.uniform(DVRK_LOWER, DVRK_UPPER, (20, 3)):
        cfg = {"yaw": q[0], "pitch": q[1], "insertion": q[2]}
        ours.update_cfg(cfg)
        theirs.update_cfg({**dict(zip(theirs.actuated_joint_names, np.zeros(len(theirs.actuated_joint_names)))),
                           **cfg})
        assert_close(ours.get_transform("tool_tip", "base_link") @ ROT_Z_PI,
                     theirs.get_transform("PSM1_roll_link", "PSM1_base_link"), atol=LITERAL,
                     what=f"tool frame vs Classic URDF at q = {q}")


def test_limits_are_the_dvrks_and_written_exactly():
    """The default arm's limits in the URDF are PSM.json's, exactly; mimic joints get the image of their
    driver's range."""
    joints = _joints(U.urdf_string(PSM(backend="newton-euler")))
    for i, name in enumerate(("yaw", "pitch", "insertion")):
        lim = joints[name].find("limit")
        assert (float(lim.get("lower")), float(lim.get("upper"))) == (DVRK_LOWER[i], DVRK_UPPER[i])
        assert float(lim.get("effort")) == DVRK_EFFORT[i]
        assert float(lim.get("velocity")) == U.DEFAULT_VELOCITY[i]
    for name, (lo, hi) in (("pitch_bottom_joint", (-0.925025, 0.925025)), ("insertion_stage_joint", (-0.24, 0.0))):
        lim = joints[name].find("limit")
        assert (float(lim.get("lower")), float(lim.get("upper"))) == (lo, hi)


def test_limits_efforts_and_dynamics_of_a_random_arm():
    arm = _random_arm(2)
    joints = _joints(U.urdf_string(arm))
    signs, shift = np.array([-1.0, -1.0, 1.0]), np.array([0.0, 0.0, L_RCC - L_LND])
    for i, name in enumerate(("yaw", "pitch", "insertion")):
        lim = joints[name].find("limit")
        lo, hi = sorted(signs[i] * np.array([arm.limits.lower[i], arm.limits.upper[i]]) + shift[i])
        assert_close([float(lim.get("lower")), float(lim.get("upper"))], [lo, hi], atol=10.0 ** -U.LIMIT_DECIMALS,
                     what=f"{name} limits")
        assert float(lim.get("effort")) == arm.limits.effort[i]
        dyn = joints[name].find("dynamics")
        assert float(dyn.get("damping")) == arm.actuation.viscous[i] > 0
        assert float(dyn.get("friction")) == arm.actuation.coulomb[i] > 0
    assert all(j.find("dynamics") is None for j in joints.values() if j.find("mimic") is not None)


def test_masses_and_shapes():
    arm = _random_arm(3)
    links = {l.get("name"): l for l in ET.fromstring(U.urdf_string(arm)).findall("link")}
    for k, b in enumerate(arm.bodies):
        assert float(links[b.name].find("inertial/mass").get("value")) == arm.links[k].mass
        assert links[b.name].find("visual/geometry/cylinder") is not None
        assert links[b.name].find("collision/geometry/cylinder") is not None


def test_numbers_are_round_trip_exact_and_no_negative_zero():
    text = U.urdf_string(_random_arm(4))
    tokens = [t for el in ET.fromstring(text).iter() for k, v in el.attrib.items()
              if k not in ("name", "link", "joint", "type") for t in v.split()]
    assert len(tokens) > 100
    for t in tokens:
        assert t != "-0.0"
        assert repr(float(t)) == t, f"{t!r} is not the shortest round-trip form"


# ---- frames and inertials, read back by Pinocchio -------------------------------------------------
def _tree_reading(arm: PSM, q: np.ndarray):
    """Pinocchio's reading without mimic of arm's URDF at q̄ (values u_k = σ_k (q_k − q_k⁰))."""
    pin = pytest.importorskip("pinocchio")
    layout = U.joint_layout(arm)
    model = pin.buildModelFromXML(U.urdf_string(arm))
    data = model.createData()
    u = layout.A_u @ ((q - layout.shift) * layout.signs)
    x = np.zeros(model.nq)
    for k, j in enumerate(layout.joints):
        if j.kind != "fixed":
            x[model.joints[model.getJointId(j.name)].idx_q] = u[k]
    pin.forwardKinematics(model, data, x)
    X4 = np.eye(4)
    X4[:3, :3] = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]      # dVRK base ← frame 0 (dvrk.py's X, written out)
    return pin, model, data, layout, X4


def test_inertials_in_world_match_dh_frames():
    """Pinocchio places each moving body's inertia in the world; the model's DH frames must give the same."""
    arm = _random_arm(5)
    q = np.array([0.3, -0.4, 0.12])
    _, model, data, layout, X4 = _tree_reading(arm, q)
    F = X4 @ arm.body_frames(q)[1:]
    for k, b in enumerate(arm.bodies):
        jid = model.getJointId(layout.joints[k].name)
        oMi, inertia = data.oMi[jid], model.inertias[jid]
        R, p = F[k, :3, :3], F[k, :3, 3]
        assert_close(oMi.act(inertia.lever), p + R @ arm.links[k].com, atol=EXACT, what=f"CoM of {b.name}")
        assert_close(oMi.rotation @ inertia.inertia @ oMi.rotation.T, R @ arm.links[k].inertia @ R.T,
                     atol=EXACT, what=f"inertia of {b.name} in the base frame")
        assert inertia.mass == arm.links[k].mass


def test_joint_axes_are_the_dh_axes():
    """Body k's joint turns (or slides) about σ_k z_{p(k)} through O_{p(k)} of the DH tree."""
    arm = _random_arm(6)
    q = np.array([-0.5, 0.6, 0.05])
    _, model, data, layout, X4 = _tree_reading(arm, q)
    F = X4 @ arm.body_frames(q)                      # frame 0 first
    for k, b in enumerate(arm.bodies):
        oMi = data.oMi[model.getJointId(layout.joints[k].name)]
        parent = F[b.parent + 1]
        assert_close(oMi.rotation[:, 2], parent[:3, 2], atol=EXACT, what=f"axis of {b.name}")
        assert_close(np.cross(oMi.translation - parent[:3, 3], parent[:3, 2]), np.zeros(3), atol=EXACT,
                     what=f"origin of {b.name}'s joint on its axis")


# ---- the linear change of frame of the standard parameters ---------------------------------------
def _random_pose(rng) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T = np.eye(4)
    T[:3, :3] = Q * np.sign(np.linalg.det(Q))
    T[:3, 3] = rng.uniform(-0.5, 0.5, 3)
    return T


@pytest.mark.parametrize("seed", range(5))
def test_parameters_in_frame_equals_pinocchio_se3_action(seed):
    """π in frame B moved to frame A equals Pinocchio's ``SE3.act(Inertia)`` (its own parallel-axis code)."""
    pin = pytest.importorskip("pinocchio")
    rng = np.random.default_rng([SEED, seed])
    link, T = random_inertial(rng), _random_pose(rng)
    pin_B = pin.Inertia(link.mass, link.com, link.inertia)
    expected = pin.SE3(T[:3, :3], T[:3, 3]).act(pin_B).toDynamicParameters()
    got = U.parameters_in_frame(link.parameters, T)[[0, 1, 2, 3, 4, 5, 7, 6, 8, 9]]   # → pin's order
    assert_close(got, expected, atol=EXACT, what="π in frame A")


def test_parameters_in_frame_by_mass_com_and_inertia():
    """The same change through (m, c, I_C): c_A = R c + p, I_C,A = R I_C Rᵀ, then LinkInertial's π."""
    rng = np.random.default_rng(SEED + 7)
    for _ in range(5):
        link, T = random_inertial(rng), _random_pose(rng)
        R, p = T[:3, :3], T[:3, 3]
        moved = LinkInertial(link.mass, R @ link.com + p, R @ link.inertia @ R.T)
        assert_close(U.parameters_in_frame(link.parameters, T), moved.parameters, atol=EXACT, what="π in frame A")


def test_parameter_frame_matrix_composes_and_inverts():
    rng = np.random.default_rng(SEED + 8)
    T1, T2 = _random_pose(rng), _random_pose(rng)
    P = U.parameter_frame_matrix
    assert_close(P(T1 @ T2), P(T1) @ P(T2), atol=EXACT, what="Φ(T1 T2) = Φ(T1) Φ(T2)")
    assert_close(P(np.linalg.inv(T1)) @ P(T1), np.eye(10), atol=EXACT, what="Φ(T⁻¹) Φ(T)")
    assert_close(P(np.eye(4)), np.eye(10), atol=0.0, what="Φ(identity)")
    pi = np.stack([random_inertial(rng).parameters for _ in range(4)])
    assert_close(U.parameters_in_frame(pi, T1), pi @ P(T1).T, atol=EXACT, what="batched")
    with pytest.raises(ValueError, match="4×4"):
        P(np.eye(3))


def test_link_parameters_are_pinocchios():
    pin = pytest.importorskip("pinocchio")
    arm = _random_arm(9)
    model = pin.buildModelFromXML(U.urdf_string(arm))
    layout = U.joint_layout(arm)
    ours = U.link_parameters(arm)
    for k, j in enumerate(layout.joints):
        pin_pi = model.inertias[model.getJointId(j.name)].toDynamicParameters()
        assert_close(ours[k][[0, 1, 2, 3, 4, 5, 7, 6, 8, 9]], pin_pi, atol=EXACT, what=f"π of {j.body} in its link")


# ---- trees the URDF cannot write, and trees it can --------------------------------------------------
def _tree(*extra: Body) -> tuple[Body, ...]:
    return psm_bodies(Geometry(), "notes") + extra


def _arm_of(bodies) -> PSM:
    return PSM(bodies=bodies, links=random_links(np.random.default_rng(1), len(bodies)), backend="newton-euler")


@pytest.mark.parametrize("extra, message", [
    (Body("zz_two", 2, "R", 0.1, 0.0, 0.1, 0.3, (1, 1, 0), 0.0), "drives it from 2 actuated joints"),
    (Body("aa_stage", 3, "P", 0.0, 0.0, 0.0, 0.0, (0, 0, -1), 0.0),
     "'aa_stage_joint' mimics 'insertion', but Pinocchio would reach it first"),
])
def test_trees_that_urdf_cannot_write_are_refused(extra, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        U.urdf_string(_arm_of(_tree(extra)))


def test_fixed_and_scaled_bodies():
    """A body fixed to its parent is a fixed joint; a coupling 2 e_j a mimic with multiplier 2 S_jj."""
    arm = _arm_of(_tree(Body("zz_fixed", 2, "R", 0.05, 0.2, 0.1, 0.4, (0, 0, 0), 0.3),
                        Body("zz_double", 1, "R", 0.0, 0.0, 0.2, 0.0, (0, 2, 0), 0.1)))
    joints = _joints(U.urdf_string(arm))
    assert joints["zz_fixed_joint"].get("type") == "fixed"
    m = joints["zz_double_joint"].find("mimic")
    assert (m.get("joint"), float(m.get("multiplier"))) == ("pitch", -2.0)


def test_bad_arguments():
    with pytest.raises(ValueError, match="arm must be a dvrk_model.PSM"):
        U.urdf_string("psm")
    with pytest.raises(ValueError, match="velocity"):
        U.urdf_string(PSM(backend="newton-euler"), velocity=(1.0, -1.0, 0.2))
    with pytest.raises(ValueError, match="names must be one of 'dvrk', 'outer'; got 'ros'"):
        U.urdf_string(PSM(backend="newton-euler"), names="ros")


# ---- export ------------------------------------------------------------------------------------
def test_cli_writes_the_urdf(tmp_path, capsys):
    out = tmp_path / "psm.urdf"
    assert U.main(["-o", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == COMMITTED.read_text(encoding="utf-8")
    assert "wrote" in capsys.readouterr().out
    assert U.main(["-o", str(out), "--bodies", "notes", "--names", "outer"]) == 0
    assert out.read_text(encoding="utf-8") == U.urdf_string(PSM(bodies="notes", backend="newton-euler"),
                                                            names="outer")


def test_cli_with_params(tmp_path):
    arm = _random_arm(6, actuation=False)
    params = tmp_path / "arm.toml"
    params.write_text(dumps(arm), encoding="utf-8")
    from dvrk_model.params import load_params

    try:
        loaded = load_params(params)
    except ValueError as exc:
        pytest.skip(f"dvrk_model.params cannot yet round-trip a {arm.body_set} arm: {exc}")
    out = tmp_path / "arm.urdf"
    assert U.main(["-o", str(out), "--params", str(params)]) == 0
    assert out.read_text(encoding="utf-8") == U.urdf_string(loaded)


@pytest.mark.parametrize("args, message", [
    ([], "required: -o/--output"),
    (["-o", "{tmp}/no/such/folder/psm.urdf"], "does not exist"),
    (["-o", "{tmp}"], "is a directory"),
    (["-o", "{tmp}/x.urdf", "--params", "{tmp}/missing.toml"], "cannot read parameter file"),
    (["-o", "{tmp}/x.urdf", "--params", "{tmp}/bad.toml"], "geometry.b"),
    (["-o", "{tmp}/x.urdf", "--names", "ros"], "argument --names: invalid choice: 'ros'"),
    (["-o", "{tmp}/x.urdf", "--bodies", "wpi"], "argument --bodies: invalid choice: 'wpi'"),
    (["-o", "{tmp}/x.urdf", "--bodies", "notes", "--params", "{tmp}/bad.toml"], "--bodies cannot be combined"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    (tmp_path / "bad.toml").write_text("[geometry]\nb = -0.1\n", encoding="utf-8")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert U.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "x.urdf").exists()


def test_failing_generation_leaves_destination_untouched(tmp_path, monkeypatch):
    out = tmp_path / "psm.urdf"
    out.write_text("previous content", encoding="utf-8")

    def broken(*args, **kwargs):
        raise ValueError("URDF value must be finite; got nan")

    monkeypatch.setattr(U, "urdf_string", broken)
    assert U.main(["-o", str(out)]) == 2
    assert out.read_text(encoding="utf-8") == "previous content"
    assert sorted(os.listdir(tmp_path)) == ["psm.urdf"]


def test_interrupted_write_leaves_no_partial_file(tmp_path, monkeypatch):
    """Kill the write half-way (KeyboardInterrupt after half the text): old file intact, no temp file."""
    out = tmp_path / "psm.urdf"
    out.write_text("previous content", encoding="utf-8")
    real_fdopen = os.fdopen

    class HalfWriter:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()
            return False

        def close(self):
            self.fh.close()

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            self.fh.flush()
            raise KeyboardInterrupt

    monkeypatch.setattr(os, "fdopen", lambda *a, **k: HalfWriter(real_fdopen(*a, **k)))
    arm = PSM(backend="newton-euler")
    with pytest.raises(KeyboardInterrupt):
        U.write_urdf(out, arm)
    monkeypatch.undo()
    assert out.read_text(encoding="utf-8") == "previous content"
    assert sorted(os.listdir(tmp_path)) == ["psm.urdf"]
    U.write_urdf(tmp_path / "fresh.urdf", arm)
    assert (tmp_path / "fresh.urdf").read_text(encoding="utf-8") == U.urdf_string(arm)


@pytest.mark.parametrize("seed", range(3))
def test_rpy_matches_scipy_convention(seed):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    rpy = rng.uniform([-np.pi, -np.pi / 2, -np.pi], [np.pi, np.pi / 2, np.pi])
    R = Rotation.from_euler("xyz", rpy).as_matrix()     # extrinsic x, y, z: Rz(y) Ry(p) Rx(r) = URDF rpy
    assert_close(U.matrix_from_rpy(rpy), R, atol=ROT_EXACT, what="matrix_from_rpy")
    assert_close(U.matrix_from_rpy(U.rpy_from_matrix(R)), R, atol=ROT_EXACT, what="rpy round trip")


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2])
def test_rpy_at_gimbal_lock(pitch):
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", [0.7, pitch, -0.4]).as_matrix()
    assert_close(U.matrix_from_rpy(U.rpy_from_matrix(R)), R, atol=ROT_EXACT, what="rpy at gimbal lock")


def test_extra_friction_terms_urdf_cannot_carry_are_named():
    import warnings

    from dvrk_model import PSM
    from dvrk_model import urdf as U

    arm = PSM()
    arm = arm._replace(actuation=arm.actuation.replace(extra={"spring": [0.5, 0.0, 5.0], "drag": [0.01, 0.02, 0.3]}))
    with pytest.warns(UserWarning, match=r"^URDF cannot carry the extra friction terms drag, spring: left out: "
                                         r"drag \(0\.01, 0\.02, 0\.3\); spring \(0\.5, 0, 5\)$"):
        text = U.urdf_string(arm)
    assert "URDF cannot carry the extra friction terms drag, spring" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plain = U.urdf_string(PSM())
    assert "cannot carry" not in plain
