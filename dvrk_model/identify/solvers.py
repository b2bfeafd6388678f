"""Solvers: OLS, WLS and the physically consistent SDP fit of the base parameters."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import friction
from ..links import pseudo_inertia
from ..model import ACTUATED, N_ACTUATED, UNITS
from ..newton_euler import N_BODY_PARAMETERS
from ..psm import ACTUATION_TERMS, PSM
from ._common import (
    _warn, COND_WARN, DATA_COND_MAX, METHODS, MIN_SAMPLES_PER_PARAMETER, MIN_SPAN, PSEUDO_INERTIA_EPS,
    SDP_REGULARIZATION)
from .base import (
    base_parameters, BaseParameters, extended_parameters, extended_regressor, parameter_columns, split_terms,
    with_extended)
from .processing import Samples


def regressor_rows(arm: PSM, samples: Samples, extra: Sequence[str] = ()) -> np.ndarray:
    """The arm's regressor stacked over the samples (3 M, p), sample-major (row 3 i + j: joint j);
    filtered like τ with parallel filtering (:meth:`Samples.through_filter`); with the columns of the
    ``extra`` friction terms appended (:func:`~dvrk_model.identify.base.extended_regressor`)."""
    Y = samples.through_filter(lambda q, v, a: extended_regressor(arm, extra, q, v, a))
    return Y.reshape(-1, Y.shape[-1])


def regressor_chunks(arm: PSM, samples: Samples, extra: Sequence[str] = (), columns: Any = None
                     ) -> Iterator[tuple[slice, np.ndarray]]:
    """:func:`regressor_rows` in pieces: ``(sl, rows)`` with rows (3 m, k) of the samples ``sl``
    (:meth:`Samples.through_filter_chunks`), restricted to ``columns`` if given."""
    for sl, Y in samples.through_filter_chunks(lambda q, v, a: extended_regressor(arm, extra, q, v, a)):
        Y = Y.reshape(-1, Y.shape[-1])
        yield sl, (Y if columns is None else Y[:, columns])


def _r_update(R: np.ndarray | None, rows: np.ndarray) -> np.ndarray:
    """The R factor of ``[previous rows; rows]`` from the previous R factor (a running QR: memory of one piece)."""
    from scipy.linalg import qr

    stack = rows if R is None else np.vstack([R, rows])
    if len(stack) == 0:
        return np.zeros((0, rows.shape[1]))
    return qr(stack, mode="r")[0][:min(stack.shape)]


def joint_factors(arm: PSM, groups: Sequence[Samples], bp: BaseParameters, own_offsets: bool = False
                  ) -> list[np.ndarray]:
    """Per joint j, the R factor (c, c) of ``[W_b,j  F_j  y_j]`` (the base regressor's rows of joint j over
    every sample of every recording, the own-offset columns F, the efforts), accumulated piece by piece
    (:func:`regressor_chunks`): ``‖W_b,j β + F_j u − y_j‖² = ‖R_j [β; u; −1]‖²`` for every β, u, so the
    least-squares fits, their residuals per joint and the SDP need these and never the stacked regressor."""
    k = len(groups)
    nf = N_ACTUATED * (k - 1) if own_offsets and k > 1 else 0
    R: list[np.ndarray | None] = [None] * N_ACTUATED
    for g_i, g in enumerate(groups):
        for sl, W in regressor_chunks(arm, g, bp.extra, bp.independent):
            m = sl.stop - sl.start
            tau = g.tau[sl]
            for j in range(N_ACTUATED):
                F = np.zeros((m, nf))
                if nf and g_i >= 1:
                    F[:, N_ACTUATED * (g_i - 1) + j] = 1.0
                R[j] = _r_update(R[j], np.hstack([W[j::N_ACTUATED], F, tau[:, j:j + 1]]))
    return [r for r in R]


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
    #: (k − 1, 3) the own offsets of recordings 2 … k (``own_offsets``), else None
    recording_offsets: np.ndarray | None = None

    def predict(self, arm: PSM, samples: Samples) -> np.ndarray:
        """Efforts τ̄ (M, 3) of the fitted model at the samples (home coordinates)."""
        out = np.empty((samples.n, N_ACTUATED))
        for sl, W in regressor_chunks(arm, samples, self.base.extra, self.base.independent):
            out[sl] = (W @ self.beta).reshape(-1, N_ACTUATED)
        return out

    def arm(self, arm: PSM) -> PSM:
        """``arm`` with the identified parameters (``sdp`` only: standard parameters are needed)."""
        if self.parameters is None:
            raise ValueError(f"a {self.method} fit identifies base parameters only; use method='sdp' for a "
                             "physically consistent full parameter set")
        return with_extended(arm, self.parameters, self.base.extra)


def _check_efforts(s: Samples) -> None:
    """ValueError naming the recording if a joint's efforts are constant (zero, saturated flat, …)."""
    tau = s.tau if s.usable is None else s.tau[s.usable]
    if tau is None or len(tau) == 0:
        return
    flat = [ACTUATED[j] for j in range(N_ACTUATED) if float(np.ptp(tau[:, j])) <= 1e-12 * max(1.0, float(np.max(np.abs(tau[:, j]))))]
    if flat:
        raise ValueError(f"{s.source}: the efforts of joint {', '.join(flat)} are constant after processing (a dead "
                         "channel or a recording without efforts?): nothing to fit")


