"""The cross-check: passes on both body sets and on random arms and trees, and every row is shown to
FAIL on a deliberately wrong URDF or model; refuses other robots and bad files with exit 2, and
states a yourdfpy bug with mimic joints."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _helpers import random_actuation, random_geometry, random_links

from dvrk_model import PSM, Geometry
from dvrk_model import check as C
from dvrk_model._report import CheckRow
from dvrk_model.dynamics import TreeModel
from dvrk_model.links import LinkInertial
from dvrk_model.model import Body, psm_bodies
from dvrk_model.params import dumps
from dvrk_model.urdf import link_offsets, matrix_from_rpy, rpy_from_matrix, urdf_string

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 20   # per arm in the tests; the CLI default is 100
PERTURBATION = 1e-9   # a hundred times the loosest tolerance

MODEL_ROWS = {"model §4: RCM p4 + b cosγ z4 = 0", "model §4: p5 = p4 + d5 z4", "model §6: full DH T05 = polar DH T03",
             "model §5: home tip at RCM, z5 = -x0"}
PIN_MIMIC_ROWS = {
    "pin mimic: tool_tip pose = PSM.fk", "pin mimic: rcm frame at base origin", "pin mimic: link frames = DH frames",
    "pin mimic: tool_tip Jacobian = PSM.jacobian", "pin mimic: rnea = PSM.rnea",
    "pin mimic: crba (WORLD) = PSM.mass_matrix", "pin mimic: nle - g = PSM.velocity_term",
    "pin mimic: gravity = PSM.gravity", "pin mimic: solve(M + Ia, tau - nle - f) = PSM.forward_dynamics",
    "pin mimic: position limits = PSM.limits (dVRK values)", "pin mimic: effort limits = PSM.limits",
    "pin mimic: velocity limits = urdf.DEFAULT_VELOCITY",
    "pin mimic: damping, friction = PSM.actuation viscous, coulomb",
    "pin mimic: rnea + armature + URDF friction = PSM.actuator_forces - offset"}
PIN_TREE_ROWS = {
    "pin tree: tool_tip pose at A_u u = PSM.fk", "pin tree: every joint's limits = multiplier x its driver's", "pin tree: rnea = tree Newton-Euler", "pin tree: crba = tree B(q)",
    "pin tree: A^T rnea = pin mimic rnea", "pin tree: A^T M A = pin mimic crba", "pin tree: A^T C A = PSM.coriolis",
    "pin tree: dynamic parameters = PSM parameters in link frames",
    "pin tree: regressor @ dynamic parameters = pin rnea", "pin tree: A^T Y M = PSM.regressor (bodies)"}
FRICTION_ROWS = {"friction: actuator_forces - rnea = armature, Coulomb, viscous, offset",
                 "friction: regressor @ parameters = actuator_forces"}
YOURDFPY_ROWS = {"yourdfpy: tool_tip pose = PSM.fk", "yourdfpy: rcm frame at base origin"}
GENERATED_METHODS = ("rnea", "mass_matrix", "coriolis", "gravity", "regressor", "actuator_forces", "forward_dynamics")
GENERATED_ROWS = {f"generated code: {m} = Newton-Euler" for m in GENERATED_METHODS}
EXPECTED_ROWS = MODEL_ROWS | PIN_MIMIC_ROWS | PIN_TREE_ROWS | FRICTION_ROWS | YOURDFPY_ROWS
KINEMATIC_ROWS = MODEL_ROWS | YOURDFPY_ROWS | {
    "pin mimic: tool_tip pose = PSM.fk", "pin mimic: rcm frame at base origin", "pin mimic: link frames = DH frames",
    "pin mimic: tool_tip Jacobian = PSM.jacobian", "pin tree: tool_tip pose at A_u u = PSM.fk"}
READINGS_AGREE_ROWS = {"pin tree: A^T rnea = pin mimic rnea", "pin tree: A^T M A = pin mimic crba"}
LIMIT_ROWS = {"pin mimic: position limits = PSM.limits (dVRK values)", "pin mimic: effort limits = PSM.limits",
              "pin mimic: velocity limits = urdf.DEFAULT_VELOCITY", "pin tree: every joint's limits = multiplier x its driver's",
              "pin mimic: damping, friction = PSM.actuation viscous, coulomb"}
GENERATED = not C.generated_unavailable(PSM(backend="newton-euler"))


@pytest.fixture(autouse=True)
def _without_mujoco_rows(request, monkeypatch):
    """The MuJoCo rows are proved (and shown to fail on tampered MJCFs) in tests/test_mjcf.py; here
    the rows of the other readings are counted, so MuJoCo's are left out except where a test asks."""
    if "with_mujoco" not in request.keywords:
        monkeypatch.setattr(C, "mujoco_rows", lambda arm, states, mjcf_xml=None: [])
        monkeypatch.setattr(C, "known_limitation_rows", lambda *a, **k: [])


MUJOCO_ROWS = {f"MuJoCo MJCF --rigid: {r}" for r in (
    "qacc (mj_forward) = PSM.forward_dynamics, relative", "mj_fullM projected = PSM.mass_matrix + armature",
    "qfrc_bias - qfrc_gravcomp projected = PSM.rnea(q, qd, 0)", "tool_tip pose = X PSM.fk",
    "joint ranges = PSM.limits (dVRK values), gravity = X g0", "motors (gear 1, ctrl/force range = effort limits)")}


@pytest.mark.with_mujoco
def test_mujoco_rows_join_the_check_and_the_urdf_route_is_reported_apart(capsys):
    pytest.importorskip("mujoco", reason="MuJoCo (the sim extra) is not installed")
    rows = C.run_checks(_ne(), samples=5, seed=0)
    assert MUJOCO_ROWS <= {r.name for r in rows}
    _assert_all_pass(rows)
    assert C.main(["--samples", "3", "--quiet"]) == 0           # the failing URDF route is not counted
    out = capsys.readouterr().out
    assert "Known limitation, not counted: MuJoCo's own reading of the URDF" in out
    assert "MuJoCo URDF (known limitation): qacc (mj_forward) = PSM.forward_dynamics, relative" in out
    assert out.rstrip().splitlines()[-1].startswith("result: ") and out.rstrip().endswith("counted checks pass")


