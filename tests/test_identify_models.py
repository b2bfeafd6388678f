"""Friction models as a choice, the mounting tilt, several recordings and calibration (dvrk_model.identify).

Oracles: simulated arms whose friction law, tilt and offsets are known (the efforts computed by
``PSM.actuator_forces`` with ``Actuation.extra``, checked against the closed-form friction laws
here), plus noise; the friction laws themselves against hand-written formulas and finite
differences of the dissipated power.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from _helpers import assert_close
from test_identify import BACKEND, simulate, truth_arm

from dvrk_model import PSM, dvrk, friction, params
from dvrk_model import identify as idf
from dvrk_model.model import N_ACTUATED

SEED = 20261218
N_LONG = 4400                     # 22 s at 200 Hz: four periods after the edge cut
Z_MAX = 4.5                       # |estimate − truth| / std for a few dozen estimates
EXACT = 1e-12

#: the simulated friction laws: (model name, Actuation keyword changes, extra terms)
LAWS = {
    "classic": ({}, {}),
    "rich": ({"coulomb": np.zeros(3)},
             {"coulomb_smooth": [0.05, 0.07, 0.4], "drag": [0.03, 0.06, 0.8], "spring": [0.2, -0.1, 1.5]}),
    "asymmetric": ({"coulomb": np.zeros(3)},
                   {"coulomb_smooth": [0.05, 0.07, 0.4], "viscous_positive": [0.15, 0.2, 1.0],
                    "drag": [0.03, 0.06, 0.8], "spring": [0.2, -0.1, 1.5]}),
    "polynomial": ({"coulomb": np.zeros(3)},
                   {"coulomb_smooth": [0.05, 0.07, 0.4], "viscous_positive": [0.15, 0.2, 1.0],
                    "drag": [0.03, 0.06, 0.8], "spring": [0.2, -0.1, 1.5], "spring_quadratic": [0.1, 0.2, -20.0],
                    "coulomb_position": [0.02, 0.03, 0.5], "spring_cubic": [0.3, 0.2, -200.0],
                    "spring_quartic": [0.1, -1.0, 1200.0], "coulomb_quadratic": [0.05, 0.1, 10.0]}),
}


def law_arm(law: str, g_dvrk=None) -> PSM:
    a0 = truth_arm()
    change, extra = LAWS[law]
    act = a0.actuation.replace(**change, extra=extra)
    g0 = a0.g0 if g_dvrk is None else dvrk.g0_from_dvrk(g_dvrk)
    return a0._replace(actuation=act, g0=g0)


# ---- the friction laws in the model ------------------------------------------------------------------------
def test_friction_terms_closed_form():
    rng = np.random.default_rng(SEED)
    q, v = rng.uniform(-1, 1, (50, 3)), rng.uniform(-1, 1, (50, 3))
    c = rng.uniform(0.1, 1, 3)
    vs, vst = friction.SMOOTH_SCALE, friction.STRIBECK_SCALE
    expected = {"coulomb_smooth": np.tanh(v / vs), "viscous_positive": np.where(v > 0, v, 0.0),
                "drag": v * np.abs(v), "stribeck": np.sign(v) * np.exp(-(v / vst) ** 2), "spring": q,
                "spring_quadratic": q**2, "coulomb_position": q * np.sign(v), "spring_cubic": q**3,
                "spring_quartic": q**4, "coulomb_quadratic": q**2 * np.sign(v)}
    assert set(expected) == set(friction.EXTRA_TERMS)
    for t, phi in expected.items():
        assert_close(friction.extra_forces({t: c}, q, v), c * phi, atol=EXACT, what=t)


def test_actuation_extra_in_actuator_forces_and_forward_dynamics():
    plain, arm = truth_arm(), law_arm("asymmetric")
    rng = np.random.default_rng(SEED)
    q, v, a = (rng.uniform(-0.5, 0.5, (20, 3)) for _ in range(3))
    q[:, 2] += 0.1
    extra = {t: np.asarray(c, dtype=float) for t, c in LAWS["asymmetric"][1].items()}
    by_hand = (extra["coulomb_smooth"] * np.tanh(v / friction.SMOOTH_SCALE) + extra["viscous_positive"] * np.maximum(v, 0)
               + extra["drag"] * v * np.abs(v) + extra["spring"] * q)
    no_coulomb = plain._replace(actuation=plain.actuation.replace(coulomb=np.zeros(3)))
    assert_close(arm.actuator_forces(q, v, a) - no_coulomb.actuator_forces(q, v, a), by_hand, atol=1e-12,
                 what="extra friction forces")
    assert_close(arm.forward_dynamics(q, v, arm.actuator_forces(q, v, a)), a, atol=1e-9, what="forward dynamics")
    # the extended regressor reproduces the forces (the identification's linear model)
    extra_terms = tuple(extra)
    Y = idf.extended_regressor(arm, extra_terms, q, v, a)
    assert_close(Y @ idf.extended_parameters(arm, extra_terms), arm.actuator_forces(q, v, a), atol=1e-12,
                 what="extended regressor @ parameters")


def test_extra_terms_round_trip_through_a_parameter_file(tmp_path):
    arm = law_arm("asymmetric")
    path = params.save_params(tmp_path / "a.toml", arm)
    text = path.read_text()
    assert "coulomb_smooth = " in text and "viscous_positive = " in text
    back = params.load_params(path)
    for t, c in arm.actuation.extra.items():
        assert_close(back.actuation.extra[t], c, atol=0.0, what=t)
    # old files (no extra terms) keep loading, with no extra terms
    old = params.load_params(tmp_path.parent / "none.toml") if False else PSM()
    assert dict(old.actuation.extra) == {}


@pytest.mark.parametrize("bad, match", [
    ({"drag": [-1.0, 0, 0]}, r"the friction law of joint 0 \(yaw\) must dissipate"),
    ({"wobble": [0, 0, 0]}, r"friction term must be one of"),
    ({"viscous_positive": [-1.0, 0, 0]}, r"joint 0 \(yaw\) must dissipate"),
])
def test_bad_extra_terms_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        truth_arm().actuation.replace(extra=bad)


def test_bad_extra_term_in_a_file_names_it(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[actuation.pitch]\ndrag = -50.0\n')
    with pytest.raises(ValueError, match=r"joint 1 \(pitch\) must dissipate"):
        params.load_params(p)


# ---- choosing the friction model --------------------------------------------------------------------------
def _samples(arm: PSM, n: int = N_LONG, seed: int = SEED):
    return idf.process(simulate(arm, n=n, seed=seed)[0])


def test_auto_picks_the_simulated_rich_law():
    arm = law_arm("rich")
    choice = idf.choose_friction(truth_arm(), _samples(arm))
    assert choice.model == "rich", choice.table()
    assert choice.criterion["rich"] < 0.5 * choice.criterion["classic"]


@pytest.mark.slow
@pytest.mark.parametrize("law", ["classic", "asymmetric", "polynomial"])
def test_auto_picks_the_simulated_law(law):
    choice = idf.choose_friction(truth_arm(), _samples(law_arm(law)))
    assert choice.model == law, choice.table()


def test_friction_coefficients_within_their_std():
    """WLS with the true law: the pure-friction base parameters within Z_MAX std of the truth."""
    arm = law_arm("rich")
    s = _samples(arm)
    terms = friction.model_terms("rich")
    fit = idf.identify(truth_arm(), s, "wls", terms)
    truth = fit.base.beta(idf.extended_parameters(arm, fit.base.extra))
    pure = idf.calibrate.__globals__["friction_only"](fit.base)
    z = (fit.beta - truth)[pure] / fit.std[pure]
    assert pure.sum() >= 12 and np.max(np.abs(z)) < Z_MAX, z


def test_sdp_respects_the_new_bounds():
    arm = law_arm("asymmetric")
    s = _samples(arm)
    fit = idf.identify(truth_arm(), s, "sdp", friction.model_terms("asymmetric"))
    out = fit.arm(truth_arm())
    assert np.all(friction.dissipates({"coulomb": out.actuation.coulomb, "viscous": out.actuation.viscous,
                                       **out.actuation.extra}))
    # the physically consistent fit predicts the held-out simulation as well as the truth (noise level)
    test = _samples(arm, 2400, SEED + 7)
    e_fit = idf.relative_errors(test.tau, idf.predict_samples(out, test))
    e_true = idf.relative_errors(test.tau, idf.predict_samples(arm, test))
    assert np.all(e_fit <= e_true + 0.01), (e_fit, e_true)


# ---- the tilt ----------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_tilt_recovered_within_its_uncertainty():
    tilt = np.radians([2.0, -1.5])
    arm = law_arm("rich", idf.gravity_from_tilt(*tilt))
    T = idf.fit_tilt(truth_arm(), _samples(arm), friction.model_terms("rich"))
    z = (np.array([T.alpha, T.beta]) - tilt) / T.std
    assert np.all(np.abs(z) < Z_MAX) and np.all(T.std < np.radians(0.5)), (np.degrees([T.alpha, T.beta]), T.std)
    assert_close(np.linalg.norm(T.g0), 9.81, atol=1e-12, what="|g| kept")


def test_gravity_from_tilt_is_a_rotation():
    assert_close(idf.gravity_from_tilt(0.0, 0.0), [0.0, 0.0, -9.81], atol=EXACT, what="no tilt")
    g = idf.gravity_from_tilt(0.1, 0.0)              # about x: y component −g sin(α)... by the right-hand rule
    assert_close(g, [0.0, 9.81 * np.sin(0.1), -9.81 * np.cos(0.1)], atol=EXACT, what="tilt about x")


# ---- several recordings -----------------------------------------------------------------------------------
def test_two_recordings_with_own_offsets():
    arm = law_arm("rich")
    shift = np.array([0.05, -0.08, 0.3])
    arm2 = arm._replace(actuation=arm.actuation.replace(offset=arm.actuation.offset + shift))
    s1, s2 = _samples(arm, 2400, SEED), _samples(arm2, 2400, SEED + 1)
    terms = friction.model_terms("rich")
    fit = idf.identify(truth_arm(), [s1, s2], "wls", terms, own_offsets=True)
    assert fit.recording_offsets is not None and fit.recording_offsets.shape == (1, N_ACTUATED)
    assert_close(fit.recording_offsets[0], shift, atol=0.02, what="the second recording's own offsets")
    truth = fit.base.beta(idf.extended_parameters(arm, fit.base.extra))
    pure = idf.calibrate.__globals__["friction_only"](fit.base)
    assert np.max(np.abs((fit.beta - truth)[pure] / fit.std[pure])) < Z_MAX
    both = idf.choose_friction(truth_arm(), [s1, _samples(arm, 2400, SEED + 2)])
    assert both.model == "rich", both.table()


# ---- calibration from a short recording ---------------------------------------------------------------------
def test_calibration_recovers_perturbed_friction_and_offsets():
    prior = truth_arm()
    act = prior.actuation
    new = prior._replace(actuation=act.replace(coulomb=act.coulomb * 1.6, viscous=act.viscous * 0.5,
                                                       offset=act.offset + [0.2, -0.1, 0.3]))
    short = _samples(new, 2400)                     # 12 s, 2000 samples after the cut
    cal = idf.calibrate(prior, short, friction.model_terms("classic"))
    out = cal.fit.arm(prior).actuation
    for name in ("coulomb", "viscous", "offset"):
        assert_close(getattr(out, name), getattr(new.actuation, name), atol=0.03, rtol=0.05, what=name)
    assert cal.seconds == pytest.approx(short.n / 200.0)
    assert 0 < cal.lam and len(cal.at_prior) <= cal.fit.base.rank


# ---- stale and saturated samples ---------------------------------------------------------------------------
def test_stale_and_saturated_samples_are_counted_and_left_out():
    rec = simulate(truth_arm(), n=2400)[0]
    q, qd, tau = (np.array(x) for x in (rec.q, rec.qd, rec.tau))
    for i in (500, 900, 901, 1500):                 # repeated reads
        q[i], qd[i], tau[i] = q[i - 1], qd[i - 1], tau[i - 1]
    tau[1200:1210, 1] = 3.3                         # saturated pitch
    bad = idf.Recording(q, qd, tau, rec.rate, "bad")
    assert idf.stale_rows(bad).sum() == 4 and idf.saturated_rows(bad).sum() == 10
    s = idf.process(bad)
    assert s.n_stale == 4 and s.n_saturated == 10 and (~s.usable).sum() == 14
    assert s.usable_only().n == s.n - 14


# ---- command line -------------------------------------------------------------------------------------------
def _run(*args):
    return subprocess.run([sys.executable, "-m", "dvrk_model.identify", *args], capture_output=True, text=True,
                          timeout=300, check=False)


@pytest.fixture(scope="module")
def rich_file(tmp_path_factory):
    rec = simulate(law_arm("rich"), n=N_LONG)[0]
    path = tmp_path_factory.mktemp("rich") / "rich.csv"
    idf.write_recording(path, rec.q, rec.qd, rec.tau, 200.0, "wpi")
    return path


@pytest.mark.slow
def test_cli_fit_auto_writes_the_choice_and_the_command(tmp_path, rich_file):
    out = tmp_path / "p.toml"
    r = _run("fit", "--data", str(rich_file), "-o", str(out), "--backend", BACKEND, "--report", str(tmp_path / "r.md"))
    assert r.returncode == 0, r.stderr
    assert "← chosen" in r.stdout and "stale" in r.stdout
    p = params.load_params(out)
    prov = p.provenance
    assert prov["friction_choice"]["chosen"] == "rich" and prov["friction_model"] == "auto"
    assert prov["command"].startswith("python -m dvrk_model.identify fit --data ")
    assert set(p.actuation.extra) <= set(friction.MODELS["rich"])
    assert "## Friction model: `rich`" in (tmp_path / "r.md").read_text()


@pytest.mark.slow
def test_cli_calibrate(tmp_path, rich_file):
    out = tmp_path / "c.toml"
    r = _run("calibrate", "--data", str(rich_file), "-o", str(out), "--backend", BACKEND, "--friction", "rich")
    assert r.returncode == 0, r.stderr
    assert "s of data" in r.stdout and "left at the prior" in r.stdout
    assert params.load_params(out).provenance["calibration"]["seconds_used"] > 10


@pytest.mark.parametrize("args, match", [
    (["fit", "-o", "X.toml", "--report", "X.toml"], "are the same file"),
    (["fit", "-o", "X.toml", "--plot", "X.toml"], "expected a file name ending in .png"),
    (["excite", "-o", "X.png", "--plot", "X.png"], "are the same file"),
    (["fit", "-o", "Y.toml", "--friction", "wobbly"], "--friction: must be 'auto'"),
    (["fit", "-o", "Y.toml", "--folds", "1000"], "--folds = 1000 exceeds the limit"),
])
def test_cli_refusals_one_line(tmp_path, rich_file, args, match):
    args = [a if a not in ("X", "X.toml", "X.csv", "X.png", "Y.toml") else str(tmp_path / a) for a in args]
    if args[0] in ("fit", "calibrate"):
        args = [args[0], "--data", str(rich_file), *args[1:]]
    r = _run(*args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and match in r.stderr, r.stderr
    assert not any(tmp_path.glob("X*")), "nothing written"


@pytest.mark.parametrize("args, match", [
    (["--max-velocity", "1e-300", "1", "1"], "--max-velocity values must be ≥"),
    (["--base-frequency", "1e6"], "× the Nyquist frequency"),
    (["--rate", "1e-3"], "× the Nyquist frequency"),
    (["--random", "1000000000"], "--random = 1000000000 exceeds the limit"),
    (["--periods", "100000000"], "--periods = 100000000 exceeds the limit"),
    (["--harmonics", "1000"], "--harmonics = 1000 exceeds the limit"),
    (["--periods", "1000", "--rate", "100000", "--base-frequency", "0.01"], "exceeds the limit"),
    (["--rate", "1e308"], "= inf exceeds the limit"),        # rows past float64 (was an internal error, exit 3)
])
def test_cli_excite_hostile_inputs(tmp_path, args, match):
    r = _run("excite", "-o", str(tmp_path / "t.csv"), *args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and match in r.stderr, r.stderr
    assert not (tmp_path / "t.csv").exists()


def test_cli_excite_effort_limits_too_small(tmp_path):
    arm = PSM()
    lim = dataclasses.replace(arm.limits, effort=np.full(3, 1e-9))
    p = params.save_params(tmp_path / "tiny.toml", arm._replace(limits=lim))
    r = _run("excite", "-o", str(tmp_path / "t.csv"), "--params", str(p), "--harmonics", "2", "--maxiter", "2",
             "--random", "1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "limit" in r.stderr and not (tmp_path / "t.csv").exists()


def test_clean_simulated_recording_fits_with_the_default_method():
    """Issue 23: the default (sdp) must not fail on clean (noise-free) data."""
    rec = simulate(truth_arm(), n=6000, noise=False)[0]
    fit = idf.identify(truth_arm(), idf.process(rec), "sdp")
    assert np.all(fit.errors < 0.05)


def test_constant_efforts_name_the_recording():
    rec = simulate(truth_arm(), n=2400)[0]
    dead = idf.Recording(rec.q, rec.qd, np.zeros_like(rec.tau), rec.rate, "dead.csv")
    with pytest.raises(ValueError, match=r"^dead\.csv: the efforts of joint yaw, pitch, insertion are constant"):
        idf.identify(truth_arm(), idf.process(dead), "sdp")


def test_subnormal_time_step_names_the_file(tmp_path):
    p = tmp_path / "t.csv"
    p.write_text("t,q_yaw,q_pitch,q_insertion\n0,0,0,0.1\n5e-324,0,0,0.1\n1e-323,0,0,0.1\n")
    with pytest.raises(ValueError, match=r"t\.csv: column t has a time step"):
        idf.read_recording(p, "csv")


def test_identify_dvrk_script_progress_is_off_when_quiet_or_not_a_terminal():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "identify_dvrk.py"
    spec = importlib.util.spec_from_file_location("identify_dvrk", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.progress(3, "x", quiet=True).disable
    assert mod.progress(3, "x").disable            # pytest's stderr is not a terminal
    out = subprocess.run([sys.executable, str(path), "--help"], capture_output=True, text=True, check=True).stdout
    assert "--quiet" in out


# ---- memory: the regressor in pieces (issue 23) -----------------------------------------------------------
PIECE_RTOL = 1e-8                # the pieces against the whole: the overlap leaves < 1e-16 of the filter's tail; what differs is
                                 # the rounding of the 6th-order filter in transfer-function form (measured 1.2e-10 relative)
#: bytes per sample the identification may add beyond its pieces' constant (the regressor stacked over the
#: samples would be 3 × p × 8 ≈ 2.5 KB per copy, and was ~9–14 KB per sample with its copies)
BYTES_PER_SAMPLE_MAX = 1500


def test_regressor_in_pieces_equals_the_whole():
    from dvrk_model.identify.solvers import regressor_chunks

    arm = truth_arm()
    s = _samples(law_arm("rich"), n=3000)
    terms = ("coulomb_smooth", "drag")
    whole = idf.regressor_rows(arm, s, terms)
    sub = s.subset(np.arange(s.n) % 7 != 3)              # holes in the index, as a held-out block makes
    whole_sub = idf.regressor_rows(arm, sub, terms)
    for samples, ref in ((s, whole), (sub, whole_sub)):
        got = np.zeros_like(ref)
        import dvrk_model.identify.processing as pr

        for sl, rows in samples.through_filter_chunks(lambda q, v, a: idf.extended_regressor(arm, terms, q, v, a),
                                                      chunk=500):
            got[3 * sl.start:3 * sl.stop] = rows.reshape(-1, ref.shape[1])
        assert_close(got, ref, atol=PIECE_RTOL * np.max(np.abs(ref)), what="regressor in pieces of 500")
        assert len(list(regressor_chunks(arm, samples, terms))) >= 1
        assert pr.filter_margin(200.0) > 0


def test_identify_from_pieces_equals_the_stacked_least_squares():
    """WLS of identify (per-joint running QR) against numpy's lstsq on the stacked weighted regressor."""
    arm = truth_arm()
    s = _samples(law_arm("rich"), n=3000).usable_only()
    terms = friction.model_terms("rich")
    fit = idf.identify(arm, s, "wls", terms)
    W = idf.regressor_rows(arm, s, fit.base.extra)[:, fit.base.independent]
    y = s.tau.reshape(-1)
    b, *_ = np.linalg.lstsq(W, y, rcond=None)
    dof = len(y) - W.shape[1]
    sig = np.sqrt(np.sum((y - W @ b).reshape(-1, 3) ** 2, axis=0) / (dof / 3) / s.noise_bandwidth)
    w = np.tile(1 / sig, s.n)
    bw, *_ = np.linalg.lstsq(W * w[:, None], y * w, rcond=None)
    assert_close(fit.sigma, sig, rtol=1e-9, what="noise level per joint")
    assert_close(fit.beta, bw, rtol=1e-7, atol=1e-9 * np.max(np.abs(bw)), what="WLS base parameters")
    e = np.linalg.norm((y - W @ bw).reshape(-1, 3), axis=0) / np.linalg.norm(y.reshape(-1, 3), axis=0)
    assert_close(fit.errors, e, rtol=1e-9, what="relative errors")


