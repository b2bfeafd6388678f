"""Sensing contact without a force sensor: external joint efforts and the tool-tip force from the model.

Coordinates and units: the package's home coordinates q̄ (yaw [rad], pitch [rad], insertion past the
RCM [m]; :mod:`dvrk_model.psm`), efforts N·m, N·m, N; tip forces in N. Gravity is the model's ``g0``.

The generalized-momentum observer (De Luca & Mattone, ICRA 2005). With ``M = B̄ + I_a`` (rigid-body
inertia plus rotor inertia), ``p = M q̄̇`` and the motors' efforts ``τ``, the arm obeys
``ṗ = τ + Ṁ q̄̇ − (C̄ q̄̇ + ḡ + f(q̄̇)) + τ_ext = τ + C̄ᵀ q̄̇ − ḡ − f(q̄̇) + τ_ext`` (``Ṁ = C̄ + C̄ᵀ``), and
the residual

    r(t) = K (p(t) − p(0) − ∫₀ᵗ (τ + C̄ᵀ q̄̇ − ḡ − f(q̄̇) + r) ds)

obeys ``ṙ = K (τ_ext − r)``: a first-order low-pass of the external efforts with bandwidth K
[rad/s] (time constant 1/K; 99 % after 5/K), with no acceleration needed. Discretised with the
trapezoidal rule (bilinear transform of ``K s / (s + K)`` applied to ``p − ∫β``), batched over a
recording (:func:`momentum_residual`) or one sample at a time (:class:`MomentumObserver`).
``f`` is the friction of :meth:`~dvrk_model.psm.PSM.feedforward`: Coulomb through ``tanh(q̄̇ / v_s)``,
so that velocity noise around zero does not switch ``±f_c``.

The external efforts map to a tool-tip force ``F`` (applied to the tip, in frame 0) through the tip
Jacobian: ``τ_ext = J_vᵀ F`` with ``J_v`` the linear rows of :meth:`~dvrk_model.psm.PSM.jacobian`
(3 × 3). Its smallest singular value is the lever arm of the yaw and pitch torques:
``q̄₃ min(1, |cos q̄₂|)`` (q̄₃ the insertion past the RCM; pitch ±π/2 would align the shaft with the yaw
axis, outside the limits); rows with ``σ_min(J_v) < MIN_LEVER`` (tip near the RCM) give no force (NaN,
flagged) instead of an amplified one. :func:`tip_forces` returns ``F`` in the dVRK base frame
(``X F``, :data:`dvrk_model.dvrk.X`) and in the tip frame (``R_0^5ᵀ F``).

The inverse-dynamics residual ``τ − actuator_forces(q̄, q̄̇, q̄̈)`` on filtered data
(:func:`inverse_dynamics_residual`: the identification's processing) is the offline alternative; it
needs q̄̈ and drops the filter's edge samples.

:class:`ContactDetector`: per-joint thresholds from the residual on free motion (a recording without
contact): contact where any ``|r_j|`` exceeds its threshold.

Command line: ``python -m dvrk_model estimate --data REC -o FORCES.csv`` (``--help``). Measurements
and the validation in MuJoCo: the README's "Sensing contact without a force sensor" and
``tests/test_estimate.py``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from . import dvrk
from ._validate import as_finite_scalar, as_float_array
from .model import ACTUATED, N_ACTUATED
from .psm import PSM, smooth_velocity_scale

# The identification's recording reader and processing: the one place this module imports them.
from .identify import FORMATS, Processing, Recording, predict_samples, process, read_recording

__all__ = ["DEFAULT_GAIN", "MIN_LEVER", "MomentumObserver", "momentum_residual", "tip_forces",
           "inverse_dynamics_residual", "ContactDetector", "Estimate", "estimate_recording", "main",
           "HEADER", "SETTLING_CONSTANTS"]

#: Default observer gain K [rad/s] (bandwidth ≈ 3.2 Hz, time constant 50 ms).
DEFAULT_GAIN = 20.0
#: Smallest singular value of the tip's linear Jacobian [m] (``q̄₃ min(1, |cos q̄₂|)``, ≈ the insertion past
#: the RCM) below which no tip force is reported.
MIN_LEVER = 0.01
#: A recording must span this many observer time constants (5/K: 99.3 % settled).
SETTLING_CONSTANTS = 5.0
#: Largest gain [rad/s] relative to the sampling rate: K dt ≤ 1 (the discretisation stays accurate).
MAX_GAIN_DT = 1.0
#: Default contact-detector quantile of |r_j| on free motion, and the margin it is multiplied by.
CONTACT_QUANTILE = 0.999
CONTACT_MARGIN = 1.0
#: Output CSV header.
HEADER = "t,fx,fy,fz,r_yaw,r_pitch,r_insertion,contact"


def _gain(gain: Any, rate: float) -> float:
    K = as_finite_scalar("gain", gain)
    if K <= 0:
        raise ValueError(f"gain must be > 0 rad/s (the observer's bandwidth); got {K}")
    if K / rate > MAX_GAIN_DT:
        raise ValueError(f"gain {K:g} rad/s is too high for {rate:g} Hz samples: K/rate must be ≤ {MAX_GAIN_DT:g} "
                         f"(at most {MAX_GAIN_DT * rate:g} rad/s)")
    return K


def _rate(rate: Any) -> float:
    f = as_finite_scalar("rate", rate)
    if f <= 0:
        raise ValueError(f"rate must be > 0 Hz; got {f}")
    return f


def _arm(arm: Any) -> PSM:
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    return arm


def _momentum_terms(arm: PSM, qbar: np.ndarray, qbar_d: np.ndarray, tau: np.ndarray,
                    vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``p = (B̄ + I_a) q̄̇`` and ``β = τ + C̄ᵀ q̄̇ − ḡ − f(q̄̇)`` (..., 3)."""
    M = arm.mass_matrix(qbar) + np.diag(arm.actuation.armature)
    p = np.einsum("...ij,...j->...i", M, qbar_d)
    C = arm.coriolis(qbar, qbar_d)
    # feedforward at zero acceleration is C̄ q̄̇ + ḡ + f(q̄̇); Cᵀq̇ − ḡ − f = (C + Cᵀ) q̇ − that
    static = arm.feedforward(qbar, qbar_d, np.zeros_like(qbar_d), velocity_scale=vs)
    Mdot_qd = np.einsum("...ij,...j->...i", C + np.swapaxes(C, -1, -2), qbar_d)
    return p, tau + Mdot_qd - static