@pytest.mark.with_mujoco
def test_mujoco_rows_on_given_rigid_and_coupled_exports(tmp_path, capsys):
    """``check --mjcf``: a --rigid export is compared with the rigid arm (and says so), a
    ``--formulation coupled`` export with the soft-equality tolerance; home only (no moving state)
    does not fail the friction row."""
    mjcf = pytest.importorskip("dvrk_model.mjcf", reason="MuJoCo (the sim extra) is not installed")
    for kw, label in (({"rigid": True}, "MuJoCo MJCF (a --rigid export)"), ({"formulation": "coupled"}, "MuJoCo MJCF")):
        path = tmp_path / "arm.xml"
        path.write_text(mjcf.mjcf_string(_ne(), **kw))
        assert C.main(["--mjcf", str(path), "--samples", "5", "--quiet"]) == 0
        assert f"{label}: qacc (mj_forward)" in capsys.readouterr().out
    assert C.main(["--samples", "0", "--quiet"]) == 0


def _expected(arm: PSM | None = None) -> set[str]:
    return EXPECTED_ROWS | (GENERATED_ROWS if not C.generated_unavailable(arm or PSM(backend="newton-euler")) else set())


def _failed(rows: list[CheckRow]) -> set[str]:
    return {r.name for r in rows if not r.passed}


def _assert_all_pass(rows: list[CheckRow]) -> None:
    bad = [f"{r.name}: {r.error:.2e} > {r.tolerance:g}" for r in rows if not r.passed]
    assert not bad, "failing rows:\n" + "\n".join(bad)


def _ne(**kw) -> PSM:
    return PSM(backend="newton-euler", **kw)


def _random_arm(seed: int, bodies: str = "dvrk") -> PSM:
    rng = np.random.default_rng(seed)
    n = len(psm_bodies(Geometry(), bodies))
    return _ne(geometry=random_geometry(rng), links=random_links(rng, n),
               g0=rng.normal(size=3) * 9.81 / np.sqrt(3), bodies=bodies, actuation=random_actuation(rng))


def _random_tree_arm(seed: int) -> PSM:
    """The notes' chain plus random bodies the URDF can write: one body fixed to its parent, the others
    coupled to one actuated joint each (multiplier ±1 or 2) and hanging off a body after that joint's
    driving body. Names start with "zz" so that Pinocchio, which visits sibling joints in name order,
    meets every driving joint first."""
    rng = np.random.default_rng(seed)
    g = random_geometry(rng)
    bodies = list(psm_bodies(g, "notes"))
    hang = {0: [0, 1, 2, 3, 4], 1: [1, 2, 3, 4], 2: [4]}            # bodies at or below each driving body
    for k in range(4):
        if k == 0:
            coupling, parent = (0, 0, 0), int(rng.integers(-1, len(bodies)))
        else:
            j = int(rng.integers(0, 3))
            coupling = tuple(int(c) for c in np.eye(3, dtype=int)[j] * rng.choice([-1, 1, 2]))
            parent = int(rng.choice(hang[j] + [b for b in range(5, len(bodies))
                                               if bodies[b].parent in hang[j] and bodies[b].coupling != (0, 0, 0)]))
        bodies.append(Body(f"zz{k}", parent, str(rng.choice(["R", "P"])), *rng.uniform(-0.3, 0.3, 2),
                           rng.uniform(-0.3, 0.3), rng.uniform(-np.pi, np.pi), coupling, float(rng.uniform(-1, 1))))
    return _ne(geometry=g, links=random_links(rng, len(bodies)), g0=rng.normal(size=3) * 5, bodies=tuple(bodies),
               actuation=random_actuation(rng))


# ---- passing ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bodies", ["dvrk", "notes"])
def test_default_arms_all_rows_pass(bodies):
    arm = _ne(bodies=bodies)
    rows = C.run_checks(arm, samples=SAMPLES, seed=0)
    assert {r.name for r in rows} == _expected(arm)
    assert all(r.tolerance <= 1e-11 for r in rows)
    _assert_all_pass(rows)


def test_outer_names_pass():
    _assert_all_pass(C.run_checks(_ne(), samples=5, names="outer"))


def test_committed_urdf_passes():
    rows = C.run_checks(_ne(), (ROOT / "urdf" / "psm.urdf").read_text(encoding="utf-8"), samples=SAMPLES)
    _assert_all_pass(rows)


@pytest.mark.parametrize("seed, bodies", [(0, "dvrk"), (1, "notes"), (2, "dvrk"), (3, "notes")])
def test_random_arms_with_friction_all_rows_pass(seed, bodies):
    _assert_all_pass(C.run_checks(_random_arm(seed, bodies), samples=SAMPLES, seed=seed))


@pytest.mark.parametrize("seed", range(3))
def test_random_trees_all_rows_pass(seed):
    """Trees with a fixed body (merged by Pinocchio into its parent: the parameter map moves its
    parameters into that link's frame) and couplings of multiplier −1, 1 and 2."""
    arm = _random_tree_arm(seed)
    assert any(b.coupling == (0, 0, 0) for b in arm.bodies)
    _assert_all_pass(C.run_checks(arm, samples=10, seed=seed))


@pytest.mark.parametrize("geometry", [Geometry(gamma=1.5707), Geometry(gamma=1e-3), Geometry(sigma=-0.3, e=0.9)],
                         ids=["gamma-near-pi/2", "gamma-near-0", "negative-sigma"])
def test_extreme_geometries_pass(geometry):
    rng = np.random.default_rng(9)
    _assert_all_pass(C.run_checks(_ne(geometry=geometry, links=random_links(rng, 8)), samples=10, seed=1))


