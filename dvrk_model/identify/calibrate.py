"""Calibration from a short recording: what differs between arms, regularised toward a prior.

A new arm of a known type differs from the prior (a parameter file, default ``PSM()``'s identified
set) mostly in friction and offsets. :func:`calibrate` fits every base parameter of the friction
model's terms, but pulls the ones that involve the bodies toward the prior's:
``β̂ = argmin ‖Λ (W_b β − τ)‖² + λ Σ_i d_i (β_i − β_prior,i)²`` with ``d_i = (W_bᵀ Λ² W_b)_ii`` (the
data's own weight on β_i, so λ is dimensionless: λ = 1 weighs the prior like the data) on the body
combinations and ``d_i = 0`` on the pure friction and offset terms (always fitted). λ is chosen
from :data:`LAMBDAS` by cross-validation over time blocks of the short recording. The data
resolution ``h_i = [(A + λ D)⁻¹ A]_ii`` (A = W_bᵀ Λ² W_b) says how much of β̂_i comes from the data:
≈ 1 fitted, ≈ 0 left at the prior (reported: those with ``h_i < AT_PRIOR``). The parameter file
holds the physically consistent standard parameters (SDP with the same ridge).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import friction
from ..model import N_ACTUATED
from ..psm import PSM
from .base import BaseParameters, base_parameters, extended_parameters
from .frictions import CV_FOLDS
from .processing import Samples
from .solvers import Fit, identify, regressor_chunks

__all__ = ["AT_PRIOR", "LAMBDAS", "Calibration", "calibrate", "friction_only"]

#: The λ grid of the cross-validation (dimensionless; see the module docstring).
LAMBDAS = tuple(float(x) for x in np.logspace(-3, 3, 13))
#: A base parameter with data resolution below this is reported as left at the prior.
AT_PRIOR = 0.5


def friction_only(base: BaseParameters) -> np.ndarray:
    """(r,) True where a base parameter lumps only friction or offset terms (not armature, no body)."""
    terms = set(friction.TERMS) - {"armature"}
    out = []
    for i in range(base.rank):
        cols = [int(base.independent[i])] + [int(base.dependent[k]) for k in np.flatnonzero(base.K[i])]
        out.append(all(base.parameter_names[c].split(".")[-1] in terms and
                       base.parameter_names[c].split(".")[0] in ("yaw", "pitch", "insertion") for c in cols))
    return np.array(out, dtype=bool)


@dataclass(frozen=True, eq=False)
class Calibration:
    """The outcome of :func:`calibrate`: the SDP ``fit`` (with the ridge), ``lam`` the λ chosen, the
    ``cv`` scores (λ → held-out e_j (3,)), ``resolution`` (r,) the data resolution h_i, ``regularised``
    (r,) which base parameters the ridge acts on, ``seconds`` of data used, ``n_samples``."""

    fit: Fit
    lam: float
    cv: dict[float, np.ndarray]
    resolution: np.ndarray
    regularised: np.ndarray
    seconds: float
    n_samples: int

    @property
    def at_prior(self) -> list[str]:
        """Labels of the base parameters left (mostly) at the prior (h_i < :data:`AT_PRIOR`)."""
        return [lab for lab, h, reg in zip(self.fit.base.labels, self.resolution, self.regularised)
                if reg and h < AT_PRIOR]

    def as_dict(self) -> dict[str, Any]:
        return {"lambda": self.lam, "seconds_used": self.seconds, "samples_used": self.n_samples,
                "lambda_scores": {f"{k:.4g}": [float(x) for x in v] for k, v in self.cv.items()},
                "base_parameters_at_prior": len(self.at_prior),
                "base_parameters_fitted": int(np.sum(self.resolution >= AT_PRIOR))}


def _ridge_cv(grams: Any, d: np.ndarray, target: np.ndarray, lambdas: Sequence[float]) -> dict[float, np.ndarray]:
    """Held-out e_j (3,) averaged over time blocks for each λ (weights from each training set's OLS), from
    the per-block, per-joint Gram matrices ``grams`` (:class:`~dvrk_model.identify.frictions._Grams`)."""
    folds = grams.folds
    out = {lam: np.zeros(N_ACTUATED) for lam in lambdas}
    for i in range(folds):
        tr = np.arange(folds) != i
        A, v = _weighted(grams, tr)
        dd = d * np.diag(A)
        for lam in lambdas:
            beta = np.linalg.solve(A + lam * np.diag(dd) + 1e-12 * np.diag(np.diag(A)), v + lam * dd * target)
            out[lam] += np.sqrt(np.maximum(_rss(grams, [i], beta), 0.0) / grams.c[i]) / folds
    return out


def _rss(grams: Any, blocks: Sequence[int], beta: np.ndarray) -> np.ndarray:
    """Per joint ``‖y_j − X_j β‖²`` over the time ``blocks``, from the Grams."""
    G, b, c = (x[list(blocks)].sum(0) for x in (grams.G, grams.b, grams.c))
    return np.array([c[j] - 2 * beta @ b[j] + beta @ G[j] @ beta for j in range(N_ACTUATED)])


def _weighted(grams: Any, blocks: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(W_bᵀ Λ² W_b, W_bᵀ Λ² y)`` over ``blocks`` (a mask of the time blocks), Λ the WLS weights 1/σ_j of
    the OLS fit on the same blocks (σ_j² the mean squared residual of joint j)."""
    from .frictions import _solve

    idx = np.flatnonzero(blocks)
    G, b, n = grams.G[idx].sum(0), grams.b[idx].sum(0), grams.n[idx].sum(0)
    beta = _solve(G.sum(0), b.sum(0))
    sig2 = np.maximum(_rss(grams, idx, beta), 0.0) / n
    w2 = 1.0 / np.where(sig2 > 0, sig2, 1.0)
    return np.tensordot(w2, G, 1), np.tensordot(w2, b, 1)


def calibrate(prior: PSM, samples: Samples, terms: Sequence[str], *, folds: int = CV_FOLDS,
              lambdas: Sequence[float] = LAMBDAS, method: str = "sdp") -> Calibration:
    """Calibrate ``prior`` (its gravity, geometry, bodies; its parameters the prior) to a short
    recording's ``samples`` with the friction ``terms`` (see the module docstring). The regressor is
    taken piece by piece (per time block and joint, its Gram matrices: memory independent of the length)."""
    from .frictions import _block_ids, _Grams

    s = samples.usable_only()
    if s.tau is None:
        raise ValueError("the samples have no efforts (tau): a calibration needs them")
    bp = base_parameters(prior, terms)
    pi_prior = extended_parameters(prior, bp.extra)
    target = bp.beta(pi_prior)
    reg = ~friction_only(bp)
    ids = _block_ids(s.n, folds)
    grams = _Grams.from_pieces(((W, s.tau[sl].reshape(-1), ids[sl])
                                for sl, W in regressor_chunks(prior, s, bp.extra, bp.independent)), bp.rank, folds)
    cv = _ridge_cv(grams, reg.astype(float), target, lambdas)
    lam = min(lambdas, key=lambda x: float(np.sum(cv[x])))
    # the ridge in data units: d_i = (W_bᵀ Λ² W_b)_ii of the whole short recording, with its WLS weights
    A, _ = _weighted(grams, np.ones(folds, dtype=bool))
    d = reg * np.diag(A)
    fit = identify(prior, s, method, terms, base=bp, prior=pi_prior, ridge=(lam, reg.astype(float), target))
    resolution = np.diag(np.linalg.solve(A + lam * np.diag(d), A))
    return Calibration(fit, float(lam), cv, resolution, reg, s.n / s.rate, s.n)
