"""The MJCF in MuJoCo against the package's model: accelerations, mass matrix, bias forces, tool pose,
friction and rotor inertia, motors, a 2 s simulation, the URDF route's known limitation, tampered
files, the committed artefact, the command line and the picture.

Independent references: MuJoCo 4 itself (its own composite-rigid-body and recursive Newton–Euler
on the bodies of the MJCF, its constraint solver, its integrator) against the package's
hand-written Newton–Euler (``reference_psm``) and its SciPy integration; the dVRK's joint map
written out here from the controller's PSM.json (signs (−1, −1, +1), insertion offset 0.4318 − 0.4162 m,
base rotation X), not taken from dvrk_model.dvrk.
"""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _helpers import EXACT, assert_close, random_links, reference_psm

from dvrk_model import Geometry, LinkInertial
from dvrk_model import mjcf as M
from dvrk_model.psm import Actuation
from dvrk_model.simulate import ComputedTorque, GravityCompensation, Sinusoid, ZeroTorque, simulate

mujoco = pytest.importorskip("mujoco", reason="MuJoCo is not installed (pip install mujoco, or dvrk-model[sim]); "
                                              "the MJCF's dynamics cannot be checked without it")

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "mjcf" / "psm.xml"
SEED = 20261214

# The dVRK's joint map and base frame (the controller's PSM.json and dvrk.py's docstring), written out here
SIGNS = np.array([-1.0, -1.0, 1.0])
INSERTION_SHIFT = 0.4318 - 0.4162                   # m: q̄3 = insertion − 0.0156
X_BASE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])

QACC_RTOL = 1e-9        # relative: two exact float64 computations (measured 3e-14; the issue asks ≤ 1e-6)
ACC_FLOOR = 1.0         # rad/s², m/s²: below it the accelerations are compared absolutely
COUPLED_QACC = 1e-3     # relative: what MuJoCo's stiffest soft equalities reach (measured 1e-4 … 1e-3)
TRAJ_TOL = 1e-3         # rad, m: the bound for the 2 s zero-torque run at MuJoCo's defaults
RK4_TRAJ_TOL = 1e-5     # rad, m: MuJoCo's RK4 at its default 2 ms step (measured 4e-11, 1.7e-7 over 0.4 s)
DRIFT_TOL = 1e-8        # rad, m: equality drift of the coupled formulation over 2 s (measured 3.1e-10)
CREEP = 1e-3            # MuJoCo's dry friction at rest leaves (1 − d) = 1e-4 of the free acceleration
HELD = 1e-6             # rad, m: how far MuJoCo's dry friction lets a held joint creep in 2 s (measured 9e-8)


def _u(qbar):
    """dVRK joint values of q̄ (independent of dvrk.py)."""
    return SIGNS * (np.asarray(qbar) - np.array([0.0, 0.0, -INSERTION_SHIFT]))


def _states(arm, n, rng, vscale=(1.0, 1.0, 0.2)):
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (n, 3))
    qd = rng.uniform(-1, 1, (n, 3)) * vscale
    qdd = rng.uniform(-2, 2, (n, 3)) * vscale
    return q, qd, qdd


class _States:
    def __init__(self, q, qd, qdd):
        self.qbar, self.qbar_d, self.qbar_dd = q, qd, qdd


def _model(arm, **kw):
    m = mujoco.MjModel.from_xml_string(M.mjcf_string(arm, **kw))
    return m, mujoco.MjData(m)


def _set(m, d, qbar, qbar_d, tau=None):
    """qpos/qvel of the folded 3-joint MJCF set by hand from the dVRK map; forces through qfrc_applied."""
    assert m.nq == m.nv == 3
    jq = [m.joint(n).qposadr[0] for n in ("yaw", "pitch", "insertion")]
    jv = [m.joint(n).dofadr[0] for n in ("yaw", "pitch", "insertion")]
    d.qpos[jq], d.qvel[jv] = _u(qbar), SIGNS * np.asarray(qbar_d)
    d.ctrl[:] = 0.0
    d.qfrc_applied[:] = 0.0
    if tau is not None:
        d.qfrc_applied[jv] = SIGNS * np.asarray(tau)
    mujoco.mj_forward(m, d)
    return jv


def _rel(a, ref):
    return np.abs(a - ref).max() / max(np.abs(ref).max(), ACC_FLOOR)


# ---- the committed artefact and the writer ---------------------------------------------------------
def test_committed_mjcf_is_regenerated_byte_for_byte(tmp_path):
    assert COMMITTED.read_text(encoding="utf-8") == M.mjcf_string(reference_psm()), \
        "mjcf/psm.xml is stale: run `python -m dvrk_model.mjcf -o mjcf/psm.xml`"
    out = tmp_path / "psm.xml"
    assert M.main(["-o", str(out)]) == 0
    assert out.read_bytes() == COMMITTED.read_bytes()
    assert not [p for p in tmp_path.iterdir() if p.name != "psm.xml"], "the atomic write left a temporary file"


def test_writer_is_deterministic_and_inertials_are_full_precision():
    arm = reference_psm(links=random_links(np.random.default_rng(SEED), 8))
    text = M.mjcf_string(arm)
    assert text == M.mjcf_string(arm)
    for formulation in M.FORMULATIONS:                                   # well-formed XML (no "--" in comments)
        for rigid in (False, True):
            ET.fromstring(M.mjcf_string(arm, formulation=formulation, rigid=rigid))
    bodies = {b.get("name"): b for b in ET.fromstring(text).iter("body")}
    links = {b.name: link for b, link in zip(arm.bodies, arm.links)}
    checked = 0
    for part in M.fold(arm).parts:
        if part.kind == "translation":
            continue
        inertial = bodies[part.name].find("inertial")
        link = links[part.source]
        I = link.inertia
        sign = -1.0 if part.kind == "reflected" else 1.0                 # the mirrored distribution
        assert float(inertial.get("mass")) == link.mass                  # repr: round-trip exact
        assert [float(x) for x in inertial.get("pos").split()] == list(sign * link.com + 0.0)
        assert [float(x) for x in inertial.get("fullinertia").split()] == [I[0, 0], I[1, 1], I[2, 2], I[0, 1],
                                                                            I[0, 2], I[1, 2]]
        checked += 1
    assert checked == arm.n