def test_states_within_limits_and_realistic():
    arm = _random_arm(3)
    s = C.sample_states(arm, 200, seed=4)
    assert len(s) == 201 and not np.any(s.qbar[0]) and not np.any(s.qbar_d[0])
    assert np.all(arm.within_limits(s.qbar))
    assert np.all(np.abs(s.qbar_d) <= C.VELOCITY_SCALE) and np.all(np.abs(s.qbar_dd) <= C.ACCEL_SCALE)
    assert np.array_equal(C.sample_states(arm, 5, seed=4).qbar, C.sample_states(arm, 5, seed=4).qbar)
    with pytest.raises(ValueError, match="samples must be an integer >= 0"):
        C.sample_states(arm, -1)


# ---- every row fails on a wrong URDF or model ---------------------------------------------------
def _edit(text: str, old: str, new: str, joint: str | None = None) -> str:
    """Replace the one ``old`` in ``text`` (inside ``<joint name="joint">`` if given)."""
    start, end = (0, len(text)) if joint is None else _joint_block(text, joint)
    block = text[start:end]
    assert block.count(old) == 1, (joint, old)
    return text[:start] + block.replace(old, new) + text[end:]


def _joint_block(text: str, joint: str) -> tuple[int, int]:
    start = text.index(f'<joint name="{joint}"')
    return start, text.index("</joint>", start)


def _zero_off_home(text: str, joint: str = "pitch_bottom_joint", delta: float = 0.01) -> str:
    """Rotate ``joint``'s origin by δ about its axis and give its <mimic> the offset −δ: the same arm for the
    mimic reading (and yourdfpy), but the tree reading's zero is δ away."""
    start, end = _joint_block(text, joint)
    block = text[start:end]
    b = block.index("<origin ")
    e = block.index("/>", b) + 2
    origin = ET.fromstring(block[b:e])
    c, s = np.cos(delta), np.sin(delta)
    R = matrix_from_rpy([float(v) for v in origin.get("rpy").split()]) @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    moved = f'<origin xyz="{origin.get("xyz")}" rpy="{" ".join(repr(v) for v in rpy_from_matrix(R))}" />'
    block = block[:b] + moved + block[e:]
    block = block.replace('offset="0.0"', f'offset="{-delta!r}"')
    return text[:start] + block + text[end:]


def _replace_origin(text: str, joint: str, origin: str) -> str:
    start, _ = _joint_block(text, joint)
    b = text.index("<origin ", start)
    return text[:b] + origin + text[text.index("/>", b) + 2:]


def _heavier(k: int, factor: float = 1.01) -> str:
    links = list(_ne().links)
    l = links[k]
    links[k] = LinkInertial(l.mass * factor, l.com, l.inertia, l.name)
    return urdf_string(_ne(links=links, actuation=_ne().actuation))


def _stiffer(k: int) -> str:
    links = list(_ne().links)
    links[k] = LinkInertial(links[k].mass, links[k].com, links[k].inertia * 1.01, links[k].name)
    return urdf_string(_ne(links=links, actuation=_ne().actuation))


def _damped() -> str:
    """The pitch joint's damping (the model's viscous friction) changed by 10 %."""
    text = urdf_string(_ne())
    start, end = _joint_block(text, "pitch")
    old = re.search(r'damping="([^"]+)"', text[start:end]).group(0)
    value = float(old.split('"')[1])
    return _edit(text, old, f'damping="{value * 1.1 + 0.1!r}"', joint="pitch")


U0 = None   # the default arm's URDF, built lazily


def _u() -> str:
    global U0
    U0 = U0 or urdf_string(_ne())
    return U0