def _check_samples(n_min: int, **arrays: Any) -> dict[str, np.ndarray]:
    out = {}
    for name, v in arrays.items():
        a = np.asarray(v, dtype=float) if not isinstance(v, np.ndarray) else v.astype(float, copy=False)
        if a.ndim != 2 or a.shape[1] != N_ACTUATED:
            raise ValueError(f"{name} must have shape (N, {N_ACTUATED}) (one row per sample); got shape {a.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        if bad.size:
            raise ValueError(f"{name} has non-finite values (NaN or inf) in row {int(bad[0])}"
                             f"{f' and {bad.size - 1} more' if bad.size > 1 else ''}; remove or repair those samples")
        out[name] = a
    shapes = {a.shape for a in out.values()}
    if len(shapes) > 1:
        raise ValueError("qbar, qbar_d and tau must have the same shape; got "
                         + ", ".join(f"{k} {v.shape}" for k, v in out.items()))
    n = next(iter(out.values())).shape[0]
    if n < n_min:
        raise ValueError(f"{n} samples is too few for the observer: it settles in {SETTLING_CONSTANTS:g}/K, "
                         f"{n_min} samples at this rate and gain")
    return out


def min_samples(rate: float, gain: float = DEFAULT_GAIN) -> int:
    """The fewest samples a recording at ``rate`` [Hz] needs for the observer of gain ``gain``
    [rad/s]: ``SETTLING_CONSTANTS / K`` seconds (and at least 2)."""
    return max(2, math.ceil(SETTLING_CONSTANTS / gain * rate) + 1)


def momentum_residual(arm: PSM, qbar: Any, qbar_d: Any, tau: Any, rate: float, gain: float = DEFAULT_GAIN, *,
                      velocity_scale: Any = None) -> np.ndarray:
    """The momentum observer's residual r (N, 3) [N·m, N·m, N] over a recording, ``r[0] = 0``.

    ``qbar``, ``qbar_d``, ``tau`` (N, 3): samples at ``rate`` [Hz] in home coordinates (motor efforts
    ``tau``: what the motors supply, :meth:`~dvrk_model.psm.PSM.actuator_forces`' convention);
    ``gain`` K [rad/s] (K/rate ≤ 1); ``velocity_scale`` of the smooth Coulomb term
    (:meth:`~dvrk_model.psm.PSM.feedforward`). ValueError (naming the argument) for non-finite samples or
    fewer than :func:`min_samples`. Equals :class:`MomentumObserver` fed one sample at a time.
    """
    from scipy.signal import lfilter

    arm = _arm(arm)
    rate = _rate(rate)
    K = _gain(gain, rate)
    vs = smooth_velocity_scale(velocity_scale, arm.arm.units)
    s = _check_samples(min_samples(rate, K), qbar=qbar, qbar_d=qbar_d, tau=tau)
    p, beta = _momentum_terms(arm, s["qbar"], s["qbar_d"], s["tau"], vs)
    dt = 1.0 / rate
    integral = np.concatenate([np.zeros((1, N_ACTUATED)), np.cumsum(0.5 * dt * (beta[1:] + beta[:-1]), axis=0)])
    u = p - p[0] - integral
    # r_k (1 + K dt/2) = K (u_k − R_{k−1} − dt/2 r_{k−1}), R the trapezoidal integral of r:
    # the bilinear transform of K s / (s + K) applied to u (u_0 = 0, r_0 = 0).
    a = 2.0 / dt
    b = np.array([K * a, -K * a]) / (a + K)
    den = np.array([1.0, -(a - K) / (a + K)])
    return lfilter(b, den, u, axis=0)


class MomentumObserver:
    """The momentum observer fed one sample at a time: ``update(qbar, qbar_d, tau) -> r`` (3,).

    ``arm``: the model; ``rate`` [Hz] of the samples; ``gain`` K [rad/s]; ``velocity_scale`` of the
    smooth Coulomb term. The first sample sets ``p(0)`` and returns ``r = 0``. :meth:`reset` starts
    again. The same numbers as :func:`momentum_residual` on the same samples.

    >>> obs = MomentumObserver(PSM(backend="newton-euler"), rate=1000.0)
    >>> obs.update([0.1, 0.2, 0.1], [0, 0, 0], PSM(backend="newton-euler").holding_forces([0.1, 0.2, 0.1]))
    array([0., 0., 0.])
    """

    def __init__(self, arm: PSM, rate: float, gain: float = DEFAULT_GAIN, *, velocity_scale: Any = None) -> None:
        self.arm = _arm(arm)
        self.rate = _rate(rate)
        self.gain = _gain(gain, self.rate)
        self.velocity_scale = smooth_velocity_scale(velocity_scale, self.arm.arm.units)
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next sample is the first."""
        self._p0: np.ndarray | None = None
        self._beta = np.zeros(N_ACTUATED)
        self._integral = np.zeros(N_ACTUATED)
        self._r = np.zeros(N_ACTUATED)
        self._R = np.zeros(N_ACTUATED)
        self.samples = 0

    @property
    def residual(self) -> np.ndarray:
        """The last residual r (3,)."""
        return self._r.copy()

    def update(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """Take one sample (each (3,), home coordinates, finite) and return the residual r (3,) [N·m, N·m, N]."""
        q = as_float_array("qbar", qbar, (N_ACTUATED,))
        qd = as_float_array("qbar_d", qbar_d, (N_ACTUATED,))
        t = as_float_array("tau", tau, (N_ACTUATED,))
        p, beta = _momentum_terms(self.arm, q, qd, t, self.velocity_scale)
        dt, K = 1.0 / self.rate, self.gain
        if self._p0 is None:
            self._p0, self._beta = p, beta
            self.samples = 1
            return self._r.copy()
        self._integral = self._integral + 0.5 * dt * (beta + self._beta)
        self._beta = beta
        r = K * (p - self._p0 - self._integral - self._R - 0.5 * dt * self._r) / (1.0 + 0.5 * K * dt)
        self._R = self._R + 0.5 * dt * (self._r + r)
        self._r = r
        self.samples += 1
        return r.copy()


def tip_forces(arm: PSM, qbar: Any, residual: Any, *, min_lever: float = MIN_LEVER
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tool-tip force that explains the external efforts ``residual`` (..., 3): ``J_vᵀ F = r``.

    Returns ``(F_base, F_tip, ok)``: the force on the tip [N] in the dVRK base frame (..., 3) and in
    the tip frame (z along the shaft) (..., 3), NaN where ``ok`` is False: the tip is nearer than
    ``min_lever`` [m] to the RCM (smallest singular value of ``J_v``), where the yaw and pitch torques
    of a tip force vanish and inverting them would amplify noise without bound.
    """
    arm = _arm(arm)
    lever = as_finite_scalar("min_lever", min_lever)
    if lever <= 0:
        raise ValueError(f"min_lever must be > 0 m; got {lever}")
    q = as_float_array("qbar", qbar, (N_ACTUATED,), batch=True)
    r = as_float_array("residual", residual, (N_ACTUATED,), batch=True)
    Jv = arm.jacobian(q)[..., :3, :]
    sv = np.linalg.svd(Jv, compute_uv=False)
    ok = sv[..., -1] >= lever
    JT = np.swapaxes(Jv, -1, -2)
    safe = np.where(ok[..., None, None], JT, np.eye(N_ACTUATED))
    F0 = np.linalg.solve(safe, np.broadcast_to(r, np.broadcast_shapes(r.shape, q.shape))[..., None])[..., 0]
    F0 = np.where(ok[..., None], F0, np.nan)
    R = arm.fk(q)[..., :3, :3]
    F_base = F0 @ np.asarray(dvrk.X).T
    F_tip = np.einsum("...ji,...j->...i", R, F0)
    return F_base, F_tip, ok


def inverse_dynamics_residual(arm: PSM, rec: Recording, options: Processing | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
    """``τ − actuator_forces(q̄, q̄̇, q̄̈)`` on the identification's processed samples (filtered, q̄̈ by
    differences, parallel filtering) — the offline estimate of the external efforts.

    Returns ``(index, r)``: the recording's samples that have a value (M,) and r (M, 3) in home
    coordinates [N·m, N·m, N]; the ``edge`` samples at each end have none.
    """
    arm = _arm(arm)
    if rec.tau is None:
        raise ValueError(f"{rec.source}: the recording has no efforts (tau): nothing to compare the model with")
    s = process(rec, options)
    return s.index, s.tau - predict_samples(arm, s)


@dataclass(frozen=True)
class ContactDetector:
    """Contact where any ``|r_j| > threshold_j`` (thresholds (3,) in N·m, N·m, N, > 0)."""

    thresholds: tuple[float, float, float]

    def __post_init__(self) -> None:
        th = as_float_array("thresholds", self.thresholds, (N_ACTUATED,))
        if np.any(th <= 0):
            raise ValueError(f"thresholds must be > 0 per joint (N·m, N·m, N); got {th.tolist()}")
        object.__setattr__(self, "thresholds", tuple(float(x) for x in th))

    @classmethod
    def from_free_motion(cls, residual: Any, quantile: float = CONTACT_QUANTILE,
                         margin: float = CONTACT_MARGIN) -> "ContactDetector":
        """Thresholds ``margin × quantile(|r_j|)`` of the residual (N, 3) of a recording without contact
        (NaN rows ignored)."""
        r = np.asarray(residual, dtype=float)
        if r.ndim != 2 or r.shape[1] != N_ACTUATED:
            raise ValueError(f"residual must have shape (N, {N_ACTUATED}); got shape {r.shape}")
        r = r[np.all(np.isfinite(r), axis=1)]
        if len(r) < 10:
            raise ValueError(f"residual has {len(r)} finite rows; the thresholds need at least 10 samples of free motion")
        q = as_finite_scalar("quantile", quantile)
        if not 0.5 <= q <= 1.0:
            raise ValueError(f"quantile must be in [0.5, 1]; got {q}")
        m = as_finite_scalar("margin", margin)
        if m <= 0:
            raise ValueError(f"margin must be > 0; got {m}")
        th = m * np.quantile(np.abs(r), q, axis=0)
        return cls(tuple(np.maximum(th, 1e-12)))

    def __call__(self, residual: Any) -> np.ndarray:
        """Boolean (...,): contact at each sample (False where the residual is NaN)."""
        r = np.asarray(residual, dtype=float)
        with np.errstate(invalid="ignore"):
            return np.any(np.abs(r) > np.asarray(self.thresholds), axis=-1)


#: Thresholds of the default detector at K = 20 rad/s (N·m, N·m, N): the 99.9th percentile of |r_j|
#: on free motion of a real dVRK Classic PSM (the WPI recording one_results.csv, samples 200…N−200,
#: the package's identified parameters; tests/test_estimate.py recomputes them when the recording is
#: there). For another arm, gain or parameter set, derive them (``--free REC``).
DEFAULT_THRESHOLDS = (0.143, 0.267, 0.322)


@dataclass(frozen=True, eq=False)
class Estimate:
    """The estimate over a recording: ``t`` (N,) [s]; ``residual`` (N, 3) home coordinates;
    ``force`` (N, 3) tip force in the dVRK base frame [N] (NaN where ``ok`` is False); ``force_tip``
    (N, 3) in the tip frame; ``ok`` (N,); ``contact`` (N,) bool; ``detector``."""

    t: np.ndarray
    residual: np.ndarray
    force: np.ndarray
    force_tip: np.ndarray
    ok: np.ndarray
    contact: np.ndarray
    detector: ContactDetector
    gain: float

    def csv(self) -> str:
        """The CSV text: :data:`HEADER`, one row per sample; residuals in the dVRK's joint coordinates."""
        r_dvrk = dvrk.efforts_to_dvrk(self.residual)
        lines = [HEADER]
        for k in range(len(self.t)):
            f = "" if not self.ok[k] else ",".join(repr(float(x)) for x in self.force[k])
            f = f or ",,"
            lines.append(f"{self.t[k]!r},{f},{','.join(repr(float(x)) for x in r_dvrk[k])},{int(self.contact[k])}")
        return "\n".join(lines) + "\n"


def estimate_recording(arm: PSM, rec: Recording, gain: float = DEFAULT_GAIN, *,
                       detector: ContactDetector | None = None, velocity_scale: Any = None,
                       tool: str = dvrk.DEFAULT_TOOL) -> Estimate:
    """The observer, tip force and contact over a recording in the dVRK's conventions (:class:`Recording`).

    Velocities: the recording's q̇ (differentiated from q by central differences when it has none).
    ``detector``: default thresholds :data:`DEFAULT_THRESHOLDS`.
    """
    arm = _arm(arm)
    if rec.tau is None:
        raise ValueError(f"{rec.source}: the recording has no efforts (tau); the observer needs the motors' efforts")
    n_min = min_samples(rec.rate, _gain(gain, rec.rate))
    if rec.n < n_min:
        raise ValueError(f"{rec.source}: {rec.n} samples ({rec.n / rec.rate:.3g} s) is too short for the observer: "
                         f"with gain {gain:g} rad/s it settles in {SETTLING_CONSTANTS:g}/K = "
                         f"{SETTLING_CONSTANTS / gain:.3g} s ({n_min} samples)")
    qd = rec.qd if rec.qd is not None else np.gradient(rec.q, 1.0 / rec.rate, axis=0)
    qbar, qbar_d, _ = dvrk.joints_from_dvrk(rec.q, qd, None, tool=tool)
    tau = dvrk.efforts_from_dvrk(rec.tau)
    r = momentum_residual(arm, qbar, qbar_d, tau, rec.rate, gain, velocity_scale=velocity_scale)
    F, Ft, ok = tip_forces(arm, qbar, r)
    det = ContactDetector(DEFAULT_THRESHOLDS) if detector is None else detector
    return Estimate(np.arange(rec.n) / rec.rate, r, F, Ft, ok, det(r), det, float(gain))


def plot(est: Estimate, path: str, title: str = "") -> str:
    """Tip-force components and the residual per joint over time, with the detector's band."""
    from .draw import new_figure, save_figure

    fig = new_figure(figsize=(9.0, 6.5))
    ax = fig.add_subplot(2, 1, 1)
    for i, c in enumerate("xyz"):
        ax.plot(est.t, est.force[:, i], lw=0.8, label=f"f{c}")
    ax.set_ylabel("tip force, dVRK base frame [N]")
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    ax.set_title(title or f"momentum observer, K = {est.gain:g} rad/s", fontsize=10)
    ax2 = fig.add_subplot(2, 1, 2, sharex=ax)
    th = np.asarray(est.detector.thresholds)
    units = ("N·m", "N·m", "N")
    for j in range(N_ACTUATED):
        scale = 1.0 / th[j]
        ax2.plot(est.t, est.residual[:, j] * scale, lw=0.8, label=f"r_{ACTUATED[j]} / {th[j]:.3g} {units[j]}")
    ax2.axhspan(-1, 1, color="0.85", zorder=0, label="free-motion band (detector thresholds)")
    if np.any(est.contact):
        ax2.fill_between(est.t, -1, 1, where=est.contact, color="tab:red", alpha=0.15, step="mid", label="contact")
    ax2.set_ylabel("residual / threshold [-]")
    ax2.set_xlabel("time [s]")
    ax2.legend(loc="upper right", fontsize=7, ncol=2)
    return save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m dvrk_model.estimate --data REC [--format wpi|csv] [--params P] [--gain K] [--plot PNG]
    -o FORCES.csv``. Exit 0 on success, 2 on bad input (one line on stderr)."""
    from ._cli import OneLineParser, positive_float
    from ._io import atomic_write_text, check_output_path

    parser = OneLineParser(prog="python -m dvrk_model.estimate",
                           description="Estimate the external joint efforts (momentum observer) and the tool-tip "
                                       "force of a dVRK PSM recording, and flag contact.")
    parser.add_argument("--data", required=True, metavar="REC", help="the recording (dVRK conventions, with efforts)")
    parser.add_argument("--format", choices=FORMATS, default="wpi", help="recording format (default wpi, 200 Hz)")
    parser.add_argument("--rate", type=positive_float, metavar="HZ", help="sampling rate (csv without a t column)")
    parser.add_argument("--params", metavar="P", help="parameter file (default: the package's identified set)")
    parser.add_argument("--gain", type=positive_float, default=DEFAULT_GAIN, metavar="K",
                        help=f"observer gain K [rad/s] (default {DEFAULT_GAIN:g}: bandwidth ≈ 3.2 Hz)")
    parser.add_argument("--free", metavar="REC", help="a free-motion recording (no contact, same format) whose "
                                                      "residual sets the contact thresholds (default: built-in)")
    parser.add_argument("--plot", metavar="PNG", help="also plot force and residual over time")
    parser.add_argument("-o", "--output", required=True, metavar="FORCES.csv", help=f"CSV to write ({HEADER})")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    inputs = [x for x in (args.data, args.params, args.free) if x]
    outs = [x for x in (args.output, args.plot) if x]
    for o in outs:
        check_output_path(o, inputs=inputs)
    if len({os.path.realpath(o) for o in outs}) < len(outs):
        raise ValueError("-o and --plot name the same file; give two different paths")
    if args.plot and not args.plot.lower().endswith((".png", ".pdf", ".svg")):
        raise ValueError(f"--plot must end in .png, .pdf or .svg; got {args.plot!r}")
    if args.params:
        from .params import load_params

        arm = load_params(args.params)
    else:
        arm = PSM()
    rec = read_recording(args.data, args.format, args.rate)
    detector = None
    if args.free:
        free = read_recording(args.free, args.format, args.rate)
        detector = ContactDetector.from_free_motion(estimate_recording(arm, free, args.gain).residual)
    est = estimate_recording(arm, rec, args.gain, detector=detector)
    text = est.csv()
    atomic_write_text(args.output, text, inputs=inputs)
    print(f"wrote {args.output} ({rec.n} rows; {int(np.sum(~est.ok))} without a tip force (tip within "
          f"{MIN_LEVER:g} m of the RCM); contact on {int(np.sum(est.contact))})")
    if args.plot:
        name = os.path.basename(args.data)
        print(f"wrote {plot(est, args.plot, f'{name}: momentum observer, K = {args.gain:g} rad/s')}")
    return 0


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
