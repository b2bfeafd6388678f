"""Pinocchio facts and bugs with mimic joints (docs/model.md §14), each stated by a test.

A test here asserts that a bug is still *present*. When a new Pinocchio fixes
it, the test fails with a message saying so: then drop the workaround in
dvrk_model/_pin.py / dvrk_model/check.py / dvrk_model/urdf.py, update docs/model.md §14 and this file.

References are independent of the buggy call: the tree reading of the same URDF
(mimic ignored) projected with A (docs/model.md §8; :class:`dvrk_model._pin.Readings` only
permutes, flips signs and rotates by the constant X), and the hand-written model.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _helpers import EXACT, assert_close, vendored

from dvrk_model import PSM
from dvrk_model._pin import Readings
from dvrk_model.urdf import urdf_string

pin = pytest.importorskip("pinocchio")

ROOT = Path(__file__).resolve().parents[1]
CLASSIC = vendored("dvrk-classic-psm1.urdf")
BUG_PRESENT = 1e-3   # an error this large is a wrong answer, not rounding (entries are of order 0.01–1)
FIXED = ("pin {v}: {what} is now correct with mimic joints (largest error {err:.2e}); the pin 4.1.0 bug "
         "is fixed — remove the workaround ({where}), update docs/model.md §14 and this test")

_INERTIAL = ('<inertial><origin xyz="{x} 0 0"/><mass value="{m}"/>'
             '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/></inertial>')
_LIMIT = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'

# Smallest reproduction found: j1, j2 mimicking j1 (multiplier -1), then an actuated j3 (nv = 2).
# Without the joint after the mimic joint (j1, j2 only, nv = 1) crba LOCAL stays right.
SMALL = f"""<robot name="small">
  <link name="base"/>
  <link name="a">{_INERTIAL.format(x=0.3, m=1.0)}</link>
  <link name="b">{_INERTIAL.format(x=0.2, m=0.5)}</link>
  <link name="c">{_INERTIAL.format(x=0.1, m=0.3)}</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>{_LIMIT}</joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.5 0 0"/><axis xyz="0 0 1"/>
    {_LIMIT}<mimic joint="j1" multiplier="-1" offset="0"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0.4 0 0" rpy="1.0 0 0"/>
    <axis xyz="0 0 1"/>{_LIMIT}</joint>
</robot>"""
A_SMALL = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])   # (j1, j2, j3) = A_SMALL (j1, j3)

# Two siblings on the base: "drive" and "aa_follow" mimicking it. A valid URDF; only the names differ
# from SIBLINGS_OK ("zz_follow").
SIBLINGS = f"""<robot name="siblings">
  <link name="base"/><link name="a">{_INERTIAL.format(x=0.3, m=1.0)}</link>
  <link name="b">{_INERTIAL.format(x=0.2, m=0.5)}</link>
  <joint name="drive" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>{_LIMIT}</joint>
  <joint name="{{follower}}" type="revolute"><parent link="base"/><child link="b"/><origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/>{_LIMIT}<mimic joint="drive" multiplier="2" offset="0"/></joint>
