"""The command line ``python -m dvrk_model.identify {fit, predict, excite, calibrate}``.

``fit`` and ``calibrate`` take one or several recordings (``--data A --data B``, each processed on
its own), choose the friction model by cross-validation unless told (``--friction auto``, the
default), and write a parameter file whose provenance records the real command line, the friction
model and its scores, the tilt if identified, and the stale and saturated samples left out.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import dvrk, friction
from ..model import ACTUATED, N_ACTUATED
from ..psm import PSM
from ._common import (
    CSV_COLUMNS, CSV_TAU, DEFAULT_CUTOFF, DEFAULT_EDGE, DEFAULT_ORDER, FORMATS, METHODS, PSEUDO_INERTIA_EPS,
    SATURATION, SDP_REGULARIZATION, WPI_RATE, IdentificationWarning)
from .base import extended_parameters
from .excitation import (
    DEFAULT_BASE_FREQUENCY, DEFAULT_HARMONICS, DEFAULT_MARGIN, DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY,
    DEFAULT_PERIODS, optimise_excitation, write_excitation)
from .frictions import CV_FOLDS, FrictionChoice, choose_friction
from .prediction import predict, predict_samples, write_prediction
from .processing import Processing, Samples, filter_signal, process, saturated_rows, stale_rows
from .recordings import Recording, read_recording
from .report import fit_summary, fit_table, plot_excitation, plot_fit, provenance, save_identified, write_report
from .solvers import Fit, _sdp, identify, joint_factors, regularization_scale, relative_errors

PROG = "python -m dvrk_model.identify"
#: calibrate's friction model unless told: ``fit --friction auto``'s choice on the second arm
#: (position polynomials up to q̄⁴ on pitch and insertion) with yaw's velocity law only (``asymmetric``):
#: a 10 s recording covers less of each joint's range, and yaw's position terms are the ones that
#: extrapolate worst outside it. Measured (README) on the second arm's rows 2000… after calibrating on
#: rows 0…2000 — which is also how this default was picked among four, so it is tuned on that run:
#: position 0.049 / 0.149 / 0.144, polynomial 0.058 / 0.118 / 0.112, position/polynomial/polynomial
#: 0.079 / 0.123 / 0.115, asymmetric/polynomial/polynomial 0.047 / 0.102 / 0.114. The cross-validation
#: of a 10 s recording is too noisy to choose (it picks poorer laws there).
CALIBRATE_FRICTION = "asymmetric/polynomial/polynomial"


def _friction_arg(text: str) -> str:
    if text == "auto":
        return text
    try:
        friction.model_terms(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"must be 'auto', {str(exc).split('must be ', 1)[1]}") from None
    return text


def _terms_arg(text: str) -> tuple[str, ...]:
    try:
        return friction.model_terms(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_data(p: argparse.ArgumentParser, several: bool = False) -> None:
    from .._cli import finite_float, nonneg_int, positive_float

    if several:
        p.add_argument("--data", required=True, metavar="FILE", action="append",
                       help="a recording (dVRK conventions); repeat for several (each processed on its own)")
    else:
        p.add_argument("--data", required=True, metavar="FILE", help="the recording (dVRK conventions)")
    p.add_argument("--format", choices=FORMATS, default="wpi",
                   help="wpi: no header, positions, velocities, efforts (3·k columns, e.g. 9 or 21), 200 Hz unless "
                        f"--rate; csv: a header naming {', '.join(CSV_COLUMNS)} (default wpi)")
    p.add_argument("--rate", type=positive_float, default=None, metavar="HZ",
                   help="sampling rate (default: 200 Hz for wpi; the t column for csv)")
    p.add_argument("--order", type=nonneg_int, default=DEFAULT_ORDER,
                   help=f"Butterworth order, applied forwards and backwards (default {DEFAULT_ORDER})")
    p.add_argument("--cutoff", type=finite_float, default=DEFAULT_CUTOFF, metavar="HZ",
                   help=f"low-pass cutoff; 0 = no filter (default {DEFAULT_CUTOFF:g} Hz)")
    p.add_argument("--edge", type=nonneg_int, default=DEFAULT_EDGE,
                   help=f"samples dropped at each end after filtering (default {DEFAULT_EDGE})")
    p.add_argument("--velocity", choices=("measured", "differentiated"), default="measured",
                   help="q̇ from the velocity columns or by differentiating q (default measured)")
    p.add_argument("--saturation", type=finite_float, default=SATURATION, metavar="NM",
                   help=f"samples with raw |τ_yaw| or |τ_pitch| above this are saturated and left out; 0 = keep all "
                        f"(default {SATURATION:g} N·m)")
    _add_arm(p)
    p.add_argument("--no-regressor-filter", dest="regressor_filter", action="store_false",
                   help="WPI-AIM's processing: the regressor (and predicted efforts) of the filtered states, not "
                        "filtered themselves (default: filtered like the efforts, parallel filtering)")
    _add_backend(p)


def _add_backend(p: argparse.ArgumentParser) -> None:
    from ..backends import BACKENDS

    p.add_argument("--backend", choices=BACKENDS, default="auto", help="dynamics backend (default auto)")


def _add_model(p: argparse.ArgumentParser, default_friction: str = friction.DEFAULT_MODEL) -> None:
    from .._cli import nonneg_int

    p.add_argument("--friction", type=_friction_arg, default=default_friction, metavar="MODEL",
                   help=f"friction model: auto (chosen by cross-validation over time blocks, among the models and one "
                        f"model per joint), one of {', '.join(friction.MODELS)}, one per joint as YAW/PITCH/INSERTION "
                        f"(e.g. position/polynomial/polynomial), or a comma-separated list of terms of "
                        f"{', '.join(friction.TERMS)} (default {default_friction})")
    p.add_argument("--terms", type=_terms_arg, default=None, help="the same as --friction with a list of terms (kept "
                   "for old command lines)")
    p.add_argument("--folds", type=nonneg_int, default=CV_FOLDS,
                   help=f"time blocks of the cross-validations (default {CV_FOLDS})")
    p.add_argument("--source", default="", help="where the recording comes from (recorded in the file's provenance)")
    p.add_argument("--report", metavar="REPORT.md", help="write a Markdown report")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of the table")


def _parser() -> argparse.ArgumentParser:
    from .._cli import OneLineParser, finite_float, nonneg_int, positive_float

    top = OneLineParser(prog=PROG, description="Identify the PSM's dynamics from dVRK recordings: fit parameters, "
                        "calibrate a prior to a short recording, predict efforts, design an excitation trajectory.")
    sub = top.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    f = sub.add_parser("fit", help="fit the parameters to recordings and write a parameter file")
    _add_data(f, several=True)
    f.add_argument("-o", "--output", required=True, metavar="PARAMS.toml", help="parameter file to write")
    f.add_argument("--method", choices=METHODS, default="sdp",
                   help="ols, wls (per-joint noise weights) or sdp (physically consistent; default). The file holds "
                        "standard parameters, which must be physically consistent: for ols/wls it holds those "
                        "nearest the least-squares fit in the data's metric (the sdp of the same residual)")
    f.add_argument("--bodies", choices=("dvrk", "notes"), default=None,
                   help="body tree fitted (default: that of --params, else dvrk)")
    f.add_argument("--params", metavar="FILE", help="start from this parameter file (geometry, g0, limits; its "
                   "parameters are the prior of the sdp); default: PSM() with the dVRK's gravity")
    f.add_argument("--tilt", action="store_true", help="identify the mounting tilt (gravity's direction, two angles) too")
    f.add_argument("--own-offsets", action="store_true", help="each recording after the first gets its own offsets")
    f.add_argument("--hold-out", type=nonneg_int, default=0, metavar="N",
                   help="leave the last N processed samples (of the last recording) out of the fit and report their "
                        "error (default 0)")
    f.add_argument("--plot", metavar="FIT.png", help="plot measured vs predicted efforts")
    _add_model(f)

    c = sub.add_parser("calibrate", help="calibrate a prior parameter file to a short recording of a new arm")
    _add_data(c, several=True)
    c.add_argument("-o", "--output", required=True, metavar="PARAMS.toml", help="parameter file to write")
    c.add_argument("--params", metavar="PRIOR.toml", help="the prior (default: PSM()'s identified parameters)")
    _add_model(c, CALIBRATE_FRICTION)

    pr = sub.add_parser("predict", help="predict the efforts of a recorded motion")
    _add_data(pr)
    pr.add_argument("--params", metavar="PARAMS.toml", help="parameter file (default: the package's defaults, PSM())")
    pr.add_argument("-o", "--output", required=True, metavar="PRED.csv",
                    help="csv: header yaw,pitch,insertion, one line per input sample (dVRK convention; "
                         "empty fields where the processing gives no value)")

    e = sub.add_parser("excite", help="optimise a Fourier excitation trajectory")
    e.add_argument("--periods", type=nonneg_int, default=DEFAULT_PERIODS, help=f"periods written (default {DEFAULT_PERIODS})")
    e.add_argument("--harmonics", type=nonneg_int, default=DEFAULT_HARMONICS,
                   help=f"harmonics per joint, ≥ 2 (default {DEFAULT_HARMONICS})")
    e.add_argument("--base-frequency", type=positive_float, default=DEFAULT_BASE_FREQUENCY, metavar="HZ",
                   help=f"base frequency (default {DEFAULT_BASE_FREQUENCY:g} Hz)")
    e.add_argument("--rate", type=positive_float, default=WPI_RATE, metavar="HZ",
                   help=f"sample rate of the file written (default {WPI_RATE:g} Hz)")
    e.add_argument("--params", metavar="PARAMS.toml", help="model whose efforts must stay within the limits "
                   "(default: the package's defaults, PSM())")
    e.add_argument("--bodies", choices=("dvrk", "notes"), default=None, help="body tree (default: that of the model)")
    e.add_argument("--max-velocity", type=positive_float, nargs=3, default=DEFAULT_MAX_VELOCITY,
                   metavar=("YAW", "PITCH", "INS"), help="rad/s, rad/s, m/s (default %(default)s)")
    e.add_argument("--max-acceleration", type=positive_float, nargs=3, default=DEFAULT_MAX_ACCELERATION,
                   metavar=("YAW", "PITCH", "INS"), help="rad/s², rad/s², m/s² (default %(default)s)")
    e.add_argument("--margin", type=finite_float, default=DEFAULT_MARGIN,
                   help=f"fraction of each position range and effort limit kept free (default {DEFAULT_MARGIN:g})")
    e.add_argument("--seed", type=nonneg_int, default=0, help="seed of the random starts (default 0)")
    e.add_argument("--random", type=nonneg_int, default=10, help="random trajectories compared (default 10)")
    e.add_argument("--maxiter", type=nonneg_int, default=100, help="optimiser iterations (default 100)")
    _add_arm(e)
    e.add_argument("-o", "--output", required=True, metavar="TRAJ.csv", help="trajectory file to write")
    _add_backend(e)
    e.add_argument("--plot", metavar="TRAJ.png", help="plot one period")
    return top


def _add_arm(p: argparse.ArgumentParser) -> None:
    """``--arm``, ``--tool``, ``--tool-length`` (the shared arguments; ``--params`` is each command's own)."""
    from .._cli import add_arm_arguments

    add_arm_arguments(p, params=False)


def _processing(args: argparse.Namespace, arm: PSM) -> Processing:
    return Processing(order=args.order, cutoff=None if args.cutoff == 0 else args.cutoff, edge=args.edge,
                      velocity=args.velocity, tool=args.tool, regressor_filter=args.regressor_filter,
                      saturation=None if args.saturation == 0 else args.saturation,
                      tool_length=args.tool_length, arm=arm)


def _load(args: argparse.Namespace, bodies: str | None = None) -> PSM:
    """The model of a command: ``--params`` (its bodies must agree with ``bodies`` if given), else
    ``PSM(arm=--arm)`` or ``PSM(bodies=bodies)`` (the package's defaults); with ``--backend``,
    ``--tool``/``--tool-length``."""
    if args.params is None:
        if args.arm is not None:
            return PSM(arm=args.arm, backend=args.backend, tool=args.tool, tool_length=args.tool_length)
        return PSM(bodies=bodies or "dvrk", backend=args.backend, tool=args.tool, tool_length=args.tool_length)
    from ..arm import load_arm
    from ..params import load_params

    arm = load_params(args.params)
    if bodies is not None and bodies != arm.body_set:
        raise ValueError(f"--bodies {bodies} differs from the bodies of {args.params} ({arm.body_set})")
    if args.arm is not None and arm.arm.name != load_arm(args.arm).name:
        raise ValueError(f"--arm {args.arm}: {args.params} describes the {arm.arm.name!r} arm")
    if args.tool is not None or args.tool_length is not None:
        arm = arm._replace(tool=args.tool, tool_length=args.tool_length)
    return arm if args.backend == "auto" else arm.with_backend(args.backend)


def _command_line(argv: Sequence[str] | None) -> str:
    """The command as run (for the provenance)."""
    words = list(sys.argv[1:] if argv is None else argv)
    return f"{PROG} {shlex.join(words)}"


#: the file names each output must have (None: any)
_OUTPUT_SUFFIXES = {"output": None, "report": None, "plot": ".png"}


def _check_outputs(args: argparse.Namespace, names: Sequence[str], inputs: Sequence[Any]) -> None:
    """Every output path valid and distinct (from each other and the inputs) before anything is written
    (:func:`dvrk_model._io.check_outputs`); a parameter file (fit, calibrate) must end in .toml."""
    from .._io import check_outputs

    params_out = args.command in ("fit", "calibrate")
    check_outputs(*((("-o" if n == "output" else f"--{n}"), getattr(args, n, None),
                     ".toml" if (n == "output" and params_out) else _OUTPUT_SUFFIXES.get(n)) for n in names),
                  inputs=inputs)


def _progress(total: int, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False, disable=None, file=sys.stderr)


def _recordings(args: argparse.Namespace, arm: PSM) -> tuple[list[Recording], list[Samples], Processing]:
    options = _processing(args, arm)
    recs = [read_recording(d, args.format, args.rate) for d in args.data]
    for rec in recs:
        if rec.tau is None:
            raise ValueError(f"{rec.source}: a fit needs the efforts ({', '.join(CSV_TAU)})")
    return recs, [process(r, options) for r in recs], options


def _excluded(samples: Sequence[Samples]) -> dict[str, int]:
    return {"stale_samples_left_out": int(sum(s.n_stale for s in samples)),
            "saturated_samples_left_out": int(sum(s.n_saturated for s in samples))}


def _friction(args: argparse.Namespace, arm: PSM, train: Sequence[Samples], bar: Any) -> tuple[tuple[str, ...],
                                                                                             FrictionChoice | None]:
    if args.terms is not None:
        return args.terms, None
    if args.friction != "auto":
        return friction.model_terms(args.friction), None
    choice = choose_friction(arm, train, folds=args.folds, progress=lambda m: bar.set_postfix_str(f"friction {m}"))
    return choice.terms, choice


def _cmd_fit(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    _check_outputs(args, ("output", "report", "plot"), [*args.data, args.params])
    from .._limits import check_limit

    check_limit("identify_folds", args.folds, "--folds")
    bar = _progress(5 + bool(args.tilt), "identify fit")
    arm = _load(args, args.bodies)
    if args.params is None:     # the dVRK's gravity (the recording's base frame), explicitly
        arm = arm._replace(g0=dvrk.g0_from_dvrk(arm=arm))
    recs, samples, options = _recordings(args, arm)
    bar.update()
    args.bodies = arm.body_set
    last = samples[-1]
    if args.hold_out >= last.n:
        raise ValueError(f"--hold-out {args.hold_out} leaves nothing to fit ({last.n} processed samples in "
                         f"{recs[-1].source})")
    n_fit = last.n - args.hold_out
    train = samples[:-1] + [last.subset(slice(0, n_fit))]
    terms, choice = _friction(args, arm, train, bar)
    bar.update()
    tilt = None
    if args.tilt:
        from .tilt import fit_tilt

        bar.set_postfix_str("tilt")
        tilt = fit_tilt(arm, train, terms)
        arm = arm._replace(g0=tilt.g0)
        bar.update()
    bar.set_postfix_str(args.method)
    fit = identify(arm, train, args.method, terms, own_offsets=args.own_offsets)
    bar.update()
    held = None
    if args.hold_out:
        test = last.subset(slice(n_fit, None)).usable_only()
        held = relative_errors(test.tau, _with_offsets(fit, arm, test, len(samples) - 1))
    # the parameter file: physically consistent standard parameters
    if fit.method == "sdp":
        file_fit = fit
    else:                      # the nearest consistent parameters in the data's metric: the sdp of the same residual
        file_fit = _nearest_consistent(arm, train, terms, fit)
    bar.update()
    identified = file_fit.arm(arm)
    file_errors = relative_errors(last.usable_only().tau, predict_samples(identified, last.usable_only()))
    prov = provenance(recs[-1], fit, options, terms, source=args.source, held_out=args.hold_out,
                      command=_command_line(argv))
    prov["recordings"] = [Path(r.source).name for r in recs]
    prov["friction_model"] = args.friction if args.terms is None else ",".join(terms)
    prov.update(_excluded(train))
    if choice is not None:
        prov["friction_choice"] = choice.as_dict()
    if tilt is not None:
        prov["tilt"] = tilt.as_dict()
    if fit.recording_offsets is not None:
        prov["own_offsets"] = {Path(r.source).name: [float(x) for x in o] for r, o in zip(recs[1:], fit.recording_offsets)}
    desc = (f"identified from {', '.join(Path(d).name for d in args.data)} by {PROG} fit --method {args.method}"
            + ("" if fit.method == "sdp" else " (standard parameters: the physically consistent ones nearest the fit)"))
    save_identified(args.output, identified, desc, prov)
    bar.update()
    bar.close()
    which = "held-out" if args.hold_out else "fitted"
    if args.plot:          # files first: a closed stdout (`| head`) must not lose them
        plot_fit(args.plot, last, dvrk.efforts_to_dvrk(last.tau), dvrk.efforts_to_dvrk(predict_samples(identified, last)),
                 n_fit if args.hold_out else None,
                 f"{Path(args.data[-1]).name}: measured vs predicted ({args.method}, {args.bodies} bodies); "
                 + (f"e on the held-out last {args.hold_out} samples (shaded)" if args.hold_out
                    else "e on the fitted data (nothing held out)"))
    if args.report:
        write_report(args.report, fit, held, file_errors, options, recs[-1], args, plot=args.plot, choice=choice,
                     tilt=tilt, excluded=_excluded(train), terms=terms)
    if args.json:
        out = fit_summary(fit, held)
        out["written_parameters_errors"] = dict(zip(ACTUATED, map(float, file_errors)))
        out["friction_terms"] = list(terms)
        out.update(_excluded(train))
        if choice is not None:
            out["friction_choice"] = choice.as_dict()
        if tilt is not None:
            out["tilt"] = tilt.as_dict()
        print(json.dumps(out, indent=2))
    else:
        if choice is not None:
            print(choice.table() + "\n")
        if tilt is not None:
            print(tilt.describe() + "\n")
        ex = _excluded(train)
        print(f"left out: {ex['stale_samples_left_out']} stale and {ex['saturated_samples_left_out']} saturated samples "
              f"(friction terms: {', '.join(terms) or 'none'})\n")
        print(fit_table(fit, held, file_errors=file_errors))
        print(f"\nparameters written to {args.output} (the plot, if any, shows the {which} error)")
    return 0


def _with_offsets(fit: Fit, arm: PSM, s: Samples, k: int) -> np.ndarray:
    """The fit's efforts at samples of recording k (its own offsets added when it has them)."""
    out = fit.predict(arm, s)
    if fit.recording_offsets is not None and k >= 1:
        out = out + fit.recording_offsets[k - 1]
    return out


def _nearest_consistent(arm: PSM, train: Sequence[Samples], terms: Sequence[str], fit: Fit) -> Fit:
    """The sdp of the ols (unweighted) or wls (weighted) residual: physically consistent parameters."""
    if fit.method == "wls":
        return identify(arm, train, "sdp", terms, base=fit.base)
    base = fit.base
    groups = [g.usable_only() for g in train]
    Rj = joint_factors(arm, groups, base)            # per joint the R factor of [W_b y]: no stacked regressor
    S = np.vstack(Rj)
    rows = N_ACTUATED * sum(g.n for g in groups)
    params, _, st, desc = _sdp(arm, base, S[:, :-1], S[:, -1], np.ones(len(S)), terms, PSEUDO_INERTIA_EPS,
                               SDP_REGULARIZATION, extended_parameters(arm, base.extra), "CLARABEL",
                               reg_scale=regularization_scale(arm, base, groups), rows=rows)
    beta = base.beta(params)
    errors = np.sqrt(np.array([np.sum((R[:, :-1] @ beta - R[:, -1]) ** 2) / np.sum(R[:, -1] ** 2) for R in Rj]))
    return Fit("sdp", base, beta, np.full(base.rank, np.nan), params, np.full(N_ACTUATED, np.nan), errors,
               float(np.linalg.cond(S[:, :-1])), base.rank, st, rows // N_ACTUATED, desc)


def _cmd_calibrate(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from .calibrate import calibrate

    _check_outputs(args, ("output", "report"), [*args.data, args.params])
    from .._limits import check_limit

    check_limit("identify_folds", args.folds, "--folds")
    bar = _progress(4, "identify calibrate")
    prior = _load(args)
    recs, samples, options = _recordings(args, prior)
    if len(samples) > 1:
        raise ValueError("calibrate takes one short recording (--data once); fit takes several")
    bar.update()
    terms, choice = _friction(args, prior, samples, bar)
    bar.update()
    bar.set_postfix_str("ridge toward the prior")
    cal = calibrate(prior, samples[0], terms, folds=args.folds)
    bar.update()
    identified = cal.fit.arm(prior)
    s = samples[0].usable_only()
    file_errors = relative_errors(s.tau, predict_samples(identified, s))
    prov = provenance(recs[0], cal.fit, options, terms, source=args.source, command=_command_line(argv))
    prov["prior"] = args.params or "PSM() (the package's identified defaults)"
    prov["friction_model"] = args.friction if args.terms is None else ",".join(terms)
    prov["calibration"] = cal.as_dict()
    prov.update(_excluded(samples))
    if choice is not None:
        prov["friction_choice"] = choice.as_dict()
    save_identified(args.output, identified, f"calibrated from {Path(args.data[0]).name} by {PROG} calibrate", prov)
    bar.update()
    bar.close()
    ex = _excluded(samples)
    lines = []
    if choice is not None:
        lines += [choice.table(), ""]
    lines += [f"calibration: {cal.seconds:.1f} s of data ({cal.n_samples} samples; {ex['stale_samples_left_out']} stale "
              f"and {ex['saturated_samples_left_out']} saturated left out), friction terms {', '.join(terms)}",
              f"prior: {prov['prior']}; ridge weight λ = {cal.lam:.3g} chosen by {args.folds}-fold cross-validation:",
              "  " + "  ".join(f"λ {k:.3g}: {np.sum(v):.4f}" for k, v in cal.cv.items()),
              f"base parameters fitted from the data (resolution ≥ 0.5): {int(np.sum(cal.resolution >= 0.5))} of "
              f"{cal.fit.base.rank}; left at the prior: {len(cal.at_prior)}"]
    lines += [f"    {_short(lab)}" for lab in cal.at_prior]
    lines += ["relative error e_j on the calibration data (written parameters): "
              + ", ".join(f"{j} {e:.4f}" for j, e in zip(ACTUATED, file_errors)),
              f"parameters written to {args.output}"]
    if args.report:
        from .._io import atomic_write_text

        atomic_write_text(args.report, "# Calibration\n\n```\n" + "\n".join(lines) + "\n```\n")
    if args.json:
        out = {"calibration": cal.as_dict(), "friction_terms": list(terms), "errors": dict(zip(ACTUATED, map(float, file_errors))),
               "at_prior": cal.at_prior, **ex}
        if choice is not None:
            out["friction_choice"] = choice.as_dict()
        print(json.dumps(out, indent=2))
    else:
        print("\n".join(lines))
    return 0


def _short(label: str, width: int = 100) -> str:
    from .report import abbreviate

    return abbreviate(label, width)


def _cmd_predict(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    _check_outputs(args, ("output",), [args.data, args.params])
    arm = _load(args)
    rec = read_recording(args.data, args.format, args.rate)
    options = _processing(args, arm)
    efforts = predict(arm, rec, options)
    write_prediction(args.output, efforts, inputs=[args.data, args.params])
    ok = np.all(np.isfinite(efforts), axis=1)
    n = int(np.sum(ok))
    msg = f"{rec.n} lines written to {args.output} ({n} predicted, {rec.n - n} empty at the ends)"
    if rec.tau is not None:
        use = ok & ~stale_rows(rec) & ~saturated_rows(rec, options.saturation)
        e = relative_errors(filter_signal(rec.tau, rec.rate, args.order, options.cutoff)[use], efforts[use])
        msg += (f"; relative error vs the filtered efforts ({int(np.sum(~use & ok))} stale or saturated samples left out): "
                + ", ".join(f"{j} {x:.3f}" for j, x in zip(ACTUATED, e)))
    print(msg)
    return 0


def _cmd_excite(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    _check_outputs(args, ("output", "plot"), [args.params])
    _check_excite(args)
    arm = _load(args, args.bodies)
    bar = _progress(max(1, args.random) + args.maxiter, "identify excite")
    exc = optimise_excitation(arm, args.harmonics, args.base_frequency, max_velocity=args.max_velocity,
                              max_acceleration=args.max_acceleration, margin=args.margin, seed=args.seed,
                              n_random=max(1, args.random), maxiter=args.maxiter, rate=args.rate,
                              progress=lambda k, n: (setattr(bar, "total", n), bar.update(k - bar.n)))
    bar.close()
    _check_excitation_result(exc)
    write_excitation(args.output, exc, args.rate, args.periods, arm=arm)
    if args.plot:
        plot_excitation(args.plot, exc, args.rate, arm=arm)
    rc = exc.random_cond
    print(f"excitation: {args.harmonics} harmonics of {args.base_frequency:g} Hz (period {exc.period:.4g} s), "
          f"{exc.iterations} iterations, {exc.seconds:.1f} s")
    print(f"cond(W_b) = {exc.cond:.4g}; random Fourier trajectories of the same size ({len(rc)}): "
          f"median {np.median(rc):.4g}, best {np.min(rc):.4g}, worst {np.max(rc):.4g}")
    print("fraction of each limit used (dense sampling):")
    for k, v in exc.ratios.items():
        print(f"  {k:<13}" + "".join(f"{j} {x:.3f}  " for j, x in zip(ACTUATED, v)))
    print(f"{args.periods} periods at {args.rate:g} Hz written to {args.output} (dVRK joint values, starts and ends at rest)")
    return 0


#: The highest harmonic must stay below this fraction of the file's Nyquist frequency (rate / 2).
EXCITE_NYQUIST_FRACTION = 0.25
#: Smallest velocity or acceleration limit an excitation accepts (rad/s, m/s; rad/s², m/s²).
EXCITE_MIN_LIMIT = 1e-4


def _check_excite(args: argparse.Namespace) -> None:
    """One-line refusals of excitation requests that cannot give a useful trajectory (limits: _limits.py)."""
    from .._limits import check_limit

    if args.periods < 1:
        raise ValueError(f"--periods must be ≥ 1; got {args.periods}")
    if args.harmonics < 2:
        raise ValueError(f"--harmonics must be ≥ 2; got {args.harmonics}")
    check_limit("excite_periods", args.periods, "--periods")
    check_limit("excite_harmonics", args.harmonics, "--harmonics")
    check_limit("excite_random", args.random, "--random")
    check_limit("excite_maxiter", args.maxiter, "--maxiter")
    top = args.harmonics * args.base_frequency
    if top > EXCITE_NYQUIST_FRACTION * args.rate / 2:
        raise ValueError(f"--base-frequency {args.base_frequency:g} Hz × --harmonics {args.harmonics} = {top:g} Hz must be "
                         f"≤ {EXCITE_NYQUIST_FRACTION:g} × the Nyquist frequency of --rate {args.rate:g} Hz "
                         f"({EXCITE_NYQUIST_FRACTION * args.rate / 2:g} Hz): lower the frequency or raise the rate")
    rows = args.periods * args.rate / args.base_frequency       # inf past float64: refused as too many rows
    check_limit("excite_rows", math.ceil(rows) if math.isfinite(rows) else rows, "--periods × --rate / --base-frequency")
    for name, v in (("--max-velocity", args.max_velocity), ("--max-acceleration", args.max_acceleration)):
        small = [x for x in v if x < EXCITE_MIN_LIMIT]
        if small:
            raise ValueError(f"{name} values must be ≥ {EXCITE_MIN_LIMIT:g} (a trajectory that barely moves identifies "
                             f"nothing); got {small[0]:g}")
    if not 0 <= args.margin < 0.5:
        raise ValueError(f"--margin must be in [0, 0.5); got {args.margin:g}")


def _check_excitation_result(exc: Any) -> None:
    """The trajectory found must be usable: finite condition number, every limit kept."""
    if not np.isfinite(exc.cond):
        raise ValueError("the excitation found does not excite every base parameter (cond(W_b) is infinite): "
                         "widen --max-velocity/--max-acceleration or the effort limits of --params")
    over = {k: float(np.max(v)) for k, v in exc.ratios.items() if np.max(v) > 1.0 + 1e-6}
    if over:
        k, v = next(iter(over.items()))
        raise ValueError(f"no excitation within the limits: the {k} limit is used {v:.3g}× (e.g. effort limits too small "
                         "for the arm's gravity: check --params)")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dvrk_model.identify {fit, calibrate, predict, excite}``; exit 0 on success, 2 on bad input."""
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("always", IdentificationWarning)
        cmd = {"fit": _cmd_fit, "calibrate": _cmd_calibrate, "predict": _cmd_predict, "excite": _cmd_excite}
        return cmd[args.command](args, argv)
