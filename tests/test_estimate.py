"""Holding torque, feed-forward and sensorless force estimation (issue 20).

Independent references: closed forms (``ḡ + f_o`` from the arm's own actuation numbers, ``tanh``),
an inverse-dynamics "recording" of an analytic trajectory (the observer must return zero), MuJoCo
with a known force applied at the tool tip (``xfrc_applied``), and the real recording of a dVRK
Classic PSM in free motion (taken from ``DVRK_MODEL_RECORDINGS``; skipped, with the path, without it).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _helpers import reference_psm

from dvrk_model import PSM, dvrk
from dvrk_model import estimate as E
from dvrk_model.identify import Recording, read_recording
from dvrk_model.psm import VELOCITY_SCALE
from dvrk_model.simulate import GravityCompensation, simulate

ROOT = Path(__file__).resolve().parents[1]
SEED = 20262020
EXACT = 1e-12             # float64 round-off of a few operations on O(1) numbers
OBSERVER_RTOL = 1e-6      # observer residual on an exact model, relative to the efforts (trapezoid error)
MATCH_RTOL = 0.02         # the 2 %: estimated vs applied tip force after settling
HOLD_TOL = 1e-6           # rad, m: holding drift over 2 s
HOLD_POSES = np.array([[0.0, 0.0, 0.05], [0.3, -0.2, 0.1], [-0.6, 0.4, 0.15], [0.9, 0.7, 0.2], [-1.2, -0.6, 0.08]])
SHARP = (1e-9, 1e-9, 1e-10)   # a velocity scale that makes tanh a sign away from |q̄̇| ~ 1e-8


def _recording(name: str) -> Path:
    """A recording below ``$DVRK_MODEL_RECORDINGS`` (default ``<repository>/../shared/data``)."""
    env = os.environ.get("DVRK_MODEL_RECORDINGS")
    base = Path(env).expanduser() if env else ROOT.parent / "shared" / "data"
    return base / name


WPI = _recording("dvrk-psm-recording/one_results.csv")
needs_wpi = pytest.mark.skipif(not WPI.exists(), reason=f"the recording {WPI} is not there (set DVRK_MODEL_RECORDINGS)")


# ---- compensation ---------------------------------------------------------------------------------------
def test_holding_forces_are_gravity_plus_offset():
    arm = reference_psm()
    rng = np.random.default_rng(SEED)
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (20, 3))
    np.testing.assert_allclose(arm.holding_forces(q), arm.rnea(q, 0 * q, 0 * q) + arm.actuation.offset, rtol=0,
                               atol=EXACT)
    np.testing.assert_allclose(arm.holding_forces(q[3]), arm.gravity(q[3]) + arm.actuation.offset, atol=EXACT)
    assert abs(arm.actuation.offset[0]) > 0.5        # the identified yaw offset (≈ 0.95 N·m): gravity() alone is not it


def test_feedforward_is_actuator_forces_with_a_smooth_coulomb_term():
    arm = reference_psm()
    rng = np.random.default_rng(SEED + 1)
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (30, 3))
    qd, qdd = rng.normal(size=(30, 3)) * 0.05, rng.normal(size=(30, 3))
    act, vs = arm.actuation, np.asarray(VELOCITY_SCALE)
    ref = (arm.rnea(q, qd, qdd) + act.armature * qdd + act.coulomb * np.tanh(qd / vs) + act.viscous * qd + act.offset)
    np.testing.assert_allclose(arm.feedforward(q, qd, qdd), ref, atol=EXACT)
    fast = qd + np.sign(qd) * 10.0                                  # |q̄̇| ≫ v_s: tanh → sign
    np.testing.assert_allclose(arm.feedforward(q, fast, qdd), arm.actuator_forces(q, fast, qdd), atol=EXACT)
    np.testing.assert_allclose(arm.feedforward(q, 0 * qd, 0 * qd), arm.holding_forces(q), atol=EXACT)
    with pytest.raises(ValueError, match="velocity_scale must be > 0"):
        arm.feedforward(q[0], qd[0], qdd[0], velocity_scale=[0.1, 0.0, 0.1])


@pytest.mark.parametrize("pose", range(len(HOLD_POSES)))
def test_holding_forces_hold_the_arm_in_simulation_and_gravity_alone_does_not(pose):
    """Under the package's integrator: holding_forces keeps the default arm within 1e-6 rad / m for 2 s;
    gravity() alone drifts by more than 1e-2 (measured: up to rad and decimetres; the yaw offset)."""
    arm = PSM()
    q0 = HOLD_POSES[pose]
    held = simulate(arm, GravityCompensation(arm), q0, duration=2.0, progress=False)
    assert np.abs(held.qbar - q0).max() <= HOLD_TOL
    loose = simulate(arm, lambda t, q, qd: arm.gravity(q), q0, duration=2.0, progress=False)
    drift = np.abs(loose.qbar[-1] - q0)
    assert drift.max() > 1e-2, drift


def test_holding_forces_hold_the_arm_in_mujoco_and_gravity_alone_does_not():
    pytest.importorskip("mujoco", reason="MuJoCo is not installed (pip install mujoco)")
    from dvrk_model.mjcf import simulate_mujoco

    arm = PSM()
    drifts = []
    for q0 in HOLD_POSES:
        held = simulate_mujoco(arm, lambda t, q, qd: arm.holding_forces(q), q0, duration=2.0)
        assert np.abs(held.qbar - q0).max() <= HOLD_TOL, (q0, np.abs(held.qbar - q0).max())
        loose = simulate_mujoco(arm, lambda t, q, qd: arm.gravity(q), q0, duration=2.0)
        drifts.append(np.abs(loose.qbar[-1] - q0).max())
    assert min(drifts) > 1e-2, drifts                  # the yaw offset (0.95 N·m) exceeds yaw's dry friction


# ---- the observer on an exact model --------------------------------------------------------------------
def _analytic(arm: PSM, rate: float, T: float = 2.0, q0=(0.1, 0.2, 0.12)):
    """A trajectory without velocity reversal (Coulomb's step is not integrable at a finite rate) and the
    efforts that produce it: an inverse-dynamics 'recording' of free motion."""
    t = np.arange(0.0, T, 1.0 / rate)[:, None]
    w, A, v0 = np.array([1.3, 0.9, 1.7]), np.array([0.3, 0.2, 0.03]), np.array([0.5, 0.4, 0.06])
    q = np.asarray(q0) + v0 * t - A / w * np.cos(w * t)
    qd, qdd = v0 + A * np.sin(w * t), A * w * np.cos(w * t)
    return t[:, 0], q, qd, qdd, arm.actuator_forces(q, qd, qdd)


def test_observer_is_zero_on_free_motion_of_an_exact_model_and_batched_equals_stream():
    arm = reference_psm()
    _, q, qd, _, tau = _analytic(arm, 1000.0)
    r = E.momentum_residual(arm, q, qd, tau, 1000.0, velocity_scale=SHARP)
    assert np.abs(r).max() <= OBSERVER_RTOL * np.abs(tau).max(), np.abs(r).max(0)
    fast = PSM()                                      # the default evaluator: ~1 ms per update
    r = E.momentum_residual(fast, q, qd, tau, 1000.0, velocity_scale=SHARP)[:300]
    obs = E.MomentumObserver(fast, 1000.0, velocity_scale=SHARP)
    stream = np.array([obs.update(*x) for x in zip(q[:300], qd[:300], tau[:300])])
    np.testing.assert_allclose(stream, r, rtol=0, atol=EXACT)


def test_observer_recovers_a_constant_external_effort_with_first_order_response():
    """ṙ = K (τ_ext − r): after a step of τ_ext at t0, r = τ_ext (1 − e^{−K (t − t0)}), to within the
    trapezoidal rule's half sample at the step (K dt / 2 of the step)."""
    arm, rate, K = reference_psm(), 1000.0, E.DEFAULT_GAIN
    t, q, qd, _, tau = _analytic(arm, rate)
    ext = np.array([0.05, -0.03, 0.4]) * (t[:, None] >= 0.5)
    r = E.momentum_residual(arm, q, qd, tau - ext, rate, K, velocity_scale=SHARP)   # motors supply less
    expected = ext * (1 - np.exp(-K * np.clip(t - 0.5, 0, None)))[:, None]
    assert np.abs(r - expected).max() <= 0.6 * K / rate * np.abs(ext).max()
    settled = t >= 0.5 + 5 / K
    assert np.abs(r[settled] - ext[settled]).max() <= 0.01 * np.abs(ext).max()


def test_tip_force_through_the_jacobian_and_the_singular_pose():
    arm = reference_psm()
    rng = np.random.default_rng(SEED + 3)
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (25, 3))
    q[:, 2] = rng.uniform(0.02, 0.2, 25)
    F_base = rng.normal(size=(25, 3))
    X = np.asarray(dvrk.X)
    F0 = F_base @ X                                      # base → frame 0: Xᵀ F
    # generalized force of a tip force by finite differences of the tip position (virtual work)
    h = 1e-6
    tau = np.zeros((25, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        dp = (arm.fk(q + dq)[:, :3, 3] - arm.fk(q - dq)[:, :3, 3]) / (2 * h)
        tau[:, j] = np.einsum("ni,ni->n", dp, F0)
    Fb, Ft, ok = E.tip_forces(arm, q, tau)
    assert ok.all()
    np.testing.assert_allclose(Fb, F_base, atol=1e-6)    # ~h² of the central differences, amplified by 1/q̄₃
    R = arm.fk(q)[:, :3, :3]
    np.testing.assert_allclose(Ft, np.einsum("nji,nj->ni", R, F0), atol=1e-6)
    Fb, Ft, ok = E.tip_forces(arm, [[0.2, 0.1, 0.0], [0.2, 0.1, 0.005], [0.2, 0.1, 0.05]], np.ones((3, 3)))
    assert ok.tolist() == [False, False, True] and np.isnan(Fb[:2]).all() and np.isfinite(Fb[2]).all()


# ---- bad input ---------------------------------------------------------------------------------------------
def test_bad_input_gives_named_one_line_errors():
    arm = reference_psm()
    q = np.zeros((100, 3)) + [0, 0, 0.1]
    with pytest.raises(ValueError, match=r"^qbar_d has non-finite values \(NaN or inf\) in row 7"):
        bad = q.copy()
        bad[7, 1] = np.nan
        E.momentum_residual(arm, q, bad, q, 200.0)
    with pytest.raises(ValueError, match="10 samples is too few for the observer"):
        E.momentum_residual(arm, q[:10], q[:10], q[:10], 200.0)
    with pytest.raises(ValueError, match="gain must be > 0 rad/s"):
        E.momentum_residual(arm, q, q, q, 200.0, gain=0)
    with pytest.raises(ValueError, match="gain 500 rad/s is too high for 200 Hz"):
        E.MomentumObserver(arm, 200.0, gain=500)
    with pytest.raises(ValueError, match=r"tau must have the same shape|shape"):
        E.momentum_residual(arm, q, q, q[:, :2], 200.0)
    rec = Recording(q[:20], q[:20] * 0, q[:20] * 0, 200.0, "short.csv")
    with pytest.raises(ValueError, match=r"^short.csv: 20 samples \(0.1 s\) is too short for the observer"):
        E.estimate_recording(arm, rec)


def _write_wpi(path: Path, q, qd, tau) -> None:
    np.savetxt(path, np.hstack([q, qd, tau]), delimiter=",")


def _cli(*args: str):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "dvrk_model.estimate", *args], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=300)


