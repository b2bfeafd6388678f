"""Identification of the PSM's dynamics from recorded motion and efforts (SPEC §13).

Source: SPEC.md §12–§13; Gautier 1990 (base parameters by QR with column pivoting);
Wensing, Kim, Slotine 2017 (physical consistency as LMIs on the pseudo-inertia);
Swevers et al. 1997 (Fourier excitation); Wang et al., RA-L 4(4) 2019 (the WPI-AIM
package whose data format and processing are the defaults here, ``ref/dvrk-psm.md`` §3–§4).

Pipeline
--------
1. :func:`read_recording`: a file of samples at a constant rate, in the **dVRK's own
   conventions** (``measured_js``: yaw [rad], pitch [rad], insertion [m]; efforts N·m, N·m, N).
   Two formats (:data:`FORMATS`):

   ``wpi``  no header; ``3 k`` comma-separated columns, k ≥ 3 joints: positions (k), velocities
            (k), efforts (k), in the controller's joint order; the first three of each group are
            yaw, pitch, insertion (the rest, e.g. the wrist, are ignored). 200 Hz unless a rate is given.
   ``csv``  a header line naming the columns (order free, other columns ignored):
            ``q_yaw, q_pitch, q_insertion`` (required), ``qd_yaw, qd_pitch, qd_insertion``
            (optional: differentiated from q when absent), ``tau_yaw, tau_pitch, tau_insertion``
            (required to fit), ``t`` (optional, s: sets or checks the rate). This is also the
            format :func:`write_excitation` writes.
2. :func:`process` (:class:`Processing`): zero-phase Butterworth low-pass (``scipy.signal.filtfilt``,
   default order 6 at 5.4 Hz) on q, q̇ and τ; q̈ from the 4-point central difference of the
   filtered q̇, then the same filter; ``edge`` samples (default 200) dropped at each end; then the
   dVRK → home-coordinate map of :mod:`dvrk_model.dvrk` (``q̄ = S q + s``, ``τ̄ = S τ``).
3. :func:`base_parameters`: the regressor ``Ȳ`` of :meth:`dvrk_model.PSM.regressor` stacked over
   random states, QR with column pivoting: rank r, the independent columns, and the combinations
   ``β = π_b + K π_d`` (:class:`BaseParameters`, with readable names).
4. :func:`identify`: ``β̂`` by OLS or WLS (per-joint noise weights) with standard deviations
   ``σ² (W_bᵀ W_b)⁻¹``, or the full parameter vector π by SDP (every body's pseudo-inertia
   ⪰ ε 𝟙, Coulomb, viscous and armature ≥ 0; cvxpy + Clarabel, the ``identify`` extra).
5. :func:`predict`: the efforts a model predicts from recorded motion, one per sample (NaN where
   the processing gives no value), in the dVRK's convention.
6. :func:`optimise_excitation`: a Fourier excitation of minimal ``cond(W_b)`` within position,
   velocity, acceleration and effort limits (checked on the densely sampled trajectory).

Conventions: q̄ (yaw rad, pitch rad, insertion m past the RCM), τ̄ (N·m, N·m, N), gravity
``g0`` in frame 0 (the dVRK's (0, 0, −9.81) in its base frame is ``dvrk.g0_from_dvrk()``).
Arrays of samples are (N, 3). The regressor rows are stacked sample-major: row ``3 i + j`` is
joint j of sample i. Relative error per joint: ``e_j = ‖τ_j − τ̂_j‖₂ / ‖τ_j‖₂``.

Command line (``python -m dvrk_model.identify``): ``fit``, ``predict``, ``excite`` (``--help``).

>>> from dvrk_model import PSM
>>> base = base_parameters(PSM(bodies="notes"))        # 5 links + friction and rotor inertia
>>> base.rank, len(base.parameter_names)
(25, 62)
>>> "insertion.m" in base.labels, "insertion.armature" in base.labels
(True, True)
>>> central_difference(np.arange(6.0)[:, None] ** 2, rate=1.0).ravel()   # d(t²)/dt = 2t inside
array([1., 2., 4., 6., 8., 9.])
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np

from . import dvrk
from ._io import atomic_open, atomic_write_text, read_text_limited
from .arm import load_arm
from .links import pseudo_inertia
from .model import ACTUATED, EFFORT_UNITS, N_ACTUATED, UNITS
from .newton_euler import N_BODY_PARAMETERS
from .psm import ACTUATION_TERMS, PSM

__all__ = [
    "CSV_COLUMNS",
    "FORMATS",
    "METHODS",
    "WPI_RATE",
    "BaseParameters",
    "Excitation",
    "Fit",
    "IdentificationWarning",
    "Processing",
    "Recording",
    "Samples",
    "base_parameters",
    "central_difference",
    "excitation_cond",
    "filter_signal",
    "fit_table",
    "fourier_trajectory",
    "identify",
    "main",
    "optimise_excitation",
    "predict",
    "predict_samples",
    "process",
    "random_excitation",
    "read_recording",
    "regressor_rows",
    "relative_errors",
    "write_excitation",
]

# ---- constants ------------------------------------------------------------------------------------
FORMATS = ("wpi", "csv")
METHODS = ("ols", "wls", "sdp")
WPI_RATE = 200.0                 # Hz, the WPI-AIM recordings
#: csv column names: positions (required), velocities (optional), efforts (required to fit), time.
CSV_Q = tuple(f"q_{j}" for j in ACTUATED)
CSV_QD = tuple(f"qd_{j}" for j in ACTUATED)
CSV_TAU = tuple(f"tau_{j}" for j in ACTUATED)
CSV_TIME = "t"
CSV_COLUMNS = (CSV_TIME,) + CSV_Q + CSV_QD + CSV_TAU

DEFAULT_ORDER = 6                # Butterworth order (applied forwards and backwards: zero phase)
DEFAULT_CUTOFF = 5.4             # Hz
DEFAULT_EDGE = 200               # samples dropped at each end after filtering
#: Relative tolerance of the rank decision: |R_ii| ≤ RANK_RTOL · |R_00| in the pivoted QR of the
#: regressor stacked over random states. Measured on the notes' chain and the dVRK tree, with and
#: without friction: the last independent column has |R_ii|/|R_00| ≈ 1.7e-3, the first dependent
#: one ≈ 4e-16 — the tolerance sits in a gap of 13 orders of magnitude.
RANK_RTOL = 1e-8
#: Number of random states the structural base parameters are computed from, and its seed.
BASE_STATES = 200
BASE_SEED = 20260
#: |K| entries below this (relative to the largest) are structural zeros in the names.
K_ZERO = 1e-9
#: A given rate and the one the velocities imply (d q / d t vs the q̇ columns) may differ by this.
RATE_RTOL = 0.05
#: A joint whose position spans less than this (rad, rad, m) does not move.
MIN_SPAN = 1e-4
#: Warn above this condition number of the data's base regressor ...
COND_WARN = 1e6
#: ... and count a singular value below s_max / DATA_COND_MAX as zero (a base parameter the data
#: cannot identify: an error).
DATA_COND_MAX = 1e9
#: Smallest eigenvalue of every body's pseudo-inertia in the SDP [kg·m², kg]: strictly realisable.
PSEUDO_INERTIA_EPS = 1e-6
#: Weight of ‖π − π_prior‖² (SI units) against the SDP's data term (the mean square of the weighted
#: residual, ≈ κ ≈ 0.05 at the optimum): picks one standard-parameter vector among those with the
#: same base parameters (it moves the fit on the dVRK recording by < 2e-4 in every e_j; without
#: it the problem is degenerate and Clarabel may stop at an inaccurate optimum).
SDP_REGULARIZATION = 1e-4
#: The identified default parameter set, in the package data (scripts/identify_dvrk.py --write-defaults).
IDENTIFIED_FILE = "identified_params.toml"
#: Largest recording file read [bytes] (~1.5 million samples of the 21-column format).
RECORDING_MAX_BYTES = 512 << 20
#: Minimum number of samples kept after the edge cut, per base parameter.
MIN_SAMPLES_PER_PARAMETER = 10


class IdentificationWarning(UserWarning):
    """A problem in the data that does not stop the fit but makes it doubtful."""


def _warn(message: str) -> None:
    warnings.warn(message, IdentificationWarning, stacklevel=3)


# ---- recordings -----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Recording:
    """Samples at a constant rate, in the dVRK's joint conventions.

    ``q`` (N, 3): yaw [rad], pitch [rad], insertion [m] (``measured_js``); ``qd`` (N, 3) their
    rates or None (differentiate q); ``tau`` (N, 3) efforts [N·m, N·m, N] or None (prediction
    only); ``rate`` [Hz]; ``source`` a file name for messages.
    """

    q: np.ndarray
    qd: np.ndarray | None
    tau: np.ndarray | None
    rate: float
    source: str = "recording"

    def __post_init__(self) -> None:
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 2 or q.shape[1] != N_ACTUATED:
            raise ValueError(f"Recording.q must have shape (N, {N_ACTUATED}); got shape {q.shape}")
        for name in ("qd", "tau"):
            v = getattr(self, name)
            if v is not None and np.shape(v) != q.shape:
                raise ValueError(f"Recording.{name} must have the shape of q {q.shape}; got shape {np.shape(v)}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"Recording.rate must be a finite number > 0 Hz; got {self.rate}")
        for name in ("q", "qd", "tau"):
            v = getattr(self, name)
            if v is not None:
                v = np.array(v, dtype=float)
                rows = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
                if rows.size:
                    raise ValueError(f"{self.source}: {name} has non-finite values (NaN or inf) in "
                                     f"{_rows(rows)}; remove or repair those samples")
                v.flags.writeable = False
                object.__setattr__(self, name, v)

    @property
    def n(self) -> int:
        return len(self.q)


def _rows(rows: np.ndarray, base: int = 0) -> str:
    """'sample 3' / 'samples 3, 4, 9 and 12 more' (0-based sample indices + base)."""
    shown = ", ".join(str(int(r) + base) for r in rows[:5])
    more = f" and {rows.size - 5} more" if rows.size > 5 else ""
    return f"sample{'s' if rows.size > 1 else ''} {shown}{more} (0-based)"


def _read_table(path: Path, header: bool) -> tuple[list[str] | None, np.ndarray]:
    """Comma-separated numbers; every row the same number of fields (error names the line)."""
    text = read_text_limited(path, "recording_bytes", what="recording")  # its env variable applies
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: the recording is empty")
    names = None
    if header:
        names = [s.strip() for s in lines[0][1].split(",")]
        lines = lines[1:]
        if not lines:
            raise ValueError(f"{path}: the recording has a header but no samples")
    width = len(names) if names is not None else len(lines[0][1].split(","))
    out = np.empty((len(lines), width))
    for r, (lineno, ln) in enumerate(lines):
        fields = ln.split(",")
        if len(fields) != width:
            raise ValueError(f"{path}: line {lineno} has {len(fields)} comma-separated fields; expected {width} "
                             f"(as {'the header' if header else 'line ' + str(lines[0][0])})")
        try:
            out[r] = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise ValueError(f"{path}: line {lineno}: {bad.strip()!r} is not a number") from None
    return names, out


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_recording(path: str | Path, fmt: str = "wpi", rate: float | None = None) -> Recording:
    """Read a recording file (see the module docstring for the formats) → :class:`Recording`.

    ``rate`` [Hz]: the sampling rate. ``wpi``: default :data:`WPI_RATE`. ``csv``: taken from the
    ``t`` column if there is one (and checked against ``rate`` if both are given), else required.
    Errors (``ValueError``) name the file and the line or column: a wrong number of columns, a
    field that is not a number, NaN or inf values, a missing column, a non-uniform or
    contradictory time column.
    """
    path = Path(path)
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a finite number > 0 Hz; got {rate}")
    if fmt == "wpi":
        _, data = _read_table(path, header=False)
        ncol = data.shape[1]
        if ncol % 3 or ncol < 3 * N_ACTUATED:
            raise ValueError(f"{path}: a wpi recording has 3·k columns (k ≥ {N_ACTUATED} joints: positions, "
                             f"velocities, efforts), e.g. 21 for the dVRK PSM; got {ncol} columns")
        k = ncol // 3
        j = np.arange(N_ACTUATED)
        return Recording(data[:, j], data[:, k + j], data[:, 2 * k + j], WPI_RATE if rate is None else rate,
                         str(path))
    names, data = _read_table(path, header=True)
    assert names is not None
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{path}: the header names column {dup[0]!r} more than once")
    missing = [c for c in CSV_Q if c not in names]
    if missing:
        raise ValueError(f"{path}: the header must name the columns {', '.join(CSV_Q)} (positions); "
                         f"missing {', '.join(missing)} (header: {', '.join(names)})")

    def cols(group: tuple[str, ...]) -> np.ndarray | None:
        present = [c in names for c in group]
        if not any(present):
            return None
        if not all(present):
            miss = [c for c, p in zip(group, present) if not p]
            raise ValueError(f"{path}: give all of {', '.join(group)} or none; missing {', '.join(miss)}")
        return data[:, [names.index(c) for c in group]]

    if CSV_TIME in names:
        t = data[:, names.index(CSV_TIME)]
        if not np.all(np.isfinite(t)):
            raise ValueError(f"{path}: column t has non-finite values in {_rows(np.flatnonzero(~np.isfinite(t)))}")
        dt = np.diff(t)
        if t.size < 2 or np.any(dt <= 0):
            raise ValueError(f"{path}: column t must increase strictly (s)")
        step = float(np.median(dt))
        if np.max(np.abs(dt - step)) > 0.1 * step:
            worst = int(np.argmax(np.abs(dt - step)))
            raise ValueError(f"{path}: column t is not uniformly sampled: step {dt[worst]:.6g} s between samples "
                             f"{worst} and {worst + 1}, median {step:.6g} s (resample to a constant rate)")
        t_rate = 1.0 / step
        if rate is not None and abs(t_rate - rate) > RATE_RTOL * rate:
            raise ValueError(f"{path}: --rate {rate:g} Hz contradicts column t ({t_rate:.6g} Hz)")
        rate = t_rate if rate is None else rate
    if rate is None:
        raise ValueError(f"{path}: a csv recording needs a column t (s) or a rate (--rate HZ)")
    return Recording(data[:, [names.index(c) for c in CSV_Q]], cols(CSV_QD), cols(CSV_TAU), rate, str(path))


def write_recording(path: str | Path, q: np.ndarray, qd: np.ndarray | None, tau: np.ndarray | None,
                    rate: float, fmt: str = "csv") -> Path:
    """Write samples (dVRK conventions, (N, 3) each) as a recording :func:`read_recording` reads.

    ``wpi``: positions, velocities, efforts (9 columns, all three needed); ``csv``: header
    ``t, q_*, [qd_*], [tau_*]`` with t = i / rate.
    """
    q = np.asarray(q, dtype=float)
    if fmt == "wpi":
        if qd is None or tau is None:
            raise ValueError("a wpi recording needs velocities and efforts")
        data, header = np.hstack([q, qd, tau]), None
    elif fmt == "csv":
        parts, names = [np.arange(len(q))[:, None] / rate, q], [CSV_TIME, *CSV_Q]
        for arr, group in ((qd, CSV_QD), (tau, CSV_TAU)):
            if arr is not None:
                parts.append(np.asarray(arr, dtype=float))
                names += group
        data, header = np.hstack(parts), ",".join(names)
    else:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    with atomic_open(path) as fh:
        if header:
            fh.write(header + "\n")
        for row in data:
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    return Path(path)


# ---- processing -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Processing:
    """How a recording becomes samples for the regressor (SPEC §13; defaults: WPI-AIM's).

    ``order``: Butterworth order (applied forwards and backwards, so the magnitude response is
    squared and the phase zero); ``cutoff`` [Hz]: its −3 dB frequency (one pass); ``cutoff=None``
    disables filtering. ``edge``: samples dropped at each end after filtering and differentiation.
    ``velocity``: ``"measured"`` (the q̇ columns) or ``"differentiated"`` (4-point central
    difference of the filtered q, then filtered); a recording without q̇ is always differentiated.
    ``tool``: the dVRK tool whose length sets the insertion offset (:func:`dvrk_model.dvrk.joints_from_dvrk`);
    None: the arm's default instrument; ``tool_length`` [m] instead of a name. ``arm``: whose joint map
    turns the recording's values into q̄ (an arm name, or the :class:`~dvrk_model.PSM` fitted).
    ``regressor_filter`` (parallel filtering): the regressor's columns, and the efforts a model
    predicts, are computed at every recorded sample and passed through the same filter as the
    measured efforts before the edge cut, so that the fitted equation ``filter(τ) = filter(Ȳ) π``
    holds exactly for the model — a filtered τ has the Coulomb steps of ``sign(q̇)`` smoothed out,
    which ``Ȳ`` of the filtered states does not. False: WPI-AIM's processing (``Ȳ`` of the
    filtered states, unfiltered).
    """

    order: int = DEFAULT_ORDER
    cutoff: float | None = DEFAULT_CUTOFF
    edge: int = DEFAULT_EDGE
    velocity: str = "measured"
    tool: str | None = None
    regressor_filter: bool = True
    tool_length: float | None = None
    arm: Any = "classic"

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)) or not 1 <= self.order <= 12:
            raise ValueError(f"Processing.order must be an integer in 1…12; got {self.order!r}")
        if self.cutoff is not None and not (math.isfinite(self.cutoff) and self.cutoff > 0):
            raise ValueError(f"Processing.cutoff must be a finite frequency > 0 Hz (or None); got {self.cutoff!r}")
        if isinstance(self.edge, bool) or not isinstance(self.edge, (int, np.integer)) or self.edge < 2:
            raise ValueError(f"Processing.edge must be an integer ≥ 2 (the differences need 2 samples each "
                             f"side); got {self.edge!r}")
        if self.velocity not in ("measured", "differentiated"):
            raise ValueError(f"Processing.velocity must be 'measured' or 'differentiated'; got {self.velocity!r}")
        if self.tool is None and self.tool_length is None:
            model = getattr(self.arm, "arm", None)
            object.__setattr__(self, "tool", getattr(self.arm, "tool", None) or (
                model.default_instrument if model is not None else load_arm(self.arm).default_instrument))
        dvrk.tool_length_of(self.tool, tool_length=self.tool_length, arm=self.arm)

    def describe(self) -> str:
        filt = ("no filter" if self.cutoff is None else
                f"zero-phase Butterworth low-pass, order {self.order}, {self.cutoff:g} Hz, forwards and backwards")
        par = ("; regressor and predicted efforts filtered like τ (parallel filtering)"
               if self.regressor_filter and self.cutoff is not None else "")
        return (f"{filt}; q̇ {self.velocity}; q̈ by the 4-point central difference of q̇, then the same filter"
                f"{par}; {self.edge} samples dropped at each end; tool "
                f"{self.tool if self.tool_length is None else f'of {self.tool_length:g} m'}")

    def as_dict(self) -> dict[str, Any]:
        return {"order": int(self.order), "cutoff_hz": "none" if self.cutoff is None else self.cutoff,
                "edge": int(self.edge),
                "velocity": self.velocity, "tool": self.tool, "regressor_filter": bool(self.regressor_filter)}


@dataclass(frozen=True, eq=False)
class Samples:
    """Processed samples in home coordinates: ``qbar``, ``qbar_d``, ``qbar_dd``, ``tau`` (M, 3)
    (``tau`` None without efforts); ``index`` (M,) the recording's sample of each; ``rate`` [Hz];
    ``n_recorded`` the recording's length; ``noise_bandwidth`` κ ∈ (0, 1] the filter's
    noise-equivalent bandwidth as a fraction of Nyquist (white noise of variance s² leaves it
    with variance κ s²; 1 without filter). With parallel filtering (``Processing.regressor_filter``),
    ``states`` holds the filtered (q̄, q̄̇, q̄̈) at every recorded sample (N, 3) and ``filter`` the
    filter's (order, cutoff): :meth:`through_filter` then applies it to quantities computed from them."""

    qbar: np.ndarray
    qbar_d: np.ndarray
    qbar_dd: np.ndarray
    tau: np.ndarray | None
    index: np.ndarray
    rate: float
    n_recorded: int
    noise_bandwidth: float = 1.0
    states: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    filter: tuple[int, float] | None = None

    @property
    def n(self) -> int:
        return len(self.qbar)

    def through_filter(self, fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]) -> np.ndarray:
        """``fn(q̄, q̄̇, q̄̈)`` (…, k…) at the samples: with parallel filtering, evaluated at every recorded
        sample, filtered along time like τ, then taken at the samples; else at the samples directly."""
        if self.states is None or self.filter is None:
            return fn(self.qbar, self.qbar_d, self.qbar_dd)
        full = fn(*self.states)
        flat = filter_signal(full.reshape(len(full), -1), self.rate, *self.filter)
        return flat.reshape(full.shape)[self.index]

    def subset(self, mask: Any) -> Samples:
        """The samples where ``mask`` (a boolean array or index array over the M samples) selects."""
        sel = np.arange(self.n)[mask]
        return replace(self, qbar=self.qbar[sel], qbar_d=self.qbar_d[sel], qbar_dd=self.qbar_dd[sel],
                       tau=None if self.tau is None else self.tau[sel], index=self.index[sel])


