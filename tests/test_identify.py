"""Identification (dvrk_model.identify) on data the package simulates itself.

The oracle is the simulation: a PSM with known parameters (representative bodies, friction,
rotor inertia) driven along a Fourier trajectory, its efforts computed in closed form and
written in the dVRK's conventions, plus measurement noise. Then the same processing and fits
as on a real recording. Independent checks: the analytic states and efforts of the simulation,
the SVD rank and Pinocchio's regressor (for the base parameters), the chi statistics of the
estimates (for the standard deviations), finite differences of the written trajectory (for the
excitation's limits).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from _helpers import EXACT_LOOSE, assert_close, recording

from dvrk_model import PSM, dvrk
from dvrk_model import identify as idf
from dvrk_model.links import default_links, pseudo_inertia
from dvrk_model.model import N_ACTUATED
from dvrk_model.psm import ACTUATION_TERMS, Actuation

SEED = 20261214
RATE = 200.0
N_SIM = 2400                    # 12 s: two periods of 0.18 Hz, 2000 samples after the edge cut
HARMONICS = 4
TRUTH_ACTUATION = Actuation(coulomb=[0.05, 0.07, 0.4], viscous=[0.1, 0.2, 1.2], offset=[0.03, -0.05, 0.1],
                            armature=[0.01, 0.02, 0.3])
NOISE_Q = 2e-6                  # rad, rad, m: encoder-like
NOISE_QD = 5e-5                 # rad/s, m/s: small enough that sign(q̇) is ambiguous only for a sample or two near
                                # the rest points (with 5e-4 those Coulomb mismatches raise the insertion residual to 0.08 N)
NOISE_TAU = np.array([0.01, 0.01, 0.03])   # N·m, N·m, N
BACKEND = "newton-euler"        # the reference evaluator

# tolerances
STATES_RTOL = 3e-4              # processed vs analytic q̄, q̄̇, q̄̈ on noise-free data, relative to each joint's peak
                                # excursion: the edge transient of filtfilt (its default 21-sample odd padding) has
                                # not quite died out 200 samples in (measured 1.1e-4 on q̈, 9e-5 on q̇ from q, 3e-6
                                # on q̇; 1e-7 away from the ends); ripple at ≤ 0.72 Hz ~1e-11, the difference ~1e-8
PREDICT_RTOL = 3e-4             # predicted vs simulated efforts on noise-free data, relative to each joint's peak
REST_VELOCITY = 1e-4            # samples this close to rest are left out of that comparison: sign(q̇) is undefined there
Z_MAX = 4.5                     # |β̂ − β| / std for 26 estimates: P(any > 4.5 | Gaussian) ≈ 2e-4
Z_RMS = (0.3, 2.0)              # the RMS of the z-scores: the stated std neither too small nor inflated
SDP_MARGIN = 0.05               # SDP held-out error ≤ (1 + margin) × OLS's (+ SDP_ATOL)
SDP_ATOL = 1e-3
SOLVER_RTOL = 1e-5              # two solves of the same SDP (Clarabel's tolerances ~1e-8 on a scaled problem)
EIG_RTOL = 1e-3                 # pseudo-inertia eigenvalues ≥ eps (1 − rtol): the solver's tolerance
FD_TRAJ = 2e-3                  # central differences of the written trajectory vs its velocities, relative to the limit


# ---- the simulation ------------------------------------------------------------------------------
def truth_arm(bodies: str = "dvrk") -> PSM:
    """The simulated arm: the representative cylinders (whatever PSM()'s defaults), known friction."""
    return PSM(links=default_links(bodies), bodies=bodies, g0=dvrk.g0_from_dvrk(), actuation=TRUTH_ACTUATION,
               backend=BACKEND)


def simulate(arm: PSM, n: int = N_SIM, seed: int = SEED, noise: bool = True):
    """(Recording, analytic q̄, q̄̇, q̄̈, efforts τ̄ without noise) of a seeded Fourier trajectory."""
    rng = np.random.default_rng(seed)
    lim = idf.ExcitationLimits.of(arm)
    t_dense = np.arange(2000) / (2000 * idf.DEFAULT_BASE_FREQUENCY)
    coef = idf.random_excitation(arm, HARMONICS, idf.DEFAULT_BASE_FREQUENCY, rng, lim, t_dense)
    t = np.arange(n) / RATE
    q, qd, qdd = idf.fourier_trajectory(t, *coef, idf.DEFAULT_BASE_FREQUENCY)
    tau = arm.actuator_forces(q, qd, qdd)
    qv, qdv, _ = dvrk.joints_to_dvrk(q, qd)
    tv = dvrk.efforts_to_dvrk(tau)
    if noise:
        qv = qv + NOISE_Q * rng.standard_normal(qv.shape)
        qdv = qdv + NOISE_QD * rng.standard_normal(qdv.shape)
        tv = tv + NOISE_TAU * rng.standard_normal(tv.shape)
    return idf.Recording(qv, qdv, tv, RATE, "simulated"), q, qd, qdd, tau


@pytest.fixture(scope="module")
def arm() -> PSM:
    return truth_arm()


@pytest.fixture(scope="module")
def noisy(arm):
    return simulate(arm)


@pytest.fixture(scope="module")
def base(arm) -> idf.BaseParameters:
    return idf.base_parameters(arm)


@pytest.fixture(scope="module")
def fits(arm, noisy, base):
    """OLS, WLS and SDP fits on the first 1600 processed samples; the last 400 held out."""
    samples = idf.process(noisy[0])
    train, test = samples.subset(slice(0, 1600)), samples.subset(slice(1600, None))
    return {m: idf.identify(arm, train, m, base=base) for m in idf.METHODS}, train, test


@pytest.fixture(scope="module")
def wpi_file(tmp_path_factory, noisy):
    rec = noisy[0]
    path = tmp_path_factory.mktemp("rec") / "sim.csv"
    idf.write_recording(path, rec.q, rec.qd, rec.tau, RATE, "wpi")
    return path


# ---- processing and prediction ---------------------------------------------------------------------
def test_processing_recovers_the_analytic_states(arm):
    rec, q, qd, qdd, _ = simulate(arm, noise=False)
    s = idf.process(rec)
    assert s.index.tolist() == list(range(idf.DEFAULT_EDGE, N_SIM - idf.DEFAULT_EDGE))

    def check(got, exact, what, centre=False):
        ref = exact[s.index]
        peak = np.max(np.abs(ref - (ref.mean(axis=0) if centre else 0)), axis=0)
        assert_close(got / peak, ref / peak, atol=STATES_RTOL, what=what)

    check(s.qbar, q, "q̄", centre=True)
    check(s.qbar_d, qd, "q̄̇")
    check(s.qbar_dd, qdd, "q̄̈")
    # velocities differentiated from q instead of the measured ones
    check(idf.process(rec, idf.Processing(velocity="differentiated")).qbar_d, qd, "q̄̇ from q")


def test_predict_with_the_true_parameters_gives_the_simulated_efforts(arm):
    from scipy.signal import butter, filtfilt

    rec, _, qd, _, tau = simulate(arm, noise=False)
    expected = dvrk.efforts_to_dvrk(tau)           # the data's own convention
    scale = np.max(np.abs(expected), axis=0)
    edge = idf.DEFAULT_EDGE
    inside = [edge <= i < N_SIM - edge for i in range(N_SIM)]
    # parallel filtering (default): the prediction went through the measurement's filter
    pred = idf.predict(arm, rec)
    assert pred.shape == (N_SIM, N_ACTUATED)
    ok = np.all(np.isfinite(pred), axis=1)
    assert ok.tolist() == inside
    b, a = butter(idf.DEFAULT_ORDER, idf.DEFAULT_CUTOFF, fs=RATE)
    assert_close(pred[ok] / scale, filtfilt(b, a, expected, axis=0)[ok] / scale, atol=PREDICT_RTOL,
                 what="predicted efforts vs the filtered simulated ones")
    # WPI's processing: the efforts at the filtered states
    pred = idf.predict(arm, rec, idf.Processing(regressor_filter=False))
    ok = np.all(np.isfinite(pred), axis=1)
    assert ok.tolist() == inside
    moving = ok & np.all(np.abs(qd) > REST_VELOCITY, axis=1)
    assert_close(pred[moving] / scale, expected[moving] / scale, atol=PREDICT_RTOL,
                 what="predicted efforts (unfiltered) vs the simulated ones")


def test_central_difference_is_fourth_order():
    t = np.arange(400) / RATE
    x = np.sin(3.0 * t)[:, None]
    err = [np.max(np.abs(idf.central_difference(x[::k], RATE / k)[2:-2, 0] - 3 * np.cos(3 * t[::k])[2:-2]))
           for k in (1, 2)]
    assert 12 < err[1] / err[0] < 20                     # halving h divides the error by 2⁴


# ---- base parameters ----------------------------------------------------------------------------
def test_base_parameters_reproduce_the_regressor(arm, base):
    rng = np.random.default_rng(SEED + 1)
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (50, N_ACTUATED))
    qd, qdd = rng.uniform(-2, 2, (2, 50, N_ACTUATED))
    Y = arm.regressor(q, qd, qdd)
    pi = rng.normal(size=len(arm.parameters))
    assert_close(base.columns_of(Y) @ base.beta(pi), Y @ pi, atol=EXACT_LOOSE, what="Y_b E π vs Y π")
    W = Y.reshape(-1, Y.shape[-1])
    assert base.rank == np.linalg.matrix_rank(W) == len(base.labels) == len(base.independent)
    assert base.gap > 1e6
    assert len(set(base.independent) | set(base.dependent)) == len(arm.parameters)