# (id, wrong URDF (a function of nothing), failing rows: set → exactly these; (must, must_not) → subsets)
WRONG_URDFS = [
    ("mimic multiplier", lambda: _edit(_u(), 'multiplier="1.0"', 'multiplier="0.9"', joint="pitch_bottom_joint"),
     ({"pin mimic: tool_tip pose = PSM.fk", "pin mimic: rcm frame at base origin", "yourdfpy: tool_tip pose = PSM.fk",
       "pin mimic: rnea = PSM.rnea"},
      {"pin tree: tool_tip pose at A_u u = PSM.fk", "pin tree: rnea = tree Newton-Euler",
       "model §6: full DH T05 = polar DH T03"})),
    # a 0.01 rad offset on pitch_end_joint moves its subtree in the mimic reading only: every mimic row but
    # the limits, yourdfpy (which applies the offset) and the two rows comparing the readings fail
    ("mimic offset", lambda: _edit(_u(), 'offset="0.0"', 'offset="0.01"', joint="pitch_end_joint"),
     (PIN_MIMIC_ROWS - LIMIT_ROWS) | YOURDFPY_ROWS | READINGS_AGREE_ROWS),
    # every tree row fails but the two that only read Pinocchio's own parameters
    ("tree zero off home", lambda: _zero_off_home(_u()),
     PIN_TREE_ROWS - {"pin tree: dynamic parameters = PSM parameters in link frames",
                      "pin tree: regressor @ dynamic parameters = pin rnea",
                      "pin tree: every joint's limits = multiplier x its driver's"}),
    # every dynamics row against the model fails, the parameters too; the readings still agree with each
    # other, the regressor (which does not depend on the inertials) still matches, nothing kinematic fails
    ("stale mass", lambda: _heavier(3),
     {"pin mimic: rnea = PSM.rnea", "pin mimic: crba (WORLD) = PSM.mass_matrix", "pin mimic: nle - g = PSM.velocity_term",
      "pin mimic: gravity = PSM.gravity", "pin mimic: solve(M + Ia, tau - nle - f) = PSM.forward_dynamics",
      "pin mimic: rnea + armature + URDF friction = PSM.actuator_forces - offset",
      "pin tree: rnea = tree Newton-Euler", "pin tree: crba = tree B(q)", "pin tree: A^T C A = PSM.coriolis",
      "pin tree: dynamic parameters = PSM parameters in link frames"}),
    ("stale long side", lambda: urdf_string(_ne(geometry=Geometry(e=0.52))),
     ({"pin mimic: link frames = DH frames", "pin tree: rnea = tree Newton-Euler", "pin tree: crba = tree B(q)"},
      {"pin mimic: rnea = PSM.rnea", "pin mimic: crba (WORLD) = PSM.mass_matrix", "pin mimic: tool_tip pose = PSM.fk"})),
    ("stale mass of a body off the chain", lambda: _heavier(7, 1.05),
     ({"pin mimic: rnea = PSM.rnea", "pin tree: dynamic parameters = PSM parameters in link frames"},
      KINEMATIC_ROWS | READINGS_AGREE_ROWS)),
    # pitch_back turns with pitch (pitch_bottom only translates: its inertia tensor is not in B̄)
    ("stale inertia tensor", lambda: _stiffer(1),
     ({"pin mimic: crba (WORLD) = PSM.mass_matrix", "pin tree: crba = tree B(q)"}, KINEMATIC_ROWS)),
    # the tool pose does not depend on b, e, σ, γ (docs/model.md §6); the link frames and the dynamics do on b (with
    # the inertials fixed in the DH frames, e only slides bodies along the yaw axis or translates them: the
    # reduced dynamics do not change, the tree's do)
    ("stale geometry", lambda: urdf_string(_ne(geometry=Geometry(b=0.155))),
     ({"pin mimic: link frames = DH frames", "pin mimic: rnea = PSM.rnea", "pin mimic: crba (WORLD) = PSM.mass_matrix",
       "pin tree: A^T Y M = PSM.regressor (bodies)", "pin tree: rnea = tree Newton-Euler"},
      {"pin mimic: tool_tip pose = PSM.fk", "yourdfpy: tool_tip pose = PSM.fk",
       "pin tree: tool_tip pose at A_u u = PSM.fk"} | MODEL_ROWS)),
    # yaw turning the other way: a mirrored yaw, so every tool pose, the link frames and the Jacobian
    # disagree; the axis still passes through the RCM, so the rcm rows pass
    ("flipped yaw axis", lambda: _edit(_u(), '<axis xyz="0.0 0.0 -1.0" />', '<axis xyz="0.0 0.0 1.0" />', joint="yaw"),
     ({"pin mimic: tool_tip pose = PSM.fk", "pin mimic: link frames = DH frames",
       "pin mimic: tool_tip Jacobian = PSM.jacobian", "pin tree: tool_tip pose at A_u u = PSM.fk",
       "yourdfpy: tool_tip pose = PSM.fk"}, KINEMATIC_ROWS - {
           "pin mimic: tool_tip pose = PSM.fk", "pin mimic: link frames = DH frames",
           "pin mimic: tool_tip Jacobian = PSM.jacobian", "pin tree: tool_tip pose at A_u u = PSM.fk",
           "yourdfpy: tool_tip pose = PSM.fk"})),
    ("wrong effort limit", lambda: _edit(_u(), 'effort="9.877926"', 'effort="9.0"', joint="insertion"),
     {"pin mimic: effort limits = PSM.limits", "pin tree: every joint's limits = multiplier x its driver's"}),
    ("wrong position limit", lambda: _edit(_u(), 'upper="1.588"', 'upper="1.5"', joint="yaw"),
     {"pin mimic: position limits = PSM.limits (dVRK values)", "pin tree: every joint's limits = multiplier x its driver's"}),
    ("wrong velocity limit", lambda: _edit(_u(), 'velocity="1.0"', 'velocity="2.0"', joint="yaw"),
     {"pin mimic: velocity limits = urdf.DEFAULT_VELOCITY", "pin tree: every joint's limits = multiplier x its driver's"}),
    ("wrong limit on a mimic joint", lambda: _edit(_u(), 'upper="0.925025"', 'upper="0.9"', joint="pitch_end_joint"),
     {"pin tree: every joint's limits = multiplier x its driver's"}),
    ("moved rcm frame", lambda: _replace_origin(_u(), "rcm_joint", '<origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0" />'),
     {"pin mimic: rcm frame at base origin", "yourdfpy: rcm frame at base origin"}),
    ("damping not the model's", _damped, {"pin mimic: damping, friction = PSM.actuation viscous, coulomb",
                                          "pin mimic: rnea + armature + URDF friction = PSM.actuator_forces - offset"}),
]


def _shift(method):
    return lambda self, *args: method(self, *args) + PERTURBATION


