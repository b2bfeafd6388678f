"""Constants and the warning class of the identification (shared by its modules)."""

from __future__ import annotations

import warnings

from ..model import ACTUATED


FORMATS = ("wpi", "csv")
METHODS = ("ols", "wls", "sdp")
WPI_RATE = 200.0                 # Hz, the WPI-AIM recordings
#: csv column names: positions (required), velocities (optional), efforts (required to fit), time.
CSV_Q = tuple(f"q_{j}" for j in ACTUATED)
CSV_QD = tuple(f"qd_{j}" for j in ACTUATED)
CSV_TAU = tuple(f"tau_{j}" for j in ACTUATED)
CSV_TIME = "t"
CSV_COLUMNS = (CSV_TIME,) + CSV_Q + CSV_QD + CSV_TAU

DEFAULT_ORDER = 6                # Butterworth order (applied forwards and backwards: zero phase)
DEFAULT_CUTOFF = 5.4             # Hz
#: Raw |τ_yaw| or |τ_pitch| above this is saturated [N·m] (the Classic PSM's current limit is 3.316 N·m).
SATURATION = 3.2
DEFAULT_EDGE = 200               # samples dropped at each end after filtering
#: Relative tolerance of the rank decision: |R_ii| ≤ RANK_RTOL · |R_00| in the pivoted QR of the
#: regressor stacked over random states. Measured on the notes' chain and the dVRK tree, with and
#: without friction: the last independent column has |R_ii|/|R_00| ≈ 1.7e-3, the first dependent
#: one ≈ 4e-16 — the tolerance sits in a gap of 13 orders of magnitude.
RANK_RTOL = 1e-8
#: Number of random states the structural base parameters are computed from, and its seed.
BASE_STATES = 200
BASE_SEED = 20260
#: |K| entries below this (relative to the largest) are structural zeros in the names.
K_ZERO = 1e-9
#: A given rate and the one the velocities imply (d q / d t vs the q̇ columns) may differ by this.
RATE_RTOL = 0.05
#: A joint whose position spans less than this (rad, rad, m) does not move.
MIN_SPAN = 1e-4
#: Warn above this condition number of the data's base regressor (columns scaled to unit norm) ...
COND_WARN = 1e6
#: ... and count a singular value below s_max / DATA_COND_MAX as zero (a base parameter the data
#: cannot identify: an error).
DATA_COND_MAX = 1e9
#: Smallest eigenvalue of every body's pseudo-inertia in the SDP [kg·m², kg]: strictly realisable.
PSEUDO_INERTIA_EPS = 1e-6
#: Weight of ‖π − π_prior‖² (SI units) against the SDP's data term (the mean square of the weighted
#: residual, ≈ κ ≈ 0.05 at the optimum): picks one standard-parameter vector among those with the
#: same base parameters (it moves the fit on the dVRK recording by < 2e-4 in every e_j; without
#: it the problem is degenerate and Clarabel may stop at an inaccurate optimum).
SDP_REGULARIZATION = 1e-4
#: The identified default parameter set, in the package data (scripts/identify_dvrk.py --write-defaults).
IDENTIFIED_FILE = "identified_params.toml"
#: Largest recording file read [bytes] (~1.5 million samples of the 21-column format).
RECORDING_MAX_BYTES = 512 << 20
#: Minimum number of samples kept after the edge cut, per base parameter.
MIN_SAMPLES_PER_PARAMETER = 10


class IdentificationWarning(UserWarning):
    """A problem in the data that does not stop the fit but makes it doubtful."""


def _warn(message: str) -> None:
    warnings.warn(message, IdentificationWarning, stacklevel=3)