def _check_moving(qbar: np.ndarray) -> None:
    """ValueError naming the joints that do not move (span below MIN_SPAN)."""
    span = np.ptp(qbar, axis=0)
    still = [f"{ACTUATED[j]} (spans {span[j]:.3g} {UNITS[j]})" for j in range(N_ACTUATED) if span[j] < MIN_SPAN]
    if still:
        raise ValueError(f"the trajectory does not excite the arm: joint {', '.join(still)} does not move; a fit needs "
                         "every joint moving (e.g. `python -m dvrk_model.identify excite`)")


def _check_excitation(arm: PSM, qbar: np.ndarray, Wb: np.ndarray, base: BaseParameters) -> tuple[int, float]:
    """Rank and condition number of the data's base regressor with its columns scaled to unit norm
    (independent of the parameters' units: a q̄⁴ column of the insertion in m is ~1e-3 of a q̄ column);
    ValueError if a joint does not move or the data cannot identify every base parameter; a warning if
    it is badly conditioned. ``Wb``: the base regressor, or its R factor (same singular values and
    column norms)."""
    _check_moving(qbar)
    norms = np.linalg.norm(Wb, axis=0)
    Ws = Wb / np.where(norms > 0, norms, 1.0)
    s = np.linalg.svd(Ws, compute_uv=False)
    rank = int(np.sum(s > s[0] / DATA_COND_MAX))
    if rank < base.rank:
        _, _, Vt = np.linalg.svd(Ws, full_matrices=False)
        worst = [base.labels[i] for i in np.argsort(-np.abs(Vt[-1]))[:2]]
        raise ValueError(f"the trajectory does not excite the arm: the data's base regressor has rank {rank} < "
                         f"{base.rank} base parameters (unidentifiable, e.g. {'; '.join(worst)})")
    cond = float(s[0] / s[-1])
    if cond > COND_WARN:
        _warn(f"the base regressor of the data is badly conditioned (cond {cond:.3g} > {COND_WARN:g}) with its columns "
              "scaled to unit norm: the base parameters are poorly determined; use a richer excitation")
    return rank, float(np.linalg.cond(Wb))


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