def test_cli_writes_the_header_and_one_row_per_sample(tmp_path):
    arm = PSM()
    t, q, qd, _, tau = _analytic(arm, 200.0, T=3.0, q0=(0.1, 0.2, 0.02))
    u, ud = dvrk.joints_to_dvrk(q, qd)[:2]
    rec = tmp_path / "rec.csv"
    _write_wpi(rec, u, ud, dvrk.efforts_to_dvrk(tau))
    out, png = tmp_path / "f.csv", tmp_path / "f.png"
    p = _cli("--data", str(rec), "-o", str(out), "--plot", str(png))
    assert p.returncode == 0, p.stderr
    lines = out.read_text().splitlines()
    assert lines[0] == "t,fx,fy,fz,r_yaw,r_pitch,r_insertion,contact" == E.HEADER
    assert len(lines) == 1 + len(t) and png.stat().st_size > 1000
    rows = [ln.split(",") for ln in lines[1:]]
    with_force = np.array([all(x != "" for x in r) for r in rows])
    assert with_force[200:-200].mean() >= 0.95                     # the target
    lever = q[:, 2] * np.minimum(1.0, np.abs(np.cos(q[:, 1])))     # σ_min of the tip's J_v (closed form)
    assert np.array_equal(with_force, lever >= E.MIN_LEVER)        # empty force fields exactly near the RCM
    assert not with_force[0] and with_force.mean() > 0.9
    assert {r[7] for r in rows} <= {"0", "1"} and all(r[4] != "" for r in rows)


