"""A new arm needs no code: a planar RR arm with one coupled body, written as data, through every layer.

The arm (a TOML string below): two revolute joints about parallel z axes (shoulder, elbow) and a
third body hanging off the first link, driven by the elbow with the exact coupling −1/2 and an
offset (a belt-driven counter-link). Its rigid-body dynamics are compared with an independent
closed form (Lagrange's equations of the planar tree, derived here with SymPy from the body
positions, not from the package's recursion); the regressor with ``Y π = actuator_forces``; the
URDF export read by Pinocchio (rnea and crba through the check's Pinocchio rows, and the
``"pinocchio"`` backend); and the check's rows on it.
"""

from __future__ import annotations

import numpy as np
import pytest

from dvrk_model import PSM, LinkInertial
from dvrk_model.actuation import Actuation
from dvrk_model.arm import parse_arm

SEED = 20261218
EXACT = 1e-12          # float64 round-off of the same equations evaluated two ways
G = 9.81

RR_TOML = """
name = "planar_rr"
description = "planar RR arm with a counter-link driven by the elbow at -1/2"
tool_body = "forearm"

[geometry]
l1 = 0.4
l2 = 0.3
l3 = 0.15

[[joints]]
name = "shoulder"
unit = "rad"
[[joints]]
name = "elbow"
unit = "rad"

[[bodies]]
name = "upper_arm"
parent = "base"
joint = "R"
a = "l1"
coupling = [1, 0]
offset = 0

[[bodies]]
name = "forearm"
parent = "upper_arm"
joint = "R"
a = "l2"
coupling = [0, 1]
offset = 0

[[bodies]]
name = "follower"
parent = "upper_arm"
joint = "R"
a = "l3"
coupling = [0, "-1/2"]
offset = "pi / 4"

[controller]
joint_names = ["shoulder", "elbow"]
signs = [1, -1]
offset = [0.0, "pi / 6"]
base_rotation = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
tool_rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
lower = [-2.0, -2.5]
upper = [2.0, 1.5]
effort = [20.0, 8.0]
gravity = [0.0, -9.81, 0.0]
"""


def _links(rng: np.random.Generator) -> tuple[LinkInertial, ...]:
    out = []
    for name, length in (("upper_arm", 0.4), ("forearm", 0.3), ("follower", 0.15)):
        m = rng.uniform(0.5, 2.0)
        com = np.array([-length / 2, 0.0, 0.0]) + rng.uniform(-0.02, 0.02, 3)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        I = R @ np.diag(rng.uniform(0.002, 0.004, 3)) @ R.T
        out.append(LinkInertial(m, com, I, name))
    return tuple(out)


@pytest.fixture(scope="module")
def rr() -> PSM:
    rng = np.random.default_rng(SEED)
    return PSM(arm=parse_arm(RR_TOML, "test RR"), links=_links(rng),
               actuation=Actuation(coulomb=[0.3, 0.1], viscous=[0.05, 0.02], offset=[0.1, -0.2], armature=[0.01, 0.02]),
               backend="newton-euler")


def _states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.uniform(-2, 2, (n, 2)), rng.uniform(-3, 3, (n, 2)), rng.uniform(-5, 5, (n, 2))


def _lagrange(arm: PSM):
    """τ̄(q̄, q̄̇, q̄̈) of the planar tree by Lagrange's equations (SymPy), from positions and angles only."""
    sp = pytest.importorskip("sympy")
    q1, q2, w1, w2, a1, a2 = sp.symbols("q1 q2 w1 w2 a1 a2", real=True)
    t = sp.symbols("t")
    f1, f2 = sp.Function("f1")(t), sp.Function("f2")(t)
    l1, l2, l3 = 0.4, 0.3, 0.15
    phi1 = f1
    phi2 = f1 + f2
    phi3 = f1 - f2 / 2 + sp.pi / 4
    o1 = sp.Matrix([l1 * sp.cos(phi1), l1 * sp.sin(phi1)])
    o2 = o1 + sp.Matrix([l2 * sp.cos(phi2), l2 * sp.sin(phi2)])
    o3 = o1 + sp.Matrix([l3 * sp.cos(phi3), l3 * sp.sin(phi3)])
    g0 = sp.Matrix([-G, 0])                      # Xᵀ (0, −9.81, 0): in frame 0's x-y plane
    L = 0
    for link, origin, phi in zip(arm.links, (o1, o2, o3), (phi1, phi2, phi3)):
        m, (cx, cy, _), Izz = link.mass, link.com, link.inertia[2, 2]
        Rot = sp.Matrix([[sp.cos(phi), -sp.sin(phi)], [sp.sin(phi), sp.cos(phi)]])
        p = origin + Rot * sp.Matrix([cx, cy])
        v = p.diff(t)
        L += sp.Rational(1, 2) * m * (v.T * v)[0] + sp.Rational(1, 2) * Izz * phi.diff(t) ** 2 + m * (g0.T * p)[0]
    subs = {f1.diff(t, 2): a1, f2.diff(t, 2): a2}
    subs2 = {f1.diff(t): w1, f2.diff(t): w2}
    subs3 = {f1: q1, f2: q2}
    tau = []
    for f in (f1, f2):
        e = sp.diff(L.diff(f.diff(t)), t) - L.diff(f)
        tau.append(e.subs(subs).subs(subs2).subs(subs3))
    return sp.lambdify((q1, q2, w1, w2, a1, a2), tau, "numpy")


