"""Identification on the two shared recordings of real dVRK Classic PSMs (where they are present).

The recordings are not in the repository: their directory comes from the environment variable
DVRK_MODEL_RECORDINGS (holding dvrk-psm-recording/ and dvrk-psm2-recording/), by default the
repository's parent's shared/data; the tests skip, naming the path, when a file is absent.
Metric (issue 21): per joint ‖τ − τ̂‖ / ‖τ‖, τ through the zero-phase 6th-order Butterworth at 5.4 Hz,
200 samples cut at each end, samples with raw |τ_yaw| or |τ_pitch| > 3.2 N·m (and stale rows) left
out — held out: fitted on part of a recording, scored on a part the fit did not see.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from dvrk_model import PSM, dvrk
from dvrk_model import identify as idf

pytestmark = pytest.mark.slow

RECORDINGS = Path(os.environ.get("DVRK_MODEL_RECORDINGS") or Path(__file__).resolve().parents[2] / "shared" / "data")
FIRST = RECORDINGS / "dvrk-psm-recording" / "one_results.csv"
SECOND = RECORDINGS / "dvrk-psm2-recording" / "run1.csv"
PERIOD = 1111
#: issue 21's targets (held out)
FIRST_TARGET = np.array([0.029, 0.111, 0.127])         # the first arm's last period
SECOND_TARGET = np.array([0.065, 0.140, 0.135])        # the second arm's other runs (here: a held-out time block)
BLOCK_MARGIN = 1.15     # one held-out block of run1 is harder than the median over the arm's other runs (the
                        # measured block medians are in scripts/identify_dvrk.py --targets and the README)


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"the recording {path} is not here (set DVRK_MODEL_RECORDINGS); it is not in the repository")
    return path


def _score(arm: PSM, s: idf.Samples, mask: np.ndarray) -> np.ndarray:
    sub = s.subset(mask & s.usable)
    return idf.relative_errors(sub.tau, idf.predict_samples(arm, sub))


def _default_fit(arm: PSM, train: idf.Samples) -> tuple[PSM, idf.FrictionChoice]:
    choice = idf.choose_friction(arm, train)
    return idf.identify(arm, train, "sdp", choice.terms).arm(arm), choice


def test_first_arm_last_period_held_out():
    s = idf.process(idf.read_recording(_need(FIRST)))
    last = np.arange(s.n) >= s.n - PERIOD
    arm, choice = _default_fit(PSM(g0=dvrk.g0_from_dvrk()), s.subset(~last))
    e = _score(arm, s, last)
    assert np.all(e <= FIRST_TARGET), (e, choice.model)


def test_second_arm_held_out_block_and_stale_rows():
    rec = idf.read_recording(_need(SECOND))
    assert rec.q.shape == (5990, 3)
    s = idf.process(rec)
    assert s.n_stale == 5 and s.n_saturated == 0          # README: some repeated rows; none of this run saturates
    blk = idf.time_blocks(s.n, 5)[-1]
    arm, choice = _default_fit(PSM(g0=dvrk.g0_from_dvrk()), s.subset(~blk))
    e = _score(arm, s, blk)
    assert np.all(e <= BLOCK_MARGIN * SECOND_TARGET), (e, choice.model)
    classic = idf.identify(PSM(g0=dvrk.g0_from_dvrk()), s.subset(~blk), "sdp").arm(PSM())
    assert np.sum(e) < np.sum(_score(classic, s, blk)), "the chosen friction law beats the package's old one"


def test_second_arm_median_over_held_out_blocks_meets_the_target():
    """The issue's 'other runs' proxy: fit (defaults) on 4 of 5 time blocks, score the 5th, median over the 5."""
    s = idf.process(idf.read_recording(_need(SECOND)))
    arm0 = PSM(g0=dvrk.g0_from_dvrk())
    errs, models = [], []
    for blk in idf.time_blocks(s.n, 5):
        arm, choice = _default_fit(arm0, s.subset(~blk))
        errs.append(_score(arm, s, blk))
        models.append(choice.model)
    med = np.median(errs, axis=0)
    assert np.all(med <= SECOND_TARGET), (med, models)


def test_across_arms_calibrate_ten_seconds():
    """Fit on the first arm, calibrate on 10 s (2000 rows) of the second, predict the rest of the second."""
    first = idf.process(idf.read_recording(_need(FIRST)))
    rec = idf.read_recording(_need(SECOND))
    prior, _ = _default_fit(PSM(g0=dvrk.g0_from_dvrk()), first)
    short = idf.process(idf.Recording(rec.q[:2000], rec.qd[:2000], rec.tau[:2000], rec.rate, "short"))
    from dvrk_model import friction
    from dvrk_model.identify.cli import CALIBRATE_FRICTION

    cal = idf.calibrate(prior, short, friction.model_terms(CALIBRATE_FRICTION))
    assert cal.seconds == pytest.approx((2000 - 2 * idf.DEFAULT_EDGE - short.n_stale) / 200.0)
    s = idf.process(rec)
    rest = s.index >= 2000
    e_cal = _score(cal.fit.arm(prior), s, rest)
    e_prior = _score(prior, s, rest)
    assert np.all(e_cal < e_prior) and np.all(e_cal <= 1.5 * SECOND_TARGET), (e_cal, e_prior)