@pytest.mark.parametrize("bodies", ["notes", "dvrk"])
@pytest.mark.parametrize("terms", [(), ACTUATION_TERMS])
def test_rank_equals_pinocchio(bodies, terms):
    """Pinocchio's regressor of the URDF's n-joint reading (mimic tags ignored), projected on the
    actuated joints with the URDF's own mimic multipliers, stacked over random states."""
    pin = pytest.importorskip("pinocchio")
    from dvrk_model.urdf import urdf_string

    arm = truth_arm(bodies)
    text = urdf_string(arm)
    model = pin.buildModelFromXML(text)
    assert model.nq == arm.n, "the n-joint reading has one joint per coupled body"
    # gravity: the URDF's base_link is the dVRK base frame (its comment); the arm's g0 mapped there
    assert "base_link = the dVRK PSM base frame" in text, "waits for urdf.py in the dVRK's joint values"
    model.gravity.linear = dvrk.g0_to_dvrk(arm.g0)
    joints = {j.get("name"): j for j in ET.fromstring(text).iter("joint")}
    names = list(model.names)[1:]
    drivers = [n for n in names if joints[n].find("mimic") is None]
    assert len(drivers) == N_ACTUATED
    Au = np.zeros((arm.n, N_ACTUATED))              # tree joint values = A_u · (driving joint values)
    for k, n in enumerate(names):
        m = joints[n].find("mimic")
        if m is None:
            Au[k, drivers.index(n)] = 1.0
        else:
            assert float(m.get("offset", 0.0)) == 0.0
            Au[k, drivers.index(m.get("joint"))] = float(m.get("multiplier", 1.0))
    lower = np.array([float(joints[n].find("limit").get("lower")) for n in drivers])
    upper = np.array([float(joints[n].find("limit").get("upper")) for n in drivers])
    rng = np.random.default_rng(SEED + 2)
    data = model.createData()
    rows = []
    for _ in range(idf.BASE_STATES):
        u, ud, udd = rng.uniform(lower, upper), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        Y = Au.T @ np.array(pin.computeJointTorqueRegressor(model, data, Au @ u, Au @ ud, Au @ udd))
        act = np.zeros((N_ACTUATED, N_ACTUATED * len(terms)))
        for j in range(N_ACTUATED):
            cols = {"coulomb": np.sign(ud[j]), "viscous": ud[j], "offset": 1.0, "armature": udd[j]}
            act[j, j * len(terms):(j + 1) * len(terms)] = [cols[t] for t in terms]
        rows.append(np.hstack([Y, act]))
    pin_rank = np.linalg.matrix_rank(np.vstack(rows))
    assert idf.base_parameters(arm, terms).rank == pin_rank