# (id, (class, method) to shift by PERTURBATION, failing rows exactly)
WRONG_MODELS = [
    ("jacobian", (PSM, "jacobian"), {"pin mimic: tool_tip Jacobian = PSM.jacobian"}),
    ("velocity_term", (PSM, "velocity_term"), {"pin mimic: nle - g = PSM.velocity_term"}),
    ("forward_dynamics", (PSM, "forward_dynamics"), {"pin mimic: solve(M + Ia, tau - nle - f) = PSM.forward_dynamics"}),
    ("mass_matrix", (PSM, "mass_matrix"), {"pin mimic: crba (WORLD) = PSM.mass_matrix"}),
    ("gravity", (PSM, "gravity"), {"pin mimic: gravity = PSM.gravity"}),
    ("coriolis", (PSM, "coriolis"), {"pin tree: A^T C A = PSM.coriolis"}),
    ("polar_fk", (PSM, "polar_fk"), {"model §6: full DH T05 = polar DH T03"}),
    ("fk", (PSM, "fk"), {"model §6: full DH T05 = polar DH T03", "model §5: home tip at RCM, z5 = -x0",
                         "pin mimic: tool_tip pose = PSM.fk", "pin tree: tool_tip pose at A_u u = PSM.fk",
                         "yourdfpy: tool_tip pose = PSM.fk"}),
    ("frames", (PSM, "frames"), {"model §4: RCM p4 + b cosγ z4 = 0", "model §4: p5 = p4 + d5 z4",
                                 "pin mimic: tool_tip Jacobian = PSM.jacobian"}),
    # the forward-dynamics row feeds rnea + const to both sides, so only these two read rnea
    ("rnea", (PSM, "rnea"), {"pin mimic: rnea = PSM.rnea",
                             "friction: actuator_forces - rnea = armature, Coulomb, viscous, offset"}),
    ("regressor", (PSM, "regressor"), {"pin tree: A^T Y M = PSM.regressor (bodies)",
                                       "friction: regressor @ parameters = actuator_forces"}),
    ("actuator_forces", (PSM, "actuator_forces"), {
        "friction: actuator_forces - rnea = armature, Coulomb, viscous, offset",
        "pin mimic: rnea + armature + URDF friction = PSM.actuator_forces - offset",
        "friction: regressor @ parameters = actuator_forces"}),
    ("tree rnea", (TreeModel, "rnea"), {"pin tree: rnea = tree Newton-Euler"}),
    ("tree mass matrix", (TreeModel, "mass_matrix"), {"pin tree: crba = tree B(q)"}),
]


def _check_failed(expected, failed: set[str]) -> None:
    if isinstance(expected, set):
        assert failed == expected
    else:
        must, must_not = expected
        assert must <= failed, must - failed
        assert not failed & must_not, failed & must_not


@pytest.mark.parametrize("make, expected", [w[1:] for w in WRONG_URDFS], ids=[w[0] for w in WRONG_URDFS])
def test_wrong_urdf_fails_its_rows(make, expected):
    failed = _failed(C.run_checks(_ne(), make(), samples=5))
    _check_failed(expected, failed - GENERATED_ROWS)


@pytest.mark.parametrize("target, expected", [w[1:] for w in WRONG_MODELS], ids=[w[0] for w in WRONG_MODELS])
def test_wrong_model_method_fails_its_rows(monkeypatch, target, expected):
    """A model method off by 1e-9 against a correct URDF: the rows comparing with that method fail, no other."""
    cls, name = target
    monkeypatch.setattr(cls, name, _shift(getattr(cls, name)))
    failed = _failed(C.run_checks(_ne(), samples=5))
    assert failed - GENERATED_ROWS == expected


def test_wrong_pinocchio_regressor_fails_its_rows(monkeypatch):
    """A Pinocchio regressor off by 1e-9: its product with Pinocchio's parameters and its projection fail."""
    import pinocchio as pin

    right = pin.computeJointTorqueRegressor
    monkeypatch.setattr(pin, "computeJointTorqueRegressor", lambda *a: np.array(right(*a)) + PERTURBATION)
    assert _failed(C.run_checks(_ne(), samples=5)) - GENERATED_ROWS == {
        "pin tree: regressor @ dynamic parameters = pin rnea", "pin tree: A^T Y M = PSM.regressor (bodies)"}


class _WrongGenerated:
    """Stands for the generated code with one method off by 1e-9 (the real one may be unavailable)."""

    def __init__(self, arm: PSM, method: str) -> None:
        self.arm, self.method = arm, method

    def __getattr__(self, name):
        f = getattr(self.arm, name)
        return (lambda *a: f(*a) + PERTURBATION) if name == self.method else f


@pytest.mark.parametrize("method", GENERATED_METHODS)
def test_wrong_generated_code_fails_its_row(method):
    arm = _ne()
    rows = C.generated_rows(arm, C.sample_states(arm, 5), generated=_WrongGenerated(arm, method))
    assert {r.name for r in rows} == GENERATED_ROWS
    assert _failed(rows) == {f"generated code: {method} = Newton-Euler"}


def test_every_row_is_shown_to_fail():
    """The union of the rows the tests above make fail is every row of the check."""
    shown = set(GENERATED_ROWS)
    shown |= {"pin tree: regressor @ dynamic parameters = pin rnea", "pin tree: A^T Y M = PSM.regressor (bodies)"}
    for _, _, expected in WRONG_URDFS + WRONG_MODELS:
        shown |= expected if isinstance(expected, set) else expected[0]
    assert shown == EXPECTED_ROWS | GENERATED_ROWS, (EXPECTED_ROWS | GENERATED_ROWS) - shown


# ---- the generated code ------------------------------------------------------------------------------
def test_generated_rows_skip_with_a_reason_when_unavailable(monkeypatch, capsys):
    monkeypatch.setattr(C, "generated_unavailable", lambda arm: "no generated module (test)")
    rows = C.run_checks(_ne(), samples=3)
    assert {r.name for r in rows} == EXPECTED_ROWS
    assert C.main(["--samples", "2", "--quiet"]) == 0
    assert "skipped: generated code rows (no generated module (test))" in capsys.readouterr().out.splitlines()


@pytest.mark.skipif(not GENERATED, reason="the generated backend is unavailable (stale or missing): "
                                          f"{C.generated_unavailable(PSM(backend='newton-euler'))}")
def test_pinocchio_rows_use_the_hand_written_recursion(monkeypatch):
    """The rows against Pinocchio check the recursion, not the generated code the default PSM runs:
    a broken generated rnea fails only the generated-code row."""
    from dvrk_model.codegen import GeneratedDynamics

    monkeypatch.setattr(GeneratedDynamics, "rnea", lambda self, *a: np.zeros(np.shape(a[0])))
    rows = C.run_checks(PSM(), samples=5, seed=0)
    assert _failed(rows) == {"generated code: rnea = Newton-Euler"}


# ---- not our URDF -------------------------------------------------------------------------------
def _ur5_urdf() -> str:
    erd = pytest.importorskip("example_robot_data")
    from example_robot_data.robots_loader import UR5Loader

    rel = os.path.join(UR5Loader.path, UR5Loader.urdf_subpath, UR5Loader.urdf_filename)
    return Path(erd.getModelPath(rel), rel).read_text(encoding="utf-8")


