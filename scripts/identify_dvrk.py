"""Identification results on a recording of a real dVRK Classic PSM (README "Identify your own arm", docs/model.md §11).

Usage::

    python scripts/identify_dvrk.py --data ../shared/data/dvrk-psm-recording/one_results.csv
        [--period 1111] [-o TABLE.md] [--friction-study] [--write-defaults dvrk_model/data/identified_params.toml] [--quiet]
    python scripts/identify_dvrk.py --data .../one_results.csv --targets .../dvrk-psm2-recording/run1.csv

The recording (WPI-AIM's ``one_results.csv``, format ``wpi``, 200 Hz) is read from the path
given; nothing of it is copied anywhere. For each processing (WPI-AIM's, and this package's
default with the regressor filtered like the efforts), each body tree (the notes' five links,
the dVRK tree of ``PSM()``), each friction model (none; Coulomb + viscous + offset; + rotor
inertia) and each method (OLS, WLS, SDP), the script fits the recording without its last period
and reports the relative error per joint ``e_j = ‖τ_j − τ̂_j‖ / ‖τ_j‖`` on the fitted part and
on the held-out last period, the number of base parameters, cond(W_b) and the SDP's solve time.
Then: the package's default parameters without any fit, and the physically consistent SDP fit
of ``PSM()`` on the whole recording — the identified default parameter set, which
``--write-defaults`` writes (with its provenance, not the data).

``--friction-study`` adds friction terms beyond the package's (linear in their coefficients,
fitted by WLS on the same split) to measure what each earns on the held-out period. ``--targets RUN1``
measures issue 21's targets with the defaults of ``identify fit`` and ``calibrate`` (the README's
table). Progress goes to stderr (tqdm), off with ``--quiet`` or when stderr is not a terminal.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from dvrk_model import PSM, dvrk, friction
from dvrk_model._io import atomic_write_text
from dvrk_model import identify as idf
from dvrk_model.links import default_links
from dvrk_model.psm import ACTUATION_TERMS, Actuation

SOURCE = ("WPI-AIM/dvrk_dynamics_identification, data/psm/measured_trajectory/one_results.csv "
          "(Wang et al., RA-L 4(4), 2019)")
PRIOR = ("the representative cylinders of docs/model.md §13 (dvrk_model.links.default_links('dvrk')), zero friction "
         "and rotor inertia; sigma = 0, g0 = the dVRK's (0, 0, -9.81) in its base frame")
PERIOD = 1111                     # samples: one period of the 0.18 Hz excitation at 200 Hz
FRICTION = {"none": (), "c+v+o": ("coulomb", "viscous", "offset"), "c+v+o+armature": ACTUATION_TERMS}
PROCESSING = {"WPI-AIM (Ȳ of the filtered states)": idf.Processing(regressor_filter=False),
              "parallel filtering (default)": idf.Processing()}


def progress(total: int, desc: str, quiet: bool = False):
    """A tqdm bar on stderr: off with --quiet or when stderr is not a terminal (as the package's commands)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="fit", leave=False, disable=True if quiet else None, file=sys.stderr)


def fmt(e: np.ndarray) -> str:
    return " | ".join(f"{x:.3f}" for x in e)


def table(rec: idf.Recording, period: int, bar=None) -> tuple[list[str], dict]:
    lines = [("| processing | bodies | friction | method | rank | cond | fit: yaw | pitch | insertion | "
              "held out: yaw | pitch | insertion | SDP solve [s] (wall) |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    best = {}
    for pname, opt in PROCESSING.items():
        samples = idf.process(rec, opt)
        train, test = samples.subset(slice(0, samples.n - period)), samples.subset(slice(samples.n - period, None))
        for bodies in ("notes", "dvrk"):
            arm = PSM(bodies=bodies, g0=dvrk.g0_from_dvrk())
            for fname, terms in FRICTION.items():
                base = idf.base_parameters(arm, terms)
                for method in idf.METHODS:
                    t0 = time.perf_counter()
                    fit = idf.identify(arm, train, method, terms, base=base)
                    wall = time.perf_counter() - t0
                    held = idf.relative_errors(test.tau, fit.predict(arm, test))
                    st = f"{fit.solve_time:.4f} ({wall:.2f})" if method == "sdp" else "—"
                    lines.append(f"| {pname} | {bodies} | {fname} | {method} | {base.rank} | {fit.cond:.3g} | "
                                 f"{fmt(fit.errors)} | {fmt(held)} | {st} |")
                    best[(pname, bodies, fname, method)] = held
                    if bar is not None:
                        bar.update()
        for label, arm in (("representative cylinders (docs/model.md §13), no fit",
                            PSM(links=default_links("dvrk"), g0=dvrk.g0_from_dvrk())),
                           ("PSM() as installed, no fit", PSM())):
            e_fit = idf.relative_errors(train.tau, idf.predict_samples(arm, train))
            e_held = idf.relative_errors(test.tau, idf.predict_samples(arm, test))
            lines.append(f"| {pname} | dvrk | {label} | — | — | — | {fmt(e_fit)} | {fmt(e_held)} | — |")
    return lines, best


def friction_study(rec: idf.Recording, period: int) -> list[str]:
    """WLS on the dVRK tree with the package's terms plus extra columns (per joint), held-out errors."""
    samples = idf.process(rec)
    arm = PSM(g0=dvrk.g0_from_dvrk())
    base = idf.base_parameters(arm)
    W = idf.regressor_rows(arm, samples)[:, base.independent]
    full = samples.states
    n = samples.n
    y = samples.tau.reshape(-1)

    def columns(feature):            # feature(q̄̇) (N, 3) at every recorded sample → (3 n, 3), filtered like τ
        X = np.zeros((len(full[1]), 3, 3))
        j = np.arange(3)
        X[:, j, j] = feature(full[1])
        if samples.filter is not None:
            X = idf.filter_signal(X.reshape(len(X), -1), samples.rate, *samples.filter).reshape(X.shape)
        return X[samples.index].reshape(-1, 3)

    coulomb = [i for i, lab in enumerate(base.labels) if lab.endswith(".coulomb")]
    studies = {
        "package terms (Coulomb, viscous, offset, armature)": (W, []),
        "+ Coulomb per direction (1 if q̇ > 0)": (W, [lambda v: (v > 0) * 1.0]),
        "+ viscous per direction (q̇ if q̇ > 0)": (W, [lambda v: v * (v > 0)]),
        "+ sqrt-velocity friction sign(q̇) √|q̇|": (W, [lambda v: np.sign(v) * np.sqrt(np.abs(v))]),
        "+ quadratic viscous q̇ |q̇|": (W, [lambda v: v * np.abs(v)]),
        "+ Stribeck sign(q̇) exp(−|q̇|/0.05)": (W, [lambda v: np.sign(v) * np.exp(-np.abs(v) / 0.05)]),
    }
    for vs in (0.01, 0.02, 0.05):
        Wt = W.copy()
        Wt[:, coulomb] = columns(lambda v, vs=vs: np.tanh(v / vs))
        studies[f"tanh(q̇/{vs}) instead of sign(q̇) (same count)"] = (Wt, [])
        studies[f"+ tanh(q̇/{vs}) beside sign(q̇)"] = (W, [lambda v, vs=vs: np.tanh(v / vs)])
    studies["+ viscous per direction + sqrt-velocity friction"] = (
        W, [lambda v: v * (v > 0), lambda v: np.sign(v) * np.sqrt(np.abs(v))])
    lines = [("| friction model (dVRK tree, WLS, parallel filtering) | columns | fit: yaw | pitch | insertion | "
              "held out: yaw | pitch | insertion |"), "|---|---|---|---|---|---|---|---|"]
    tr, te = np.arange(3 * (n - period)), np.arange(3 * (n - period), 3 * n)
    for name, (Wm, extra) in studies.items():
        X = np.hstack([Wm] + [columns(f) for f in extra])
        b, *_ = np.linalg.lstsq(X[tr], y[tr], rcond=None)
        r = (y[tr] - X[tr] @ b).reshape(-1, 3)
        w = np.tile(1 / np.sqrt(np.mean(r**2, axis=0)), n - period)
        b, *_ = np.linalg.lstsq(X[tr] * w[:, None], y[tr] * w, rcond=None)
        e_fit = idf.relative_errors(y[tr].reshape(-1, 3), (X[tr] @ b).reshape(-1, 3))
        e_te = idf.relative_errors(y[te].reshape(-1, 3), (X[te] @ b).reshape(-1, 3))
        lines.append(f"| {name} | {X.shape[1]} | {fmt(e_fit)} | {fmt(e_te)} |")
    return lines


def defaults(rec: idf.Recording, period: int, write: str | None) -> list[str]:
    """The identified default set: SDP on the whole recording for PSM() (dvrk tree, σ = 0, dVRK gravity)."""
    opt = idf.Processing()
    samples = idf.process(rec, opt)
    # the SDP's prior is fixed (the representative cylinders, no friction), not PSM()'s defaults:
    # those become this very result, and regenerating must not depend on it
    arm = PSM(links=default_links("dvrk"), g0=dvrk.g0_from_dvrk(), actuation=Actuation())
    t0 = time.perf_counter()
    fit = idf.identify(arm, samples, "sdp")
    wall = time.perf_counter() - t0
    identified = fit.arm(arm)
    e_all = idf.relative_errors(samples.tau, idf.predict_samples(identified, samples))
    first = samples.subset(slice(0, period))       # README's e_j: the first period after the cut
    last = samples.subset(slice(samples.n - period, None))
    lines = [(f"identified default set: SDP on all {samples.n} processed samples, {fit.base.rank} base parameters, "
              f"cond {fit.cond:.4g}, solve {fit.solve_time:.4f} s (wall {wall:.2f} s, {fit.solver})"),
             f"  whole recording   e = {fmt(e_all)}",
             f"  first period      e = {fmt(idf.relative_errors(first.tau, idf.predict_samples(identified, first)))}",
             f"  last period       e = {fmt(idf.relative_errors(last.tau, idf.predict_samples(identified, last)))}",
             "  bodies: " + ", ".join(f"{b.name} {lk.mass:.3f} kg" for b, lk in zip(identified.bodies, identified.links)),
             "  actuation: " + ", ".join(f"{t} {np.round(getattr(identified.actuation, t), 4).tolist()}"
                                         for t in ACTUATION_TERMS)]
    if write:
        prov = idf.provenance(rec, fit, opt, ACTUATION_TERMS, source=SOURCE,
                              command="python scripts/identify_dvrk.py --data PATH --write-defaults FILE")
        prov["prior"] = PRIOR
        prov["symmetric_links"] = "translating links (pitch_bottom, pitch_top): centre of mass on the link line in the parallelogram plane (my = 0)"
        idf.save_identified(write, identified,
                            "dVRK Classic PSM, identified (physically consistent SDP) from the WPI-AIM recording "
                            "one_results.csv by scripts/identify_dvrk.py", prov)
        lines.append(f"  written to {write}")
    return lines


def _score(arm: PSM, s: idf.Samples, mask: np.ndarray) -> np.ndarray:
    """Issue 21's metric on the processed samples selected by ``mask``: per joint ‖τ − τ̂‖ / ‖τ‖ with τ
    the recorded efforts through the zero-phase 6th-order Butterworth at 5.4 Hz, the 200 samples at each
    end left out (the processing's edge), samples with raw |τ_yaw| or |τ_pitch| > 3.2 N·m (and stale
    rows) left out; τ̂ what ``arm`` predicts (``identify.predict_samples``, filtered like τ)."""
    keep = mask & (s.usable if s.usable is not None else True)
    sub = s.subset(keep)
    return idf.relative_errors(sub.tau, idf.predict_samples(arm, sub))


def _default_fit(arm: PSM, train: idf.Samples) -> tuple[PSM, str]:
    """What ``identify fit`` does by default: friction model by cross-validation, then the SDP."""
    choice = idf.choose_friction(arm, train)
    return idf.identify(arm, train, "sdp", choice.terms).arm(arm), choice.model


def targets(psm1: str | None, psm2: str | None, folds: int = 5, quiet: bool = False) -> list[str]:
    """Issue 21's targets with the defaults of ``identify fit`` and ``identify calibrate`` (see README)."""
    from dvrk_model.identify.calibrate import calibrate

    lines = []
    steps = (folds + 3 if psm2 else 0) + (1 if psm1 else 0)
    bar = progress(steps, "targets", quiet)
    arm0 = PSM(g0=dvrk.g0_from_dvrk())
    if psm2:
        rec = idf.read_recording(psm2, "wpi")
        s = idf.process(rec)
        blocks = idf.time_blocks(s.n, folds)
        errs, models = [], []
        for blk in blocks:
            fitted, model = _default_fit(arm0, s.subset(~blk))
            errs.append(_score(fitted, s, blk))
            models.append(model)
            bar.update()
        errs = np.array(errs)
        full, model = _default_fit(arm0, s)
        bar.update()
        lines += [f"second arm ({Path(psm2).name}): {s.n_stale} stale and {s.n_saturated} saturated samples left out",
                  f"  fit on {folds - 1} of {folds} time blocks, scored on the one left out (the 'other runs' proxy): "
                  f"models chosen {', '.join(models)}",
                  *(f"    block {i + 1}: e = {fmt(e)}" for i, e in enumerate(errs)),
                  f"  median over blocks e = {fmt(np.median(errs, axis=0))}   (target ≤ 0.065 | 0.140 | 0.135)",
                  f"  full fit: friction model {model}"]
        short = idf.Recording(rec.q[:2000], rec.qd[:2000], rec.tau[:2000], rec.rate, "first 2000 rows")
        ss = idf.process(short)
        prior = PSM()
        from dvrk_model.identify.cli import CALIBRATE_FRICTION

        cal = calibrate(prior, ss, friction.model_terms(CALIBRATE_FRICTION))
        calibrated = cal.fit.arm(prior)
        bar.update()
        rest = s.index >= 2000
        e_cal, e_full_rest, e_prior = (_score(a, s, rest) for a in (calibrated, full, prior))
        med = np.median(errs, axis=0)
        lines += [f"  calibrate on the first 2000 rows ({cal.seconds:.1f} s used) from PSM(): friction {CALIBRATE_FRICTION}, "
                  f"λ = {cal.lam:.3g}, {len(cal.at_prior)} of {cal.fit.base.rank} base parameters left at the prior",
                  f"    on rows 2000…end (not seen): calibrated e = {fmt(e_cal)}; PSM() e = {fmt(e_prior)}",
                  f"    ratio to the full fit's held-out median: {fmt(e_cal / med)} (target ≤ 1.10)",
                  f"    (the full fit on the same rows, which it saw: e = {fmt(e_full_rest)})"]
        from dvrk_model.identify.tilt import fit_tilt

        for m in ("classic", model):
            t = fit_tilt(arm0, s, friction.model_terms(m))
            lines.append(f"  tilt with the {m} law: {t.describe()}")
        bar.update()
    if psm1:
        rec = idf.read_recording(psm1, "wpi")
        s = idf.process(rec)
        last = np.arange(s.n) >= s.n - PERIOD
        fitted, model = _default_fit(arm0, s.subset(~last))
        bar.update()
        lines += [f"first arm ({Path(psm1).name}): default fit without the last period (friction {model}), that period: "
                  f"e = {fmt(_score(fitted, s, last))}   (target ≤ 0.029 | 0.111 | 0.127)"]
        from dvrk_model.identify.tilt import fit_tilt

        for m in ("classic", model):
            lines.append(f"  tilt with the {m} law (whole recording): {fit_tilt(arm0, s, friction.model_terms(m)).describe()}")
    bar.close()
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="path to one_results.csv (WPI-AIM format, 200 Hz)")
    p.add_argument("--period", type=int, default=PERIOD, help=f"held-out samples at the end (default {PERIOD})")
    p.add_argument("-o", "--output", help="also write the tables (Markdown) there")
    p.add_argument("--friction-study", action="store_true", help="measure richer friction models")
    p.add_argument("--write-defaults", metavar="FILE", help="write the identified default parameter file")
    p.add_argument("--targets", metavar="PSM2_RUN1", help="issue 21's targets: the second arm's run1.csv "
                   "(and --data, the first arm's recording)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a terminal)")
    args = p.parse_args(argv)
    if args.targets:
        text = "\n".join(targets(args.data, args.targets, quiet=args.quiet))
        print(text)
        if args.output:
            atomic_write_text(args.output, text + "\n")
        return 0
    rec = idf.read_recording(args.data, "wpi")
    n_fits = len(PROCESSING) * 2 * len(FRICTION) * len(idf.METHODS)
    bar = progress(n_fits + 1 + bool(args.friction_study), "identify_dvrk", args.quiet)
    out, _ = table(rec, args.period, bar)
    if args.friction_study:
        out += [""] + friction_study(rec, args.period)
        bar.update()
    out += [""] + defaults(rec, args.period, args.write_defaults)
    bar.update()
    bar.close()
    text = "\n".join(out)
    print(text)
    if args.output:
        atomic_write_text(args.output, text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