@pytest.mark.parametrize("args, message", [
    (["--gain", "0"], "--gain"),
    (["--gain", "nan"], "--gain"),
    (["--format", "xml"], "--format"),
])
def test_cli_bad_arguments_exit_2_with_one_line(tmp_path, args, message):
    rec = tmp_path / "rec.csv"
    _write_wpi(rec, np.zeros((300, 3)) + [0, 0, 0.1], np.zeros((300, 3)), np.zeros((300, 3)))
    p = _cli("--data", str(rec), "-o", str(tmp_path / "o.csv"), *args)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and message in p.stderr, p.stderr
    assert not (tmp_path / "o.csv").exists()


def test_cli_nan_short_and_same_output_refused(tmp_path):
    rec = tmp_path / "rec.csv"
    data = np.zeros((300, 9))
    data[:, 2] = 0.1
    data[40, 4] = np.nan
    np.savetxt(rec, data, delimiter=",")
    p = _cli("--data", str(rec), "-o", str(tmp_path / "o.csv"))
    assert p.returncode == 2 and "non-finite" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    np.savetxt(rec, data[:20] * 0, delimiter=",")
    p = _cli("--data", str(rec), "-o", str(tmp_path / "o.csv"))
    assert p.returncode == 2 and "too short for the observer" in p.stderr, p.stderr
    p = _cli("--data", str(rec), "-o", str(tmp_path / "o.png"), "--plot", str(tmp_path / "o.png"))
    assert p.returncode == 2 and "same file" in p.stderr, p.stderr
    assert not (tmp_path / "o.csv").exists() and not (tmp_path / "o.png").exists()


