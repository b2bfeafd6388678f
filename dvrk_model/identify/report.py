"""Reports: fit tables, Markdown reports, plots, provenance and parameter files."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

from .. import dvrk
from .._io import atomic_open
from ..model import ACTUATED, EFFORT_UNITS, N_ACTUATED, UNITS
from ..psm import PSM
from ._common import PSEUDO_INERTIA_EPS, SDP_REGULARIZATION, WPI_RATE
from .excitation import Excitation
from .processing import Processing, Samples
from .recordings import Recording
from .solvers import Fit, relative_errors


#: Base-parameter combinations longer than this are shortened in tables (the full text is in --json).
LABEL_WIDTH = 110


def abbreviate(label: str, width: int = LABEL_WIDTH) -> str:
    """``label`` (a sum of terms) cut after the terms that fit in ``width`` characters, with
    ``… (+k more terms)`` appended; unchanged if it fits."""
    if len(label) <= width:
        return label
    parts = label.replace(" − ", " + −").split(" + ")
    out, k = "", 0
    for i, t in enumerate(parts):
        piece = t if not out else (f" − {t[1:]}" if t.startswith("−") else f" + {t}")
        if len(out) + len(piece) > width - 20 and out:
            k = len(parts) - i
            break
        out += piece
    return f"{out} … (+{k} more terms)" if k else out


def _row(label: str, values: Sequence[float], fmt: str = "{:>10.4f}") -> str:
    return f"{label:<22}" + "".join(fmt.format(v) for v in values)


def fit_table(fit: Fit, held_out: np.ndarray | None = None, *, file_errors: np.ndarray | None = None) -> str:
    """The fit table (text): per joint the relative error on the fitted data (and ``held_out``,
    and of the written ``file_errors``), the noise level, then every base parameter ± its
    standard deviation and what it lumps together, and the condition number."""
    head = f"{'':<22}" + "".join(f"{j:>10}" for j in ACTUATED)
    title = (f"identification: method {fit.method} ({fit.solver}), {fit.n_samples} samples, "
             f"{fit.base.rank} base parameters, cond(W_b) = {fit.cond:.4g}, solve time {fit.solve_time:.3g} s")
    lines = [title, "", "relative error e_j = ‖τ_j − τ̂_j‖ / ‖τ_j‖", head, _row("fitted data", fit.errors)]
    if held_out is not None:
        lines.append(_row("held-out data", held_out))
    if file_errors is not None:
        lines.append(_row("written parameters", file_errors))
    lines.append(_row("noise σ_j", fit.sigma, "{:>10.4g}") + "   (" + ", ".join(EFFORT_UNITS) + ")")
    lines += ["", "base parameters β = π_b + K π_d (SI units)", f"{'#':>3}  {'value':>12}  {'std':>10}  combination"]
    for i, (b, sd, lab) in enumerate(zip(fit.beta, fit.std, fit.base.labels)):
        lines.append(f"{i + 1:>3}  {b:>12.5g}  {sd:>10.3g}  {abbreviate(lab)}")
    return "\n".join(lines)


def fit_summary(fit: Fit, held_out: np.ndarray | None = None) -> dict[str, Any]:
    """The fit as plain data (JSON ready)."""
    out: dict[str, Any] = {
        "method": fit.method, "solver": fit.solver, "n_samples": fit.n_samples, "rank": fit.base.rank,
        "cond": fit.cond, "solve_time_s": fit.solve_time,
        "errors": dict(zip(ACTUATED, map(float, fit.errors))), "sigma": dict(zip(ACTUATED, map(float, fit.sigma))),
        "base_parameters": [{"name": lab, "value": float(b), "std": float(sd)}
                            for lab, b, sd in zip(fit.base.labels, fit.beta, fit.std)]}
    if held_out is not None:
        out["held_out_errors"] = dict(zip(ACTUATED, map(float, held_out)))
    return out


def plot_fit(path: str | Path, samples: Samples, measured: np.ndarray, predicted: np.ndarray,
             held_out_from: int | None = None, title: str = "") -> Path:
    """PNG: measured and predicted efforts (dVRK convention) of the three joints against time;
    the held-out samples (from index ``held_out_from``) shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = samples.index / samples.rate
    fig, axes = plt.subplots(N_ACTUATED, 1, figsize=(10, 7.5), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t, measured[:, j], color="0.25", lw=1.0, label="measured (filtered)")
        ax.plot(t, predicted[:, j], color="tab:red", lw=1.0, label="predicted")
        if held_out_from is not None and held_out_from < len(t):
            ax.axvspan(t[held_out_from], t[-1], color="tab:blue", alpha=0.08, lw=0,
                       label="held out" if j == 0 else None)
        e = relative_errors(measured[:, j:j + 1], predicted[:, j:j + 1])[0]
        ax.set_ylabel(f"{ACTUATED[j]} [{EFFORT_UNITS[j]}]")
        ax.text(0.01, 0.92, f"e = {e:.3f}", transform=ax.transAxes, va="top", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


def plot_excitation(path: str | Path, exc: Excitation, rate: float = WPI_RATE, tool: str | None = None, *,
                    tool_length: float | None = None, arm: Any = "classic") -> Path:
    """PNG: one period of the excitation in dVRK joint values (positions, velocities) with the limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, q, qd, _ = exc.sample(rate, 1)
    kw = dict(tool=tool, tool_length=tool_length, arm=arm)
    qv, qdv, _ = dvrk.joints_to_dvrk(q, qd, **kw)
    lo, hi = dvrk.joints_to_dvrk(exc.limits.lower, **kw)[0], dvrk.joints_to_dvrk(exc.limits.upper, **kw)[0]
    fig, axes = plt.subplots(2, N_ACTUATED, figsize=(12, 5.5), sharex=True)
    for j in range(N_ACTUATED):
        ax = axes[0, j]
        ax.plot(t, qv[:, j], color="tab:blue")
        for lim in (lo[j], hi[j]):
            ax.axhline(lim, color="tab:red", lw=0.8, ls="--")
        ax.set_title(f"{ACTUATED[j]} [{UNITS[j]}]", fontsize=10)
        ax = axes[1, j]
        ax.plot(t, qdv[:, j], color="tab:green")
        for s in (-1, 1):
            ax.axhline(s * exc.limits.velocity[j], color="tab:red", lw=0.8, ls="--")
        ax.set_xlabel("time [s]")
    axes[0, 0].set_ylabel("position (dVRK)")
    axes[1, 0].set_ylabel("velocity")
    fig.suptitle(f"excitation: cond(W_b) {exc.cond:.4g}, random Fourier trajectories {np.median(exc.random_cond):.4g} "
                 "(median); limits dashed", fontsize=10)
    fig.tight_layout()
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


# ---- parameter files ------------------------------------------------------------------------------
def provenance(rec: Recording, fit: Fit, options: Processing, terms: Sequence[str], *, source: str = "",
               held_out: int = 0, command: str = "python -m dvrk_model.identify fit") -> dict[str, Any]:
    """What a parameter file records about how it was identified (never the data itself):
    the recording's file name, ``source`` (where it comes from), method, options, date, ``command``."""
    from .._version import __version__

    return {
        "recording": Path(rec.source).name, "source": source, "samples": int(rec.n), "rate_hz": float(rec.rate),
        "held_out_samples": int(held_out), "method": fit.method, "solver": fit.solver,
        "terms": list(terms), "processing": options.as_dict(),
        "pseudo_inertia_eps": PSEUDO_INERTIA_EPS, "regularization": SDP_REGULARIZATION,
        "base_parameters": int(fit.base.rank), "fit_errors": [float(e) for e in fit.errors],
        "date": date.today().isoformat(), "software": f"dvrk_model {__version__}", "command": command,
    }


def save_identified(path: str | Path, arm: PSM, description: str, prov: dict[str, Any]) -> Path:
    """Write ``arm`` as a parameter file (:func:`dvrk_model.params.save_params`) with its ``[provenance]``."""
    from ..params import save_params

    return save_params(path, arm, description, provenance=prov)


def write_report(path: str | Path, fit: Fit, held: np.ndarray | None, file_errors: np.ndarray, options: Processing,
                 rec: Recording, args: Any, plot: str | None = None, *, choice: Any = None, tilt: Any = None,
                 excluded: dict[str, int] | None = None, terms: Sequence[str] = ()) -> Path:
    """A Markdown report of a ``fit`` run: data, processing, friction model (and its cross-validation
    scores), tilt, errors per joint (fitted, held out, written parameters), base parameters."""
    from .._io import atomic_write_text

    def row(name: str, v: Sequence[float]) -> str:
        return f"| {name} | " + " | ".join(f"{x:.4f}" for x in v) + " |"

    data = getattr(args, "data", [rec.source])
    data = [data] if isinstance(data, str) else list(data)
    lines = [f"# Identification of {', '.join(Path(d).name for d in data)}", "",
             f"- recording(s): {', '.join(f'`{Path(d).name}`' for d in data)}; the last: {rec.n} samples at "
             f"{rec.rate:g} Hz" + (f" ({args.source})" if getattr(args, "source", "") else ""),
             f"- processing: {options.describe()}",
             f"- model: {getattr(args, 'bodies', 'dvrk')} bodies, friction terms {', '.join(terms) or 'none'}",
             f"- method: {fit.method} ({fit.solver}); solve time {fit.solve_time:.3g} s",
             f"- {fit.n_samples} samples fitted" + (f", the last {args.hold_out} held out" if getattr(args, "hold_out", 0)
                                                    else "")]
    if excluded:
        lines.append(f"- left out: {excluded.get('stale_samples_left_out', 0)} stale and "
                     f"{excluded.get('saturated_samples_left_out', 0)} saturated samples")
    lines.append(f"- {fit.base.rank} base parameters; cond(W_b) = {fit.cond:.4g}")
    if tilt is not None:
        lines.append(f"- {tilt.describe()}")
    lines += ["", "## Relative error per joint, e_j = ‖τ_j − τ̂_j‖ / ‖τ_j‖", "",
              "| data | " + " | ".join(ACTUATED) + " |", "|---|" + "---|" * N_ACTUATED, row("fitted", fit.errors)]
    if held is not None:
        lines.append(row("held out", held))
    lines.append(row("written parameters, all samples of the last recording", file_errors))
    if choice is not None:
        lines += ["", f"## Friction model: `{choice.model}` (cross-validation, {choice.folds} time blocks)", "",
                  "| model | " + " | ".join(ACTUATED) + " | sum |", "|---|" + "---|" * (N_ACTUATED + 1)]
        for m, v in choice.scores.items():
            lines.append(f"| {m}{' (chosen)' if m == choice.model else ''} | " + " | ".join(f"{x:.4f}" for x in v)
                         + f" | {choice.criterion[m]:.4f} |")
    lines += ["", "## Base parameters", "", "| # | value | std | combination |", "|---|---|---|---|"]
    for i, (b, sd, lab) in enumerate(zip(fit.beta, fit.std, fit.base.labels)):
        lines.append(f"| {i + 1} | {b:.6g} | {sd:.3g} | `{abbreviate(lab)}` |")
    if plot:
        lines += ["", f"![measured vs predicted efforts]({Path(plot).name})"]
    return atomic_write_text(path, "\n".join(lines) + "\n")
