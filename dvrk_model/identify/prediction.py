"""Prediction: the efforts a model predicts from recorded motion."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import dvrk
from .._io import atomic_write_text
from ..model import ACTUATED, N_ACTUATED
from ..psm import PSM
from .processing import process, Processing, Samples
from .recordings import Recording


def predict_samples(arm: PSM, samples: Samples) -> np.ndarray:
    """What the motors supply according to ``arm`` at the samples: :meth:`~dvrk_model.PSM.actuator_forces`
    (M, 3), home coordinates (N·m, N·m, N); filtered like τ with parallel filtering
    (:meth:`Samples.through_filter`), so that it compares with the processed measured efforts."""
    out = np.empty((samples.n, N_ACTUATED))
    for sl, f in samples.through_filter_chunks(arm.actuator_forces):      # memory of one piece
        out[sl] = f
    return out


def predict(arm: PSM, rec: Recording, options: Processing | None = None) -> np.ndarray:
    """Efforts (N, 3) that ``arm`` predicts from the recorded motion, one row per recorded sample,
    in the **dVRK's convention** (:func:`dvrk_model.dvrk.efforts_to_dvrk`); NaN where the processing
    gives no value (the ``edge`` samples at each end). Every sample at least ``edge`` samples
    from either end gets a value. With parallel filtering (the default) the predicted efforts go
    through the same zero-phase filter as the measured ones (:func:`predict_samples`)."""
    s = process(rec, options)
    out = np.full((rec.n, N_ACTUATED), np.nan)
    out[s.index] = dvrk.efforts_to_dvrk(predict_samples(arm, s), arm=arm)
    return out


def write_prediction(path: str | Path, efforts: np.ndarray, inputs: Sequence[Any] = ()) -> Path:
    """CSV: a header ``yaw,pitch,insertion``, then one line per sample; NaN rows are ``,,``."""
    lines = [",".join(ACTUATED)]
    for row in np.asarray(efforts, dtype=float):
        lines.append(",".join("" if not math.isfinite(x) else repr(float(x)) for x in row))
    return atomic_write_text(path, "\n".join(lines) + "\n", inputs=inputs)