# ---- MuJoCo: a known force at the tool tip ----------------------------------------------------------------
def _mujoco_run(arm: PSM, force, q0, v, *, T: float = 2.0, dt: float = 1e-3, amp=(0.01, 0.01, 0.002), w: float = 2.0):
    """Track ``q0 + v t + amp sin(w t)`` in MuJoCo under the package's feed-forward plus PD with ``force(t)``
    [N] (dVRK base frame) at the tool tip (:func:`dvrk_model.mujoco.track_with_tip_force`)."""
    pytest.importorskip("mujoco", reason="MuJoCo is not installed (pip install mujoco)")
    from dvrk_model.mujoco import track_with_tip_force

    q0, v, amp = (np.asarray(x, float) for x in (q0, v, amp))

    def ref(t):
        return q0 + v * t + amp * np.sin(w * t), v + amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t)

    return track_with_tip_force(arm, ref, force, T, timestep=dt)


def _lowpass(x: np.ndarray, K: float, dt: float) -> np.ndarray:
    """The observer's own response K/(s + K), same discretisation (bilinear), on samples x (N, 3)."""
    from scipy.signal import lfilter

    a = 2.0 / dt
    return lfilter(np.array([K, K]) / (a + K), [1.0, -(a - K) / (a + K)], x - x[0], axis=0) + x[0]