TINY = """<robot name="pendulum"><link name="base"/><link name="bob"/>
<joint name="hinge" type="revolute"><parent link="base"/><child link="bob"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


@pytest.mark.parametrize("text, message", [
    ("<robot name='x'><link name='a'/><joint", "malformed URDF (XML error"),
    ("<sdf version='1.6'/>", "the root element is <sdf>"),
    (TINY, "not a dvrk_model PSM URDF (robot 'pendulum'): no joint 'yaw' or no joint 'outer_yaw' (joints found: hinge)"),
])
def test_inspect_rejects_other_files(text, message):
    with pytest.raises(C.UrdfError) as info:
        C.inspect_urdf(text)
    assert message in str(info.value)


def test_inspect_rejects_another_robot():
    with pytest.raises(C.UrdfError, match="robot 'ur5'.*no joint 'yaw'.*shoulder_pan_joint"):
        C.inspect_urdf(_ur5_urdf())


def test_inspect_rejects_the_other_body_set():
    with pytest.raises(C.UrdfError, match="no joint 'pitch_top_joint'"):
        C.inspect_urdf(urdf_string(_ne(bodies="notes")), _ne())
    with pytest.raises(C.UrdfError, match="joint 'insertion_stage_joint' is none of the arm's 5 bodies"):
        C.inspect_urdf(_u(), _ne(bodies="notes"))


@pytest.mark.parametrize("old, new, joint, message", [
    ('<mimic joint="pitch" multiplier="1.0" offset="0.0" />', "", "pitch_bottom_joint",
     "'pitch_bottom_joint' must <mimic> 'pitch'"),
    ('type="revolute"', 'type="continuous"', "pitch_end_joint",
     "'pitch_end_joint' must be revolute (Pinocchio reads mimic joints only if revolute or prismatic)"),
    ('type="prismatic"', 'type="revolute"', "insertion", "must be prismatic"),
    ('<child link="tool_tip" />', '<child link="tip" />', "tool_tip_joint", "no fixed frame 'tool_tip'"),
    ('<parent link="base_link" />', '<parent link="yaw_link" />', "dh_frame_0_joint", "no fixed frame 'dh_frame_0'"),
])
def test_inspect_rejects_broken_psm_structure(old, new, joint, message):
    with pytest.raises(C.UrdfError) as info:
        C.inspect_urdf(_edit(_u(), old, new, joint=joint))
    assert message in str(info.value)


def test_inspect_detects_the_names():
    assert C.inspect_urdf(_u()) == "dvrk"
    assert C.inspect_urdf(urdf_string(_ne(), names="outer")) == "outer"


# ---- yourdfpy with mimic joints ----------------------------------------------------------------
def test_yourdfpy_bug_center_cfg_with_mimic_joints():
    """yourdfpy 0.0.60 ``URDF.center_cfg`` indexes its per-actuated-joint list with the index of the
    mimic joint among *all* joints: IndexError here (on other URDFs, a wrong entry is overwritten).
    The check uses ``update_cfg`` with the actuated values only, which drives the mimic joints right."""
    import io

    import yourdfpy

    robot = yourdfpy.URDF.load(io.BytesIO(_u().encode()), load_meshes=False)
    assert robot.actuated_joint_names == ["yaw", "pitch", "insertion"]
    try:
        center = robot.center_cfg
    except IndexError:
        return   # the bug, as in yourdfpy 0.0.60
    lo, hi = np.array([-1.588, -0.925025, 0.0]), np.array([1.588, 0.925025, 0.24])
    assert not np.allclose(center, (lo + hi) / 2, rtol=0, atol=1e-15), (
        f"yourdfpy {yourdfpy.__version__}: center_cfg is now right with mimic joints; update this test")


def test_yourdfpy_drives_mimic_joints_from_a_partial_dict():
    """Updating only pitch by name moves every mimic joint of pitch too (same pose as the model)."""
    import io

    import yourdfpy

    arm = _ne()
    robot = yourdfpy.URDF.load(io.BytesIO(_u().encode()), load_meshes=False)
    robot.update_cfg({"yaw": 0.2, "pitch": -0.3, "insertion": 0.1})
    robot.update_cfg({"pitch": 0.4})
    X = np.eye(4)
    X[:3, :3] = [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
    qbar = [-0.2, -0.4, 0.1 - (0.4318 - 0.4162)]         # the dVRK's values mapped to q̄ (signs −, −, +)
    err = np.abs(robot.get_transform("tool_tip", "base_link") - X @ arm.fk(qbar)).max()
    assert err <= C.TOL_KINEMATICS
    k = [b.name for b in arm.bodies].index("pitch_front")          # a mimic off the notes' chain
    link = X @ arm.body_frames(qbar)[k + 1] @ np.linalg.inv(link_offsets(arm)[k])
    assert np.abs(robot.get_transform("pitch_front", "base_link") - link).max() <= C.TOL_KINEMATICS


# ---- command line -------------------------------------------------------------------------------
@pytest.mark.parametrize("bodies", ["dvrk", "notes"])
def test_cli_default_passes(capsys, bodies):
    assert C.main(["--samples", "10", "--quiet", "--bodies", bodies]) == 0
    out = capsys.readouterr().out
    n = len(_expected())
    assert f"checks: {n} of {n} pass" in out and "FAIL" not in out
    assert f"{bodies} bodies, n = {len(psm_bodies(Geometry(), bodies))}" in out


def test_cli_json(capsys):
    assert C.main(["--samples", "3", "--seed", "5", "--json", "--bodies", "notes"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["passed"] is True and data["samples"] == 3 and data["seed"] == 5 and data["bodies"] == "notes"
    assert {r["name"] for r in data["rows"]} == _expected()
    assert set(data["skipped"]) == (set() if GENERATED else {"generated code"})


def test_cli_params_gives_its_own_urdf(tmp_path, capsys):
    arm = _random_arm(11)
    params = tmp_path / "arm.toml"
    params.write_text(dumps(arm), encoding="utf-8")
    from dvrk_model.params import load_params

    try:
        load_params(params)
    except ValueError as exc:
        pytest.skip(f"dvrk_model.params cannot yet round-trip a {arm.body_set} arm: {exc}")
    assert C.main(["--samples", "5", "--params", str(params)]) == 0
    # the committed (default) URDF is stale for that model: exit 1, failing rows named
    assert C.main(["--samples", "5", "--params", str(params), "--urdf", str(ROOT / "urdf" / "psm.urdf")]) == 1
    assert "FAIL" in capsys.readouterr().out


def test_cli_wrong_urdf_exits_1(tmp_path, capsys):
    path = tmp_path / "bad.urdf"
    path.write_text(_edit(_u(), 'multiplier="-1.0"', 'multiplier="1.0"', joint="pitch_end_joint"), encoding="utf-8")
    assert C.main(["--samples", "5", "--urdf", str(path)]) == 1
    out = capsys.readouterr().out
    assert any(line.startswith("pin mimic: tool_tip pose = PSM.fk") and line.rstrip().endswith("FAIL")
               for line in out.splitlines())


def _bad_files(tmp: Path) -> None:
    files = {"malformed.urdf": "<robot name='x'><link", "pendulum.urdf": TINY,
             "wrongkey.toml": "[geometry]\nlenght = 0.1\n", "negative.toml": "[[links]]\n"}
    for name, text in files.items():
        (tmp / name).write_text(text, encoding="utf-8")
    (tmp / "latin1.urdf").write_bytes(b"<robot name='\xe9'/>")
    (tmp / "notes.urdf").write_text(urdf_string(_ne(bodies="notes")), encoding="utf-8")


@pytest.mark.parametrize("args, message", [
    (["--samples", "-3"], "--samples: must be an integer >= 0"),
    (["--samples", "many"], "--samples: must be an integer >= 0"),
    (["--colour"], "unrecognized arguments: --colour"),
    (["--bodies", "wpi"], "argument --bodies: invalid choice: 'wpi'"),
    (["--names", "ros"], "argument --names: invalid choice: 'ros'"),
    (["--urdf", "{tmp}/missing.urdf"], "missing.urdf: no such file"),
    (["--urdf", "{tmp}"], "cannot read"),
    (["--urdf", "{tmp}/malformed.urdf"], "malformed URDF (XML error"),
    (["--urdf", "{tmp}/latin1.urdf"], "cannot read"),
    (["--urdf", "{tmp}/pendulum.urdf"], "not a dvrk_model PSM URDF (robot 'pendulum')"),
    (["--urdf", "{tmp}/notes.urdf"], "no joint 'pitch_top_joint'"),
    (["--params", "{tmp}/wrongkey.toml"], "geometry.lenght: unknown key"),
    (["--params", "{tmp}/negative.toml"], "links"),
    (["--params", "{tmp}/missing.toml"], "cannot read parameter file"),
    (["--robot", "ur5", "--urdf", "x.urdf"], "--robot cannot be combined with --urdf, --params, --bodies or --mjcf"),
    (["--robot", "ur5", "--bodies", "notes"], "--robot cannot be combined with --urdf, --params, --bodies or --mjcf"),
])
def test_cli_bad_input_exits_2_with_one_line(tmp_path, capsys, args, message):
    _bad_files(tmp_path)
    assert C.main([a.replace("{tmp}", str(tmp_path)) for a in args]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert message in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err and captured.out == ""


def test_cli_other_robot_urdf_exits_2(tmp_path, capsys):
    path = tmp_path / "ur5.urdf"
    path.write_text(_ur5_urdf(), encoding="utf-8")
    assert C.main(["--urdf", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a dvrk_model PSM URDF (robot 'ur5')" in err and len(err.splitlines()) == 1


def test_cli_help_exits_0(capsys):
    assert C.main(["--help"]) == 0
    assert "--samples" in capsys.readouterr().out


# ---- --robot wiring (dvrk_model.robots is another module) --------------------------------------
@pytest.fixture
def fake_robots(monkeypatch):
    calls = []

    def robot_report(name: str, samples: int, seed: int) -> list[CheckRow]:
        calls.append((name, samples, seed))
        if name != "pendulum":
            raise ValueError(f"unknown robot {name!r}; known: pendulum")
        return [CheckRow("pendulum: rnea", 1e-15, 1e-12), CheckRow("pendulum: crba", 2e-3 if seed == 99 else 0.0, 1e-12)]

    module = types.ModuleType("dvrk_model.robots")
    module.robot_report = robot_report
    monkeypatch.setitem(sys.modules, "dvrk_model.robots", module)
    return calls


def test_cli_robot_is_delegated(fake_robots, capsys):
    assert C.main(["--robot", "pendulum", "--samples", "7", "--seed", "3"]) == 0
    assert fake_robots == [("pendulum", 7, 3)]
    out = capsys.readouterr().out
    assert "pendulum: rnea" in out and "checks: 2 of 2 pass" in out
    assert C.main(["--robot", "pendulum", "--seed", "99"]) == 1
    assert "FAIL" in capsys.readouterr().out
    assert C.main(["--robot", "pendulum", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robot"] == "pendulum"


def test_cli_unknown_robot_exits_2(fake_robots, capsys):
    assert C.main(["--robot", "r2d2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown robot 'r2d2'" in err and len(err.splitlines()) == 1


def test_cli_robot_with_the_real_module(capsys):
    robots = pytest.importorskip("dvrk_model.robots")
    assert callable(robots.robot_report)
    assert C.main(["--robot", "no-such-robot-xyz"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# ---- a real process ----------------------------------------------------------------------------
def test_subprocess_run():
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    for bodies in ("dvrk", "notes"):
        proc = subprocess.run([sys.executable, "-m", "dvrk_model.check", "--samples", "10", "--bodies", bodies],
                              check=False, capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        first = re.search(r"^checks: (\d+) of (\d+) pass$", proc.stdout, re.M)      # the counted table
        assert first and first.group(1) == first.group(2), proc.stdout
        assert int(first.group(1)) >= len(_expected()) + (len(MUJOCO_ROWS) if C.mujoco_available() else 0)
    bad = subprocess.run([sys.executable, "-m", "dvrk_model.check", "--urdf", "/no/such.urdf"],
                         check=False, capture_output=True, text=True, timeout=120, env=env)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "Traceback" not in bad.stderr


def test_subprocess_urdf_pinocchio_rejects_gives_one_line(tmp_path):
    """urdfdom prints its complaints on the C-level stderr; they are captured into the one-line reason."""
    text = _u()
    start, _ = _joint_block(text, "yaw")
    limit = text.index("<limit", start)
    path = tmp_path / "nolimit.urdf"
    path.write_text(text[:limit] + text[text.index("/>", limit) + 2:], encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "dvrk_model.check", "--urdf", str(path)],
                          check=False, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        ("python -m dvrk_model.check: error: Pinocchio cannot read the URDF: "
         "Joint [yaw] is of type REVOLUTE but it does not specify limits")]


def test_cli_home_only(capsys):
    assert C.main(["--samples", "0"]) == 0
    assert "home + 0 random states" in capsys.readouterr().out


@pytest.mark.with_mujoco
@pytest.mark.parametrize("pattern, replacement", [
    (r'<mass value="[^"]*"', '<mass value="0.0"'),                          # a massless link
    (r'<axis xyz="0.0 0.0 -1.0" />', '<axis xyz="0.0 0.0 0.0" />'),        # a zero joint axis
    (r'ixx="[^"]*"', 'ixx="0.0"'),                                          # a singular inertia
], ids=["zero mass", "zero axis", "zero inertia"])
def test_degenerate_urdf_fails_rows_not_the_program(tmp_path, capsys, pattern, replacement):
    """Issue 13 class 9: a zero mass, inertia or axis in a URDF fails the rows it breaks (exit 1) —
    never a 'Singular matrix' exit 2 or a traceback (MuJoCo refusing such a URDF only skips its
    reading, reported apart)."""
    bad = tmp_path / "bad.urdf"
    bad.write_text(re.sub(pattern, replacement, (ROOT / "urdf" / "psm.urdf").read_text(), count=1))
    assert C.main(["--urdf", str(bad), "--samples", "3", "--quiet"]) == 1
    out, err = capsys.readouterr()
    assert "FAIL" in out and err == ""


# ---- issue 23: the header names the backend that ran, and a source tree that shadows an installed build ----
def test_header_names_the_backend_that_ran(capsys):
    from dvrk_model import PSM

    assert C.main(["--samples", "1", "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith(f"backend: {PSM().backend} (")
    assert C.main(["--samples", "1", "--quiet", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["backend"].startswith(PSM().backend)


def _fake_distribution(monkeypatch, site: Path, files: list[str]):
    from importlib import metadata

    class Dist:
        def __init__(self, name, files):
            self.metadata = {"Name": name}
            self.files = [Path(f) for f in files]

        def locate_file(self, f):
            return site / f

    # the source tree's own egg-info (no extension listed) comes first, as on sys.path after `pip install .`
    dists = [Dist("dvrk_model", ["dvrk_model/__init__.py"]), Dist("numpy", [files[-1]]), Dist("dvrk-model", files)]
    monkeypatch.setattr(metadata, "distributions", lambda: iter(dists))


def test_a_source_tree_shadowing_an_installed_build_is_named(tmp_path, monkeypatch):
    """Issue 23: ``pip install . && python -m dvrk_model.check`` from the repository root imported
    ./dvrk_model (no extension) instead of the installed, compiled copy, and only said "not built"."""
    from dvrk_model import _build as _report

    source, site = tmp_path / "src" / "dvrk_model", tmp_path / "site"
    (source / "generated").mkdir(parents=True)
    so = "dvrk_model/generated/_psm_dynamics.cpython-311-x86_64-linux-gnu.so"
    (site / so).parent.mkdir(parents=True)
    (site / so).write_bytes(b"")
    _fake_distribution(monkeypatch, site, ["dvrk_model/__init__.py", so])
    assert _report.shadowed_build(str(source)) == str(site / "dvrk_model")
    # no shadowing: the imported tree has its own extension, or the installed one has none, or it is the same tree
    (source / "generated" / "_psm_dynamics.so").write_bytes(b"")
    assert _report.shadowed_build(str(source)) == ""
    (source / "generated" / "_psm_dynamics.so").unlink()
    _fake_distribution(monkeypatch, site, ["dvrk_model/__init__.py"])
    assert _report.shadowed_build(str(source)) == ""
    _fake_distribution(monkeypatch, source.parent, [so])
    assert _report.shadowed_build(str(source)) == ""


def test_backend_line_says_exactly_that_the_source_tree_shadows_the_build(tmp_path, monkeypatch):
    from dvrk_model import _build as _report

    monkeypatch.setenv("DVRK_MODEL_NO_EXTENSION", "1")          # the dynamics run on the numpy path here
    monkeypatch.setattr(_report, "shadowed_build", lambda package_dir=None: "/site/dvrk_model")
    line = _report.backend_line()
    assert line.startswith("backend: generated (numpy path of the generated code; the source tree ")
    assert "shadows the installed build at /site/dvrk_model, which has the compiled extension" in line
    monkeypatch.setattr(_report, "shadowed_build", lambda package_dir=None: "")
    assert _report.backend_line().endswith("(DVRK_MODEL_NO_EXTENSION is set))")