@pytest.mark.parametrize("links", ["identified", "representative"])
def test_default_arm_folds_without_constraints(links):
    """Both parameter sets fold exactly: the identified one (the default) has its translating links'
    in-plane first moment constrained to zero (my = 0), the condition of the translating split.
    Three actuators, the motors, in every export: a non-zero friction offset (the identified arm has
    three) is its motor's constant bias, so ``d.ctrl[:] = efforts`` works."""
    arm = reference_psm(links=links)
    fd = M.fold(arm)
    kinds = {p.name: p.kind for p in fd.parts}
    assert kinds == {"yaw_link": "rigid", "pitch_back": "moved", "pitch_bottom_rotation": "rotation",
                     "pitch_bottom_translation": "translation", "pitch_end": "rigid", "insertion": "rigid",
                     "pitch_top_rotation": "rotation", "pitch_top_translation": "translation",
                     "pitch_front": "rigid", "insertion_stage": "reflected"}
    offsets = [j for j, f in zip(("yaw", "pitch", "insertion"), arm.actuation.offset) if f != 0]
    assert len(offsets) == (3 if links == "identified" else 0)
    m, _ = _model(arm)
    assert (m.nq, m.nv, m.nu, m.neq) == (3, 3, 3, 0)     # no equality: nothing to drift
    assert [m.actuator(i).name for i in range(m.nu)] == ["yaw", "pitch", "insertion"]
    assert [m.actuator(j).biasprm[0] != 0 for j in ("yaw", "pitch", "insertion")] == [
        f != 0 for f in arm.actuation.offset]
    assert [m.joint(i).name for i in range(m.njnt)] == ["yaw", "pitch", "insertion"]
    assert m.body_gravcomp[m.body("insertion_stage").id] == M.REFLECTED_GRAVCOMP
    m_rigid, _ = _model(arm, rigid=True)
    assert (m_rigid.nq, m_rigid.nv, m_rigid.nu, m_rigid.neq) == (3, 3, 3, 0)


def test_every_mujoco_body_is_physical():
    """Moved and mirrored bodies and point masses: each a real mass distribution, as MuJoCo stores it."""
    for arm in (reference_psm(), reference_psm(links="representative"),
                reference_psm(links=random_links(np.random.default_rng(SEED), 8))):
        m, _ = _model(arm)
        for b in range(1, m.nbody):
            mass, I = m.body_mass[b], np.sort(m.body_inertia[b])
            if mass == 0:
                assert not I.any(), m.body(b).name              # a frame only (no carrier here has none)
                continue
            assert mass > 0 and I[0] >= 0 and I[2] <= (I[0] + I[1]) * (1 + 1e-12), (m.body(b).name, mass, I)


# ---- dynamics against the model ----------------------------------------------------------------------
@pytest.mark.parametrize("bodies, links", [("dvrk", "identified"), ("dvrk", "representative"),
                                           ("notes", "representative")])
def test_qacc_mass_matrix_bias_and_tool_pose_equal_the_model(bodies, links):
    """The issue's rows on 30 random states within the limits, with qpos set by hand: the rigid export
    (--rigid) of the arm against the same arm without friction and rotor inertia (the default arm
    is the identified one; its export with friction is compared in the tests below)."""
    arm = reference_psm(bodies=bodies, links=links, actuation=Actuation())      # the rigid body only
    m, d = _model(reference_psm(bodies=bodies, links=links), rigid=True)      # --rigid of the arm as given
    assert not (m.dof_armature.any() or m.dof_damping.any() or m.dof_frictionloss.any()) and m.nu == 3
    rng = np.random.default_rng(SEED)
    q, qd, qdd = _states(arm, 30, rng)
    tau = arm.rnea(q, qd, qdd) + rng.uniform(-1, 1, (30, 3))      # forces the model did not produce
    fd = arm.forward_dynamics(q, qd, tau)
    B, h, T = arm.mass_matrix(q), arm.rnea(q, qd, 0 * q), arm.fk(q)
    Mfull = np.zeros((3, 3))
    worst = 0.0
    for i in range(len(q)):
        jv = _set(m, d, q[i], qd[i], tau[i])
        worst = max(worst, _rel(SIGNS * d.qacc[jv], fd[i]))
        try:
            mujoco.mj_fullM(m, d, Mfull)                            # MuJoCo 4
        except TypeError:
            mujoco.mj_fullM(m, Mfull, d.qM)                         # MuJoCo 3
        S = np.diag(SIGNS)
        assert_close(S @ Mfull[np.ix_(jv, jv)] @ S, B[i], atol=EXACT, what="mj_fullM vs PSM.mass_matrix")
        assert_close(SIGNS * (d.qfrc_bias - d.qfrc_gravcomp)[jv], h[i], atol=10 * EXACT,
                     what="qfrc_bias - qfrc_gravcomp vs PSM.rnea(q, qd, 0)")
        site = d.site("tool_tip")
        assert_close(site.xpos, X_BASE @ T[i, :3, 3], atol=EXACT, what="tool_tip position vs X fk")
        assert_close(site.xmat.reshape(3, 3), X_BASE @ T[i, :3, :3], atol=EXACT, what="tool_tip rotation vs X fk")
    assert worst <= QACC_RTOL, f"MuJoCo's qacc differs from PSM.forward_dynamics by {worst:.3e} (relative)"