def test_labels_name_what_is_lumped(base, arm):
    assert "insertion.m" in base.labels                       # alone: its gravity and inertia along insertion
    assert "pitch_bottom.my + pitch_top.my" in base.labels    # two long links that translate together
    # every label is the row of E it names: parse it back
    names = arm.parameter_names
    for lab, row in zip(base.labels, base.E):
        parsed = np.zeros(len(names))
        for sign, coef, name in re.findall(r"(^−?|[+−]) ?(?:([0-9.e+-]+)·)?([a-z_]+\.\w+)", lab):
            parsed[names.index(name)] = (-1.0 if "−" in sign else 1.0) * (float(coef) if coef else 1.0)
        assert_close(parsed, row, rtol=1e-5, atol=0.0, what=f"label {lab!r}")


# ---- fits -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["ols", "wls"])
def test_least_squares_recovers_base_parameters_within_their_std(fits, base, arm, method):
    fit = fits[0][method]
    z = (fit.beta - base.beta(arm.parameters)) / fit.std
    assert np.max(np.abs(z)) < Z_MAX, f"worst: {base.labels[int(np.argmax(np.abs(z)))]} at z = {np.max(np.abs(z)):.2f}"
    rms = float(np.sqrt(np.mean(z**2)))
    assert Z_RMS[0] < rms < Z_RMS[1], f"RMS z-score {rms:.3f}: the stated standard deviations are off"
    assert fit.rank == base.rank and np.isfinite(fit.cond)