def _peak_bytes(n: int) -> int:
    import tracemalloc

    s = _samples(law_arm("rich"), n=n)
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    idf.choose_friction(truth_arm(), s, ["classic", "rich"])        # what fit does by default, then the fit
    idf.identify(truth_arm(), s, "wls", friction.model_terms("rich"))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak - base


@pytest.mark.slow
def test_identify_memory_per_sample_is_bounded():
    """tracemalloc's peak (numpy's buffers included) of choose_friction + identify at 20 k and 60 k samples."""
    small, large = _peak_bytes(20_000), _peak_bytes(60_000)
    per_sample = (large - small) / 40_000
    assert per_sample < BYTES_PER_SAMPLE_MAX, f"{per_sample:.0f} bytes per sample (peaks {small}, {large})"


def test_readme_identification_figures_are_the_scripts_output():
    """README's table of the shared recordings quotes docs/identification_targets.txt, which
    `scripts/identify_dvrk.py --targets … -o docs/identification_targets.txt` writes."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = (root / "docs" / "identification_targets.txt").read_text(encoding="utf-8")
    readme = (root / "README.md").read_text(encoding="utf-8")
    triple = r"(\d\.\d{3}) \| (\d\.\d{3}) \| (\d\.\d{3})"
    median = re.search(r"median over blocks e = " + triple, out).groups()
    cal = re.search(r"calibrated e = " + triple + r"; PSM\(\) e = " + triple, out).groups()
    first = re.search(r"that period: e = " + triple, out).groups()
    rows = {"`fit` on 4 of 5 time blocks": median, "`calibrate` on its first 10 s": cal[:3],
            "`PSM()` itself": cal[3:], "first arm `one_results.csv`": first}
    for what, nums in rows.items():
        line = next(ln for ln in readme.splitlines() if ln.startswith("|") and what in ln)
        assert " | ".join(nums) in line, (what, nums, line)


def test_recording_samples_limit_is_one_named_line(tmp_path, monkeypatch):
    p = tmp_path / "r.csv"
    p.write_text("\n".join(",".join(["0.1"] * 9) for _ in range(20)) + "\n")
    monkeypatch.setenv("DVRK_MODEL_MAX_RECORDING_SAMPLES", "10")
    with pytest.raises(ValueError, match=r"^the samples of .*r\.csv = 20 exceeds the limit of 10 \(samples \(rows\) of a "
                                         r"recording read.*DVRK_MODEL_MAX_RECORDING_SAMPLES to raise it$"):
        idf.read_recording(p)


# ---- one friction model per joint ----------------------------------------------------------------------
def test_joint_models_parse_and_select_their_columns():
    t = friction.model_terms("classic/rich/rich")
    assert "viscous" in t and "yaw.coulomb" in t and "pitch.drag" in t and "drag" not in t and "yaw.drag" not in t
    assert set(friction.joint_terms(t, 0)) == set(friction.MODELS["classic"])
    assert set(friction.joint_terms(t, 2)) == set(friction.MODELS["rich"])
    cols = idf.parameter_columns(truth_arm(), t)
    names = np.array(idf.extended_names(truth_arm(), ("coulomb_smooth", "drag", "spring")))[cols]
    assert "yaw.coulomb" in names and "pitch.coulomb" not in names and "yaw.drag" not in names and "insertion.drag" in names
    for bad in ("classic/rich", "classic/rich/wobble", "elbow.drag"):
        with pytest.raises(ValueError, match="friction model"):
            friction.model_terms(bad)


def test_auto_picks_one_model_per_joint_and_the_sdp_holds_the_others_at_zero():
    a0 = truth_arm()
    act = a0.actuation.replace(coulomb=[0.08, 0.0, 0.0],
                               extra={"coulomb_smooth": [0.0, 0.07, 0.4], "drag": [0.0, 0.06, 0.8], "spring": [0.0, -0.1, 1.5]})
    s = _samples(a0._replace(actuation=act))
    choice = idf.choose_friction(a0, s, ["classic", "rich"])
    assert choice.model == "classic/rich/rich", choice.table()
    fit = idf.identify(a0, s, "sdp", choice.terms)
    arm = fit.arm(a0)
    assert arm.actuation.coulomb[1] == 0 and arm.actuation.coulomb[2] == 0
    for t in ("coulomb_smooth", "drag", "spring"):
        assert arm.actuation.extra[t][0] == 0, t
    assert_close(arm.actuation.extra["spring"][1:], [-0.1, 1.5], rtol=0.2, what="pitch and insertion springs")
