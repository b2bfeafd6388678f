"""Base parameters: the identifiable combinations of the parameters (Gautier 1990, QR with pivoting)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..model import N_ACTUATED
from ..newton_euler import N_BODY_PARAMETERS
from ..psm import ACTUATION_TERMS, PSM
from ._common import BASE_SEED, BASE_STATES, K_ZERO, RANK_RTOL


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