def test_the_arm_is_read_from_data(rr):
    assert rr.arm.name == "planar_rr" and rr.body_set == "planar_rr" and rr.n == 3
    assert rr.joint_names == ("shoulder", "elbow") and rr.tool_index == 1 and rr.rcm_index is None
    assert rr.A.tolist() == [[1.0, 0.0], [0.0, 1.0], [0.0, -0.5]]
    assert rr.bodies[2].coupling[1] == pytest.approx(-0.5, abs=0) and rr.c[2] == np.pi / 4
    assert np.array_equal(rr.g0, [-G, 0.0, 0.0])
    # the limits are the controller's through q̄ = S q + s: elbow q̄2 = −q2 + π/6
    assert np.allclose(rr.limits.lower, [-2.0, -1.5 + np.pi / 6], rtol=0, atol=EXACT)
    assert np.allclose(rr.limits.upper, [2.0, 2.5 + np.pi / 6], rtol=0, atol=EXACT)
    with pytest.raises(ValueError, match="declares no polar"):
        rr.polar_fk([0.0, 0.0])
    with pytest.raises(ValueError, match="no remote centre of motion"):
        rr.rcm([0.0, 0.0])


def test_forward_kinematics_closed_form(rr):
    rng = np.random.default_rng(SEED + 1)
    q = rng.uniform(-2, 2, (20, 2))
    T = rr.fk(q)
    x = 0.4 * np.cos(q[:, 0]) + 0.3 * np.cos(q[:, 0] + q[:, 1])
    y = 0.4 * np.sin(q[:, 0]) + 0.3 * np.sin(q[:, 0] + q[:, 1])
    assert np.abs(T[:, 0, 3] - x).max() < EXACT and np.abs(T[:, 1, 3] - y).max() < EXACT
    J = rr.jacobian(q)
    Jx = np.stack([-y, -0.3 * np.sin(q[:, 0] + q[:, 1])], axis=-1)
    assert J.shape == (20, 6, 2) and np.abs(J[:, 0, :] - Jx).max() < EXACT


def test_rnea_matches_lagrange_closed_form(rr):
    tau_of = _lagrange(rr)
    rng = np.random.default_rng(SEED + 2)
    q, qd, qdd = _states(rng, 25)
    ref = np.array(tau_of(q[:, 0], q[:, 1], qd[:, 0], qd[:, 1], qdd[:, 0], qdd[:, 1]), dtype=float).T
    got = rr.rnea(q, qd, qdd)
    assert np.abs(got - ref).max() < 1e-11 * max(1.0, np.abs(ref).max())
    # the parts: gravity, mass matrix (columns of unit accelerations at zero velocity, without gravity)
    z = np.zeros_like(q)
    g_ref = np.array(tau_of(q[:, 0], q[:, 1], z[:, 0], z[:, 1], z[:, 0], z[:, 1]), dtype=float).T
    assert np.abs(rr.gravity(q) - g_ref).max() < 1e-11
    for j in range(2):
        e = np.zeros_like(q)
        e[:, j] = 1.0
        col = np.array(tau_of(q[:, 0], q[:, 1], z[:, 0], z[:, 1], e[:, 0], e[:, 1]), dtype=float).T - g_ref
        assert np.abs(rr.mass_matrix(q)[:, :, j] - col).max() < 1e-11