def identify(arm: PSM, samples: Samples | Sequence[Samples], method: str = "sdp",
             terms: Sequence[str] = ACTUATION_TERMS, *,
             base: BaseParameters | None = None, eps: float = PSEUDO_INERTIA_EPS,
             regularization: float = SDP_REGULARIZATION, prior: Any = None, solver: str = "CLARABEL",
             symmetric_links: bool = True, own_offsets: bool = False,
             ridge: tuple[float, np.ndarray, np.ndarray] | None = None) -> Fit:
    """Fit ``arm``'s parameters to processed samples (docs/model.md §11).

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

    ``samples``: one :class:`Samples` or a sequence of them (several recordings, each processed on
    its own, stacked); ``own_offsets``: each recording after the first gets its own offset per joint
    (free columns; :attr:`Fit.recording_offsets`). ``ridge`` = ``(λ, d (r,), β_prior (r,))`` adds
    ``λ Σ_i d_i A_ii (β_i − β_prior,i)²`` (A = W_bᵀ Λ² W_b: λ dimensionless) to the least-squares objective (a calibration toward a prior,
    :mod:`~dvrk_model.identify.calibrate`); the SDP's ``regularization`` then pulls toward ``prior``.

    Standard deviations: ``σ² (W_bᵀ W_b)⁻¹`` (weighted for wls/sdp), with σ² the residual variance
    divided by the filter's noise bandwidth κ (:attr:`Samples.noise_bandwidth`): the filtered
    residual of white noise keeps κ of its variance but the estimate's variance is that of the
    unfiltered noise (W is smooth). Raises ``ValueError`` for samples without efforts, too few
    samples, a joint that does not move or data that cannot identify every base parameter.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    groups = [samples] if isinstance(samples, Samples) else list(samples)
    if not groups:
        raise ValueError("samples: give at least one recording's samples")
    if any(g.tau is None for g in groups):
        raise ValueError("the samples have no efforts (tau): a fit needs them")
    _check_moving(np.vstack([g.qbar for g in groups]))
    for g in groups:
        _check_efforts(g)
    groups = [g.usable_only() for g in groups]       # stale and saturated samples are left out
    bp = base_parameters(arm, terms) if base is None else base
    if base is not None and not np.array_equal(base.columns, parameter_columns(arm, terms)):
        raise ValueError(f"base was computed for other actuation terms than terms={list(terms)}")
    n_all = sum(g.n for g in groups)
    need = MIN_SAMPLES_PER_PARAMETER * bp.rank
    if n_all < need:
        raise ValueError(f"{n_all} samples after processing is too few to fit {bp.rank} base parameters "
                         f"(need ≥ {need}); record longer")
    # per joint the R factor of [W_b F y] (memory of one piece of the regressor, not of the recording)
    Rj = joint_factors(arm, groups, bp, own_offsets)
    r = bp.rank
    nf = Rj[0].shape[1] - r - 1
    m = N_ACTUATED * n_all
    yy = np.array([float(np.sum(R[:, -1] ** 2)) for R in Rj])

    def rss(R: np.ndarray, x: np.ndarray) -> float:
        return float(np.sum((R[:, :-1] @ x - R[:, -1]) ** 2))

    S = np.vstack(Rj)                                  # the unweighted problem, (3 c) rows
    rank, cond = _check_excitation(arm, np.vstack([g.qbar for g in groups]), S[:, :r], bp)
    kappa = float(np.mean([g.noise_bandwidth for g in groups]))
    t0 = time.perf_counter()
    beta, *_ = np.linalg.lstsq(S[:, :-1], S[:, -1], rcond=None)
    dof = m - (r + nf)
    sigma = np.sqrt(np.array([rss(R, beta) for R in Rj]) / (dof / N_ACTUATED) / kappa)
    weights = np.ones(N_ACTUATED)
    if method in ("wls", "sdp"):
        weights = 1.0 / np.where(sigma > 0, sigma, 1.0)
    Sw = np.vstack([wj * R for wj, R in zip(weights, Rj)])
    Xw, yw = Sw[:, :-1], Sw[:, -1]
    A = Xw.T @ Xw
    if ridge is not None:                 # d relative to the data's weight on each β_i: λ dimensionless
        lam, d, target = ridge
        D = np.zeros(Xw.shape[1])
        D[:r] = lam * np.asarray(d, dtype=float) * np.diag(A)[:r]
        ridge = (1.0, D[:r], np.asarray(target, dtype=float))
        beta = np.linalg.solve(A + np.diag(D), Xw.T @ yw + D * np.concatenate([target, np.zeros(nf)]))
    else:
        beta, *_ = np.linalg.lstsq(Xw, yw, rcond=None)
    s2 = sum(wj**2 * rss(R, beta) for wj, R in zip(weights, Rj)) / dof / kappa
    cov = s2 * np.linalg.inv(A)
    if method != "ols":
        cond = float(np.linalg.cond(Xw[:, :r]))
    solve_time = time.perf_counter() - t0
    std = np.sqrt(np.diag(cov))
    offsets = beta[r:].reshape(-1, N_ACTUATED) if nf else None
    full = beta
    beta, std = beta[:r], std[:r]
    params, desc = None, "numpy.linalg.lstsq" if ridge is None else "ridge least squares toward the prior"
    if method == "sdp":
        zero = [N_BODY_PARAMETERS * k + 2 for k in translating_links(arm)] if symmetric_links else []
        params, u, solve_time, desc = _sdp(arm, bp, Sw[:, :r], yw, np.ones(len(yw)), terms, eps, regularization,
                                           extended_parameters(arm, bp.extra) if prior is None
                                           else np.asarray(prior, dtype=float), solver, zero,
                                           free=Sw[:, r:r + nf] if nf else None, ridge=ridge,
                                           reg_scale=regularization_scale(arm, bp, groups), rows=m)
        beta = bp.beta(params)
        offsets = u.reshape(-1, N_ACTUATED) if nf else None
        full = np.concatenate([beta, u]) if nf else beta
    errors = np.sqrt(np.array([rss(R, full) for R in Rj]) / yy)
    return Fit(method, bp, beta, std, params, sigma, errors, cond, rank, solve_time, n_all, desc, weights, offsets)


def regularization_scale(arm: PSM, bp: BaseParameters, groups: Sequence[Samples]) -> np.ndarray:
    """Per extended parameter, the factor of its deviation from the prior in the SDP's regularisation:
    1 for the arm's own parameters (body parameters, the four actuation terms), and for an extra friction
    term of joint j the RMS of its φ over the samples (so its penalty is that of the force it makes, in
    N·m or N, independent of the coefficient's unit: a q̄⁴ coefficient of the insertion in N/m⁴ would
    otherwise be pulled to zero by the regularisation alone)."""
    p = len(arm.parameters)
    out = np.ones(p + N_ACTUATED * len(bp.extra))
    if not bp.extra:
        return out
    q = np.vstack([g.qbar for g in groups])
    v = np.vstack([g.qbar_d for g in groups])
    for k, t in enumerate(bp.extra):
        rms = np.sqrt(np.mean(friction.basis(t, q, v, np.zeros_like(v)) ** 2, axis=0))
        for j in range(N_ACTUATED):
            out[p + len(bp.extra) * j + k] = rms[j] if rms[j] > 0 else 1.0
    return out


def _offset_columns(counts: Sequence[int]) -> np.ndarray:
    """Free columns (3 Σ n, 3 (k − 1)): recording i ≥ 1's own offset per joint (1 on its rows of joint j)."""
    total = sum(counts)
    F = np.zeros((N_ACTUATED * total, N_ACTUATED * (len(counts) - 1)))
    start = counts[0]
    for i, n in enumerate(counts[1:]):
        for j in range(N_ACTUATED):
            F[N_ACTUATED * start + j:N_ACTUATED * (start + n):N_ACTUATED, N_ACTUATED * i + j] = 1.0
        start += n
    return F