def test_wls_weights_are_the_noise_levels(fits):
    fit = fits[0]["wls"]
    # σ_j estimates the simulated noise (within 20 %: 2000 filtered samples, ~100 independent ones)
    assert_close(fit.sigma, NOISE_TAU, rtol=0.2, atol=0.0, what="σ_j")
    assert_close(fit.weights, 1 / fit.sigma, rtol=1e-12, atol=0.0, what="weights")


def test_sdp_is_physically_consistent_and_predicts_as_ols(fits, arm):
    fit_set, _, test = fits
    sdp, ols = fit_set["sdp"], fit_set["ols"]
    pi = sdp.parameters
    nb = 10 * arm.n
    eig = np.linalg.eigvalsh(pseudo_inertia(pi[:nb].reshape(arm.n, 10)))
    assert np.min(eig) >= idf.PSEUDO_INERTIA_EPS * (1 - EIG_RTOL)
    act = Actuation.from_parameters(pi[nb:])
    assert np.all(act.coulomb >= 0) and np.all(act.viscous >= 0) and np.all(act.armature >= 0)
    identified = sdp.arm(arm)                       # LinkInertial's own checks accept every body
    e_sdp = idf.relative_errors(test.tau, idf.predict_samples(identified, test))
    e_ols = idf.relative_errors(test.tau, ols.predict(arm, test))
    assert np.all(e_sdp <= (1 + SDP_MARGIN) * e_ols + SDP_ATOL), (e_sdp, e_ols)
    assert_close(sdp.beta, sdp.base.beta(identified.parameters), atol=EXACT_LOOSE, what="β of the identified arm")
    assert sdp.solve_time > 0
    with pytest.raises(ValueError, match="base parameters only"):
        ols.arm(arm)