@pytest.mark.parametrize("magnitude", [0.2, 1.0, 5.0])
def test_mujoco_constant_tip_force_is_recovered_within_2_percent_and_flagged(magnitude):
    """K = 20 rad/s; settling 5/K = 0.25 s after the step at 0.5 s. The arm moves slowly in yaw and pitch
    (0.02 rad/s) so that the joint-space image of the constant force changes little within the observer's
    1/K = 50 ms lag; the observer's Coulomb term is a sign (MuJoCo's saturated dry friction)."""
    arm = PSM()
    direction = np.array([0.6, -0.64, 0.48])
    F = magnitude * direction / np.linalg.norm(direction)
    t, q, qd, tau = _mujoco_run(arm, lambda t: F * (t >= 0.5), (-0.2, -0.3, 0.12), (0.03, 0.03, 0.02),
                                amp=(0.005, 0.005, 0.002))
    rate = 1.0 / (t[1] - t[0])
    r = E.momentum_residual(arm, q, qd, tau, rate, velocity_scale=SHARP)
    Fb, _, ok = E.tip_forces(arm, q, r)
    settled = t >= 0.5 + 5 / E.DEFAULT_GAIN
    err = np.linalg.norm(Fb[settled] - F, axis=1).max() / magnitude
    assert ok.all() and err <= MATCH_RTOL, err      # measured 1.3 % (the observer's 1/K lag as the pose moves)
    free = (t > 0.05) & (t < 0.5)              # thresholds from the simulated arm's own free motion
    detector = E.ContactDetector.from_free_motion(r[free], margin=2.0)
    assert detector(r[settled]).all() and not detector(r[free]).any()


def test_mujoco_time_varying_tip_force_follows_the_observer_response():
    """F(t) = (0.2 … 5 N) sinusoid at 0.5 Hz: the estimate equals the applied force passed through the
    observer's response K/(s + K), within 2 % of the peak after settling."""
    arm = PSM()
    K = E.DEFAULT_GAIN
    base = np.array([0.3, 0.5, -0.8])

    def force(t):
        return base / np.linalg.norm(base) * (2.6 + 2.4 * np.sin(np.pi * t)) * (t >= 0.2)

    t, q, qd, tau = _mujoco_run(arm, force, (0.2, -0.3, 0.12), (0.2, 0.15, 0.02))
    rate = 1.0 / (t[1] - t[0])
    r = E.momentum_residual(arm, q, qd, tau, rate, K, velocity_scale=SHARP)
    X = np.asarray(dvrk.X)
    J = arm.jacobian(q)[:, :3, :]
    truth = np.einsum("nij,ni->nj", J, np.array([force(x) for x in t]) @ X)   # Jᵀ F at MuJoCo's states
    settled = t >= 0.2 + 5 / K
    expected = _lowpass(truth, K, 1.0 / rate)
    err = np.abs(r - expected)[settled].max() / np.abs(truth).max()
    assert err <= MATCH_RTOL, err


def _perturbed(arm: PSM, rel: float, rng: np.random.Generator) -> PSM:
    """``arm`` with every body's mass, centre of mass and inertia, and every actuation term, scaled by
    1 + rel·U(−1, 1) (independently; physically consistent by construction)."""
    from dvrk_model.actuation import Actuation
    from dvrk_model.links import LinkInertial

    u = lambda *shape: 1 + rel * rng.uniform(-1, 1, shape)       # noqa: E731
    links = [LinkInertial(k.mass * u(1)[0], k.com * u(3), k.inertia * u(1)[0], k.name) for k in arm.links]
    a = arm.actuation
    act = Actuation(a.coulomb * u(3), a.viscous * u(3), a.offset * u(3), a.armature * u(3))
    return PSM(links=links, actuation=act)


