"""The command line ``python -m dvrk_model.identify {fit, predict, excite, calibrate}``."""

from __future__ import annotations

import argparse
import json
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .. import dvrk
from .._io import atomic_write_text
from ..model import ACTUATED, N_ACTUATED
from ..psm import ACTUATION_TERMS, PSM
from ._common import (
    CSV_COLUMNS, CSV_TAU, DEFAULT_CUTOFF, DEFAULT_EDGE, DEFAULT_ORDER, FORMATS, IdentificationWarning, METHODS,
    PSEUDO_INERTIA_EPS, SDP_REGULARIZATION, WPI_RATE)
from .base import BaseParameters
from .excitation import (
    DEFAULT_BASE_FREQUENCY, DEFAULT_HARMONICS, DEFAULT_MARGIN, DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY,
    DEFAULT_PERIODS, optimise_excitation, write_excitation)
from .prediction import predict, predict_samples, write_prediction
from .processing import filter_signal, process, Processing, Samples
from .recordings import read_recording, Recording
from .report import fit_summary, fit_table, plot_excitation, plot_fit, provenance, save_identified
from .solvers import _sdp, Fit, identify, regressor_rows, relative_errors


PROG = "python -m dvrk_model.identify"


def _terms_arg(text: str) -> tuple[str, ...]:
    if text.strip() in ("", "none"):
        return ()
    out = tuple(t.strip() for t in text.split(","))
    bad = [t for t in out if t not in ACTUATION_TERMS]
    if bad or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(f"must be 'none' or a comma-separated subset of {','.join(ACTUATION_TERMS)}; "
                                         f"got {text!r}")
    return tuple(t for t in ACTUATION_TERMS if t in out)


def _add_data(p: argparse.ArgumentParser) -> None:
    from .._cli import finite_float, nonneg_int, positive_float

    p.add_argument("--data", required=True, metavar="FILE", help="the recording (dVRK conventions)")
    p.add_argument("--format", choices=FORMATS, default="wpi",
                   help="wpi: no header, positions, velocities, efforts (3·k columns, e.g. 21), 200 Hz unless --rate; "
                        f"csv: a header naming {', '.join(CSV_COLUMNS)} (default wpi)")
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
    p.add_argument("--tool", default=dvrk.DEFAULT_TOOL, help=f"dVRK tool (insertion offset; default {dvrk.DEFAULT_TOOL})")
    p.add_argument("--no-regressor-filter", dest="regressor_filter", action="store_false",
                   help="WPI-AIM's processing: the regressor (and predicted efforts) of the filtered states, not "
                        "filtered themselves (default: filtered like the efforts, parallel filtering)")
    _add_backend(p)


def _add_backend(p: argparse.ArgumentParser) -> None:
    from ..backends import BACKENDS

    p.add_argument("--backend", choices=BACKENDS, default="auto", help="dynamics backend (default auto)")


def _parser() -> argparse.ArgumentParser:
    from .._cli import OneLineParser, finite_float, nonneg_int, positive_float

    top = OneLineParser(prog=PROG, description="Identify the PSM's dynamics from a dVRK recording (SPEC §13): "
                        "fit parameters, predict efforts, design an excitation trajectory.")
    sub = top.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    f = sub.add_parser("fit", help="fit the parameters to a recording and write a parameter file")
    _add_data(f)
    f.add_argument("-o", "--output", required=True, metavar="PARAMS.toml", help="parameter file to write")
    f.add_argument("--method", choices=METHODS, default="sdp",
                   help="ols, wls (per-joint noise weights) or sdp (physically consistent; default). The file holds "
                        "standard parameters, which must be physically consistent: for ols/wls it holds those "
                        "nearest the least-squares fit in the data's metric (the sdp of the same residual)")
    f.add_argument("--bodies", choices=("dvrk", "notes"), default=None,
                   help="body tree fitted (default: that of --params, else dvrk)")
    f.add_argument("--terms", type=_terms_arg, default=ACTUATION_TERMS,
                   help=f"actuation terms fitted: 'none' or a subset of {','.join(ACTUATION_TERMS)} (default all)")
    f.add_argument("--params", metavar="FILE", help="start from this parameter file (geometry, g0, limits; its "
                   "parameters are the prior of the sdp); default: PSM() with the dVRK's gravity")
    f.add_argument("--hold-out", type=nonneg_int, default=0, metavar="N",
                   help="leave the last N processed samples out of the fit and report their error (default 0)")
    f.add_argument("--source", default="", help="where the recording comes from (recorded in the file's provenance)")
    f.add_argument("--report", metavar="REPORT.md", help="write a Markdown report")
    f.add_argument("--plot", metavar="FIT.png", help="plot measured vs predicted efforts")
    f.add_argument("--json", action="store_true", help="print the fit as JSON instead of the table")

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
    e.add_argument("--tool", default=dvrk.DEFAULT_TOOL, help=f"dVRK tool (default {dvrk.DEFAULT_TOOL})")
    e.add_argument("-o", "--output", required=True, metavar="TRAJ.csv", help="trajectory file to write")
    _add_backend(e)
    e.add_argument("--plot", metavar="TRAJ.png", help="plot one period")
    return top