def test_fit_without_friction_leaves_it_zero(arm, fits):
    _, train, _ = fits
    fit = idf.identify(arm, train, "sdp", ())
    assert np.all(fit.parameters[10 * arm.n:] == 0)
    full = fits[0]["sdp"]
    assert np.all(fit.errors > full.errors)           # the simulated arm has friction


# ---- bad data -------------------------------------------------------------------------------------
def _write(path, text):
    path.write_text(text)
    return path


def test_wrong_column_count(tmp_path):
    row = ",".join(["0.1"] * 20)
    with pytest.raises(ValueError, match=r"3·k columns.*got 20"):
        idf.read_recording(_write(tmp_path / "a.csv", (row + "\n") * 5))
    row21 = ",".join(["0.1"] * 21)
    with pytest.raises(ValueError, match=r"line 3 has 20 comma-separated fields; expected 21"):
        idf.read_recording(_write(tmp_path / "b.csv", f"{row21}\n{row21}\n{row}\n"))
    with pytest.raises(ValueError, match="missing q_insertion"):
        idf.read_recording(_write(tmp_path / "c.csv", "t,q_yaw,q_pitch\n0,1,2\n"), "csv")
    with pytest.raises(ValueError, match=r"line 2: 'x' is not a number"):
        idf.read_recording(_write(tmp_path / "d.csv", f"{row21}\n{row21[:-4]},x\n"))


def test_nan_rows(tmp_path, noisy):
    rec = noisy[0]
    tau = rec.tau.copy()
    tau[[10, 11]] = np.nan
    path = idf.write_recording(tmp_path / "nan.csv", rec.q, rec.qd, tau, RATE, "wpi")
    with pytest.raises(ValueError, match=r"tau has non-finite values .* samples 10, 11"):
        idf.read_recording(path)


def test_too_few_samples(arm, noisy, base):
    rec = noisy[0]
    short = idf.Recording(rec.q[:300], rec.qd[:300], rec.tau[:300], RATE, "short")
    with pytest.raises(ValueError, match="300 samples is too few"):
        idf.process(short)
    s = idf.process(idf.Recording(rec.q[:600], rec.qd[:600], rec.tau[:600], RATE, "short"))
    with pytest.raises(ValueError, match="too few to fit 26 base parameters"):
        idf.identify(arm, s, "ols", base=base)


def test_rate_mismatch(tmp_path, noisy, wpi_file):
    with pytest.raises(ValueError, match=r"rate 100 Hz does not match the data.*at 200"):
        idf.process(idf.read_recording(wpi_file, rate=100.0))
    rec = noisy[0]
    path = idf.write_recording(tmp_path / "t.csv", rec.q, rec.qd, rec.tau, RATE, "csv")
    with pytest.raises(ValueError, match="contradicts column t"):
        idf.read_recording(path, "csv", rate=150.0)
    assert idf.read_recording(path, "csv").rate == pytest.approx(RATE, rel=1e-9)


def test_constant_trajectory(arm, base):
    n = 1000
    q = np.tile([0.1, -0.2, 0.1], (n, 1))
    rec = idf.Recording(q, np.zeros((n, 3)), np.ones((n, 3)), RATE, "still")
    with pytest.raises(ValueError, match="does not excite the arm: joint yaw .*pitch .*insertion"):
        idf.identify(arm, idf.process(rec), "ols", base=base)


def test_one_still_joint_is_named(arm, noisy, base):
    rec = noisy[0]
    q = rec.q.copy()
    q[:, 1] = -0.2
    qd = rec.qd.copy()
    qd[:, 1] = 0.0
    with pytest.raises(ValueError, match=r"joint pitch \(spans [0-9.e-]+ rad\) does not move"):
        idf.identify(arm, idf.process(idf.Recording(q, qd, rec.tau, RATE, "x")), "ols", base=base)