def test_regressor_is_linear_in_the_parameters(rr):
    rng = np.random.default_rng(SEED + 3)
    q, qd, qdd = _states(rng, 30)
    Y = rr.regressor(q, qd, qdd)
    assert Y.shape == (30, 2, 10 * 3 + 4 * 2)
    assert np.abs(Y @ rr.parameters - rr.actuator_forces(q, qd, qdd)).max() < EXACT * 100
    assert np.abs(Y[..., :30] @ rr.parameters[:30] - rr.rnea(q, qd, qdd)).max() < EXACT * 100


def test_forward_dynamics_inverts_actuator_forces(rr):
    rng = np.random.default_rng(SEED + 4)
    q, qd, qdd = _states(rng, 10)
    tau = rr.actuator_forces(q, qd, qdd)
    assert np.abs(rr.forward_dynamics(q, qd, tau) - qdd).max() < 1e-9


def test_controller_joint_map(rr):
    from dvrk_model import dvrk

    q = np.array([0.3, -0.4])
    qbar, _, _ = dvrk.joints_from_dvrk(q, arm=rr)
    assert np.allclose(qbar, [0.3, 0.4 + np.pi / 6], rtol=0, atol=EXACT)
    assert np.allclose(dvrk.joints_to_dvrk(qbar, arm=rr)[0], q, rtol=0, atol=EXACT)
    T = dvrk.tool_pose(q, arm=rr)
    X = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=float)
    assert np.abs(T[:3, 3] - X @ rr.fk(qbar)[:3, 3]).max() < EXACT


def test_urdf_export_read_by_pinocchio_and_the_check_rows(rr):
    pytest.importorskip("pinocchio")
    from dvrk_model import check
    from dvrk_model.urdf import urdf_string

    xml = urdf_string(rr)
    assert 'mimic joint="elbow" multiplier="0.5"' in xml      # −1/2 times the sign −1 of the elbow axis
    # (Pinocchio visits sibling joints in name order: "follower_joint" comes after "elbow", which it mimics)
    assert check.inspect_urdf(xml, rr) == "dvrk"
    states = check.sample_states(rr, 12, seed=3)
    rows = check.pinocchio_rows(rr, xml, states) + check.friction_rows(rr, states) + check.spec_rows(rr, states)
    names = [r.name for r in rows]
    assert "pin mimic: rnea = PSM.rnea" in names and "pin mimic: crba (WORLD) = PSM.mass_matrix" in names
    assert "pin tree: A^T Y M = PSM.regressor (bodies)" in names
    failed = [(r.name, r.error) for r in rows if not r.passed]
    assert not failed, failed
    assert check.generated_rows(rr, states) == []              # the generated code covers the Classic only


def test_pinocchio_backend_equals_newton_euler(rr):
    pytest.importorskip("pinocchio")
    pin_arm = rr.with_backend("pinocchio")
    assert pin_arm.backend == "pinocchio"
    rng = np.random.default_rng(SEED + 5)
    q, qd, qdd = _states(rng, 8)
    for method, args in (("rnea", (q, qd, qdd)), ("mass_matrix", (q,)), ("gravity", (q,)),
                         ("velocity_term", (q, qd)), ("coriolis", (q, qd)), ("regressor", (q, qd, qdd)),
                         ("actuator_forces", (q, qd, qdd)), ("forward_dynamics", (q, qd, qdd))):
        ref, got = getattr(rr, method)(*args), getattr(pin_arm, method)(*args)
        assert np.abs(got - ref).max() < 1e-10 * max(1.0, np.abs(ref).max()), method


def test_bad_arm_files_name_the_key():
    with pytest.raises(ValueError, match=r"bodies\[1\] \(b\): parent 'nope' must be 'base' or an earlier body"):
        parse_arm(RR_TOML.replace('parent = "upper_arm"\njoint = "R"\na = "l2"', 'parent = "nope"\njoint = "R"\na = "l2"')
                  .replace('name = "forearm"', 'name = "b"').replace('tool_body = "forearm"', 'tool_body = "b"'))
    with pytest.raises(ValueError, match="unknown name 'l9'"):
        parse_arm(RR_TOML.replace('a = "l3"', 'a = "l9"'))
    with pytest.raises(ValueError, match="coupling must have 2 entries"):
        parse_arm(RR_TOML.replace('coupling = [0, "-1/2"]', "coupling = [0, 1, 0]"))
    with pytest.raises(ValueError, match="Call is not allowed|unknown function"):
        parse_arm(RR_TOML.replace('offset = "pi / 4"', 'offset = "open(1)"'))