</robot>"""


@pytest.fixture(scope="module", params=["dvrk", "notes"])
def readings(request):
    arm = PSM(bodies=request.param, backend="newton-euler")
    return arm, Readings(arm)


def _sym(M):
    M = np.array(M)
    return np.triu(M) + np.triu(M, 1).T


def _states(arm, n, seed):
    rng = np.random.default_rng(seed)
    return (rng.uniform(arm.limits.lower, arm.limits.upper, (n, 3)), rng.uniform(-1, 1, (n, 3)))


def test_fact_mimic_tag_is_silently_ignored_without_mimic_true(readings):
    arm, r = readings
    assert (r.mimic.nq, r.mimic.nv) == (3, 3)
    m = pin.buildModelFromXML(urdf_string(arm))   # same file, no error, no warning: one joint per body
    assert (m.nq, m.nv) == (arm.n, arm.n)


def test_fact_urdf_damping_and_friction_are_read_armature_never(readings):
    """Pinocchio reads <dynamics damping friction> into model.damping / model.friction (the URDF carries
    viscous and Coulomb friction); there is no URDF armature, and model.armature stays zero until set."""
    from dvrk_model.psm import Actuation

    arm = PSM(bodies=readings[0].body_set, backend="newton-euler",
              actuation=Actuation((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), (0.7, 0.8, 0.9), (0.01, 0.02, 0.03)))
    r = Readings(arm)
    assert_close(r.mimic.damping[r.idx_mimic], arm.actuation.viscous, atol=0.0, what="damping")
    assert_close(r.mimic.friction[r.idx_mimic], arm.actuation.coulomb, atol=0.0, what="friction")
    assert not np.any(r.mimic.armature) and not np.any(r.tree.armature)
    # set by hand, Pinocchio's crba and rnea add it (what the check's actuator-forces row relies on)
    m = pin.Model(r.mimic)
    m.armature[r.idx_mimic] = arm.actuation.armature
    u = r.mimic_q([0.2, -0.3, 0.1])
    added = r.qbar_matrix(_sym(pin.crba(m, m.createData(), u)) - _sym(pin.crba(r.mimic, r.mimic.createData(), u)))
    assert_close(added, np.diag(arm.actuation.armature), atol=EXACT, what="crba with model.armature")


def test_bug_crba_local_convention_accumulates_error_on_reused_data(readings):
    arm, r = readings
    m3, d3, mt, dt = r.mimic, r.mimic.createData(), r.tree, r.tree.createData()
    errors = []
    for q in _states(arm, 6, seed=11)[0]:
        u = r.mimic_q(q)
        ref = r.project_matrix(r.body_matrix(pin.crba(mt, dt, r.tree_q(q))))       # tree reading, no mimic
        assert_close(r.qbar_matrix(_sym(pin.crba(m3, m3.createData(), u))), ref, atol=EXACT, what="LOCAL, fresh Data")
        assert_close(r.qbar_matrix(_sym(pin.crba(m3, d3, u, pin.Convention.WORLD))), ref, atol=EXACT, what="WORLD")
        errors.append(np.abs(r.qbar_matrix(_sym(pin.crba(m3, d3, u))) - ref).max())     # LOCAL, reused Data
    later = max(errors[1:])
    assert later > BUG_PRESENT, FIXED.format(v=pin.__version__, what="crba (LOCAL, reused Data)", err=later,
                                             where="Convention.WORLD in dvrk_model/_pin.py crba")


def test_bug_crba_local_on_small_model_with_one_mimic():
    m, m_serial = pin.buildModelFromXML(SMALL, mimic=True), pin.buildModelFromXML(SMALL)
    assert (m.nv, m_serial.nv) == (2, 3)
    d = m.createData()
    errors = []
    for q in np.random.default_rng(14).uniform(-1, 1, (5, 2)):
        ref = A_SMALL.T @ _sym(pin.crba(m_serial, m_serial.createData(), A_SMALL @ q)) @ A_SMALL
        errors.append(np.abs(_sym(pin.crba(m, d, q)) - ref).max())
        assert_close(_sym(pin.crba(m, d, q, pin.Convention.WORLD)), ref, atol=EXACT, what="crba WORLD")
    assert errors[0] < EXACT                        # the first call on a fresh Data is right
    worst = max(errors[1:])
    assert worst > BUG_PRESENT, FIXED.format(       # entries ~0.1 here; errors 0.015-0.07 measured
        v=pin.__version__, what="crba (LOCAL) on a small model", err=worst, where="dvrk_model/_pin.py crba")


def test_bug_compute_coriolis_matrix_wrong_with_mimic(readings):
    arm, r = readings
    errors = []
    for q, v in zip(*_states(arm, 5, seed=12)):
        C3 = r.qbar_matrix(pin.computeCoriolisMatrix(r.mimic, r.mimic.createData(), r.mimic_q(q), r.mimic_v(v)))
        Ct = pin.computeCoriolisMatrix(r.tree, r.tree.createData(), r.tree_q(q), r.tree_v(v))
        ref = r.project_matrix(r.body_matrix(Ct))
        assert_close(ref, arm.coriolis(q, v), atol=EXACT, what="tree computeCoriolisMatrix projected with A")
        errors.append(np.abs(C3 - ref).max())
    assert min(errors) > BUG_PRESENT, FIXED.format(
        v=pin.__version__, what="computeCoriolisMatrix", err=min(errors),
        where="tree reading projected with A in dvrk_model/check.py")


@pytest.mark.parametrize("name", ["aba", "computeJointTorqueRegressor", "computeRNEADerivatives"])
def test_bug_algorithms_refuse_mimic(readings, name):
    """``aba``, the joint torque regressor and the RNEA derivatives raise on mimic models (the check takes
    forward dynamics from ``solve(M, τ − nle)`` and the regressor from the tree reading)."""
    _, r = readings
    z = np.zeros(3)
    with pytest.raises(RuntimeError, match="(?i)mimic"):
        getattr(pin, name)(r.mimic, r.mimic.createData(), z, z, z)


def test_workaround_regressor_on_the_tree_reading(readings):
    """On the tree reading the regressor works: times Pinocchio's parameters it is its rnea."""
    arm, r = readings
    for q, v in zip(*_states(arm, 3, seed=15)):
        a = -v
        x, xd, xdd = r.tree_q(q), r.tree_v(v), r.tree_v(a)
        Y = pin.computeJointTorqueRegressor(r.tree, r.tree_data, x, xd, xdd)
        assert_close(Y @ r.pin_parameters(), pin.rnea(r.tree, r.tree_data, x, xd, xdd), atol=EXACT, what="Y π")


