"""Friction models as a choice: held-out errors by cross-validation over time blocks, the best one chosen.

A friction model is a set of terms of :mod:`dvrk_model.friction` (each linear in its coefficient,
so the base-parameter and SDP machinery is unchanged). :func:`choose_friction` fits every
candidate of :data:`dvrk_model.friction.MODELS` (or those given) by WLS on all but one of ``folds``
contiguous time blocks of each recording and scores the left-out block with the relative error per
joint ``e_j = ‖τ_j − τ̂_j‖ / ‖τ_j‖`` (stale and saturated samples left out); the model with the
smallest mean held-out error summed over the joints wins (the one with the fewest terms among
those within :data:`AUTO_TOLERANCE` of it). Each joint's own best model (the simplest within
:data:`AUTO_TOLERANCE` of its best e_j) is a candidate too when the joints differ (``"YAW/PITCH/INSERTION"``,
e.g. ``position/polynomial/polynomial``): a high-order position polynomial on a joint that gains nothing
from it (yaw on the second arm) extrapolates badly outside the recorded range. The regressor is computed once for the
union of the candidates' terms; each candidate takes its base-parameter columns from it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import friction
from ..model import ACTUATED, N_ACTUATED
from ..psm import PSM
from .base import BaseParameters, base_parameters, extended_names
from .processing import Samples
from .solvers import regressor_chunks

__all__ = ["CV_FOLDS", "FrictionChoice", "choose_friction", "cv_scores", "time_blocks"]

#: Candidates within this fraction of the best criterion count as equal: the one with the fewest
#: terms among them is chosen (a superset of the true law scores the same up to noise).
AUTO_TOLERANCE = 0.03
#: Number of contiguous time blocks of the cross-validation (each recording is cut into this many).
CV_FOLDS = 5


@dataclass(frozen=True)
class FrictionChoice:
    """The outcome of :func:`choose_friction`: the ``model`` chosen (a name of
    :data:`dvrk_model.friction.MODELS`), its ``terms``, and per candidate the held-out error per joint
    (3,) averaged over the folds (``scores``) and the criterion (their sum, ``criterion``); ``folds``."""

    model: str
    terms: tuple[str, ...]
    scores: dict[str, np.ndarray]
    criterion: dict[str, float]
    folds: int

    def as_dict(self) -> dict[str, Any]:
        """Plain data for a parameter file's provenance."""
        return {"chosen": self.model, "terms": list(self.terms), "folds": self.folds,
                "criterion": "sum over the joints of the mean held-out e_j over time blocks (WLS fits)",
                "held_out": {m: [float(x) for x in v] for m, v in self.scores.items()}}

    def table(self) -> str:
        """One line per candidate: its held-out e_j and the criterion; the chosen one marked."""
        w = max(12, *(len(m) + 1 for m in self.scores))
        lines = [f"friction model by {self.folds}-fold cross-validation over time blocks (held-out e_j, WLS):",
                 f"  {'model':<{w}}" + "".join(f"{j:>10}" for j in ACTUATED) + f"{'sum':>10}"]
        for m, v in self.scores.items():
            mark = "  ← chosen" if m == self.model else ""
            lines.append(f"  {m:<{w}}" + "".join(f"{x:>10.4f}" for x in v) + f"{self.criterion[m]:>10.4f}{mark}")
        return "\n".join(lines)


def time_blocks(n: int, folds: int = CV_FOLDS) -> list[np.ndarray]:
    """``folds`` boolean masks (n,) of contiguous, nearly equal time blocks covering 0 … n − 1."""
    if not 2 <= folds <= n:
        raise ValueError(f"folds must be an integer in 2…{n} (the samples); got {folds}")
    edges = np.linspace(0, n, folds + 1).astype(int)
    out = []
    for i in range(folds):
        m = np.zeros(n, dtype=bool)
        m[edges[i]:edges[i + 1]] = True
        out.append(m)
    return out


class _Grams:
    """Per recording, time block and joint: ``Xᵀ X``, ``Xᵀ y``, ``yᵀ y`` of a design (rows 3 i + j), so that
    the WLS fit of any column subset on any union of blocks is a small solve (no pass over the rows)."""

    def __init__(self, designs: Sequence[np.ndarray], targets: Sequence[np.ndarray], folds: int) -> None:
        self._empty(designs[0].shape[1], folds)
        for X, y in zip(designs, targets):
            m = len(y) // N_ACTUATED
            self.add(X, y, _block_ids(m, folds))

    def _empty(self, p: int, folds: int) -> None:
        self.folds = folds
        self.G = np.zeros((folds, N_ACTUATED, p, p))
        self.b = np.zeros((folds, N_ACTUATED, p))
        self.c = np.zeros((folds, N_ACTUATED))
        self.n = np.zeros((folds, N_ACTUATED))

    @classmethod
    def from_pieces(cls, pieces: Any, p: int, folds: int) -> "_Grams":
        """From ``(X, y, block ids)`` pieces of the designs (rows 3 i + j; one block id per sample)."""
        out = cls.__new__(cls)
        out._empty(p, folds)
        for X, y, ids in pieces:
            out.add(X, y, ids)
        return out

    def add(self, X: np.ndarray, y: np.ndarray, ids: np.ndarray) -> None:
        for i in np.unique(ids):
            sel = ids == i
            for j in range(N_ACTUATED):
                Xj, yj = X[j::N_ACTUATED][sel], y[j::N_ACTUATED][sel]
                self.G[i, j] += Xj.T @ Xj
                self.b[i, j] += Xj.T @ yj
                self.c[i, j] += yj @ yj
                self.n[i, j] += len(yj)

    def scores(self, idx: Sequence[int]) -> np.ndarray:
        """Held-out e_j (folds, 3) of the WLS fit on columns ``idx``, fold i leaving out block i."""
        ix = np.asarray(idx)
        G, b = self.G[:, :, ix[:, None], ix[None, :]], self.b[:, :, ix]
        out = np.empty((self.folds, N_ACTUATED))
        for i in range(self.folds):
            tr = np.arange(self.folds) != i
            Gj, bj, cj, nj = G[tr].sum(0), b[tr].sum(0), self.c[tr].sum(0), self.n[tr].sum(0)
            beta = _solve(Gj.sum(0), bj.sum(0))                      # OLS: the noise level per joint
            rss = np.array([cj[j] - 2 * beta @ bj[j] + beta @ Gj[j] @ beta for j in range(N_ACTUATED)])
            w2 = 1.0 / np.maximum(rss / nj, 1e-300)
            beta = _solve(np.tensordot(w2, Gj, 1), np.tensordot(w2, bj, 1))
            res = np.array([self.c[i, j] - 2 * beta @ b[i, j] + beta @ G[i, j] @ beta for j in range(N_ACTUATED)])
            out[i] = np.sqrt(np.maximum(res, 0.0) / self.c[i])
        return out