def _processing(args: argparse.Namespace) -> Processing:
    return Processing(order=args.order, cutoff=None if args.cutoff == 0 else args.cutoff, edge=args.edge,
                      velocity=args.velocity, tool=args.tool, regressor_filter=args.regressor_filter)


def _load(args: argparse.Namespace, bodies: str | None = None) -> PSM:
    """The model of a command: ``--params`` (its bodies must agree with ``bodies`` if given), else
    ``PSM(bodies=bodies)`` (the package's defaults); with ``--backend``."""
    if args.params is None:
        return PSM(bodies=bodies or "dvrk", backend=args.backend)
    from ..params import load_params

    arm = load_params(args.params)
    if bodies is not None and bodies != arm.body_set:
        raise ValueError(f"--bodies {bodies} differs from the bodies of {args.params} ({arm.body_set})")
    return arm if args.backend == "auto" else arm.with_backend(args.backend)


def _cmd_fit(args: argparse.Namespace) -> int:
    from .._io import check_output_path

    inputs = [args.data, args.params]
    for out in (args.output, args.report, args.plot):
        if out is not None:
            check_output_path(out, inputs)
    options = _processing(args)
    rec = read_recording(args.data, args.format, args.rate)
    if rec.tau is None:
        raise ValueError(f"{args.data}: a fit needs the efforts ({', '.join(CSV_TAU)})")
    if args.params is None:     # the dVRK's gravity (the recording's base frame), explicitly
        arm = PSM(bodies=args.bodies or "dvrk", g0=dvrk.g0_from_dvrk(), backend=args.backend)
    else:
        arm = _load(args, args.bodies)
    args.bodies = arm.body_set
    samples = process(rec, options)
    if args.hold_out >= samples.n:
        raise ValueError(f"--hold-out {args.hold_out} leaves nothing to fit ({samples.n} processed samples)")
    n_fit = samples.n - args.hold_out
    train = samples.subset(slice(0, n_fit))
    fit = identify(arm, train, args.method, args.terms)
    held = None
    if args.hold_out:
        test = samples.subset(slice(n_fit, None))
        held = relative_errors(test.tau, fit.predict(arm, test))
    # the parameter file: physically consistent standard parameters
    if fit.method == "sdp":
        file_fit = fit
    elif fit.method == "wls":  # the nearest consistent parameters in the weighted metric: the sdp itself
        file_fit = identify(arm, train, "sdp", args.terms, base=fit.base)
    else:                      # ... in the unweighted metric
        file_fit = _sdp_unweighted(arm, train, args.terms, fit.base)
    identified = file_fit.arm(arm)
    file_errors = relative_errors(samples.tau, predict_samples(identified, samples))
    prov = provenance(rec, fit, options, args.terms, source=args.source, held_out=args.hold_out,
                      command=f"python -m dvrk_model.identify fit --method {args.method}")
    desc = (f"identified from {Path(args.data).name} by python -m dvrk_model.identify fit --method {args.method}"
            + ("" if fit.method == "sdp" else " (standard parameters: the physically consistent ones nearest the fit)"))
    save_identified(args.output, identified, desc, prov)
    if args.plot:          # files first: a closed stdout (`| head`) must not lose them
        plot_fit(args.plot, samples, dvrk.efforts_to_dvrk(samples.tau),
                 dvrk.efforts_to_dvrk(predict_samples(identified, samples)), n_fit if args.hold_out else None,
                 f"{Path(args.data).name}: measured vs predicted ({args.method}, {args.bodies} bodies)")
    if args.report:
        write_report(args.report, fit, held, file_errors, options, rec, args, plot=args.plot)
    if args.json:
        out = fit_summary(fit, held)
        out["written_parameters_errors"] = dict(zip(ACTUATED, map(float, file_errors)))
        print(json.dumps(out, indent=2))
    else:
        print(fit_table(fit, held, file_errors=file_errors))
        print(f"\nparameters written to {args.output}")
    return 0