def _butter(order: int, cutoff: float, rate: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import butter

    if not cutoff < rate / 2:
        raise ValueError(f"the filter cutoff {cutoff:g} Hz must be below the Nyquist frequency {rate / 2:g} Hz "
                         f"of the {rate:g} Hz recording")
    b, a = butter(order, cutoff, fs=rate)
    return b, a


def filter_signal(x: np.ndarray, rate: float, order: int = DEFAULT_ORDER, cutoff: float | None = DEFAULT_CUTOFF
                  ) -> np.ndarray:
    """Zero-phase Butterworth low-pass of the columns of ``x`` (N, k) sampled at ``rate`` [Hz]:
    ``scipy.signal.filtfilt(b, a, x, axis=0)`` with ``b, a = butter(order, cutoff, fs=rate)``."""
    if cutoff is None:
        return np.array(x, dtype=float)
    from scipy.signal import filtfilt

    b, a = _butter(order, cutoff, rate)
    return filtfilt(b, a, np.asarray(x, dtype=float), axis=0)


def noise_bandwidth(rate: float, order: int = DEFAULT_ORDER, cutoff: float | None = DEFAULT_CUTOFF) -> float:
    """κ = (1/π) ∫₀^π |H(e^{iω})|⁴ dω of the forwards-backwards filter (1 without filter): the
    fraction of a white noise's variance that :func:`filter_signal` keeps."""
    if cutoff is None:
        return 1.0
    from scipy.signal import freqz

    b, a = _butter(order, cutoff, rate)
    w, h = freqz(b, a, worN=1 << 16)
    return float(np.trapezoid(np.abs(h) ** 4, w) / np.pi) if hasattr(np, "trapezoid") else \
        float(np.trapz(np.abs(h) ** 4, w) / np.pi)


def central_difference(x: np.ndarray, rate: float) -> np.ndarray:
    """d x / d t of the columns of ``x`` (N, k) at ``rate`` [Hz] by the 4-point central difference
    ``(−x[i+2] + 8 x[i+1] − 8 x[i−1] + x[i−2]) / (12 h)`` (error O(h⁴)); the two samples at
    each end use the 2-point central and one-sided differences (they fall in the edge cut)."""
    x = np.asarray(x, dtype=float)
    h = 1.0 / rate
    d = np.empty_like(x)
    d[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * h)
    d[1] = (x[2] - x[0]) / (2 * h)
    d[-2] = (x[-1] - x[-3]) / (2 * h)
    d[0] = (x[1] - x[0]) / h
    d[-1] = (x[-1] - x[-2]) / h
    return d


def implied_rate(q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Per joint, the rate [Hz] at which the sample differences of ``q`` best match ``qd``:
    ``argmin_r ‖r Δq − q̇‖`` with Δq the central difference per sample (NaN for a joint at rest)."""
    dq = np.gradient(np.asarray(q, dtype=float), axis=0)
    den = np.sum(dq * dq, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, np.sum(dq * qd, axis=0) / den, np.nan)


def check_rate(rec: Recording) -> None:
    """ValueError if the recording's velocities contradict its rate (the differences of q imply
    another rate, by more than :data:`RATE_RTOL`, on every moving joint)."""
    if rec.qd is None or rec.n < 5:
        return
    moving = np.ptp(rec.q, axis=0) >= MIN_SPAN
    if not np.any(moving):
        return
    r = implied_rate(rec.q, rec.qd)[moving]
    if np.all(np.abs(r - rec.rate) > RATE_RTOL * rec.rate):
        raise ValueError(f"{rec.source}: the rate {rec.rate:g} Hz does not match the data: the velocity columns "
                         f"are the derivative of the positions at {np.median(r):.4g} Hz "
                         f"(per moving joint: {', '.join(f'{x:.4g}' for x in r)}); pass the right --rate")


def process(rec: Recording, options: Processing | None = None, *, check: bool = True) -> Samples:
    """Filter, differentiate, cut the edges and map to home coordinates (see :class:`Processing`).

    Returns the :class:`Samples` for recording indices ``edge … N − 1 − edge``. Raises
    ``ValueError`` if fewer than ``2 edge + 1`` samples are recorded, or (``check``) if the
    velocity columns contradict the rate (:func:`check_rate`).
    """
    opt = Processing() if options is None else options
    need = 2 * opt.edge + 1
    if rec.n < need:
        raise ValueError(f"{rec.source}: {rec.n} samples is too few: processing drops {opt.edge} at each end, "
                         f"so it needs at least {need} (and many more to fit)")
    if check:
        check_rate(rec)
    f = lambda x: filter_signal(x, rec.rate, opt.order, opt.cutoff)
    q = f(rec.q)
    if rec.qd is None or opt.velocity == "differentiated":
        qd = f(central_difference(q, rec.rate))
    else:
        qd = f(rec.qd)
    qdd = f(central_difference(qd, rec.rate))
    tau = None if rec.tau is None else f(rec.tau)
    keep = np.arange(opt.edge, rec.n - opt.edge)
    full = dvrk.joints_from_dvrk(q, qd, qdd, tool=opt.tool, tool_length=opt.tool_length, arm=opt.arm)
    tau_bar = None if tau is None else dvrk.efforts_from_dvrk(tau[keep], arm=opt.arm)
    parallel = opt.regressor_filter and opt.cutoff is not None
    return Samples(full[0][keep], full[1][keep], full[2][keep], tau_bar, keep, rec.rate, rec.n,
                   noise_bandwidth(rec.rate, opt.order, opt.cutoff),
                   states=full if parallel else None, filter=(opt.order, opt.cutoff) if parallel else None)


# ---- base parameters ------------------------------------------------------------------------------
def _fmt_coef(c: float) -> str:
    return f"{c:.6g}"


@dataclass(frozen=True, eq=False)
class BaseParameters:
    """The identifiable combinations of an arm's parameters (Gautier 1990).

    ``parameter_names`` (p,) the arm's :attr:`~dvrk_model.PSM.parameter_names`; ``columns``
    the indices of the parameters considered (the rest, e.g. friction when it is left out, are
    held at zero); ``independent`` (r,) and ``dependent`` indices into the p parameters;
    ``K`` (r, len(dependent)); ``E`` (r, p) with ``β = E π`` (``E[:, independent] = 𝟙``,
    ``E[:, dependent] = K``, zero elsewhere); ``labels`` (r,) readable sums of what each base
    parameter lumps together, in parameter order, e.g. ``"pitch_bottom.my + pitch_top.my"``; ``rank`` r; ``tolerance`` the |R_ii| threshold used;
    ``gap`` ``|R_{r-1,r-1}| / |R_{r,r}|`` (how clear the decision was).
    The regressor of the base parameters is ``Ȳ[..., independent]``: ``Ȳ π = Ȳ_b β`` for every π
    that is zero outside ``columns``.
    """

    parameter_names: tuple[str, ...]
    columns: np.ndarray
    independent: np.ndarray
    dependent: np.ndarray
    K: np.ndarray
    E: np.ndarray
    labels: tuple[str, ...]
    rank: int
    tolerance: float
    gap: float

    def beta(self, parameters: Any) -> np.ndarray:
        """The base parameters ``E π`` (r,) of a full parameter vector (p,)."""
        return self.E @ np.asarray(parameters, dtype=float)

    def columns_of(self, Y: np.ndarray) -> np.ndarray:
        """The base regressor: the independent columns of a regressor (..., p)."""
        return Y[..., self.independent]


def _label(names: Sequence[str], terms: Sequence[tuple[int, float]]) -> str:
    """``"a + b − 0.5·c"`` of (index, coefficient) terms, in parameter order."""
    out = ""
    for k, c in sorted(terms):
        sign = "−" if c < 0 else "+"
        mag = "" if abs(c) == 1 else f"{_fmt_coef(abs(c))}·"
        out += (("−" if c < 0 else "") if not out else f" {sign} ") + mag + names[k]
    return out


def structural_states(arm: PSM, n: int = BASE_STATES, seed: int = BASE_SEED
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` random states (q̄ uniform within ``arm.limits``, q̄̇ and q̄̈ uniform in [−1, 1] per unit)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (n, N_ACTUATED))
    return q, rng.uniform(-1, 1, (n, N_ACTUATED)), rng.uniform(-1, 1, (n, N_ACTUATED))


def parameter_columns(arm: PSM, terms: Sequence[str] = ACTUATION_TERMS) -> np.ndarray:
    """Indices into ``arm.parameters`` of the bodies' parameters and the actuation ``terms``
    (a subset of :data:`~dvrk_model.psm.ACTUATION_TERMS`) of every actuated joint."""
    bad = [t for t in terms if t not in ACTUATION_TERMS]
    if bad:
        raise ValueError(f"terms must be a subset of {ACTUATION_TERMS}; got {list(terms)}")
    nb = N_BODY_PARAMETERS * arm.n
    extra = [nb + len(ACTUATION_TERMS) * j + ACTUATION_TERMS.index(t) for j in range(N_ACTUATED) for t in terms]
    return np.array(list(range(nb)) + sorted(extra), dtype=int)


def base_parameters(arm: PSM, terms: Sequence[str] = ACTUATION_TERMS, *, n_states: int = BASE_STATES,
                    seed: int = BASE_SEED, rtol: float = RANK_RTOL) -> BaseParameters:
    """The base parameters of ``arm`` with the actuation ``terms`` (SPEC §13, Gautier 1990).

    W = :meth:`~dvrk_model.PSM.regressor` stacked over ``n_states`` random states
    (:func:`structural_states`), restricted to :func:`parameter_columns`; ``W P = Q R`` by
    ``scipy.linalg.qr(W, pivoting=True)``; the rank r is the number of ``|R_ii| > rtol · |R_00|``;
    the first r pivoted columns are independent and ``K = R₁₁⁻¹ R₁₂`` gives the others:
    ``W_d = W_b K``, hence ``W π = W_b (π_b + K π_d)``.
    """
    from scipy.linalg import qr, solve_triangular

    cols = parameter_columns(arm, terms)
    q, qd, qdd = structural_states(arm, n_states, seed)
    W = arm.regressor(q, qd, qdd).reshape(-1, len(arm.parameters))[:, cols]
    if W.shape[0] < W.shape[1]:
        raise ValueError(f"n_states must give at least as many rows as parameters ({W.shape[1]}); got {n_states}")
    _, R, piv = qr(W, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    tol = rtol * d[0]
    r = int(np.sum(d > tol))
    gap = float(d[r - 1] / d[r]) if r < len(d) and d[r] > 0 else math.inf
    K = solve_triangular(R[:r, :r], R[:r, r:])
    K[np.abs(K) < K_ZERO * max(1.0, float(np.max(np.abs(K), initial=0.0)))] = 0.0
    near = np.abs(K - np.round(K)) < 1e-9
    K[near] = np.round(K[near])
    ind, dep = cols[piv[:r]], cols[piv[r:]]
    # order the base parameters as the parameters (readable), the combinations with them
    order = np.argsort(ind)
    ind, K = ind[order], K[order]
    p = len(arm.parameters)
    E = np.zeros((r, p))
    E[np.arange(r), ind] = 1.0
    E[:, dep] = K
    names = arm.parameter_names
    labels = []
    for i in range(r):
        coefs = [(int(ind[i]), 1.0)] + [(int(dep[k]), float(K[i, k])) for k in np.flatnonzero(K[i])]
        labels.append(_label(names, coefs))
    return BaseParameters(names, cols, ind, dep, K, E, tuple(labels), r, float(tol), gap)


# ---- fits -----------------------------------------------------------------------------------------
def regressor_rows(arm: PSM, samples: Samples) -> np.ndarray:
    """The arm's regressor stacked over the samples (3 M, p), sample-major (row 3 i + j: joint j);
    filtered like τ with parallel filtering (:meth:`Samples.through_filter`)."""
    Y = samples.through_filter(arm.regressor)
    return Y.reshape(-1, Y.shape[-1])


def relative_errors(tau: np.ndarray, tau_hat: np.ndarray) -> np.ndarray:
    """``e_j = ‖τ_j − τ̂_j‖₂ / ‖τ_j‖₂`` per joint (3,) over the samples (M, 3) (NaN rows ignored)."""
    tau, tau_hat = np.asarray(tau, dtype=float), np.asarray(tau_hat, dtype=float)
    ok = np.all(np.isfinite(tau) & np.isfinite(tau_hat), axis=-1)
    return np.linalg.norm(tau[ok] - tau_hat[ok], axis=0) / np.linalg.norm(tau[ok], axis=0)


@dataclass(frozen=True, eq=False)
class Fit:
    """The result of :func:`identify`.

    ``method`` one of :data:`METHODS`; ``base`` the :class:`BaseParameters`; ``beta`` (r,) and
    ``std`` (r,) the base parameters and their standard deviations (for ``sdp``: ``E π̂`` and the
    WLS standard deviations of the same data); ``parameters`` (p,) a full physically consistent
    parameter vector (``sdp``; None for ``ols``/``wls``); ``sigma`` (3,) the per-joint noise level
    of the residual (N·m, N·m, N; of the unfiltered-equivalent noise, see :func:`identify`);
    ``errors`` (3,) the relative error per joint on the fitted samples; ``cond`` the condition
    number of the (weighted) base regressor; ``rank`` its numerical rank on the data;
    ``solve_time`` [s] of the estimator (the SDP's solve alone for ``sdp``); ``n_samples``;
    ``solver`` a description.
    """

    method: str
    base: BaseParameters
    beta: np.ndarray
    std: np.ndarray
    parameters: np.ndarray | None
    sigma: np.ndarray
    errors: np.ndarray
    cond: float
    rank: int
    solve_time: float
    n_samples: int
    solver: str = ""
    weights: np.ndarray = field(default_factory=lambda: np.ones(N_ACTUATED))

    def predict(self, arm: PSM, samples: Samples) -> np.ndarray:
        """Efforts τ̄ (M, 3) of the fitted model at the samples (home coordinates)."""
        return (regressor_rows(arm, samples)[:, self.base.independent] @ self.beta).reshape(-1, N_ACTUATED)

    def arm(self, arm: PSM) -> PSM:
        """``arm`` with the identified parameters (``sdp`` only: standard parameters are needed)."""
        if self.parameters is None:
            raise ValueError(f"a {self.method} fit identifies base parameters only; use method='sdp' for a "
                             "physically consistent full parameter set")
        return arm.with_parameters(self.parameters)


def _check_excitation(arm: PSM, samples: Samples, Wb: np.ndarray, base: BaseParameters) -> tuple[int, float]:
    """Rank and condition number of the data's base regressor; ValueError if a joint does not move
    or the data cannot identify every base parameter; a warning if it is badly conditioned."""
    span = np.ptp(samples.qbar, axis=0)
    still = [f"{ACTUATED[j]} (spans {span[j]:.3g} {UNITS[j]})" for j in range(N_ACTUATED) if span[j] < MIN_SPAN]
    if still:
        raise ValueError(f"the trajectory does not excite the arm: joint {', '.join(still)} does not move; a fit needs "
                         "every joint moving (e.g. `python -m dvrk_model.identify excite`)")
    s = np.linalg.svd(Wb, compute_uv=False)
    rank = int(np.sum(s > s[0] / DATA_COND_MAX))
    if rank < base.rank:
        _, _, Vt = np.linalg.svd(Wb, full_matrices=False)
        worst = [base.labels[i] for i in np.argsort(-np.abs(Vt[-1]))[:2]]
        raise ValueError(f"the trajectory does not excite the arm: the data's base regressor has rank {rank} < "
                         f"{base.rank} base parameters (unidentifiable, e.g. {'; '.join(worst)})")
    cond = float(s[0] / s[-1])
    if cond > COND_WARN:
        _warn(f"the base regressor of the data is badly conditioned (cond {cond:.3g} > {COND_WARN:g}): "
              "the base parameters are poorly determined; use a richer excitation")
    return rank, cond


def _ls(Wb: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    beta, *_ = np.linalg.lstsq(Wb, y, rcond=None)
    return beta, y - Wb @ beta


def translating_links(arm: PSM, samples: int = 16, seed: int = 0) -> list[int]:
    """Bodies that translate with the parallelogram: revolute, their frame's rotation relative to the
    yaw link's frame (frame 1) constant over q̄, and their z axis along the pitch axis z_1 — the
    notes' ``pitch_bottom`` and the dVRK tree's ``pitch_top``. Found numerically from the frames."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, (samples, N_ACTUATED))
    F = arm.body_frames(q)
    R1 = F[:, 1, :3, :3]
    out = []
    for k, body in enumerate(arm.bodies[1:], start=1):
        rel = np.swapaxes(R1, -1, -2) @ F[:, k + 1, :3, :3]
        if body.joint == "R" and np.abs(rel - rel[0]).max() < 1e-12 and np.abs(rel[0][:, 2] - [0, 0, 1]).max() < 1e-12:
            out.append(k)
    return out


def identify(arm: PSM, samples: Samples, method: str = "sdp", terms: Sequence[str] = ACTUATION_TERMS, *,
             base: BaseParameters | None = None, eps: float = PSEUDO_INERTIA_EPS,
             regularization: float = SDP_REGULARIZATION, prior: Any = None, solver: str = "CLARABEL",
             symmetric_links: bool = True) -> Fit:
    """Fit ``arm``'s parameters to processed samples (SPEC §13).

    ``method``: ``"ols"`` ``β̂ = argmin ‖W_b β − τ‖²``; ``"wls"`` the same with the rows of joint j
    weighted by ``1/σ_j``, σ_j the per-joint noise level of the OLS residual; ``"sdp"``
    ``π̂ = argmin ‖Λ (W π − τ)‖² + λ ‖π − π_prior‖²`` (Λ the WLS weights) over the full parameter
    vector π subject to every body's pseudo-inertia ``J_k(π) ⪰ eps 𝟙`` and Coulomb, viscous,
    armature ≥ 0 (physically consistent; cvxpy with ``solver``). ``terms``: the actuation terms
    fitted (the others are zero). ``prior``: parameters (p,) that the regularisation λ =
    ``regularization`` pulls the unidentifiable directions toward (default ``arm.parameters``).
    ``symmetric_links`` (sdp): the links that translate with the parallelogram
    (:func:`translating_links`) have their centre of mass on their link line in the
    parallelogram's plane (first moment ``my = 0`` in their DH frame), as straight symmetric links
    do. That in-plane offset is one base parameter of its own (measured on the recording: a few
    1e-4 kg·m, within its standard deviation), and without it the arm folds exactly into a
    3-joint MuJoCo tree (:mod:`dvrk_model.mjcf`); ``False`` leaves it free.

    Standard deviations: ``σ² (W_bᵀ W_b)⁻¹`` (weighted for wls/sdp), with σ² the residual variance
    divided by the filter's noise bandwidth κ (:attr:`Samples.noise_bandwidth`): the filtered
    residual of white noise keeps κ of its variance but the estimate's variance is that of the
    unfiltered noise (W is smooth). Raises ``ValueError`` for samples without efforts, too few
    samples, a joint that does not move or data that cannot identify every base parameter.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if samples.tau is None:
        raise ValueError("the samples have no efforts (tau): a fit needs them")
    bp = base_parameters(arm, terms) if base is None else base
    if base is not None and not np.array_equal(base.columns, parameter_columns(arm, terms)):
        raise ValueError(f"base was computed for other actuation terms than terms={list(terms)}")
    need = MIN_SAMPLES_PER_PARAMETER * bp.rank
    if samples.n < need:
        raise ValueError(f"{samples.n} samples after processing is too few to fit {bp.rank} base parameters "
                         f"(need ≥ {need}); record longer")
    W = regressor_rows(arm, samples)
    Wb = W[:, bp.independent]
    y = samples.tau.reshape(-1)
    m, r = Wb.shape
    rank, cond = _check_excitation(arm, samples, Wb, bp)
    kappa = samples.noise_bandwidth
    t0 = time.perf_counter()
    beta, res = _ls(Wb, y)
    dof = m - r
    sigma = np.sqrt(np.sum(res.reshape(-1, N_ACTUATED) ** 2, axis=0) / (dof / N_ACTUATED) / kappa)
    weights = np.ones(N_ACTUATED)
    if method in ("wls", "sdp"):
        weights = 1.0 / np.where(sigma > 0, sigma, 1.0)
        w = np.tile(weights, samples.n)
        beta, res_w = _ls(Wb * w[:, None], y * w)
        s2 = float(res_w @ res_w) / dof / kappa
        cov = s2 * np.linalg.inv((Wb * w[:, None]).T @ (Wb * w[:, None]))
        cond = float(np.linalg.cond(Wb * w[:, None]))
    else:
        cov = float(res @ res) / dof / kappa * np.linalg.inv(Wb.T @ Wb)
    solve_time = time.perf_counter() - t0
    std = np.sqrt(np.diag(cov))
    params, desc = None, "numpy.linalg.lstsq"
    if method == "sdp":
        zero = [N_BODY_PARAMETERS * k + 2 for k in translating_links(arm)] if symmetric_links else []
        params, solve_time, desc = _sdp(arm, bp, Wb, y, np.tile(weights, samples.n), terms, eps, regularization,
                                        arm.parameters if prior is None else np.asarray(prior, dtype=float), solver,
                                        zero)
        beta = bp.beta(params)
    tau_hat = (Wb @ beta).reshape(-1, N_ACTUATED)
    return Fit(method, bp, beta, std, params, sigma, relative_errors(samples.tau, tau_hat), cond, rank,
               solve_time, samples.n, desc, weights)


def _need_cvxpy() -> Any:
    from ._cli import require

    cp = require("cvxpy", purpose="method 'sdp' (physically consistent identification)")
    require("clarabel", purpose="method 'sdp' (its SDP solver)")
    return cp


#: pseudo-inertia J = Σ_i π_i B_i (the linear map of links.pseudo_inertia, one 4×4 per parameter)
_PSEUDO_BASIS = np.array([pseudo_inertia(e) for e in np.eye(N_BODY_PARAMETERS)])


def _sdp(arm: PSM, bp: BaseParameters, Wb: np.ndarray, y: np.ndarray, w: np.ndarray, terms: Sequence[str],
         eps: float, lam: float, prior: np.ndarray, solver: str,
         zero: Sequence[int] = ()) -> tuple[np.ndarray, float, str]:
    """The physically consistent fit: see :func:`identify`. Returns (π̂, solve time, solver text)."""
    cp = _need_cvxpy()
    from scipy.linalg import qr

    # ‖Λ (W_b E π − y)‖² = ‖R E π − Qᵀ Λ y‖² + const with Λ W_b = Q R: r rows instead of 3 M
    Q, R = qr(Wb * w[:, None], mode="economic")
    z = Q.T @ (y * w)
    rows = len(y)
    p = len(arm.parameters)
    pi = cp.Variable(p)
    nb = N_BODY_PARAMETERS * arm.n
    cons = []
    for k in range(arm.n):
        seg = pi[N_BODY_PARAMETERS * k:N_BODY_PARAMETERS * (k + 1)]
        J = sum(seg[i] * _PSEUDO_BASIS[i] for i in range(N_BODY_PARAMETERS))
        cons.append(0.5 * (J + J.T) >> eps * np.eye(4))
    for j in range(N_ACTUATED):
        for t in ACTUATION_TERMS:
            i = nb + len(ACTUATION_TERMS) * j + ACTUATION_TERMS.index(t)
            if t not in terms:
                cons.append(pi[i] == 0)
            elif t != "offset":
                cons.append(pi[i] >= 0)
    cons += [pi[i] == 0 for i in zero]
    objective = cp.sum_squares(R @ bp.E @ pi - z) / rows + lam * cp.sum_squares(pi - prior)
    prob = cp.Problem(cp.Minimize(objective), cons)
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        raise ValueError(f"the SDP solver {solver} failed: {exc}") from None
    if prob.status not in ("optimal", "optimal_inaccurate") or pi.value is None:
        raise ValueError(f"the SDP did not solve: status {prob.status}")
    if prob.status == "optimal_inaccurate":
        _warn("the SDP solver reports an inaccurate optimum")
    stats = prob.solver_stats
    out = np.array(pi.value, dtype=float)
    # the solver's tolerance leaves ~1e-12 where a bound or an equality holds: make those exact
    for j in range(N_ACTUATED):
        for t in ACTUATION_TERMS:
            i = nb + len(ACTUATION_TERMS) * j + ACTUATION_TERMS.index(t)
            if t not in terms:
                out[i] = 0.0
            elif t != "offset":
                out[i] = max(out[i], 0.0)
    out[list(zero)] = 0.0
    st = float(stats.solve_time) if stats.solve_time is not None else math.nan
    return out, st, f"cvxpy {cp.__version__} + {solver}, {stats.num_iters} iterations, status {prob.status}"


# ---- prediction -----------------------------------------------------------------------------------
def predict_samples(arm: PSM, samples: Samples) -> np.ndarray:
    """What the motors supply according to ``arm`` at the samples: :meth:`~dvrk_model.PSM.actuator_forces`
    (M, 3), home coordinates (N·m, N·m, N); filtered like τ with parallel filtering
    (:meth:`Samples.through_filter`), so that it compares with the processed measured efforts."""
    return samples.through_filter(arm.actuator_forces)


def predict(arm: PSM, rec: Recording, options: Processing | None = None) -> np.ndarray:
    """Efforts (N, 3) that ``arm`` predicts from the recorded motion, one row per recorded sample,
    in the **dVRK's convention** (:func:`dvrk_model.dvrk.efforts_to_dvrk`); NaN where the processing
    gives no value (the ``edge`` samples at each end). Every sample at least ``edge`` samples
    from either end gets a value. With parallel filtering (the default) the predicted efforts go
    through the same zero-phase filter as the measured ones (:func:`predict_samples`)."""
    s = process(rec, options)
    out = np.full((rec.n, N_ACTUATED), np.nan)
    out[s.index] = dvrk.efforts_to_dvrk(predict_samples(arm, s))
    return out


def write_prediction(path: str | Path, efforts: np.ndarray, inputs: Sequence[Any] = ()) -> Path:
    """CSV: a header ``yaw,pitch,insertion``, then one line per sample; NaN rows are ``,,``."""
    lines = [",".join(ACTUATED)]
    for row in np.asarray(efforts, dtype=float):
        lines.append(",".join("" if not math.isfinite(x) else repr(float(x)) for x in row))
    return atomic_write_text(path, "\n".join(lines) + "\n", inputs=inputs)


# ---- excitation -----------------------------------------------------------------------------------
#: Velocity and acceleration limits of an excitation (rad/s, rad/s, m/s; rad/s², rad/s², m/s²):
#: about the envelope of the WPI-AIM excitation that ran on a real dVRK Classic PSM (ref §4).
DEFAULT_MAX_VELOCITY = (1.5, 1.5, 0.3)
DEFAULT_MAX_ACCELERATION = (8.0, 8.0, 2.0)
DEFAULT_HARMONICS = 6
DEFAULT_BASE_FREQUENCY = 0.18      # Hz (WPI-AIM's)
DEFAULT_PERIODS = 5
#: Fraction of each position range and effort limit kept free as a margin.
DEFAULT_MARGIN = 0.05
#: Points per period at which the optimiser evaluates cond and the limits, per harmonic.
POINTS_PER_HARMONIC = 20
#: The optimiser keeps this fraction of every limit at its points (peaks between them go a little higher).
OPTIMISER_SAFETY = 0.98
#: Points per period of the dense check of the limits (at least; also ≥ 4 × the output rate).
DENSE_POINTS = 2000


def fourier_trajectory(t: Any, q0: Any, a: Any, b: Any, base_frequency: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swevers' finite Fourier series (SPEC §13) at times ``t`` (T,) [s]: ``(q, q̇, q̈)`` (T, 3).

    ``q_j(t) = q_j0 + Σ_l [a_jl/(l ω) sin(l ω t) − b_jl/(l ω) cos(l ω t)]``, ω = 2π ``base_frequency``;
    ``q0`` (3,), ``a``, ``b`` (3, L). Units as q̄ (rad, rad, m; a, b in units/s).
    """
    t = np.asarray(t, dtype=float)[:, None, None]
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    w = 2 * np.pi * base_frequency
    lw = w * np.arange(1, a.shape[1] + 1)
    s, c = np.sin(lw * t), np.cos(lw * t)
    q = np.asarray(q0, dtype=float) + np.sum(a / lw * s - b / lw * c, axis=-1)
    qd = np.sum(a * c + b * s, axis=-1)
    qdd = np.sum(lw * (-a * s + b * c), axis=-1)
    return q, qd, qdd


def _coefficients(x: np.ndarray, L: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Free variables → (q0, a, b) with the trajectory at rest at t = 0 (and every period):
    ``Σ_l a_jl = 0`` (q̇(0) = 0) and ``Σ_l l b_jl = 0`` (q̈(0) = 0)."""
    q0 = x[:N_ACTUATED]
    fa = x[N_ACTUATED:N_ACTUATED + N_ACTUATED * (L - 1)].reshape(N_ACTUATED, L - 1)
    fb = x[N_ACTUATED + N_ACTUATED * (L - 1):].reshape(N_ACTUATED, L - 1)
    ls = np.arange(1, L)
    a = np.hstack([fa, -fa.sum(axis=1, keepdims=True)])
    b = np.hstack([fb, -(fb @ ls)[:, None] / L])
    return q0, a, b


@dataclass(frozen=True, eq=False)
class ExcitationLimits:
    """Bounds an excitation keeps, in home coordinates q̄: positions ``lower``/``upper`` (3,) (already
    shrunk by the margin), ``velocity``, ``acceleration`` (3,) magnitudes, ``effort`` (3,) magnitudes."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray

    @classmethod
    def of(cls, arm: PSM, max_velocity: Any = DEFAULT_MAX_VELOCITY, max_acceleration: Any = DEFAULT_MAX_ACCELERATION,
           margin: float = DEFAULT_MARGIN) -> ExcitationLimits:
        if not 0 <= margin < 0.5:
            raise ValueError(f"margin must be in [0, 0.5) (a fraction of each range); got {margin}")
        lo, hi = arm.limits.lower, arm.limits.upper
        span = hi - lo
        v = np.asarray(max_velocity, dtype=float)
        acc = np.asarray(max_acceleration, dtype=float)
        for name, x in (("max_velocity", v), ("max_acceleration", acc)):
            if x.shape != (N_ACTUATED,) or not np.all(np.isfinite(x) & (x > 0)):
                raise ValueError(f"{name} must be {N_ACTUATED} finite numbers > 0; got {x.tolist()}")
        return cls(lo + margin * span, hi - margin * span, v, acc, arm.limits.effort * (1 - margin))

    def ratios(self, arm: PSM, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> dict[str, np.ndarray]:
        """Per joint, the largest fraction of each limit used (≤ 1 within limits): ``position`` is
        the excursion beyond the centre relative to the half-range."""
        mid, half = (self.upper + self.lower) / 2, (self.upper - self.lower) / 2
        tau = arm.actuator_forces(q, qd, qdd)
        return {"position": np.max(np.abs(q - mid), axis=0) / half,
                "velocity": np.max(np.abs(qd), axis=0) / self.velocity,
                "acceleration": np.max(np.abs(qdd), axis=0) / self.acceleration,
                "effort": np.max(np.abs(tau), axis=0) / self.effort}

    def within(self, arm: PSM, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> bool:
        return all(bool(np.all(r <= 1.0)) for r in self.ratios(arm, q, qd, qdd).values())


def excitation_cond(arm: PSM, base: BaseParameters, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> float:
    """``cond(W_b)`` (2-norm, SI units) of the base regressor stacked over the states (T, 3)."""
    Wb = base.columns_of(arm.regressor(q, qd, qdd)).reshape(-1, base.rank)
    s = np.linalg.svd(Wb, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


@dataclass(frozen=True, eq=False)
class Excitation:
    """An excitation trajectory (:func:`fourier_trajectory`) in home coordinates: ``q0`` (3,), ``a``,
    ``b`` (3, L), ``base_frequency`` [Hz]; ``cond`` its base regressor's condition number over one
    period densely sampled; ``random_cond`` (n,) the same for random Fourier trajectories of the
    same size (same L and frequency, scaled to the largest amplitude within the limits); ``ratios``
    the fraction of every limit used (dense sampling, see :meth:`ExcitationLimits.ratios`);
    ``limits``; ``iterations``, ``seconds`` of the optimiser."""

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    base_frequency: float
    cond: float
    random_cond: np.ndarray
    ratios: dict[str, np.ndarray]
    limits: ExcitationLimits
    iterations: int = 0
    seconds: float = 0.0

    @property
    def period(self) -> float:
        return 1.0 / self.base_frequency

    def sample(self, rate: float, periods: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(t, q̄, q̄̇, q̄̈)`` at ``rate`` [Hz] over ``periods`` periods: t = i / rate, i = 0 … ⌊periods T rate⌋."""
        n = math.floor(periods * self.period * rate + 1e-9) + 1
        t = np.arange(n) / rate
        return (t, *fourier_trajectory(t, self.q0, self.a, self.b, self.base_frequency))


def _dense_times(base_frequency: float, rate: float = 0.0) -> np.ndarray:
    n = max(DENSE_POINTS, math.ceil(4 * rate / base_frequency))
    return np.arange(n) / (n * base_frequency)


def _scale_into_limits(arm: PSM, lim: ExcitationLimits, q0: np.ndarray, a: np.ndarray, b: np.ndarray,
                       f: float, t: np.ndarray, s_max: Any = math.inf, t_coarse: np.ndarray | None = None
                       ) -> np.ndarray:
    """Largest per-joint scales s (3,), s_j ≤ ``s_max``, with (q0, s a, s b) within ``lim`` at times t:
    exact for positions, velocities and accelerations (joint j's are affine in s_j), then one common
    factor for the efforts (which couple the joints): bisection (16 steps) at the times ``t_coarse``
    (default t), then reduced by 2 % steps until the efforts hold at every time t."""
    q, qd, qdd = fourier_trajectory(t, q0, a, b, f)
    if np.any((q0 < lim.lower) | (q0 > lim.upper)):
        return np.zeros(N_ACTUATED)
    d = q - q0                          # q0 + s d within [lower, upper]: s ≤ room / d on each side
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(d > 0, (lim.upper - q0) / d, np.inf)
        down = np.where(d < 0, (lim.lower - q0) / d, np.inf)
        caps = np.stack([np.min(up, axis=0), np.min(down, axis=0), lim.velocity / np.max(np.abs(qd), axis=0),
                         lim.acceleration / np.max(np.abs(qdd), axis=0)])
    s_hi = np.minimum(np.asarray(s_max, dtype=float), np.min(caps, axis=0) * (1 - 1e-12))

    def effort_ok(k: float, times: np.ndarray) -> bool:
        s = k * s_hi[:, None]
        return bool(np.all(np.abs(arm.actuator_forces(*fourier_trajectory(times, q0, s * a, s * b, f))) <= lim.effort))

    if effort_ok(1.0, t):
        return s_hi
    lo, hi = 0.0, 1.0
    for _ in range(16):
        mid_k = 0.5 * (lo + hi)
        lo, hi = (mid_k, hi) if effort_ok(mid_k, t if t_coarse is None else t_coarse) else (lo, mid_k)
    while lo > 1e-6 and not effort_ok(lo, t):
        lo *= 0.98
    return lo * s_hi


def random_excitation(arm: PSM, harmonics: int, base_frequency: float, rng: np.random.Generator,
                      limits: ExcitationLimits, t: np.ndarray, t_coarse: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random Fourier trajectory at rest at t = 0: q0 the centre of the position box, free
    coefficients standard normal, each joint scaled to the largest amplitude its position,
    velocity and acceleration limits allow, then all together within the effort limits (at times t)."""
    L = harmonics
    x = np.concatenate([(limits.lower + limits.upper) / 2, rng.standard_normal(2 * N_ACTUATED * (L - 1))])
    q0, a, b = _coefficients(x, L)
    s = _scale_into_limits(arm, limits, q0, a, b, base_frequency, t, t_coarse=t_coarse)[:, None]
    return q0, s * a, s * b


def optimise_excitation(arm: PSM, harmonics: int = DEFAULT_HARMONICS, base_frequency: float = DEFAULT_BASE_FREQUENCY,
                        *, base: BaseParameters | None = None, terms: Sequence[str] = ACTUATION_TERMS,
                        max_velocity: Any = DEFAULT_MAX_VELOCITY, max_acceleration: Any = DEFAULT_MAX_ACCELERATION,
                        margin: float = DEFAULT_MARGIN, seed: int = 0, n_random: int = 10, maxiter: int = 100,
                        points: int | None = None, rate: float = WPI_RATE) -> Excitation:
    """Minimise ``log cond(W_b)`` over a Fourier excitation within the limits (Swevers et al. 1997).

    Variables: q0 and the coefficients of ``harmonics`` ≥ 2 harmonics per joint, with the trajectory
    at rest at t = 0 (so it starts and ends a period at rest: :func:`_coefficients`). ``W_b`` and the
    limits (:class:`ExcitationLimits`: positions within the arm's limits less ``margin``, velocity,
    acceleration, and the efforts ``arm`` predicts within its effort limits less ``margin``) are
    evaluated at ``points`` times per period (default :data:`POINTS_PER_HARMONIC` × harmonics) by
    SLSQP (``maxiter``); it starts from the best of ``n_random`` random trajectories
    (:func:`random_excitation`, seeded). The result is then checked on one period sampled densely
    (≥ :data:`DENSE_POINTS` points and ≥ 4 × ``rate``) and, if a limit is exceeded between the
    optimiser's points, its amplitude is scaled down until every limit holds there.
    """
    from scipy.optimize import minimize

    if isinstance(harmonics, bool) or not isinstance(harmonics, (int, np.integer)) or harmonics < 2:
        raise ValueError(f"harmonics must be an integer ≥ 2; got {harmonics!r}")
    if not (math.isfinite(base_frequency) and base_frequency > 0):
        raise ValueError(f"base_frequency must be a finite number > 0 Hz; got {base_frequency!r}")
    if n_random < 1:
        raise ValueError(f"n_random must be ≥ 1; got {n_random}")
    t0 = time.perf_counter()
    bp = base_parameters(arm, terms) if base is None else base
    lim = ExcitationLimits.of(arm, max_velocity, max_acceleration, margin)
    L, f = int(harmonics), float(base_frequency)
    n_pts = POINTS_PER_HARMONIC * L if points is None else int(points)
    if 3 * n_pts < bp.rank:
        raise ValueError(f"points must give at least {bp.rank} regressor rows (≥ {math.ceil(bp.rank / 3)} points); "
                         f"got {n_pts}")
    t_opt = np.arange(n_pts) / (n_pts * f)
    t_dense = _dense_times(f, rate)
    rng = np.random.default_rng(seed)
    randoms = [random_excitation(arm, L, f, rng, lim, t_dense, t_opt) for _ in range(n_random)]
    random_cond = np.array([excitation_cond(arm, bp, *fourier_trajectory(t_dense, *c, f)) for c in randoms])
    best = randoms[int(np.argmin(random_cond))]
    # free variables of the best random start
    x0 = np.concatenate([best[0], best[1][:, :-1].ravel(), best[2][:, :-1].ravel()])

    mid, half = (lim.upper + lim.lower) / 2, OPTIMISER_SAFETY * (lim.upper - lim.lower) / 2
    vel, acc, eff = (OPTIMISER_SAFETY * x for x in (lim.velocity, lim.acceleration, lim.effort))

    # the optimiser works on z = x / D: positions in half-ranges, coefficients in velocity limits
    D = np.concatenate([half, np.repeat(lim.velocity, L - 1), np.repeat(lim.velocity, L - 1)])

    def traj(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return fourier_trajectory(t_opt, *_coefficients(z * D, L), f)

    def cost(x: np.ndarray) -> float:
        c = excitation_cond(arm, bp, *traj(x))
        return math.log(c) if math.isfinite(c) else 1e3

    coulomb = arm.actuation.coulomb

    def cons(x: np.ndarray) -> np.ndarray:
        q, qd, qdd = traj(x)
        # efforts bounded smoothly: Coulomb friction at its worst sign, |τ − f_c sign(q̇)| + f_c
        bound = np.abs(arm.actuator_forces(q, qd, qdd) - coulomb * np.sign(qd)) + coulomb
        return np.concatenate([(1 - ((q - mid) / half) ** 2).ravel(), (1 - (qd / vel) ** 2).ravel(),
                               (1 - (qdd / acc) ** 2).ravel(), (1 - (bound / eff) ** 2).ravel()])

    # SLSQP may wander off (a step far outside the limits): keep the best iterate (nearly) within
    # them; the scaling below then makes every limit hold exactly on the dense sampling
    kept = {"z": x0 / D, "f": cost(x0 / D)}

    def keep_best(z: np.ndarray) -> None:
        if np.min(cons(z)) >= -1e-3:
            fz = cost(z)
            if fz < kept["f"]:
                kept.update(z=np.array(z), f=fz)

    res = minimize(cost, x0 / D, method="SLSQP", constraints=[{"type": "ineq", "fun": cons}],
                   options={"maxiter": maxiter, "ftol": 1e-6}, callback=keep_best)
    keep_best(res.x)
    q0, a, b = _coefficients(kept["z"] * D, L)
    s = _scale_into_limits(arm, lim, q0, a, b, f, t_dense, 1.0, t_coarse=t_opt)[:, None]
    a, b = s * a, s * b
    cond = excitation_cond(arm, bp, *fourier_trajectory(t_dense, q0, a, b, f))
    if not cond < float(np.min(random_cond)):     # no better than the start after all (e.g. after scaling)
        q0, a, b = best
        cond = float(np.min(random_cond))
    ratios = lim.ratios(arm, *fourier_trajectory(t_dense, q0, a, b, f))
    return Excitation(q0, a, b, f, cond, random_cond, ratios, lim, int(res.nit), time.perf_counter() - t0)


def write_excitation(path: str | Path, exc: Excitation, rate: float = WPI_RATE, periods: int = DEFAULT_PERIODS,
                     tool: str | None = None, *, tool_length: float | None = None, arm: Any = "classic") -> Path:
    """The excitation as a dVRK playback file: csv (the ``csv`` recording format), a ``#`` comment
    line, a header ``t,q_yaw,q_pitch,q_insertion,qd_yaw,qd_pitch,qd_insertion``, then one line per
    sample at ``rate`` [Hz] over ``periods`` periods, in the **dVRK's joint values** (``measured_js``:
    rad, rad, m; rad/s, rad/s, m/s; :func:`dvrk_model.dvrk.joints_to_dvrk`). It starts and ends at rest."""
    t, q, qd, _ = exc.sample(rate, periods)
    qv, qdv, _ = dvrk.joints_to_dvrk(q, qd, tool=tool, tool_length=tool_length, arm=arm)
    comment = (f"# dvrk_model.identify excite: {periods} periods of {exc.period:.6g} s at {rate:g} Hz, "
               f"{exc.a.shape[1]} harmonics of {exc.base_frequency:g} Hz; dVRK joint values (rad, rad, m) and "
               f"velocities; cond(W_b) {exc.cond:.4g} (random: median {np.median(exc.random_cond):.4g})")
    lines = [comment, ",".join((CSV_TIME, *CSV_Q, *CSV_QD))]
    for i in range(len(t)):
        lines.append(",".join(repr(float(x)) for x in (t[i], *qv[i], *qdv[i])))
    return atomic_write_text(path, "\n".join(lines) + "\n")


# ---- tables, reports, plots -----------------------------------------------------------------------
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
        lines.append(f"{i + 1:>3}  {b:>12.5g}  {sd:>10.3g}  {lab}")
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
    from . import __version__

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
    from .params import save_params

    return save_params(path, arm, description, provenance=prov)


# ---- command line ---------------------------------------------------------------------------------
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
    from ._cli import finite_float, nonneg_int, positive_float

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
    _add_arm(p)
    p.add_argument("--no-regressor-filter", dest="regressor_filter", action="store_false",
                   help="WPI-AIM's processing: the regressor (and predicted efforts) of the filtered states, not "
                        "filtered themselves (default: filtered like the efforts, parallel filtering)")
    _add_backend(p)


def _add_arm(p: argparse.ArgumentParser) -> None:
    """``--arm``, ``--tool``, ``--tool-length`` (the shared arguments; ``--params`` is each command's own)."""
    from ._cli import add_arm_arguments

    add_arm_arguments(p, params=False)


def _add_backend(p: argparse.ArgumentParser) -> None:
    from .backends import BACKENDS

    p.add_argument("--backend", choices=BACKENDS, default="auto", help="dynamics backend (default auto)")


def _parser() -> argparse.ArgumentParser:
    from ._cli import OneLineParser, finite_float, nonneg_int, positive_float

    top = OneLineParser(prog=PROG, description="Identify the PSM's dynamics from a dVRK recording (docs/model.md §11): "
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
    _add_arm(e)
    e.add_argument("-o", "--output", required=True, metavar="TRAJ.csv", help="trajectory file to write")
    _add_backend(e)
    e.add_argument("--plot", metavar="TRAJ.png", help="plot one period")
    return top


def _processing(args: argparse.Namespace, arm: PSM) -> Processing:
    return Processing(order=args.order, cutoff=None if args.cutoff == 0 else args.cutoff, edge=args.edge,
                      velocity=args.velocity, tool=args.tool, regressor_filter=args.regressor_filter,
                      tool_length=args.tool_length, arm=arm)


def _load(args: argparse.Namespace, bodies: str | None = None) -> PSM:
    """The model of a command: ``--params`` (its bodies must agree with ``bodies`` if given), else
    ``PSM(bodies=bodies)`` (the package's defaults); with ``--backend``."""
    if args.params is None:
        if args.arm is not None:
            return PSM(arm=args.arm, backend=args.backend, tool=args.tool, tool_length=args.tool_length)
        return PSM(bodies=bodies or "dvrk", backend=args.backend, tool=args.tool, tool_length=args.tool_length)
    from .params import load_params

    arm = load_params(args.params)
    if bodies is not None and bodies != arm.body_set:
        raise ValueError(f"--bodies {bodies} differs from the bodies of {args.params} ({arm.body_set})")
    if args.arm is not None and arm.arm.name != load_arm(args.arm).name:
        raise ValueError(f"--arm {args.arm}: {args.params} describes the {arm.arm.name!r} arm")
    if args.tool is not None or args.tool_length is not None:
        arm = arm._replace(tool=args.tool, tool_length=args.tool_length)
    return arm if args.backend == "auto" else arm.with_backend(args.backend)


def _cmd_fit(args: argparse.Namespace) -> int:
    from ._io import check_outputs

    inputs = [args.data, args.params]
    check_outputs(("-o", args.output, ".toml"), ("--report", args.report, None), ("--plot", args.plot, ".png"), inputs=inputs)
    rec = read_recording(args.data, args.format, args.rate)
    if rec.tau is None:
        raise ValueError(f"{args.data}: a fit needs the efforts ({', '.join(CSV_TAU)})")
    arm = _load(args, args.bodies)
    if args.params is None:     # the dVRK's gravity (the recording's base frame), explicitly
        arm = arm._replace(g0=dvrk.g0_from_dvrk(arm=arm))
    options = _processing(args, arm)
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
    from ._io import check_output_path

    check_output_path(args.output, [args.data, args.params])
    arm = _load(args)
    rec = read_recording(args.data, args.format, args.rate)
    efforts = predict(arm, rec, _processing(args, arm))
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
    from ._io import check_outputs

    check_outputs(("-o", args.output, None), ("--plot", args.plot, ".png"), inputs=[args.params])
    if args.periods < 1:
        raise ValueError(f"--periods must be ≥ 1; got {args.periods}")
    arm = _load(args, args.bodies)
    exc = optimise_excitation(arm, args.harmonics, args.base_frequency, max_velocity=args.max_velocity,
                              max_acceleration=args.max_acceleration, margin=args.margin, seed=args.seed,
                              n_random=max(1, args.random), maxiter=args.maxiter, rate=args.rate)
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


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dvrk_model.identify {fit, predict, excite}``; exit 0 on success, 2 on bad input."""
    args = _parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("always", IdentificationWarning)
        return {"fit": _cmd_fit, "predict": _cmd_predict, "excite": _cmd_excite}[args.command](args)


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