def test_check_rows_pass_on_the_default_and_a_random_arm():
    rng = np.random.default_rng(SEED + 1)
    for arm in (reference_psm(), reference_psm(links="representative"),
                reference_psm(actuation=Actuation([0.1, 0.15, 0.5], [0.05, 0.04, 1.0], [0.02, -0.03, 0.1],
                                                  [0.01, 0.02, 0.3]))):
        rows = M.mujoco_rows(arm, _States(*_states(arm, 25, rng)))
        assert rows and all(r.passed for r in rows), [(r.name, r.error) for r in rows if not r.passed]
        assert len(rows) == (6 if arm.actuation.is_zero else 12)


def test_armature_viscous_and_offset_are_exact_even_at_rest():
    """damping = viscous, armature = rotor inertia, a bias actuator = the offset: equal at every state."""
    act = Actuation(coulomb=[0, 0, 0], viscous=[0.05, 0.04, 1.0], offset=[0.02, -0.03, 0.1], armature=[0.01, 0.02, 0.3])
    arm = reference_psm(actuation=act)
    m, d = _model(arm)
    rng = np.random.default_rng(SEED + 2)
    q, qd, _ = _states(arm, 20, rng)
    qd[:5] = 0.0
    tau = rng.uniform(-1, 1, (20, 3))
    ref = arm.forward_dynamics(q, qd, tau)
    for i in range(len(q)):
        jv = _set(m, d, q[i], qd[i], tau[i])
        assert _rel(SIGNS * d.qacc[jv], ref[i]) <= QACC_RTOL
    assert m.nu == 3 and m.actuator("yaw").biasprm[0] == -SIGNS[0] * 0.02
    m_rigid, _ = _model(arm, rigid=True)
    assert m_rigid.nu == 3 and not m_rigid.dof_armature.any() and not m_rigid.dof_damping.any()


def test_dry_friction_equals_coulomb_only_away_from_zero_velocity():
    """MuJoCo's frictionloss is a constraint: sliding, it applies −f_c sign(q̇) exactly; at rest it holds
    the joint against net forces below f_c, where the model (sign(0) = 0) has no friction at all."""
    fc = np.array([0.1, 0.15, 0.5])
    arm = reference_psm(actuation=Actuation(coulomb=fc))
    m, d = _model(arm)
    rng = np.random.default_rng(SEED + 3)
    q, qd, _ = _states(arm, 20, rng)
    qd = np.sign(qd) * np.maximum(np.abs(qd), [0.3, 0.3, 0.05])     # sliding, above the measured band
    tau = rng.uniform(-1, 1, (20, 3))
    ref = arm.forward_dynamics(q, qd, tau)
    for i in range(len(q)):
        jv = _set(m, d, q[i], qd[i], tau[i])
        assert _rel(SIGNS * d.qacc[jv], ref[i]) <= QACC_RTOL, i
    # at rest, gravity held by the motors and a net force of half the friction: MuJoCo holds
    for i in range(5):
        push = 0.5 * fc * np.sign(rng.uniform(-1, 1, 3))
        tau_i = arm.gravity(q[i]) + push
        jv = _set(m, d, q[i], np.zeros(3), tau_i)
        free = np.linalg.solve(arm.mass_matrix(q[i]), push)            # the model's acceleration
        assert_close(arm.forward_dynamics(q[i], np.zeros(3), tau_i), free, atol=1e-12, what="model at rest")
        assert np.abs(d.qacc[jv]).max() <= CREEP * np.abs(free).max(), (d.qacc[jv], free)


def test_motors_zero_control_is_zero_force_and_ctrl_is_the_effort():
    """The default arm: three actuators; at zero control each motor's force is its joint's friction
    offset, a constant bias −f_o on q̄ (the model's f(q̄̇) contains +f_o, which the motors must supply);
    ``d.ctrl[:] = efforts`` applies the efforts on top (the README's snippet)."""
    arm = reference_psm()
    m, d = _model(arm)
    motors = [m.actuator(n).id for n in ("yaw", "pitch", "insertion")]
    offset = arm.actuation.offset
    assert np.all(offset != 0)                                          # the identified arm's: all three
    rng = np.random.default_rng(SEED + 4)
    q, qd, _ = _states(arm, 10, rng)
    tau = rng.uniform(-1, 1, (10, 3))                                   # within the effort limits
    for i in range(len(q)):
        jv = _set(m, d, q[i], qd[i])
        assert m.nu == 3 and motors == [0, 1, 2]
        assert_close(SIGNS * d.actuator_force[motors], -offset, atol=1e-15, what="motor force at zero control")
        assert_close(SIGNS * d.qfrc_actuator[jv], -offset, atol=1e-15, what="actuator force at zero control")
        a0 = d.qacc.copy()
        _set(m, d, q[i], qd[i], tau[i])
        a_applied = d.qacc.copy()
        d.qfrc_applied[:] = 0.0
        d.ctrl[:] = SIGNS * tau[i]
        mujoco.mj_forward(m, d)
        assert_close(d.qacc, a_applied, atol=1e-12, what="ctrl vs qfrc_applied")
        assert not np.allclose(a0, a_applied)
    assert_close(m.actuator_ctrlrange[motors, 1], arm.limits.effort, atol=0.0, what="ctrlrange")
    assert not m.actuator_forcelimited[motors].any()          # the bias is a load on the joint, not the motor
    assert_close(m.jnt_range, [[-1.588, 1.588], [-0.925025, 0.925025], [0.0, 0.24]], atol=1e-12, what="ranges")
    assert_close(m.qpos0, [0.0, 0.0, INSERTION_SHIFT], atol=1e-15, what="qpos0 = home")