def test_pinocchio_backend_on_the_classic_tree():
    """The same evaluator on the Classic's eight bodies (a branched tree with prismatic joints)."""
    pytest.importorskip("pinocchio")
    ne, pa = PSM(backend="newton-euler"), PSM(backend="pinocchio")
    rng = np.random.default_rng(SEED + 6)
    q, qd, qdd = rng.uniform(-0.5, 0.5, (6, 3)), rng.normal(size=(6, 3)), rng.normal(size=(6, 3))
    for method, args in (("rnea", (q, qd, qdd)), ("mass_matrix", (q,)), ("coriolis", (q, qd)),
                         ("regressor", (q, qd, qdd)), ("forward_dynamics", (q, qd, qdd))):
        ref, got = getattr(ne, method)(*args), getattr(pa, method)(*args)
        assert np.abs(got - ref).max() < 1e-10 * max(1.0, np.abs(ref).max()), method


def test_shipped_arms_and_the_old_spellings_agree():
    """arm="classic"/"notes" are the old bodies="dvrk"/"notes"; parameters= is links= by name."""
    rng = np.random.default_rng(SEED + 7)
    q, qd, qdd = _states(rng, 5)
    q = np.column_stack([q, rng.uniform(0, 0.2, 5)])
    qd, qdd = np.column_stack([qd, qd[:, :1]]), np.column_stack([qdd, qdd[:, :1]])
    for new, old in ((PSM(arm="classic"), PSM()), (PSM(arm="notes"), PSM(bodies="notes")),
                     (PSM(parameters="representative"), PSM(links="representative"))):
        assert new.body_set == old.body_set and new.parameter_names == old.parameter_names
        assert np.array_equal(new.parameters, old.parameters)
        assert np.array_equal(new.actuator_forces(q, qd, qdd), old.actuator_forces(q, qd, qdd))
    with pytest.raises(ValueError, match="arm must be one of"):
        PSM(arm="nope")
    with pytest.raises(ValueError, match="bodies='notes' is the arm 'notes'"):
        PSM(arm="classic", bodies="notes")


def test_instruments_of_another_generation_are_refused_by_name():
    from dvrk_model import dvrk

    arm = parse_arm('name = "classic_test"\nbase = "classic"\n[instruments]\n'
                    'OTHER_420006 = { tool_length = 0.467, generation = "si" }\n')
    with pytest.raises(ValueError, match="tool 'OTHER_420006' is a dVRK-si instrument, not for the 'classic_test' arm"):
        PSM(arm=arm, tool="OTHER_420006")
    model = PSM(arm=arm, tool="OTHER_420006", tool_length=0.467)     # an explicit length admits it
    assert model.tool_length == 0.467
    # the insertion offset follows the length: s3 = −(L_RCC − l_tool)
    qbar = dvrk.joints_from_dvrk([0.0, 0.0, 0.1], arm=model)[0]
    assert qbar[2] == pytest.approx(0.1 - (0.4318 - 0.467), abs=EXACT)
    assert dvrk.joints_from_dvrk([0.0, 0.0, 0.1], tool_length=0.467)[0][2] == qbar[2]
    with pytest.raises(ValueError, match="unknown dVRK tool 'SCISSORS'"):
        dvrk.tool_pose([0.0, 0.0, 0.1], arm="classic", tool="SCISSORS")


def test_parameter_file_of_an_arm_given_as_data(rr, tmp_path):
    """A parameter file with ``arm = "<arm file>"`` gives the arm's bodies by name (no code for the arm)."""
    from dvrk_model.params import load_params

    arm_file = tmp_path / "rr.toml"
    arm_file.write_text(RR_TOML)
    lines = [f"arm = {str(arm_file)!r}"]
    for body, link in zip(rr.bodies, rr.links):
        lines += [f"[links.{body.name}]", f"mass = {link.mass!r}", f"com = {link.com.tolist()!r}",
                  f"inertia = {link.inertia.tolist()!r}"]
    for j, joint in enumerate(rr.joint_names):
        lines += [f"[actuation.{joint}]"] + [f"{t} = {float(v[j])!r}" for t, v in rr.actuation.coefficients.items()]
    path = tmp_path / "rr_params.toml"
    path.write_text("\n".join(lines) + "\n")
    back = load_params(path)
    assert back.arm.name == "planar_rr" and np.array_equal(back.parameters, rr.parameters)
    assert np.array_equal(back.limits.lower, rr.limits.lower) and np.array_equal(back.g0, rr.g0)