def _sdp_unweighted(arm: PSM, samples: Samples, terms: Sequence[str], base: BaseParameters) -> Fit:
    """The sdp fit of the unweighted (ols) residual."""
    W = regressor_rows(arm, samples)[:, base.independent]
    y = samples.tau.reshape(-1)
    params, st, desc = _sdp(arm, base, W, y, np.ones(len(y)), terms, PSEUDO_INERTIA_EPS, SDP_REGULARIZATION,
                            arm.parameters, "CLARABEL")
    beta = base.beta(params)
    errors = relative_errors(samples.tau, (W @ beta).reshape(-1, N_ACTUATED))
    return Fit("sdp", base, beta, np.full(base.rank, np.nan), params, np.full(N_ACTUATED, np.nan), errors,
               float(np.linalg.cond(W)), base.rank, st, samples.n, desc)


def write_report(path: str | Path, fit: Fit, held: np.ndarray | None, file_errors: np.ndarray, options: Processing,
                 rec: Recording, args: argparse.Namespace, plot: str | None = None) -> Path:
    """A Markdown report of a ``fit`` run."""
    def row(name: str, v: Sequence[float]) -> str:
        return f"| {name} | " + " | ".join(f"{x:.4f}" for x in v) + " |"

    lines = [f"# Identification of {Path(rec.source).name}", "",
             f"- recording: `{Path(rec.source).name}`, {rec.n} samples at {rec.rate:g} Hz"
             + (f" ({args.source})" if args.source else ""),
             f"- processing: {options.describe()}",
             f"- model: {args.bodies} bodies, actuation terms {', '.join(args.terms) or 'none'}",
             f"- method: {fit.method} ({fit.solver}); solve time {fit.solve_time:.3g} s",
             f"- {fit.n_samples} samples fitted" + (f", the last {args.hold_out} held out" if args.hold_out else ""),
             f"- {fit.base.rank} base parameters; cond(W_b) = {fit.cond:.4g}", "",
             "## Relative error per joint, e_j = ‖τ_j − τ̂_j‖ / ‖τ_j‖", "",
             "| data | " + " | ".join(ACTUATED) + " |", "|---|" + "---|" * N_ACTUATED,
             row("fitted", fit.errors)]
    if held is not None:
        lines.append(row("held out", held))
    lines += [row("written parameters, all samples", file_errors), "",
              "## Base parameters", "", "| # | value | std | combination |", "|---|---|---|---|"]
    for i, (b, sd, lab) in enumerate(zip(fit.beta, fit.std, fit.base.labels)):
        lines.append(f"| {i + 1} | {b:.6g} | {sd:.3g} | `{lab}` |")
    if plot:
        lines += ["", f"![measured vs predicted efforts]({Path(plot).name})"]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _cmd_predict(args: argparse.Namespace) -> int:
    from .._io import check_output_path

    check_output_path(args.output, [args.data, args.params])
    arm = _load(args)
    rec = read_recording(args.data, args.format, args.rate)
    efforts = predict(arm, rec, _processing(args))
    write_prediction(args.output, efforts, inputs=[args.data, args.params])
    n = int(np.sum(np.all(np.isfinite(efforts), axis=1)))
    msg = f"{rec.n} lines written to {args.output} ({n} predicted, {rec.n - n} empty at the ends)"
    if rec.tau is not None:
        ok = np.all(np.isfinite(efforts), axis=1)
        e = relative_errors(filter_signal(rec.tau, rec.rate, args.order, None if args.cutoff == 0 else args.cutoff)[ok],
                            efforts[ok])
        msg += "; relative error vs the filtered efforts: " + ", ".join(f"{j} {x:.3f}" for j, x in zip(ACTUATED, e))
    print(msg)
    return 0


def _cmd_excite(args: argparse.Namespace) -> int:
    from .._io import check_output_path

    for out in (args.output, args.plot):
        if out is not None:
            check_output_path(out, [args.params])
    if args.periods < 1:
        raise ValueError(f"--periods must be ≥ 1; got {args.periods}")
    arm = _load(args, args.bodies)
    exc = optimise_excitation(arm, args.harmonics, args.base_frequency, max_velocity=args.max_velocity,
                              max_acceleration=args.max_acceleration, margin=args.margin, seed=args.seed,
                              n_random=max(1, args.random), maxiter=args.maxiter, rate=args.rate)
    write_excitation(args.output, exc, args.rate, args.periods, args.tool)
    if args.plot:
        plot_excitation(args.plot, exc, args.rate, args.tool)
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


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dvrk_model.identify {fit, predict, excite}``; exit 0 on success, 2 on bad input."""
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("always", IdentificationWarning)
        return {"fit": _cmd_fit, "predict": _cmd_predict, "excite": _cmd_excite}[args.command](args)