@pytest.mark.parametrize("rel", [0.02, 0.1])
def test_mujoco_perturbed_parameters_grow_the_error_as_stated(rel):
    """The observer's model off by ``rel`` in every parameter (the identification's relative standard
    deviations on the recording are ~1–10 %) while MuJoCo runs the exact arm. The error grows linearly
    with the model error, ≈ 13 N per unit of ``rel`` at insertion 0.12 m: measured (seeded) false force
    on free motion 0.26 N at rel = 2 % and 1.27 N at 10 % (the exact model: 6e-5 N); the error on a
    1 N force 0.21 N and 1.04 N (exact: 1 %). The yaw terms dominate: gravity (−0.95 N·m) and the
    offset (+0.95 N·m) cancel in the plant, a relative error of each does not (2 % × 0.95 N·m × √2
    ≈ 0.027 N·m over a 0.1 m lever ≈ 0.27 N). Asserted: 5 rel N ≤ errors ≤ 20 rel N."""
    arm = PSM()
    model = _perturbed(arm, rel, np.random.default_rng(SEED + 5))
    F = np.array([0.0, 0.6, -0.8])
    t, q, qd, tau = _mujoco_run(arm, lambda t: F * (t >= 1.0), (-0.2, -0.3, 0.12), (0.03, 0.03, 0.02),
                                amp=(0.005, 0.005, 0.002))
    rate = 1.0 / (t[1] - t[0])
    free = (t > 5 / E.DEFAULT_GAIN) & (t < 1.0)
    settled = t >= 1.0 + 5 / E.DEFAULT_GAIN
    out = {}
    for name, m in (("exact", arm), ("perturbed", model)):
        r = E.momentum_residual(m, q, qd, tau, rate, velocity_scale=SHARP)
        Fb = E.tip_forces(m, q, r)[0]
        out[name] = (np.linalg.norm(Fb[free], axis=1).max(), np.linalg.norm(Fb[settled] - F, axis=1).max())
    assert out["exact"][0] < 1e-3 and out["exact"][1] <= MATCH_RTOL
    assert 5 * rel <= out["perturbed"][0] <= 20 * rel
    assert 5 * rel <= out["perturbed"][1] <= 20 * rel


@pytest.mark.parametrize("case", ["along 1 N", "across yaw 3 N", "across pitch 3 N"])
def test_mujoco_contact_is_detected_within_100_ms(case):
    """Default thresholds (from the real recording's free motion); insertion 0.10 m (dVRK) for the force
    along the shaft and across it in the yaw direction, 0.15 m across in the pitch direction (the pitch
    threshold, 0.267 N·m, needs a lever of 0.089 m for 3 N: not reachable at 0.10 m)."""
    arm = PSM()
    insertion = 0.15 if case == "across pitch 3 N" else 0.10
    q0 = dvrk.joints_from_dvrk([0.2, -0.3, insertion])[0]
    T0 = arm.fk(q0)
    z = np.asarray(dvrk.X) @ T0[:3, 2]                       # shaft axis in the base frame
    if case == "along 1 N":
        F = 1.0 * z
    else:
        J = arm.jacobian(q0)[:3, :]
        j = 0 if "yaw" in case else 1
        d = np.asarray(dvrk.X) @ J[:, j]
        F = 3.0 * d / np.linalg.norm(d)
    t, q, qd, tau = _mujoco_run(arm, lambda t: F * (t >= 0.5), q0, (0.03, 0.03, 0.02), amp=(0.005, 0.005, 0.002),
                                T=0.8)          # every joint slides: a sticking joint's dry friction is unknown
    rate = 1.0 / (t[1] - t[0])
    r = E.momentum_residual(arm, q, qd, tau, rate, velocity_scale=SHARP)
    flagged = E.ContactDetector(E.DEFAULT_THRESHOLDS)(r)
    assert not flagged[t < 0.5].any()
    first = t[np.flatnonzero(flagged & (t >= 0.5))[0]]
    assert first - 0.5 <= 0.100, first - 0.5


# ---- the real recording (free motion) ----------------------------------------------------------------------
def _stats(F: np.ndarray) -> tuple[float, float, float]:
    n = np.linalg.norm(F, axis=1)
    n = n[np.isfinite(n)]
    return float(np.sqrt(np.mean(n**2))), float(np.median(n)), float(np.percentile(n, 95))