def _need_cvxpy() -> Any:
    from .._cli import require

    cp = require("cvxpy", purpose="method 'sdp' (physically consistent identification)")
    require("clarabel", purpose="method 'sdp' (its SDP solver)")
    return cp


#: pseudo-inertia J = Σ_i π_i B_i (the linear map of links.pseudo_inertia, one 4×4 per parameter)
_PSEUDO_BASIS = np.array([pseudo_inertia(e) for e in np.eye(N_BODY_PARAMETERS)])


#: Velocities [rad/s, rad/s, m/s] up to which the friction law must dissipate (the SDP's friction
#: constraint): beyond the dVRK's speeds in the recordings (~3 rad/s, ~0.5 m/s).
DISSIPATION_VELOCITY = friction.DISSIPATION_VELOCITY
DISSIPATION_POINTS = friction.DISSIPATION_POINTS
_VELOCITY_LAW = friction.VELOCITY_LAW


def _bounds(arm: PSM, bp: BaseParameters, terms: Sequence[str]) -> tuple[list[int], list[int], np.ndarray]:
    """Constraints on the extended parameters: (indices held at zero, indices ≥ 0, rows G with G π ≥ 0).

    ``armature``, ``coulomb``, ``viscous`` ≥ 0; the friction law of each joint dissipates: ``f_j(v) sign(v) ≥ 0`` for the
    velocity terms (``coulomb``, ``viscous``, ``coulomb_smooth``, ``viscous_positive``, ``drag``,
    ``stribeck``) on a grid of ±v up to :data:`DISSIPATION_VELOCITY` (linear in the coefficients;
    with one term alone it is that coefficient ≥ 0). Position terms and ``offset`` are free."""
    basic, extra = split_terms(terms)
    nb = N_BODY_PARAMETERS * arm.n
    p = len(arm.parameters)
    zero, nonneg, rows = [], [], []
    for j in range(N_ACTUATED):
        where: dict[str, int] = {}
        for t in ACTUATION_TERMS:
            i = nb + len(ACTUATION_TERMS) * j + ACTUATION_TERMS.index(t)
            if t not in basic or i not in bp.columns:         # not fitted, or not this joint's (joint-qualified)
                zero.append(i)
            elif t in ("armature", "coulomb", "viscous"):       # the package's Actuation requires these ≥ 0
                nonneg.append(i)
                if t != "armature":
                    where[t] = i
            else:
                where[t] = i
        for k, t in enumerate(bp.extra):
            i = p + len(bp.extra) * j + k
            if i in bp.columns:
                where[t] = i
            else:                                  # a term other joints have, not this one (joint-qualified)
                zero.append(i)
        law = [t for t in _VELOCITY_LAW if t in where]
        if not law:
            continue
        for v in friction.dissipation_grid(j):
            vel = np.zeros(N_ACTUATED)
            vel[j] = v
            g = np.zeros(bp.E.shape[1])
            for t in law:
                g[where[t]] = friction.basis(t, np.zeros(N_ACTUATED), vel, np.zeros(N_ACTUATED))[j] * np.sign(v)
            rows.append(g / max(np.max(np.abs(g)), 1e-300))
    return zero, nonneg, np.array(rows).reshape(-1, bp.E.shape[1])


