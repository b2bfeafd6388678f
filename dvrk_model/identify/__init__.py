"""Identification of the PSM's dynamics from recorded motion and efforts (docs/model.md §10–§11).

Source: docs/model.md §10–§12; Gautier 1990 (base parameters by QR with column pivoting);
Wensing, Kim, Slotine 2017 (physical consistency as LMIs on the pseudo-inertia);
Swevers et al. 1997 (Fourier excitation); Wang et al., RA-L 4(4) 2019 (the WPI-AIM
package whose data format and processing are the defaults here: WPI-AIM/dvrk_psm_dynamics_identification).

Pipeline
--------
1. :func:`read_recording`: a file of samples at a constant rate, in the **dVRK's own
   conventions** (``measured_js``: yaw [rad], pitch [rad], insertion [m]; efforts N·m, N·m, N).
   Two formats (:data:`FORMATS`):

   ``wpi``  no header; ``3 k`` comma-separated columns, k ≥ 3 joints: positions (k), velocities
            (k), efforts (k), in the controller's joint order; the first three of each group are
            yaw, pitch, insertion (the rest, e.g. the wrist, are ignored). 200 Hz unless a rate is given.
   ``csv``  a header line naming the columns (order free, other columns ignored):
            ``q_yaw, q_pitch, q_insertion`` (required), ``qd_yaw, qd_pitch, qd_insertion``
            (optional: differentiated from q when absent), ``tau_yaw, tau_pitch, tau_insertion``
            (required to fit), ``t`` (optional, s: sets or checks the rate). This is also the
            format :func:`write_excitation` writes.
2. :func:`process` (:class:`Processing`): zero-phase Butterworth low-pass (``scipy.signal.filtfilt``,
   default order 6 at 5.4 Hz) on q, q̇ and τ; q̈ from the 4-point central difference of the
   filtered q̇, then the same filter; ``edge`` samples (default 200) dropped at each end; then the
   dVRK → home-coordinate map of :mod:`dvrk_model.dvrk` (``q̄ = S q + s``, ``τ̄ = S τ``).
3. :func:`base_parameters`: the regressor ``Ȳ`` of :meth:`dvrk_model.PSM.regressor` stacked over
   random states, QR with column pivoting: rank r, the independent columns, and the combinations
   ``β = π_b + K π_d`` (:class:`BaseParameters`, with readable names).
4. :func:`identify`: ``β̂`` by OLS or WLS (per-joint noise weights) with standard deviations
   ``σ² (W_bᵀ W_b)⁻¹``, or the full parameter vector π by SDP (every body's pseudo-inertia
   ⪰ ε 𝟙, Coulomb, viscous and armature ≥ 0; cvxpy + Clarabel, the ``identify`` extra).
5. :func:`predict`: the efforts a model predicts from recorded motion, one per sample (NaN where
   the processing gives no value), in the dVRK's convention.
6. :func:`optimise_excitation`: a Fourier excitation of minimal ``cond(W_b)`` within position,
   velocity, acceleration and effort limits (checked on the densely sampled trajectory).

Conventions: q̄ (yaw rad, pitch rad, insertion m past the RCM), τ̄ (N·m, N·m, N), gravity
``g0`` in frame 0 (the dVRK's (0, 0, −9.81) in its base frame is ``dvrk.g0_from_dvrk()``).
Arrays of samples are (N, 3). The regressor rows are stacked sample-major: row ``3 i + j`` is
joint j of sample i. Relative error per joint: ``e_j = ‖τ_j − τ̂_j‖₂ / ‖τ_j‖₂``.

Modules (one idea each): :mod:`.recordings` (files), :mod:`.processing` (filter, derivatives,
stale and saturated samples), :mod:`.base` (base parameters), :mod:`.solvers` (OLS/WLS/SDP),
:mod:`.frictions` (friction models as a choice, chosen by cross-validation), :mod:`.tilt` (the
gravity direction as an unknown), :mod:`.multi` (several recordings in one fit),
:mod:`.calibrate` (a short recording, regularised toward a prior), :mod:`.prediction`,
:mod:`.excitation`, :mod:`.report`, :mod:`.cli`.

Command line (``python -m dvrk_model.identify``): ``fit``, ``predict``, ``excite``, ``calibrate`` (``--help``).

>>> from dvrk_model import PSM
>>> base = base_parameters(PSM(bodies="notes"))        # 5 links + friction and rotor inertia
>>> base.rank, len(base.parameter_names)
(25, 62)
>>> "insertion.m" in base.labels, "insertion.armature" in base.labels
(True, True)
>>> central_difference(np.arange(6.0)[:, None] ** 2, rate=1.0).ravel()   # d(t²)/dt = 2t inside
array([1., 2., 4., 6., 8., 9.])
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (the doctest above uses it)

from ._common import (
    BASE_SEED, BASE_STATES, COND_WARN, CSV_COLUMNS, CSV_Q, CSV_QD, CSV_TAU, CSV_TIME, DATA_COND_MAX, DEFAULT_CUTOFF,
    DEFAULT_EDGE, DEFAULT_ORDER, FORMATS, IDENTIFIED_FILE, K_ZERO, METHODS, MIN_SAMPLES_PER_PARAMETER, MIN_SPAN,
    PSEUDO_INERTIA_EPS, RANK_RTOL, RATE_RTOL, RECORDING_MAX_BYTES, SDP_REGULARIZATION, WPI_RATE,
    SATURATION, IdentificationWarning)
from .base import (
    BaseParameters, base_parameters, extended_names, extended_parameters, extended_regressor, parameter_columns,
    split_terms, structural_states, with_extended)
from .calibrate import Calibration, calibrate
from .frictions import CV_FOLDS, FrictionChoice, choose_friction, time_blocks
from .cli import PROG, main
from .excitation import (
    DEFAULT_BASE_FREQUENCY, DEFAULT_HARMONICS, DEFAULT_MARGIN, DEFAULT_MAX_ACCELERATION, DEFAULT_MAX_VELOCITY,
    DEFAULT_PERIODS, Excitation, ExcitationLimits, excitation_cond, fourier_trajectory, optimise_excitation,
    random_excitation, write_excitation)
from .prediction import predict, predict_samples, write_prediction
from .processing import (
    Processing, Samples, central_difference, check_rate, filter_signal, implied_rate, noise_bandwidth, process,
    saturated_rows, stale_rows)
from .recordings import Recording, read_recording, write_recording
from .report import (
    abbreviate, fit_summary, fit_table, plot_excitation, plot_fit, provenance, save_identified, write_report)
from .solvers import Fit, identify, regressor_rows, relative_errors, translating_links
from .tilt import Tilt, fit_tilt, gravity_from_tilt

__all__ = [
    "CV_FOLDS",
    "Calibration",
    "FrictionChoice",
    "Tilt",
    "calibrate",
    "choose_friction",
    "fit_tilt",
    "gravity_from_tilt",
    "saturated_rows",
    "stale_rows",
    "CSV_COLUMNS",
    "FORMATS",
    "METHODS",
    "WPI_RATE",
    "BaseParameters",
    "Excitation",
    "Fit",
    "IdentificationWarning",
    "Processing",
    "Recording",
    "Samples",
    "base_parameters",
    "central_difference",
    "excitation_cond",
    "filter_signal",
    "fit_table",
    "fourier_trajectory",
    "identify",
    "main",
    "optimise_excitation",
    "predict",
    "predict_samples",
    "process",
    "random_excitation",
    "read_recording",
    "regressor_rows",
    "relative_errors",
    "write_excitation",]
