"""Processing: filtering, differentiation, edge cut and the map to home coordinates."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import dvrk
from ..arm import load_arm
from ._common import DEFAULT_CUTOFF, DEFAULT_EDGE, DEFAULT_ORDER, MIN_SPAN, RATE_RTOL, SATURATION

#: Recorded samples per piece when the regressor is computed in pieces (:meth:`Samples.through_filter_chunks`):
#: its memory is ~3 KB per recorded sample of a piece, whatever the recording's length.
REGRESSOR_CHUNK = 8192
#: Fraction of its start below which the filter's impulse response counts as decayed (the overlap of the pieces)
FILTER_TAIL = 1e-16
#: Safety factor on the decay length of the slowest pole (filtfilt runs twice; its padding)
FILTER_MARGIN_FACTOR = 1.5
from .recordings import Recording


@dataclass(frozen=True)
class Processing:
    """How a recording becomes samples for the regressor (docs/model.md §11; defaults: WPI-AIM's).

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
    #: |τ| on yaw or pitch above this [N·m] is saturated (current limit): such samples are left out
    #: of a fit and of the scores (None: keep all). Stale rows (a row equal to the one before, a
    #: repeated read) are replaced by the interpolation of their neighbours before filtering and
    #: left out likewise.
    saturation: float | None = SATURATION
    tool_length: float | None = None
    arm: Any = "classic"

    def __post_init__(self) -> None:
        if self.saturation is not None and not (math.isfinite(self.saturation) and self.saturation > 0):
            raise ValueError(f"Processing.saturation must be a finite effort > 0 N·m (or None); got {self.saturation!r}")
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
        sat = ("" if self.saturation is None else
               f"; samples with |τ_yaw| or |τ_pitch| > {self.saturation:g} N·m (saturated) and stale rows left out")
        return (f"{filt}; q̇ {self.velocity}; q̈ by the 4-point central difference of q̇, then the same filter"
                f"{par}; {self.edge} samples dropped at each end{sat}; tool "
                f"{self.tool if self.tool_length is None else f'of {self.tool_length:g} m'}")

    def as_dict(self) -> dict[str, Any]:
        return {"order": int(self.order), "cutoff_hz": "none" if self.cutoff is None else self.cutoff,
                "edge": int(self.edge),
                "velocity": self.velocity, "tool": self.tool if self.tool_length is None else f"{self.tool_length:g} m", "regressor_filter": bool(self.regressor_filter),
                "saturation_nm": "none" if self.saturation is None else float(self.saturation)}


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
    #: (M,) False where the sample is stale or saturated (left out of fits and scores); None: all usable
    usable: np.ndarray | None = None
    #: how many of the M samples are stale rows / saturated
    n_stale: int = 0
    n_saturated: int = 0
    #: the recording's name, for messages
    source: str = "recording"

    def usable_only(self) -> Samples:
        """The samples without the stale and saturated ones."""
        return self if self.usable is None or bool(np.all(self.usable)) else self.subset(self.usable)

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

    def through_filter_chunks(self, fn: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                              chunk: int = REGRESSOR_CHUNK) -> Iterator[tuple[slice, np.ndarray]]:
        """:meth:`through_filter` in pieces, for memory bounded independently of the recording's length:
        yields ``(sl, out)`` with ``out`` = ``through_filter(fn)[sl]`` for consecutive slices ``sl`` of the
        M samples whose recorded indices span at most ``chunk`` samples. With parallel filtering each
        piece is evaluated and filtered over its span plus :func:`filter_margin` recorded samples each
        side (clipped at the recording's ends, where it is then the same filter as on the whole): the
        filter's impulse response has decayed below :data:`FILTER_TAIL` there, so the pieces agree with
        the whole to rounding (tested)."""
        if self.n == 0:
            return
        if self.states is None or self.filter is None:
            for a in range(0, self.n, chunk):
                sl = slice(a, min(a + chunk, self.n))
                yield sl, fn(self.qbar[sl], self.qbar_d[sl], self.qbar_dd[sl])
            return
        margin = filter_margin(self.rate, *self.filter)
        n_rec = len(self.states[0])
        a = 0
        while a < self.n:
            b = int(np.searchsorted(self.index, self.index[a] + chunk, side="left"))
            b = max(b, a + 1)
            lo, hi = max(0, int(self.index[a]) - margin), min(n_rec, int(self.index[b - 1]) + 1 + margin)
            full = fn(*(x[lo:hi] for x in self.states))
            flat = filter_signal(full.reshape(len(full), -1), self.rate, *self.filter)
            yield slice(a, b), flat.reshape(full.shape)[self.index[a:b] - lo]
            a = b

    def subset(self, mask: Any) -> Samples:
        """The samples where ``mask`` (a boolean array or index array over the M samples) selects."""
        sel = np.arange(self.n)[mask]
        return replace(self, qbar=self.qbar[sel], qbar_d=self.qbar_d[sel], qbar_dd=self.qbar_dd[sel],
                       tau=None if self.tau is None else self.tau[sel], index=self.index[sel],
                       usable=None if self.usable is None else self.usable[sel])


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


def filter_margin(rate: float, order: int = DEFAULT_ORDER, cutoff: float | None = DEFAULT_CUTOFF) -> int:
    """Samples after which the filter's impulse response has decayed below :data:`FILTER_TAIL` of its
    start (from its slowest pole p: ``FILTER_MARGIN_FACTOR · log(FILTER_TAIL) / log |p|``); 0 without filter."""
    if cutoff is None:
        return 0
    from scipy.signal import tf2zpk

    b, a = _butter(order, cutoff, rate)
    r = float(np.max(np.abs(tf2zpk(b, a)[1])))
    return int(math.ceil(FILTER_MARGIN_FACTOR * math.log(FILTER_TAIL) / math.log(r))) if 0 < r < 1 else 0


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
    stale = stale_rows(rec)
    rq, rqd, rtau = (None if x is None else _interpolate(x, stale) for x in (rec.q, rec.qd, rec.tau))
    assert rq is not None
    if check:
        check_rate(replace(rec, q=rq, qd=rqd, tau=rtau) if np.any(stale) else rec)
    f = lambda x: filter_signal(x, rec.rate, opt.order, opt.cutoff)
    q = f(rq)
    if rqd is None or opt.velocity == "differentiated":
        qd = f(central_difference(q, rec.rate))
    else:
        qd = f(rqd)
    qdd = f(central_difference(qd, rec.rate))
    tau = None if rtau is None else f(rtau)
    keep = np.arange(opt.edge, rec.n - opt.edge)
    full = dvrk.joints_from_dvrk(q, qd, qdd, tool=opt.tool, tool_length=opt.tool_length, arm=opt.arm)
    tau_bar = None if tau is None else dvrk.efforts_from_dvrk(tau[keep], arm=opt.arm)
    parallel = opt.regressor_filter and opt.cutoff is not None
    sat = saturated_rows(rec, opt.saturation)
    usable = ~(stale | sat)[keep]
    return Samples(full[0][keep], full[1][keep], full[2][keep], tau_bar, keep, rec.rate, rec.n,
                   noise_bandwidth(rec.rate, opt.order, opt.cutoff),
                   states=full if parallel else None, filter=(opt.order, opt.cutoff) if parallel else None,
                   usable=usable, n_stale=int(np.sum(stale[keep])), n_saturated=int(np.sum(sat[keep])),
                   source=rec.source)


def stale_rows(rec: Recording) -> np.ndarray:
    """(N,) True where a row repeats the one before in every column (a stale read of the controller)."""
    cols = [x for x in (rec.q, rec.qd, rec.tau) if x is not None]
    data = np.hstack(cols)
    out = np.zeros(rec.n, dtype=bool)
    out[1:] = np.all(data[1:] == data[:-1], axis=1)
    return out


def saturated_rows(rec: Recording, limit: float | None = SATURATION) -> np.ndarray:
    """(N,) True where the raw |τ_yaw| or |τ_pitch| exceeds ``limit`` [N·m] (all False without efforts or limit)."""
    if rec.tau is None or limit is None:
        return np.zeros(rec.n, dtype=bool)
    return np.any(np.abs(rec.tau[:, :2]) > limit, axis=1)


def _interpolate(x: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """``x`` (N, k) with the rows where ``bad`` replaced by linear interpolation of the good ones."""
    if not np.any(bad):
        return x
    good = np.flatnonzero(~bad)
    t = np.arange(len(x))
    return np.stack([np.interp(t, good, x[good, j]) for j in range(x.shape[1])], axis=1)