# ---- simulation ------------------------------------------------------------------------------------------
# The rigid-body runs: the arm's inertials without friction and rotor inertia, from a state where it
# coasts within its limits for 2 s (the package's integrator only reports limit crossings, MuJoCo
# enforces them: a run that reaches a limit is not comparable). The identified inertials without the
# insertion's rotor inertia (0.36 kg) let the light insertion retract under the rotation, so their
# state starts deep and turns slowly.
RIGID_RUNS = {"identified": ((0.3, -0.4, 0.2), (0.5, 0.2, 0.02)),
              "representative": ((0.3, -0.4, 0.05), (0.5, 0.5, 0.0))}


@pytest.mark.parametrize("links", sorted(RIGID_RUNS))
def test_two_seconds_zero_torque_at_mujocos_defaults_match_the_package(links):
    """No gravity: the arm coasts (Coriolis and centrifugal coupling), within its limits, 2 s at 2 ms Euler.

    The rigid export (``rigid=True``) against the arm without friction: this compares the rigid-body
    dynamics through two integrators. With the default arm's friction a zero-torque run is pushed out
    of its range by the 0.95 N·m yaw offset, and MuJoCo's dry friction is a constraint, not
    ``f_c sign(q̇)``; the default arm as it is is compared in the two tests below (measured here
    2.4e-4 m identified, 2.1e-4 rad representative)."""
    arm = reference_psm(links=links, g0=(0.0, 0.0, 0.0), actuation=Actuation())
    q0, qd0 = RIGID_RUNS[links]
    xml = M.mjcf_string(reference_psm(links=links, g0=(0.0, 0.0, 0.0)), rigid=True)
    ref = simulate(arm, ZeroTorque(), q0, qd0, 2.0, progress=False, sample_rate=500)
    run = M.simulate_mujoco(arm, ZeroTorque(), q0, qd0, 2.0, sample_rate=500, mjcf_xml=xml)
    assert not ref.violations and not run.violations and run.success and run.t.shape == ref.t.shape
    assert_close(run.t, ref.t, atol=1e-12, what="sample times")
    err = np.abs(run.qbar - ref.qbar).max(axis=0)
    assert np.all(err <= TRAJ_TOL), f"MuJoCo vs dvrk_model.simulate over 2 s: {err} (rad, rad, m)"
    assert err.max() > 1e-6                 # Euler's first-order error is there: the comparison is real
    assert np.ptp(ref.qbar, axis=0).min() > 0.01                        # every joint moves
    via = simulate(arm, ZeroTorque(), q0, qd0, 2.0, backend="mujoco", sample_rate=500)
    assert via.backend == "mujoco" and np.array_equal(via.qbar, run.qbar)


def test_default_arm_zero_torque_with_gravity_two_seconds_match_the_package():
    """The default arm as it is (identified inertials, friction, offsets, rotor inertia) under gravity,
    zero torque, 2 s at MuJoCo's defaults. It is nearly balanced: its friction holds yaw and insertion
    (the package's Filippov sticking: exactly still; MuJoCo's dry-friction constraint: a creep of
    ~1e-7 in 2 s) while pitch slides 0.4 rad under gravity against Coulomb and viscous friction.
    Measured: 4e-8 rad, 1.8e-4 rad, 9e-8 m."""
    arm = reference_psm()
    q0 = (0.2, 0.3, 0.05)
    ref = simulate(arm, ZeroTorque(), q0, None, 2.0, progress=False, sample_rate=500)
    run = M.simulate_mujoco(arm, ZeroTorque(), q0, None, 2.0, sample_rate=500)
    assert not ref.violations and run.success and run.t.shape == ref.t.shape
    assert np.all(ref.qbar[:, [0, 2]] == np.array(q0)[[0, 2]])                # stuck in the package …
    assert np.abs(run.qbar[:, [0, 2]] - np.array(q0)[[0, 2]]).max() <= HELD    # … and held by MuJoCo
    assert np.ptp(ref.qbar[:, 1]) > 0.1                                         # pitch slides
    err = np.abs(run.qbar - ref.qbar).max(axis=0)
    assert np.all(err <= TRAJ_TOL), f"MuJoCo vs dvrk_model.simulate over 2 s: {err} (rad, rad, m)"


def test_default_arm_coasting_to_rest_under_friction_matches_the_package():
    """The default arm with gravity and friction offsets compensated (GravityCompensation: ḡ + f_o), set
    coasting: Coulomb and viscous friction stop each joint (insertion at 0.05 s, pitch 0.95 s, yaw
    1.35 s), and both simulators hold it there — MuJoCo's dry friction as a constraint, the package's
    by Filippov sticking. 1.5 s at MuJoCo's defaults; measured 4.7e-4 rad, 2.5e-4 rad, 4.9e-5 m, the
    semi-implicit Euler's error (1.2e-4 rad at 0.5 ms, 4.7e-5 at 0.2 ms: first order)."""
    arm = reference_psm()
    q0, qd0 = (0.3, -0.4, 0.05), (0.5, 0.5, 0.05)
    ref = simulate(arm, GravityCompensation(arm), q0, qd0, 1.5, progress=False, sample_rate=500)
    run = M.simulate_mujoco(arm, GravityCompensation(arm), q0, qd0, 1.5, sample_rate=500)
    assert not ref.violations and run.success and run.t.shape == ref.t.shape
    assert np.all(ref.qbar_d[-1] == 0.0) and np.abs(run.qbar_d[-1]).max() <= 1e-6      # both at rest
    err = np.abs(run.qbar - ref.qbar).max(axis=0)
    assert np.all(err <= TRAJ_TOL), f"MuJoCo vs dvrk_model.simulate over 1.5 s: {err} (rad, rad, m)"