def test_poor_excitation_warns(arm, base):
    rec, *_ = simulate(arm, noise=True, seed=SEED + 7)
    # pitch shrunk to 10 % of its excursion about its mean: cond 1.8e6 with unit-norm columns (26 base parameters
    # still identifiable)
    q, qd = rec.q.copy(), rec.qd.copy()
    mean = q[:, 1].mean()
    q[:, 1], qd[:, 1] = mean + 0.1 * (q[:, 1] - mean), 0.1 * qd[:, 1]
    with pytest.warns(idf.IdentificationWarning, match=r"badly conditioned \(cond [0-9.e+]+ > 1e\+06\)"):
        idf.identify(arm, idf.process(idf.Recording(q, qd, rec.tau, RATE, "small")), "ols", base=base)
    # 1 % of everything: cond ~1e12, not every base parameter is identifiable any more
    mean = rec.q.mean(axis=0)
    tiny = idf.Recording(mean + 0.01 * (rec.q - mean), 0.01 * rec.qd, rec.tau, RATE, "tiny")
    with pytest.raises(ValueError, match=r"does not excite the arm: the data's base regressor has rank \d+ < 26"):
        idf.identify(arm, idf.process(tiny), "ols", base=base)


# ---- excitation -----------------------------------------------------------------------------------
def test_excitation_lowers_cond_and_keeps_every_limit(tmp_path):
    arm = PSM(g0=dvrk.g0_from_dvrk(), actuation=TRUTH_ACTUATION)      # the default backend: fast
    exc = idf.optimise_excitation(arm, harmonics=3, n_random=3, maxiter=15, seed=SEED)
    assert exc.cond < np.min(exc.random_cond)
    rate = 100.0
    path = idf.write_excitation(tmp_path / "traj.csv", exc, rate=rate, periods=1)
    rec = idf.read_recording(path, "csv")           # the playback file is a csv recording
    assert rec.rate == pytest.approx(rate, rel=1e-9) and rec.tau is None
    # dVRK limits, straight from the dVRK's numbers, less the margin
    span = dvrk.DVRK_UPPER - dvrk.DVRK_LOWER
    m = idf.DEFAULT_MARGIN * span
    assert np.all(rec.q >= dvrk.DVRK_LOWER + m - 1e-12) and np.all(rec.q <= dvrk.DVRK_UPPER - m + 1e-12)
    vmax, amax = np.array(idf.DEFAULT_MAX_VELOCITY), np.array(idf.DEFAULT_MAX_ACCELERATION)
    assert np.all(np.abs(rec.qd) <= vmax)
    # the file's velocities are the derivative of its positions; accelerations by differences
    h = 1 / rate
    fd_v = (rec.q[2:] - rec.q[:-2]) / (2 * h)
    assert_close(fd_v / vmax, rec.qd[1:-1] / vmax, atol=FD_TRAJ, what="velocities vs differences of positions")
    fd_a = (rec.qd[2:] - rec.qd[:-2]) / (2 * h)
    assert np.all(np.abs(fd_a) <= amax * (1 + FD_TRAJ))
    # starts and ends at rest
    assert_close(rec.qd[0], np.zeros(3), atol=1e-12, what="velocity at t = 0")
    # efforts the model predicts along the file's motion, within the effort limits less the margin
    qbar, qbar_d, _ = dvrk.joints_from_dvrk(rec.q, rec.qd)
    qbar_dd = dvrk.joints_from_dvrk(rec.q, rec.qd, np.vstack([fd_a[:1], fd_a, fd_a[-1:]]))[2]
    tau = arm.actuator_forces(qbar, qbar_d, qbar_dd)
    assert np.all(np.abs(tau) <= arm.limits.effort * (1 - idf.DEFAULT_MARGIN) * (1 + FD_TRAJ))
    assert all(np.all(r <= 1.0) for r in exc.ratios.values())