def _sdp(arm: PSM, bp: BaseParameters, Wb: np.ndarray, y: np.ndarray, w: np.ndarray, terms: Sequence[str],
         eps: float, lam: float, prior: np.ndarray, solver: str,
         zero: Sequence[int] = (), *, free: np.ndarray | None = None,
         ridge: tuple[float, np.ndarray, np.ndarray] | None = None,
         reg_scale: np.ndarray | None = None, rows: int | None = None) -> tuple[np.ndarray, np.ndarray, float, str]:
    """The physically consistent fit: see :func:`identify`. ``reg_scale`` (p,): the regularisation is
    ``lam Σ_i (reg_scale_i (π_i − prior_i))²`` (default all 1; :func:`regularization_scale`). Returns (π̂, the free columns' values,
    solve time, solver text). ``free`` (3 M, f): columns with unconstrained coefficients (own offsets).

    π is the extended parameter vector (:func:`~dvrk_model.identify.base.extended_names`). If the
    solver fails, the same problem is solved again scaled to unit objective at the prior (a clean,
    noise-free recording has a tiny optimum that Clarabel's absolute tolerances can miss), then
    with SCS if it is installed; the error says what to do if all fail."""
    cp = _need_cvxpy()
    from scipy.linalg import qr

    # ‖Λ (W_b E π − y)‖² = ‖R E π − Qᵀ Λ y‖² + const with Λ W_b = Q R: r rows instead of 3 M
    nf = 0 if free is None else free.shape[1]
    Q, R = qr(np.hstack([Wb, free]) * w[:, None] if nf else Wb * w[:, None], mode="economic")
    z = Q.T @ (y * w)
    rows = len(y) if rows is None else rows         # the data's rows (Wb, y may be an R factor of them)
    p = bp.E.shape[1]
    u = cp.Variable(nf) if nf else None
    if len(prior) != p:
        raise ValueError(f"prior must have {p} parameters (the extended parameter vector); got {len(prior)}")
    pi = cp.Variable(p)
    cons = []
    for k in range(arm.n):
        seg = pi[N_BODY_PARAMETERS * k:N_BODY_PARAMETERS * (k + 1)]
        J = sum(seg[i] * _PSEUDO_BASIS[i] for i in range(N_BODY_PARAMETERS))
        cons.append(0.5 * (J + J.T) >> eps * np.eye(4))
    held, nonneg, G = _bounds(arm, bp, terms)
    held = sorted(set(held) | set(zero))
    cons += [pi[i] == 0 for i in held] + [pi[i] >= 0 for i in nonneg]
    if len(G):
        cons.append(G @ pi >= 0)
    r = bp.E.shape[0]
    fitted = R[:, :r] @ bp.E @ pi + (R[:, r:] @ u if nf else 0)
    data = cp.sum_squares(fitted - z) / rows
    sc = np.ones(p) if reg_scale is None else np.asarray(reg_scale, dtype=float)
    reg = lam * cp.sum_squares(cp.multiply(sc, pi - prior))
    if ridge is not None:
        rl, rd, rt = ridge
        reg = reg + rl * cp.sum(cp.multiply(np.asarray(rd, dtype=float), cp.square(bp.E @ pi - rt))) / rows
    at_prior = float(np.sum((R[:, :r] @ bp.E @ prior - z) ** 2) / rows)
    attempts = [(solver, 1.0), (solver, 1.0 / max(at_prior, 1e-300))]
    if "SCS" in cp.installed_solvers() and solver != "SCS":
        attempts.append(("SCS", 1.0 / max(at_prior, 1e-300)))
    prob, used, errors = None, solver, []
    for name, scale in attempts:
        prob = cp.Problem(cp.Minimize(scale * (data + reg)), cons)
        try:
            prob.solve(solver=name)
        except cp.error.SolverError as exc:
            errors.append(f"{name}: {str(exc).splitlines()[0] if str(exc) else 'failed'}")
            continue
        if prob.status in ("optimal", "optimal_inaccurate") and pi.value is not None:
            used = name
            break
        errors.append(f"{name}: status {prob.status}")
    else:
        raise ValueError(f"the SDP did not solve ({'; '.join(errors)}); use --method wls (base parameters only) "
                         "or check the recording (a constant or tiny effort signal?)")
    if prob.status == "optimal_inaccurate":
        _warn("the SDP solver reports an inaccurate optimum")
    stats = prob.solver_stats
    out = np.array(pi.value, dtype=float)
    # the solver's tolerance leaves ~1e-12 where a bound or an equality holds: make those exact
    out[held] = 0.0
    out[nonneg] = np.maximum(out[nonneg], 0.0)
    st = float(stats.solve_time) if stats.solve_time is not None else math.nan
    uv = np.zeros(0) if not nf else np.array(u.value, dtype=float)
    return out, uv, st, f"cvxpy {cp.__version__} + {used}, {stats.num_iters} iterations, status {prob.status}"
