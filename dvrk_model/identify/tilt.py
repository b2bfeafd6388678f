"""The gravity direction as an unknown: the arm's mounting tilt, two angles, with its uncertainty.

Gravity in the dVRK base frame is ``g = |g| R_x(α) R_y(β) (0, 0, −1)`` (α about the base's x axis,
β about its y axis; α = β = 0 is the dVRK's (0, 0, −9.81)); the package's ``g0`` in frame 0 is
``dvrk.g0_from_dvrk(g)``. The regressor is linear in g0 — ``Ȳ(q̄, q̄̇, q̄̈; g0) = Ȳ(q̄, q̄̇, q̄̈; 0) +
Σ_i g0_i (Ȳ(q̄, 0, 0; e_i) − Ȳ(q̄, 0, 0; 0))`` — so five regressor evaluations give it for every
tilt, and :func:`fit_tilt` minimises the concentrated weighted residual ``S(α, β) = min_β ‖Λ (W(α, β)
β − τ)‖²`` (the linear fit inside, WLS weights of the untilted fit) over the two angles (Nelder–Mead
from 0). Uncertainty: ``cov(α, β) = 2 s² H⁻¹`` with H the finite-difference Hessian of S at the
minimum and s² = S / (3 M − r − 2) / κ (κ the filter's noise bandwidth): the Gauss–Newton
covariance of the two angles with the linear parameters projected out.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .. import dvrk
from ..model import N_ACTUATED
from ..psm import PSM
from .base import base_parameters, split_terms
from .processing import Samples
from .solvers import regressor_chunks

__all__ = ["Tilt", "TILT_STEP", "fit_tilt", "gravity_from_tilt"]

#: Largest tilt searched [degrees] (a mounting tilt is a few degrees; beyond this the linear
#: parameters absorb a rotated gravity and the search would wander).
TILT_MAX = 10.0
#: Finite-difference step of the Hessian [rad].
TILT_STEP = 2e-3


def gravity_from_tilt(alpha: float, beta: float, g: float = 9.81) -> np.ndarray:
    """Gravity (3,) in the dVRK base frame [m/s²] of the tilt (α, β) [rad] (see the module docstring)."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    Ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    return g * (Rx @ Ry @ np.array([0.0, 0.0, -1.0]))


@dataclass(frozen=True)
class Tilt:
    """The identified tilt: ``alpha``, ``beta`` [rad] and their standard deviations ``std`` (2,), the
    covariance ``cov`` (2, 2), gravity ``g_dvrk`` (3,) in the dVRK base frame and ``g0`` (3,) in frame 0
    [m/s²], the weighted residual at the tilt (``rss``) and untilted (``rss0``)."""

    alpha: float
    beta: float
    std: np.ndarray
    cov: np.ndarray
    g_dvrk: np.ndarray
    g0: np.ndarray
    rss: float
    rss0: float

    @property
    def angle(self) -> float:
        """Angle [rad] between the identified gravity and the dVRK's −z."""
        g = self.g_dvrk / np.linalg.norm(self.g_dvrk)
        return float(np.arccos(np.clip(-g[2], -1.0, 1.0)))

    def describe(self) -> str:
        a, b = np.degrees([self.alpha, self.beta])
        sa, sb = np.degrees(self.std)
        return (f"mounting tilt α = {a:.3f}° ± {sa:.3f}°, β = {b:.3f}° ± {sb:.3f}° (gravity {np.degrees(self.angle):.3f}° "
                f"from the dVRK's −z; g = ({', '.join(f'{x:.4f}' for x in self.g_dvrk)}) m/s² in the base frame); "
                f"weighted residual {self.rss:.6g} vs {self.rss0:.6g} untilted")

    def as_dict(self) -> dict[str, Any]:
        return {"alpha_rad": self.alpha, "beta_rad": self.beta, "alpha_std_rad": float(self.std[0]),
                "beta_std_rad": float(self.std[1]), "g_dvrk": [float(x) for x in self.g_dvrk]}


def _gravity_designs(arm: PSM, s: Samples, extra: Sequence[str], columns: Any = None
                     ) -> Iterator[tuple[slice, np.ndarray, list[np.ndarray]]]:
    """Piece by piece (:func:`~dvrk_model.identify.solvers.regressor_chunks`): (the samples' slice, W at
    g0 = 0, [∂W/∂g0_i for i = 0, 1, 2]) over the piece's samples (3 m, k) each, restricted to ``columns``."""
    a0 = arm._replace(g0=np.zeros(3))
    # the static part at zero velocity and acceleration: through the same filter as the motion
    stat = replace(s, qbar_d=0 * s.qbar_d, qbar_dd=0 * s.qbar_dd,
                   states=None if s.states is None else (s.states[0], 0 * s.states[1], 0 * s.states[2]))
    pieces = [regressor_chunks(a0, s, extra, columns), regressor_chunks(a0, stat, extra, columns),
              *(regressor_chunks(arm._replace(g0=e), stat, extra, columns) for e in np.eye(3))]
    for (sl, W0), (_, Z), *G in zip(*pieces):
        yield sl, W0, [Gi - Z for _, Gi in G]