@pytest.mark.parametrize("links", ["identified", "representative"])
def test_with_gravity_the_difference_is_the_integrator(links):
    """The rigid zero-torque arm falls; Euler at 2 ms is off by more than the issue's 1e-3 after 0.4 s
    (measured 1.8e-3 identified: nearly balanced, a slow fall; 0.083 rad representative: an inverted
    pendulum with the insertion pulled out), MuJoCo's RK4 at the same step agrees to 1e-5 (measured
    4e-11, 1.7e-7) and Euler's error shrinks with the step (first order: ~10x for a 10x smaller step).
    Rigid (``rigid=True``): the integrators compared on the same smooth equations."""
    arm = reference_psm(links=links, actuation=Actuation())
    q0 = (0.2, 0.3, 0.05)
    ref = simulate(arm, ZeroTorque(), q0, None, 0.4, progress=False, sample_rate=500)
    xml = M.mjcf_string(reference_psm(links=links), rigid=True)
    rk4 = xml.replace("<option ", '<option integrator="RK4" ', 1)
    err_rk4 = np.abs(M.simulate_mujoco(arm, ZeroTorque(), q0, None, 0.4, mjcf_xml=rk4, joint_limits=False,
                                       sample_rate=500).qbar - ref.qbar).max()
    assert err_rk4 <= RK4_TRAJ_TOL
    err = [np.abs(M.simulate_mujoco(arm, ZeroTorque(), q0, None, 0.4, timestep=dt, joint_limits=False,
                                    mjcf_xml=xml, sample_rate=500).qbar - ref.qbar).max()
           for dt in (0.002, 0.0002)]
    assert err[0] > TRAJ_TOL and err[1] < err[0] / 5, err            # first order: ~10x for a 10x smaller step


def test_controllers_drive_the_mjcf_through_the_motors():
    """Computed torque through the motors at 2 ms (zero-order hold). Without Coulomb friction (the default
    arm's viscous friction, offsets and rotor inertia, exact in MuJoCo) it tracks as with a perfect
    model (measured 3.5e-4 rad)."""
    default = reference_psm()
    act = default.actuation
    arm = reference_psm(actuation=Actuation(viscous=act.viscous, offset=act.offset, armature=act.armature))
    traj = Sinusoid([0.1, 0.1, 0.1], [0.2, 0.1, 0.02], frequency=0.5)
    run = M.simulate_mujoco(arm, ComputedTorque(arm, traj, omega=10.0), traj(0.0)[0], traj(0.0)[1], 1.0)
    assert run.success and not [v for v in run.violations if v.bound == "effort"]
    assert np.abs(run.tracking_error).max() < 2e-3                       # a perfect model, ZOH at 2 ms


def test_computed_torque_sticks_at_velocity_reversal_in_mujoco_with_the_default_friction():
    """The default arm as it is: the controller compensates ``f_c sign(q̄̇)`` from the sampled velocity,
    and MuJoCo's dry friction holds a joint at rest against any net force below f_c. Where the
    trajectory reverses (t = 0.5 s) the insertion's inertial force (~0.7 kg · 0.2 m/s²) is below its
    f_c = 0.55 N: MuJoCo holds it (measured: stuck 0.50 … 0.69 s) until the feedback error exceeds
    the dead band, 4.1e-3 m; yaw and pitch, whose inertial forces exceed their f_c, keep tracking
    (3.3e-4, 2.7e-4 rad). The package's own integration (Filippov, friction of the plant and the
    controller set-valued alike at q̄̇ = 0) passes through and tracks to 1e-12: a known difference
    of a sampled Coulomb compensation, not of the model (see dvrk_model.mjcf)."""
    arm = reference_psm()
    traj = Sinusoid([0.1, 0.1, 0.1], [0.2, 0.1, 0.02], frequency=0.5)
    run = M.simulate_mujoco(arm, ComputedTorque(arm, traj, omega=10.0), traj(0.0)[0], traj(0.0)[1], 1.0)
    assert run.success and not [v for v in run.violations if v.bound == "effort"]
    e = np.abs(run.tracking_error)
    before = run.t < 0.5
    assert e[before].max() < 2e-3 and e[:, :2].max() < 2e-3                # tracks until the reversal
    held = (run.t > 0.5) & (np.abs(run.qbar_d[:, 2]) < 1e-6)
    assert 0.1 < run.t[held].max() - run.t[held].min() < 0.3, run.t[held]   # insertion held ~0.19 s
    assert 2e-3 < e[:, 2].max() < 1e-2, e[:, 2].max()                       # the dead band's error