def test_random_excitation_within_limits():
    arm = PSM(bodies="notes", backend=BACKEND)
    lim = idf.ExcitationLimits.of(arm)
    t = np.arange(4000) / (4000 * 0.2)
    q0, a, b = idf.random_excitation(arm, 3, 0.2, np.random.default_rng(SEED), lim, t)
    q, qd, qdd = idf.fourier_trajectory(t, q0, a, b, 0.2)
    assert lim.within(arm, q, qd, qdd)
    r = lim.ratios(arm, q, qd, qdd)
    assert np.all(np.max(np.stack([r["position"], r["velocity"], r["acceleration"]]), axis=0) > 0.999) or \
        np.max(r["effort"]) > 0.999                 # each joint uses one of its limits fully (or the efforts do)


# ---- command line ---------------------------------------------------------------------------------
def _run(*args):
    return subprocess.run([sys.executable, "-m", "dvrk_model.identify", *args], capture_output=True, text=True,
                          timeout=120, check=False)


def test_cli_fit_writes_a_parameter_file_load_params_reads(tmp_path, wpi_file, fits, arm):
    from dvrk_model import params

    out = tmp_path / "arm.toml"
    r = _run("fit", "--data", str(wpi_file), "-o", str(out), "--backend", BACKEND, "--hold-out", "400",
             "--report", str(tmp_path / "r.md"), "--friction", "classic")
    assert r.returncode == 0, r.stderr
    assert "held-out data" in r.stdout and "base parameters" in r.stdout and out.exists()
    assert (tmp_path / "r.md").read_text().startswith("# Identification of sim.csv")
    if "actuation" not in getattr(params, "TOP_KEYS", ()):
        pytest.skip("waits for the parameter-file format with bodies and [actuation] (params.py)")
    loaded = params.load_params(out)
    assert loaded.n == arm.n and loaded.body_set == "dvrk"
    assert loaded.provenance["recording"] == "sim.csv" and loaded.provenance["method"] == "sdp"
    # the same problem in the library: the 1600 samples before the held-out 400, PSM()'s prior
    train = fits[1]
    sdp = idf.identify(PSM(g0=dvrk.g0_from_dvrk(), backend=BACKEND), train, "sdp")
    assert_close(sdp.base.beta(loaded.parameters), sdp.beta, rtol=SOLVER_RTOL, atol=1e-9, what="β of the file")


def test_cli_predict_contract(tmp_path, wpi_file, noisy, arm):
    out = tmp_path / "pred.csv"
    r = _run("predict", "--data", str(wpi_file), "-o", str(out), "--backend", BACKEND)
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0] == "yaw,pitch,insertion"
    assert len(lines) == N_SIM + 1
    edge = idf.DEFAULT_EDGE
    for i, ln in enumerate(lines[1:]):
        if edge <= i < N_SIM - edge:
            assert all(f != "" for f in ln.split(",")), f"sample {i} has no value"
        else:
            assert ln == ",,", f"sample {i}: {ln!r}"
    got = np.array([[float(x) for x in ln.split(",")] for ln in lines[1 + edge:N_SIM + 1 - edge]])
    expected = idf.predict(PSM(backend=BACKEND), idf.read_recording(wpi_file))[edge:N_SIM - edge]
    assert_close(got, expected, atol=1e-12, what="predict CLI vs predict()")


def test_cli_bad_input_is_one_line_exit_2(tmp_path):
    bad = _write(tmp_path / "bad.csv", ",".join(["1"] * 20) + "\n")
    r = _run("fit", "--data", str(bad), "-o", str(tmp_path / "x.toml"), "--backend", BACKEND)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "3·k columns" in r.stderr
    r = _run("fit", "--data", str(bad), "-o", str(tmp_path / "x.toml"), "--method", "magic")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_cli_excite(tmp_path):
    out = tmp_path / "traj.csv"
    r = _run("excite", "--harmonics", "2", "--maxiter", "3", "--random", "2", "--periods", "2", "-o", str(out),
             "--base-frequency", "0.25")
    assert r.returncode == 0, r.stderr
    assert "random Fourier trajectories" in r.stdout
    rec = idf.read_recording(out, "csv")
    assert rec.n == int(2 / 0.25 * idf.WPI_RATE) + 1