def fit_tilt(arm: PSM, samples: Samples | Sequence[Samples], terms: Sequence[str]) -> Tilt:
    """The mounting tilt that best explains the data with the linear fit inside (module docstring).
    ``arm``'s gravity magnitude is kept; its direction is the unknown. The regressor is taken piece by
    piece: per joint the cross-Grams of (W at g0 = 0, ∂W/∂g0_i) are what the search needs."""
    from scipy.optimize import minimize

    groups = [samples] if isinstance(samples, Samples) else list(samples)
    groups = [g.usable_only() for g in groups]
    g_mag = float(np.linalg.norm(arm.g0))
    _, extra = split_terms(terms)
    bp = base_parameters(arm, terms)
    r = bp.rank
    Mj = np.zeros((N_ACTUATED, 4, 4, r, r))                           # per joint: cross-Grams of (W0, G0, G1, G2)
    vj = np.zeros((N_ACTUATED, 4, r))
    yyj = np.zeros(N_ACTUATED)
    n_rows = 0
    for g in groups:
        for sl, W0, G in _gravity_designs(arm, g, extra, bp.independent):
            y = g.tau[sl].reshape(-1)
            n_rows += len(y)
            for j in range(N_ACTUATED):
                A = np.stack([B[j::N_ACTUATED] for B in (W0, *G)])      # (4, m, r)
                Mj[j] += np.einsum("amr,bms->abrs", A, A)
                vj[j] += np.einsum("amr,m->ar", A, y[j::N_ACTUATED])
                yyj[j] += float(y[j::N_ACTUATED] @ y[j::N_ACTUATED])

    def coefficients(ab: np.ndarray) -> np.ndarray:
        return np.concatenate([[1.0], dvrk.g0_from_dvrk(gravity_from_tilt(ab[0], ab[1], g_mag))])

    c0 = coefficients(np.zeros(2))                                   # OLS at zero tilt: the noise level per joint
    A0 = np.einsum("a,b,jabrs->rs", c0, c0, Mj)
    b0 = np.einsum("a,jar->r", c0, vj)
    dd = np.sqrt(np.maximum(np.diag(A0), 1e-300))
    b, *_ = np.linalg.lstsq(A0 / dd[:, None] / dd[None, :], b0 / dd, rcond=1e-13)
    b = b / dd
    res = np.array([yyj[j] - 2 * b @ (c0 @ vj[j]) + b @ np.einsum("a,b,abrs->rs", c0, c0, Mj[j]) @ b
                    for j in range(N_ACTUATED)])
    sig = np.sqrt(np.maximum(res, 0.0) / (n_rows // N_ACTUATED))
    w2 = 1.0 / np.where(sig > 0, sig, 1.0) ** 2
    M = np.einsum("j,jabrs->abrs", w2, Mj)                           # (4, 4, r, r) weighted cross-Grams
    v = np.einsum("j,jar->ar", w2, vj)                               # (4, r)
    yy = float(w2 @ yyj)
    d = np.sqrt(np.maximum(np.einsum("aaii->i", M), 1e-300))

    def rss(ab: np.ndarray) -> float:
        c = coefficients(ab)
        A = np.einsum("a,b,abij->ij", c, c, M) / d[:, None] / d[None, :]
        rhs = (c @ v) / d
        x, *_ = np.linalg.lstsq(A, rhs, rcond=1e-12)
        return float(max(yy - x @ rhs, 0.0))

    lim = np.radians(TILT_MAX)
    bounded = lambda z: lim * np.tanh(np.asarray(z) / lim)        # the search stays within ±TILT_MAX

    rss0 = rss(np.zeros(2))
    opt = minimize(lambda z: rss(bounded(z)), np.zeros(2), method="Nelder-Mead",
                   options={"xatol": 1e-7, "fatol": 1e-10 * rss0, "maxiter": 600, "initial_simplex":
                            np.array([[0, 0], [0.02, 0], [0, 0.02]])})
    ab = bounded(opt.x)
    h = TILT_STEP
    H = np.empty((2, 2))
    f0 = rss(ab)
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h, np.eye(2)[j] * h
            H[i, j] = (rss(ab + ei + ej) - rss(ab + ei - ej) - rss(ab - ei + ej) + rss(ab - ei - ej)) / (4 * h * h)
    kappa = float(np.mean([g.noise_bandwidth for g in groups]))
    dof = n_rows - bp.rank - 2
    s2 = f0 / dof / kappa
    try:
        cov = 2 * s2 * np.linalg.inv(H)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
    g_dvrk = gravity_from_tilt(ab[0], ab[1], g_mag)
    return Tilt(float(ab[0]), float(ab[1]), np.sqrt(np.abs(np.diag(cov))), cov, g_dvrk, dvrk.g0_from_dvrk(g_dvrk),
                f0, rss0)
