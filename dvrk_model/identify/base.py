"""Base parameters: the identifiable combinations of the parameters (Gautier 1990, QR with pivoting)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import friction
from ..model import ACTUATED, N_ACTUATED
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
    extra: tuple[str, ...] = ()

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


def split_terms(terms: Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``terms`` (names of :data:`dvrk_model.friction.TERMS`) → (the package's actuation terms among them,
    the extra friction terms among them), each in :data:`~dvrk_model.friction.TERMS` order."""
    terms = friction.model_terms(list(terms))
    names = {t.partition(".")[2] or t for t in terms}          # joint-qualified terms count (some joint has them)
    return (tuple(t for t in ACTUATION_TERMS if t in names), tuple(t for t in friction.EXTRA_TERMS if t in names))


def extended_names(arm: PSM, extra: Sequence[str] = ()) -> tuple[str, ...]:
    """The names of the extended parameter vector: ``arm.parameter_names``, then ``joint.term`` of the
    ``extra`` friction terms, joint-major (as :func:`dvrk_model.friction.columns`)."""
    return arm.parameter_names + tuple(f"{j}.{t}" for j in ACTUATED for t in extra)


def extended_parameters(arm: PSM, extra: Sequence[str] = ()) -> np.ndarray:
    """``arm.parameters`` followed by its coefficients of the ``extra`` terms (zero where it has none)."""
    zero = np.zeros(N_ACTUATED)
    ex = [arm.actuation.extra.get(t, zero)[j] for j in range(N_ACTUATED) for t in extra]
    return np.concatenate([arm.parameters, np.array(ex, dtype=float)])


def extended_regressor(arm: PSM, extra: Sequence[str], qbar: np.ndarray, qbar_d: np.ndarray,
                       qbar_dd: np.ndarray) -> np.ndarray:
    """``[Ȳ, friction columns of extra]`` (..., 3, p + 3 k): ``@ extended_parameters`` gives the forces."""
    Y = arm.regressor(qbar, qbar_d, qbar_dd)
    if not extra:
        return Y
    return np.concatenate([Y, friction.columns(extra, qbar, qbar_d, qbar_dd)], axis=-1)


def with_extended(arm: PSM, parameters: Any, extra: Sequence[str] = ()) -> PSM:
    """``arm`` with an extended parameter vector (see :func:`extended_names`): its extra friction
    terms are exactly ``extra`` (the arm's others are dropped)."""
    p = np.asarray(parameters, dtype=float)
    n = len(arm.parameters)
    bare = arm._replace(actuation=arm.actuation.replace(extra={})) if arm.actuation.extra else arm
    out = bare.with_parameters(p[:n])
    ex = p[n:].reshape(N_ACTUATED, len(extra)) if extra else np.zeros((N_ACTUATED, 0))
    return out._replace(actuation=out.actuation.replace(extra={t: ex[:, i] for i, t in enumerate(extra)}))


def parameter_columns(arm: PSM, terms: Sequence[str] = ACTUATION_TERMS) -> np.ndarray:
    """Indices into the extended parameter vector (:func:`extended_names`) of the bodies' parameters,
    the package's actuation ``terms`` and the extra friction terms among ``terms`` of every joint (a
    joint-qualified term, ``"pitch.spring_cubic"``, of that joint only)."""
    basic, extra = split_terms(terms)
    nb = N_BODY_PARAMETERS * arm.n
    own = [friction.joint_terms(friction.model_terms(list(terms)), j) for j in range(N_ACTUATED)]
    cols = [nb + len(ACTUATION_TERMS) * j + ACTUATION_TERMS.index(t) for j in range(N_ACTUATED) for t in basic
            if t in own[j]]
    p = len(arm.parameters)
    ex = [p + len(extra) * j + k for j in range(N_ACTUATED) for k, t in enumerate(extra) if t in own[j]]
    return np.array(list(range(nb)) + sorted(cols) + ex, dtype=int)


def base_parameters(arm: PSM, terms: Sequence[str] = ACTUATION_TERMS, *, n_states: int = BASE_STATES,
                    seed: int = BASE_SEED, rtol: float = RANK_RTOL) -> BaseParameters:
    """The base parameters of ``arm`` with the actuation ``terms`` (docs/model.md §11, Gautier 1990).

    W = :meth:`~dvrk_model.PSM.regressor` stacked over ``n_states`` random states
    (:func:`structural_states`), restricted to :func:`parameter_columns`; ``W P = Q R`` by
    ``scipy.linalg.qr(W, pivoting=True)``; the rank r is the number of ``|R_ii| > rtol · |R_00|``;
    the first r pivoted columns are independent and ``K = R₁₁⁻¹ R₁₂`` gives the others:
    ``W_d = W_b K``, hence ``W π = W_b (π_b + K π_d)``.
    """
    from scipy.linalg import qr, solve_triangular

    _, extra = split_terms(terms)
    cols = parameter_columns(arm, terms)
    q, qd, qdd = structural_states(arm, n_states, seed)
    Y = extended_regressor(arm, extra, q, qd, qdd)
    W = Y.reshape(-1, Y.shape[-1])[:, cols]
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
    p = Y.shape[-1]
    E = np.zeros((r, p))
    E[np.arange(r), ind] = 1.0
    E[:, dep] = K
    names = extended_names(arm, extra)
    labels = []
    for i in range(r):
        coefs = [(int(ind[i]), 1.0)] + [(int(dep[k]), float(K[i, k])) for k in np.flatnonzero(K[i])]
        labels.append(_label(names, coefs))
    return BaseParameters(names, cols, ind, dep, K, E, tuple(labels), r, float(tol), gap, extra)