def test_coupled_formulation_drift_and_accuracy_are_as_stated():
    """Drift of the coupled formulation's joint equalities over a 2 s zero-torque run without gravity
    (the folded default has none: ``neq == 0`` above), on the rigid export of the default inertials
    from a state that stays within the limits (a joint limit's impact adds its own violation: measured
    6e-7 when the default arm's yaw offset drives yaw into its limit). Measured drift 3.1e-10; qacc
    9e-5 relative (rigid) and 1.2e-5 (the full export with friction, on the states where MuJoCo's dry
    friction is saturated)."""
    default = reference_psm(g0=(0.0, 0.0, 0.0))
    arm = reference_psm(g0=(0.0, 0.0, 0.0), actuation=Actuation())
    xml = M.mjcf_string(default, formulation="coupled", rigid=True)
    ma = M.load_mjcf(xml, arm)
    assert ma.model.neq == 3 and ma.model.nv == 6             # pitch_back, pitch_bottom (+ pitch_top), stage
    ma.set_state(*RIGID_RUNS["identified"])
    drift, limits = 0.0, 0
    for _ in range(1000):                                      # 2 s at 2 ms
        mujoco.mj_step(ma.model, ma.data)
        limits += int(np.sum(ma.data.efc_type[:ma.data.nefc] == mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT))
        for qa, _, j, c in ma.coupled:
            x = ma.data.qpos[ma.qadr[j]] - ma.model.qpos0[ma.qadr[j]]
            drift = max(drift, abs(ma.data.qpos[qa] - ma.model.qpos0[qa] - c[1] * x))
    assert limits == 0 and 0 < drift <= DRIFT_TOL, (limits, drift)
    states = _States(*_states(arm, 20, np.random.default_rng(SEED + 5)))
    for model, text in ((arm, xml), (default, M.mjcf_string(default, formulation="coupled"))):
        rows = M.mujoco_rows(model, states, mjcf_xml=text)
        by = {r.name.split(": ", 1)[1]: r for r in rows}
        qacc = by["qacc (mj_forward) = PSM.forward_dynamics, relative"]
        # soft: not exact (above the exact tier), but within the coupled formulation's stated tolerance
        assert qacc.passed and M.TOL_QACC < qacc.error <= min(COUPLED_QACC, M.TOL_QACC_COUPLED), qacc
        assert all(r.passed for k, r in by.items() if not k.startswith(("qacc", "coupled"))), rows


def test_unfoldable_arm_falls_back_to_equalities():
    """σ ≠ 0: pitch_back turns about a point off the yaw axis — no 3-joint tree has its energy."""
    arm = reference_psm(geometry=Geometry(sigma=0.0568))
    kinds = {p.source: p.kind for p in M.fold(arm).parts}
    assert kinds["pitch_back"] == "coupled" and kinds["pitch_end"] == "rigid"
    rows = M.mujoco_rows(arm, _States(*_states(arm, 15, np.random.default_rng(SEED + 6))))
    qacc = [r for r in rows if r.name.endswith("relative")]
    assert len(qacc) == 2 and all(0 < r.error <= COUPLED_QACC for r in qacc), qacc      # --rigid and full
    assert all(r.passed for r in rows if "qacc" not in r.name)


def test_an_in_plane_first_moment_of_a_translating_link_falls_back_to_equalities():
    """The identified default folds because its translating links were identified with my = 0; another
    identified set need not be: 1e-3 kg·m across pitch_bottom's link line (a base parameter of its
    own, B̄₁₁ ∝ cos q̄₂) has no 3-joint tree, so pitch_bottom keeps its own joint (measured 4e-5)."""
    base = reference_psm()
    names = [b.name for b in base.bodies]
    assert all(base.links[names.index(n)].com[1] == 0.0 for n in ("pitch_bottom", "pitch_top"))
    k = names.index("pitch_bottom")
    links = list(base.links)
    com = links[k].com.copy()
    com[1] = 1e-3 / links[k].mass
    links[k] = LinkInertial(links[k].mass, com, links[k].inertia, links[k].name)
    arm = reference_psm(links=links)
    kinds = {p.source: p.kind for p in M.fold(arm).parts}
    assert kinds["pitch_bottom"] == "coupled" and kinds["pitch_top"] == "translation"
    rows = M.mujoco_rows(arm, _States(*_states(arm, 15, np.random.default_rng(SEED + 9))))
    qacc = next(r for r in rows if r.name.endswith("relative"))
    assert 0 < qacc.error <= COUPLED_QACC, qacc
    assert all(r.passed for r in rows if "qacc" not in r.name)


# ---- the URDF route and tampered files -------------------------------------------------------------------
def test_mujoco_reading_the_urdf_is_wrong_known_limitation():
    """KNOWN LIMITATION (MuJoCo 4.0): its reading of urdf/psm.urdf turns <mimic> into soft equalities;
    its qacc is off by O(1) relative while its mass matrix and bias forces are right. If this test
    fails because the qacc row passes, MuJoCo has started to enforce mimic joints exactly."""
    from dvrk_model.urdf import urdf_string

    arm = reference_psm()
    rows = M.mujoco_urdf_rows(arm, urdf_string(arm), _States(*_states(arm, 20, np.random.default_rng(SEED + 7))))
    by = {r.name.split(": ", 1)[1]: r for r in rows}
    assert by["qacc (mj_forward) = PSM.forward_dynamics, relative"].error > 0.1
    assert by["coupled joints' qacc = multiplier x driver's"].error > 1.0
    for key in ("mj_fullM projected = PSM.mass_matrix + armature",
                "qfrc_bias - qfrc_gravcomp projected = PSM.rnea(q, qd, 0)",
                "tool_tip pose = X PSM.fk", "joint ranges = PSM.limits (dVRK values), gravity = X g0"):
        assert by[key].passed, (key, by[key].error)


def _tamper(xml: str, body: str, attr: str, value: str, tag: str = "body") -> str:
    root = ET.fromstring(xml)
    el = next(e for e in root.iter(tag) if e.get("name") == body)
    target = el.find("inertial") if attr == "mass" else el
    assert target.get(attr) is not None, (body, attr)
    target.set(attr, value)
    return ET.tostring(root, encoding="unicode")


