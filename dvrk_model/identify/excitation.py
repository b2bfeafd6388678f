"""Excitation: optimised Fourier trajectories within position, velocity, acceleration and effort limits."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import dvrk
from .._io import atomic_write_text
from ..model import N_ACTUATED
from ..psm import ACTUATION_TERMS, PSM
from ._common import CSV_Q, CSV_QD, CSV_TIME, WPI_RATE
from .base import base_parameters, BaseParameters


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
    """Swevers' finite Fourier series (docs/model.md §11) at times ``t`` (T,) [s]: ``(q, q̇, q̈)`` (T, 3).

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
                        points: int | None = None, rate: float = WPI_RATE,
                        progress: Callable[[int, int], None] | None = None) -> Excitation:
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
    ``progress(done, total)`` is called after each random start and each optimiser iteration
    (total ``n_random + maxiter``; the optimiser may stop early).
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
    total, done = n_random + maxiter, [0]

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(min(done[0], total), total)

    randoms = []
    for _ in range(n_random):
        randoms.append(random_excitation(arm, L, f, rng, lim, t_dense, t_opt))
        tick()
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
        tick()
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