# ---- the identified default parameters (need the real recording, which is not in the repository) ----------
RECORDING = recording("dvrk-psm-recording/one_results.csv")
IDENTIFIED = Path(idf.__file__).resolve().parent.parent / "data" / idf.IDENTIFIED_FILE
TARGETS = np.array([0.070, 0.150, 0.175])       # issue 12: held-out e_j of a physically consistent fit
#: the SDP re-solved on the same data: an interior-point optimum agrees to its tolerance relative to the problem's
#: scale, not per component (a small base parameter moved 1.2e-7 of its 0.003 between cvxpy 1.9.3 and 1.9.4)
REGENERATE_RTOL = 1e-6


def _identified_or_skip():
    if not RECORDING.exists():
        pytest.skip(f"the dVRK recording is not here ({RECORDING}); it is not part of the repository")
    if not IDENTIFIED.exists():
        pytest.skip(f"{IDENTIFIED.name} has not been generated (scripts/identify_dvrk.py --write-defaults)")
    from dvrk_model import params

    if "actuation" not in getattr(params, "TOP_KEYS", ()):
        pytest.skip("waits for the parameter-file format with bodies and [actuation] (params.py)")
    return params.load_params(IDENTIFIED)


def test_identified_defaults_predict_the_recording():
    """The defaults' structure and method (dVRK tree, four actuation terms, SDP), fitted on the recording
    without its last period, predict that held-out period within the issue's targets; the stored
    defaults (fitted on all of it) predict it too."""
    arm = _identified_or_skip()
    assert arm.body_set == "dvrk" and arm.geometry.sigma == 0.0
    assert_close(arm.g0, dvrk.g0_from_dvrk(), atol=1e-15, what="g0: the dVRK's gravity")
    samples = idf.process(idf.read_recording(RECORDING))
    fit_part, last = samples.subset(slice(0, samples.n - 1111)), samples.subset(slice(samples.n - 1111, None))
    from dvrk_model import Actuation, PSM
    from dvrk_model.links import default_links

    prior = PSM(links=default_links("dvrk"), g0=dvrk.g0_from_dvrk(), actuation=Actuation(), backend="newton-euler")
    held_out = idf.identify(prior, fit_part, "sdp").arm(prior)
    e = idf.relative_errors(last.tau, idf.predict_samples(held_out, last))
    assert np.all(e <= TARGETS), e
    e_defaults = idf.relative_errors(last.tau, idf.predict_samples(arm, last))
    assert np.all(e_defaults <= TARGETS), e_defaults


def test_identified_defaults_regenerate(tmp_path):
    stored = _identified_or_skip()
    import runpy

    script = runpy.run_path(str(Path(__file__).resolve().parents[1] / "scripts" / "identify_dvrk.py"))
    out = tmp_path / IDENTIFIED.name
    script["defaults"](idf.read_recording(RECORDING), 1111, str(out))
    from dvrk_model import params

    again = params.load_params(out)
    samples = idf.process(idf.read_recording(RECORDING))
    base = idf.base_parameters(stored)
    beta = base.beta(stored.parameters)
    assert_close(base.beta(again.parameters), beta, rtol=REGENERATE_RTOL, atol=REGENERATE_RTOL * np.abs(beta).max(),
                 what="base parameters of the regenerated defaults")
    assert_close(idf.predict_samples(again, samples), idf.predict_samples(stored, samples), atol=1e-6,
                 what="predictions of the regenerated defaults")


def test_sdp_without_cvxpy_says_how_to_install(monkeypatch, fits, arm, base):
    monkeypatch.setitem(sys.modules, "cvxpy", None)          # import cvxpy → ModuleNotFoundError
    with pytest.raises(ValueError, match=r"needs the Python package 'cvxpy' \(pip install 'dvrk-model\[identify\]'\)"):
        idf.identify(arm, fits[1], "sdp", base=base)