@pytest.mark.parametrize("formulation, tag, name, attr, value, failing", [
    ("folded", "body", "pitch_end", "mass", "2.2", {"qacc", "mj_fullM"}),
    ("folded", "body", "insertion_stage", "gravcomp", "1.0", {"qacc", "qfrc_bias"}),
    ("folded", "body", "pitch_back", "pos", "-0.04 0.0 0.01", {"qacc", "mj_fullM"}),
    ("coupled", "joint", "pitch_bottom_joint_coupling", "polycoef", "0.0 1.1 0.0 0.0 0.0", {"mj_fullM"}),
])
def test_tampered_mjcf_fails_the_named_row(formulation, tag, name, attr, value, failing):
    """The rigid export of the default arm against the arm without friction: the inertial rows."""
    arm = reference_psm(actuation=Actuation())
    states = _States(*_states(arm, 12, np.random.default_rng(SEED + 8)))
    xml = M.mjcf_string(reference_psm(), rigid=True, formulation=formulation)
    before = {r.name.split(": ", 1)[1].split(" ")[0]: r.passed for r in M.mujoco_rows(arm, states, mjcf_xml=xml)}
    after = {r.name.split(": ", 1)[1].split(" ")[0]: r.passed
             for r in M.mujoco_rows(arm, states, mjcf_xml=_tamper(xml, name, attr, value, tag))}
    for row in failing:
        assert before[row] and not after[row], (row, before[row], after[row])


@pytest.mark.parametrize("tag, name, attr, value, failing", [
    ("joint", "insertion", "armature", "0.5", {"qacc", "mj_fullM"}),
    ("joint", "pitch", "damping", "0.3", {"qacc"}),
    ("joint", "yaw", "frictionloss", "0.1", {"qacc"}),
    ("general", "yaw", "biasprm", "-0.9 0.0 0.0", {"qacc"}),
])
def test_tampered_friction_fails_the_named_row(tag, name, attr, value, failing):
    """The full export of the default arm (identified friction, offsets, rotor inertia) against it."""
    arm = reference_psm()
    states = _States(*_states(arm, 12, np.random.default_rng(SEED + 10)))
    xml = M.mjcf_string(arm)
    before = {r.name.split(": ", 1)[1].split(" ")[0]: r.passed for r in M.mujoco_rows(arm, states, mjcf_xml=xml)}
    after = {r.name.split(": ", 1)[1].split(" ")[0]: r.passed
             for r in M.mujoco_rows(arm, states, mjcf_xml=_tamper(xml, name, attr, value, tag))}
    for row in failing:
        assert before[row] and not after[row], (row, before[row], after[row])


# ---- command line and picture ----------------------------------------------------------------------------
@pytest.mark.parametrize("argv, message", [
    ([], "give -o/--output"),
    (["-o", "/nonexistent-folder/psm.xml"], "does not exist"),
    (["-o", "x.xml", "--formulation", "soft"], "invalid choice"),
    (["-o", "x.xml", "--params", "/nonexistent.toml"], "nonexistent.toml"),
])
def test_cli_bad_input_exits_2_with_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert M.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_cli_rigid_writes_no_friction(tmp_path):
    out = tmp_path / "rigid.xml"
    assert M.main(["-o", str(out), "--rigid"]) == 0
    assert "frictionloss" not in out.read_text() and "Rigid body only" in out.read_text()


def test_render_offscreen_or_skip_cleanly(tmp_path):
    """The picture needs an OpenGL backend (EGL or OSMesa); without one this test is skipped — the dynamics
    tests above never depend on it. Run in a subprocess: MUJOCO_GL is read when mujoco is imported."""
    out = tmp_path / "mujoco.png"
    reasons = []
    for gl in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=gl)
        p = subprocess.run([sys.executable, "-m", "dvrk_model.mjcf", "--render", str(out)], env=env,
                           capture_output=True, text=True, timeout=300, check=False)
        if p.returncode == 0:
            break
        reasons.append(f"{gl}: {p.stderr.strip()[-200:]}")
    else:
        pytest.skip("no OpenGL backend for MuJoCo's offscreen rendering: " + "; ".join(reasons))
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    import matplotlib.image as mpimg

    img = mpimg.imread(out)
    assert img.shape[0] > 300 and img[..., :3].std() > 0.05           # not blank


def test_readme_mujoco_snippet_runs():
    """The README's "Simulating in MuJoCo" snippet (three actuators: ``d.ctrl[:] = efforts``) runs as written."""
    import os
    import re

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Simulating in MuJoCo"):]
    code = re.search(r"```python\n(import mujoco\n.*?)```", section, re.S).group(1)
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)
        exec(compile(code, "README.md", "exec"), {})
    finally:
        os.chdir(cwd)