@pytest.fixture(scope="module")
def held_out():
    """Parameters fitted (``identify``'s defaults: SDP, the default processing) on the first 60 % of the
    recording; the estimators evaluated on the remaining 40 %, which the fit did not see."""
    if not WPI.exists():
        pytest.skip(f"the recording {WPI} is not there (set DVRK_MODEL_RECORDINGS)")
    from dvrk_model.identify import identify, process

    rec = read_recording(WPI, "wpi")
    cut = int(0.6 * rec.n)

    def part(a, b):
        return Recording(rec.q[a:b], rec.qd[a:b], rec.tau[a:b], rec.rate, f"{WPI.name}[{a}:{b}]")

    train, test = part(0, cut), part(cut, rec.n)
    arm = identify(PSM(), process(train)).arm(PSM())
    return rec, arm, train, test


@needs_wpi
def test_false_tip_force_on_held_out_free_motion(held_out):
    """Measured (rms, median, 95th percentile, N): observer K = 5: 0.42/0.26/0.95; K = 20: 0.74/0.55/1.38;
    K = 50: 1.29/0.99/2.38; inverse-dynamics residual (5.4 Hz zero-phase filter): 0.65/0.44/1.29."""
    rec, arm, train, test = held_out
    got = {}
    for K in (5.0, 20.0, 50.0):
        est = E.estimate_recording(arm, test, K)
        got[K] = _stats(est.force[200:-200])
        assert est.ok[200:-200].mean() >= 0.95
    idx, r = E.inverse_dynamics_residual(arm, test)
    from dvrk_model.identify import process

    s = process(test)
    got["id"] = _stats(E.tip_forces(arm, s.qbar, r)[0])
    print("false tip force (rms, median, p95) [N]:", {k: tuple(round(x, 3) for x in v) for k, v in got.items()})
    assert got[20.0][0] <= 0.8                                          # the target at K = 20
    assert got[5.0][0] < got[20.0][0] < got[50.0][0]                    # bandwidth costs false force
    assert got["id"][0] <= 0.8


@needs_wpi
def test_contact_detector_false_positives_on_held_out_free_motion(held_out):
    rec, arm, train, test = held_out
    det = E.ContactDetector.from_free_motion(E.estimate_recording(arm, train).residual[200:-200])
    fp = E.estimate_recording(arm, test, detector=det).contact[200:-200].mean()
    assert fp <= 0.01, fp
    fp_default = E.estimate_recording(arm, test).contact[200:-200].mean()
    assert fp_default <= 0.01, fp_default


@needs_wpi
def test_default_thresholds_are_the_recordings_999th_percentile():
    rec = read_recording(WPI, "wpi")
    est = E.estimate_recording(PSM(), rec)
    th = np.quantile(np.abs(est.residual[200:-200]), 0.999, axis=0)
    np.testing.assert_allclose(E.DEFAULT_THRESHOLDS, th, rtol=0.01)


def test_dvrk_coordinate_versions_are_the_signed_maps():
    from dvrk_model.compensation import feedforward_efforts, holding_efforts

    arm = reference_psm()
    u = np.array([[0.3, -0.2, 0.12], [-0.5, 0.4, 0.2]])
    ud, udd = np.array([[0.1, -0.3, 0.02]] * 2), np.array([[1.0, 0.5, -0.1]] * 2)
    S = np.array([-1.0, -1.0, 1.0])                      # the Classic's signs (README "Using it with a dVRK")
    qbar = S * u + [0.0, 0.0, -0.0156]                   # LND: insertion offset −(0.4318 − 0.4162) m
    np.testing.assert_allclose(holding_efforts(u, arm), S * arm.holding_forces(qbar), atol=EXACT)
    np.testing.assert_allclose(feedforward_efforts(u, ud, udd, arm), S * arm.feedforward(qbar, S * ud, S * udd),
                               atol=EXACT)