def _block_ids(n: int, folds: int) -> np.ndarray:
    """(n,) the time block (0 … folds − 1) of each of n samples (:func:`time_blocks`)."""
    ids = np.empty(n, dtype=int)
    for i, m in enumerate(time_blocks(n, folds)):
        ids[m] = i
    return ids


def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.maximum(np.diag(A), 1e-300))                 # column scaling: cond of the scaled Gram
    x, *_ = np.linalg.lstsq(A / d[:, None] / d[None, :], b / d, rcond=1e-13)
    return x / d


def cv_scores(designs: Sequence[np.ndarray], targets: Sequence[np.ndarray], folds: int = CV_FOLDS) -> np.ndarray:
    """Held-out e_j (folds, 3) of the WLS fit of ``designs[k] β = targets[k]`` (rows 3 i + j, the usable
    samples of recording k), fold i leaving out time block i of every recording."""
    return _Grams(designs, targets, folds).scores(range(designs[0].shape[1]))


def choose_friction(arm: PSM, samples: Samples | Sequence[Samples], candidates: Sequence[str] | None = None,
                    folds: int = CV_FOLDS, *, progress: Callable[[str], None] | None = None,
                    bases: dict[str, BaseParameters] | None = None) -> FrictionChoice:
    """The friction model (a name of :data:`dvrk_model.friction.MODELS`) with the smallest held-out error
    by cross-validation over time blocks (see the module docstring); ``samples``: one recording's or
    several (each blocked on its own). ``progress(name)`` is called before each candidate;
    ``bases`` (optional, filled) caches the candidates' base parameters."""
    groups = [samples] if isinstance(samples, Samples) else list(samples)
    names = list(friction.MODELS) if candidates is None else list(candidates)
    bad = [m for m in names if m not in friction.MODELS]
    if bad or not names:
        raise ValueError(f"candidates must be names of {', '.join(friction.MODELS)}; got {names}")
    union = tuple(t for t in friction.EXTRA_TERMS if any(t in friction.MODELS[m] for m in names))
    col = {n: i for i, n in enumerate(extended_names(arm, union))}
    groups = [g.usable_only() for g in groups]
    if any(g.tau is None for g in groups):
        raise ValueError("the samples have no efforts (tau): choosing a friction model needs them")
    def pieces():                  # the regressor piece by piece (memory of one piece, not of the recording)
        for g in groups:
            ids = _block_ids(g.n, folds)
            for sl, X in regressor_chunks(arm, g, union):
                yield X, g.tau[sl].reshape(-1), ids[sl]

    grams = _Grams.from_pieces(pieces(), len(col), folds)
    bases = {} if bases is None else bases
    scores, crit = {}, {}
    for m in names:
        if progress is not None:
            progress(m)
        terms = friction.MODELS[m]
        if m not in bases:
            bases[m] = base_parameters(arm, terms)
        bp = bases[m]
        idx = [col[bp.parameter_names[i]] for i in bp.independent]
        e = grams.scores(idx)
        scores[m] = np.mean(e, axis=0)
        crit[m] = float(np.sum(scores[m]))
    # one model per joint: each joint's own best (the simplest within AUTO_TOLERANCE of its best held-out
    # e_j), if the joints differ, scored as a candidate of its own (the bodies are shared: its e_j differ a little)
    size = {m: len(friction.MODELS[m]) for m in names}
    per_joint = []
    for j in range(N_ACTUATED):
        low_j = min(scores[m][j] for m in names)
        per_joint.append(min((m for m in names if scores[m][j] <= low_j * (1 + AUTO_TOLERANCE)),
                             key=lambda m: (size[m], scores[m][j])))
    mixed = "/".join(per_joint)
    if len(set(per_joint)) > 1:
        terms_mixed = friction.joint_model(per_joint)
        if terms_mixed:
            if progress is not None:
                progress(mixed)
            if mixed not in bases:
                bases[mixed] = base_parameters(arm, terms_mixed)
            bp = bases[mixed]
            scores[mixed] = np.mean(grams.scores([col[bp.parameter_names[i]] for i in bp.independent]), axis=0)
            crit[mixed] = float(np.sum(scores[mixed]))
            size[mixed] = sum(len(friction.MODELS[m]) for m in per_joint) / N_ACTUATED
    low = min(crit.values())
    near = [m for m in scores if crit[m] <= low * (1 + AUTO_TOLERANCE)]     # parsimony among the near-best
    best = min(near, key=lambda m: (size[m], crit[m]))
    return FrictionChoice(best, friction.model_terms(best),
                          scores, crit, folds)