# ---- hostile inputs (issue 23) -------------------------------------------------------------------------------
def _run(*args: str, pre: str = "pass") -> subprocess.CompletedProcess:
    """A command in a fresh interpreter; ``pre`` runs first (e.g. hiding MuJoCo)."""
    code = (f"import sys; {pre}; from dvrk_model._cli import run_main; import importlib; "
            f"mod = importlib.import_module(sys.argv[1]); raise SystemExit(run_main(mod.main, sys.argv[2:], "
            f"prog='python -m ' + sys.argv[1]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=600)


def test_export_refuses_a_subnormal_inertia_that_mujoco_cannot_load():
    arm = reference_psm()
    links = list(arm.links)
    links[0] = LinkInertial(links[0].mass, links[0].com, np.diag([5e-324] * 3), links[0].name)
    with pytest.raises(ValueError, match=r"body 'yaw_link'.*below MuJoCo's smallest value 1e-15"):
        M.mjcf_string(reference_psm(links=links, actuation=arm.actuation))


def test_every_output_is_checked_before_anything_is_written(tmp_path):
    out = tmp_path / "K.xml"
    p = _run("dvrk_model.mjcf", "-o", str(out), "--render", str(tmp_path / "bad.txt"))
    assert p.returncode == 2 and "--render" in p.stderr and ".png" in p.stderr and not out.exists(), p.stderr
    p = _run("dvrk_model.mjcf", "-o", str(out), "--q", "0", "0", "0.1")
    assert p.returncode == 2 and "--q is the rendered pose" in p.stderr and not out.exists(), p.stderr


@pytest.mark.parametrize("args, message", [
    (["--qbar-d0", "1e6", "0", "0"], "MuJoCo cannot start this run"),
    (["--g0", "1e30", "0", "0"], "MuJoCo cannot start this run"),
    (["--qbar-d0", "1e200", "0", "0"], "MuJoCo"),
    (["--sample-rate", "10000", "--duration", "0.1"], "exceeds MuJoCo's step rate"),
])
def test_mujoco_instability_is_refused_not_reported_as_success(args, message):
    p = _run("dvrk_model.simulate", "--backend", "mujoco", "--duration", "0.2", *args)
    assert p.returncode in (1, 2) and "success" not in p.stdout, (p.stdout, p.stderr)
    assert len(p.stderr.strip().splitlines()) == 1 and message in p.stderr, p.stderr


def test_mujoco_json_is_valid_json_with_null_tolerances():
    import json

    p = _run("dvrk_model.simulate", "--backend", "mujoco", "--duration", "0.1", "--json")
    assert p.returncode == 0, p.stderr

    def no_nan(x):
        raise AssertionError(f"invalid JSON constant {x}")

    s = json.loads(p.stdout, parse_constant=no_nan)
    assert s["rtol"] is None and s["atol"] is None and s["success"] is True


def test_without_mujoco_the_commands_name_the_package():
    hide = "sys.modules['mujoco'] = None"
    p = _run("dvrk_model.simulate", "--backend", "mujoco", "--duration", "0.1", pre=hide)
    assert p.returncode == 2 and "'mujoco'" in p.stderr and "pip install" in p.stderr and "'?'" not in p.stderr, \
        p.stderr
    p = _run("dvrk_model.check", "--mjcf", str(COMMITTED), "--samples", "2", pre=hide)
    assert p.returncode == 2 and "needs MuJoCo" in p.stderr and "pip install" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


# ---- the extra friction terms (dvrk_model.friction) in the export --------------------------------
SPRING = {"spring": [0.5, 0.8, 5.0]}                                  # N·m/rad, N·m/rad, N/m
SPRING_ACT = Actuation(coulomb=[0, 0, 0], viscous=[0.05, 0.04, 1.0], offset=[0.0, 0.0, -0.5], armature=[0.01, 0.02, 0.3],
                       extra=SPRING)                                   # insertion at rest at q̄ = 0.1 m


def test_spring_term_is_exact_in_mujocos_motor_bias():
    arm = reference_psm(actuation=SPRING_ACT)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")                                 # spring is carried: no warning
        m, d = _model(arm)
    rng = np.random.default_rng(SEED + 7)
    q, qd, _ = _states(arm, 20, rng)
    tau = rng.uniform(-1, 1, (20, 3))
    ref = arm.forward_dynamics(q, qd, tau)
    for i in range(len(q)):
        jv = _set(m, d, q[i], qd[i], tau[i])
        assert _rel(SIGNS * d.qacc[jv], ref[i]) <= QACC_RTOL
    # the bias by hand: the load −f_o − c q̄ in q̄ is S (−f_o − c q̄) in u
    u = np.array([0.1, -0.2, 0.15])
    qbar = SIGNS * u + np.array([0.0, 0.0, -INSERTION_SHIFT])
    for j, name in enumerate(("yaw", "pitch", "insertion")):
        b = m.actuator(name).biasprm
        assert b[0] + b[1] * u[j] == pytest.approx(SIGNS[j] * (-SPRING_ACT.offset[j] - SPRING["spring"][j] * qbar[j]),
                                                   abs=1e-12)


def test_package_simulator_and_mujoco_agree_with_a_spring_term():
    """The package's simulator runs PSM.forward_dynamics, which has the extra terms: against MuJoCo (another
    engine, the spring in its motor bias), no gravity, zero torque, 2 s; and the spring matters."""
    arm = reference_psm(g0=(0.0, 0.0, 0.0), actuation=SPRING_ACT)
    q0 = (0.3, 0.2, 0.14)
    ref = simulate(arm, ZeroTorque(), q0, None, 2.0, progress=False, sample_rate=500)
    run = M.simulate_mujoco(arm, ZeroTorque(), q0, None, 2.0, sample_rate=500)
    assert not ref.violations and run.success
    err = np.abs(run.qbar - ref.qbar).max(axis=0)
    assert np.all(err <= TRAJ_TOL), err
    plain = reference_psm(g0=(0.0, 0.0, 0.0), actuation=SPRING_ACT.replace(extra={}))
    without = simulate(plain, ZeroTorque(), q0, None, 2.0, progress=False, sample_rate=500)
    assert np.all(np.abs(without.qbar - ref.qbar).max(axis=0) > 10 * TRAJ_TOL)


def test_terms_mujoco_cannot_carry_are_named_in_a_warning_and_the_file():
    act = SPRING_ACT.replace(extra={**SPRING, "drag": [0.01, 0.02, 0.3], "spring_cubic": [0.1, 0.0, 2.0]})
    arm = reference_psm(actuation=act)
    with pytest.warns(UserWarning, match=r"^MJCF cannot carry the extra friction terms drag, spring_cubic: left out"):
        text = M.mjcf_string(arm)
    assert "MJCF cannot carry the extra friction terms drag, spring_cubic" in text and "\n" not in \
        text.split("MJCF cannot carry")[1].split("-->")[0].strip()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        M.mjcf_string(arm, rigid=True)                                 # rigid: no friction at all, nothing to say