_ABA_IN_PARALLEL = """
import numpy as np, pinocchio as pin
model = pin.buildModelFromXML(open({path!r}, encoding="utf-8").read(), mimic=True)
q = np.zeros((model.nq, 2), order="F")
pin.abaInParallel(1, pin.ModelPool(model, 1), q, q, q)
"""


def test_bug_aba_in_parallel_crashes_on_mimic_models():
    """``aba`` raises on mimic joints, but ``abaInParallel`` kills the process (SIGSEGV)."""
    proc = subprocess.run([sys.executable, "-c", _ABA_IN_PARALLEL.format(path=str(ROOT / "urdf" / "psm.urdf"))],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode < 0, (f"pin {pin.__version__}: abaInParallel no longer crashes on mimic models (exit "
                                 f"{proc.returncode}: {proc.stderr[-300:]}); update docs/model.md §14 and this test")


def test_workaround_forward_dynamics_solve_m_tau_minus_nle(readings):
    """``solve(M, τ − nle)`` with the WORLD crba recovers the accelerations that produced τ."""
    arm, r = readings
    rng = np.random.default_rng(13)
    for q, v in zip(*_states(arm, 5, seed=13)):
        a = rng.uniform(-2, 2, 3)
        assert_close(r.forward_dynamics(q, v, arm.rnea(q, v, a)), a, atol=1e-11, what="q̄̈")


def test_bug_mimic_joint_visited_before_its_sibling_driver_is_refused():
    """Pinocchio visits a link's child joints in the order of their names (urdfdom keeps joints in a
    sorted map): a mimic joint on a sibling branch whose name sorts before its driver's is refused —
    "The parent joint of the mimic joint is not in the kinematic tree" — although the URDF is valid.
    dvrk_model.urdf.joint_layout refuses to write such a tree; this test says when that can go."""
    ok = pin.buildModelFromXML(SIBLINGS.format(follower="zz_follow"), mimic=True)
    assert ok.nq == 1
    try:
        pin.buildModelFromXML(SIBLINGS.format(follower="aa_follow"), mimic=True)
    except ValueError as exc:
        assert "mimic joint is not in the kinematic tree" in str(exc)
        return
    pytest.fail(f"pin {pin.__version__} now reads a mimic joint named before its sibling driver: drop "
                "_check_visit_order in dvrk_model/urdf.py, update docs/model.md §14 and this test")


def test_published_classic_urdf_is_refused_with_mimic_because_its_mimic_joints_are_continuous():
    """The dVRK Classic PSM1 URDF (ref §2) has continuous mimic joints (pitch_2 … pitch_6): Pinocchio reads it
    without mimic, refuses it with mimic=True ("Mimicking and mimicked configuration spaces have different
    sizes": a continuous joint has nq = 2), and reads it once they are revolute (with limits). This is why
    the package's URDF writes revolute and prismatic mimic joints only (stack-of-tasks/pinocchio#2753)."""
    text = CLASSIC.read_text(encoding="utf-8")
    continuous_mimic = re.findall(r'<joint name="(\w+)" type="continuous">(?:(?!</joint>).)*<mimic', text, re.S)
    assert continuous_mimic == ["pitch_2", "pitch_3", "pitch_4", "pitch_5", "pitch_6"]
    assert pin.buildModelFromXML(text).nq > 3
    try:
        pin.buildModelFromXML(text, mimic=True)
    except ValueError as exc:
        assert "Mimicking and mimicked configuration spaces have different sizes" in str(exc)
    else:
        pytest.fail(f"pin {pin.__version__} now reads continuous mimic joints: update docs/model.md §14 and this test")
    patched = text.replace('type="continuous">', f'type="revolute">{_LIMIT}')
    model = pin.buildModelFromXML(patched, mimic=True)
    names = [model.names[i] for i in range(1, model.njoints)]
    assert {"yaw", "pitch", "insertion", "pitch_2", "pitch_6"} <= set(names)
