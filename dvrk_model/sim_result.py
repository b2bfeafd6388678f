"""What a simulation returns: :class:`SimulationResult` (samples, energy balance, limit violations) and
:func:`result_from_samples`, which builds one from the samples of any integrator (the package's own in
:mod:`dvrk_model.simulate`, MuJoCo's in :mod:`dvrk_model.mujoco.runtime`).

Units: s, rad, m, N·m, N, J. Below both simulators: neither imports the other.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from . import friction as _friction
from ._validate import as_float_array
from .model import EFFORT_UNITS, N_ACTUATED, UNITS
from .psm import PSM, JointLimits

__all__ = ["LimitViolation", "SimulationResult", "result_from_samples"]


def _number_or_none(x: float) -> float | None:
    """JSON has no NaN: a tolerance that does not apply (MuJoCo's fixed step) is null."""
    return float(x) if math.isfinite(x) else None


def _tol(x: float) -> str:
    return f"{x:g}" if math.isfinite(x) else "n/a"


@dataclass(frozen=True)
class LimitViolation:
    """One interval during which a joint was outside its position (or effort) limit.

    ``bound`` is ``"lower"``, ``"upper"`` or ``"effort"``; ``limit`` the bound's
    value; ``t_start``/``t_end`` [s] the interval (``ongoing`` if still outside at
    the end); ``max_excess`` how far past the bound it went (rad, m, N·m or N) at
    ``t_max``; ``located`` ``"event"`` (crossings located by the solver) or
    ``"samples"`` (from the output samples only: times to within a sample period).
    """

    joint: int
    name: str
    bound: str
    limit: float
    t_start: float
    t_end: float
    ongoing: bool
    max_excess: float
    t_max: float
    unit: str
    located: str = "event"

    def __str__(self) -> str:
        what = (f"effort limit ±{self.limit:g}" if self.bound == "effort"
                else f"{self.bound} limit {self.limit:g} {self.unit}")
        end = "end of run" if self.ongoing else f"{self.t_end:.4g} s"
        return (f"{self.name} (joint {self.joint + 1}) beyond {what} from t = {self.t_start:.4g} s to {end}, "
                f"by up to {self.max_excess:.3g} {self.unit} at t = {self.t_max:.4g} s"
                + (" (sampled)" if self.located == "samples" else ""))



def position_work(psm: Any, q: np.ndarray) -> np.ndarray:
    """(M,) ``f_oᵀ (q̄ − q̄(0))`` plus the work against the conservative extra position terms
    (:func:`dvrk_model.friction.position_work`) along the sampled ``q`` (M, 3)."""
    out = (q - q[0]) @ psm.actuation.offset
    if psm.actuation.extra:
        out = out + _friction.position_work(psm.actuation.extra, q, q[0])
    return out


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Samples of a simulation. Shapes: ``t`` (M,); ``qbar``, ``qbar_d``, ``tau``, ``reference``
    (M, N_ACTUATED); ``kinetic``, ``potential``, ``work``, ``dissipated``, ``offset_work`` (M,) in J.

    ``work`` is ``W(t) = ∫ τ̄ᵀ q̄̇ dt`` and ``dissipated`` ``D(t) = ∫ PSM.dissipated_power(q̄̇) dt``
    (both integrated with the state by :func:`simulate`; with the power of the position-dependent
    Coulomb terms of ``Actuation.extra``); ``offset_work`` is ``f_oᵀ (q̄(t) − q̄(0))``, the work against
    the constant friction offsets, plus that against the conservative position terms of
    ``Actuation.extra`` (:func:`position_work`). ``reference`` is
    None for controllers without one. ``g0`` and ``limits`` are the plant's; ``transitions``
    counts the Coulomb events (velocity reversals, sticking, breakaway; see the module docstring).
    """

    t: np.ndarray
    qbar: np.ndarray
    qbar_d: np.ndarray
    tau: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    work: np.ndarray
    dissipated: np.ndarray
    offset_work: np.ndarray
    reference: np.ndarray | None
    violations: tuple[LimitViolation, ...]
    controller: str
    backend: str
    method: str
    rtol: float
    atol: float
    nfev: int
    wall_time: float
    success: bool
    message: str
    g0: np.ndarray
    limits: JointLimits
    transitions: int = 0

    @property
    def energy(self) -> np.ndarray:
        """``E = T + U`` (M,) [J]."""
        return self.kinetic + self.potential

    @property
    def energy_residual(self) -> np.ndarray:
        """Power-balance residual ``E(t) − E(0) − W(t) + D(t) + f_oᵀ(q̄(t) − q̄(0))`` (M,) [J]; zero for
        exact integration."""
        return self.energy - self.energy[0] - self.work + self.dissipated + self.offset_work

    @property
    def energy_drift(self) -> float:
        """``max_t |energy_residual|`` [J]."""
        return float(np.max(np.abs(self.energy_residual)))

    @property
    def energy_scale(self) -> float:
        """The energy exchanged in the run, ``max(max T, max |U − U(0)|, max |W|, max D)`` [J].

        The zero of U is arbitrary (CoMs at the RCM), so drift is relative to this,
        not to E itself.
        """
        return float(max(self.kinetic.max(), np.abs(self.potential - self.potential[0]).max(),
                         np.abs(self.work).max(), np.abs(self.dissipated).max(), np.abs(self.offset_work).max()))

    @property
    def relative_energy_drift(self) -> float:
        """``energy_drift / energy_scale`` (0 if nothing moved)."""
        drift, scale = self.energy_drift, self.energy_scale
        return 0.0 if drift == 0 else (drift / scale if scale > 0 else math.inf)

    @property
    def tracking_error(self) -> np.ndarray | None:
        """``q̄_r − q̄`` (M, N_ACTUATED), or None without a reference."""
        return None if self.reference is None else self.reference - self.qbar

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary of the run."""
        err = self.tracking_error
        return {
            "controller": self.controller, "backend": self.backend, "method": self.method,
            "rtol": _number_or_none(self.rtol), "atol": _number_or_none(self.atol), "duration": float(self.t[-1] - self.t[0]),
            "samples": int(self.t.size), "nfev": self.nfev, "wall_time": self.wall_time,
            "success": self.success, "message": self.message, "g0": self.g0.tolist(),
            "joints": list(self.limits.names),
            "qbar0": self.qbar[0].tolist(), "qbar_final": self.qbar[-1].tolist(),
            "qbar_d_final": self.qbar_d[-1].tolist(),
            "energy_initial": float(self.energy[0]), "energy_final": float(self.energy[-1]),
            "work_final": float(self.work[-1]), "dissipated_final": float(self.dissipated[-1]),
            "offset_work_final": float(self.offset_work[-1]), "energy_drift": self.energy_drift,
            "energy_scale": self.energy_scale, "relative_energy_drift": self.relative_energy_drift,
            "transitions": self.transitions,
            "final_error": None if err is None else err[-1].tolist(),
            "final_error_norm": None if err is None else float(np.linalg.norm(err[-1])),
            "max_error_norm": None if err is None else float(np.linalg.norm(err, axis=1).max()),
            "violations": [asdict(v) for v in self.violations],
        }

    def format_summary(self) -> str:
        """A few human-readable lines: solver, energy balance, final error, limit violations."""
        s = self.summary()
        units = ", ".join(UNITS)
        lines = [
            f"PSM simulation: controller {self.controller}, backend {self.backend}, {s['duration']:g} s, "
            f"{self.method} rtol {_tol(self.rtol)} atol {_tol(self.atol)}, g0 = {self.g0.tolist()} m/s²",
            f"solver: {'success' if self.success else 'FAILED: ' + self.message}, {self.nfev} dynamics evaluations, "
            f"{self.transitions} Coulomb transitions, {self.wall_time:.2f} s wall",
            f"energy: E(0) = {s['energy_initial']:.6g} J, E(end) = {s['energy_final']:.6g} J, "
            f"controller work W = {s['work_final']:.6g} J, dissipated by friction D = {s['dissipated_final']:.6g} J",
            f"energy balance: max |E − E(0) − W + D + f_o·Δq̄| = {self.energy_drift:.3e} J "
            f"(relative {self.relative_energy_drift:.2e} of {self.energy_scale:.4g} J exchanged)",
            f"final q̄ = [{', '.join(f'{x:.6g}' for x in self.qbar[-1])}] ({units})",
        ]
        if s["final_error"] is not None:
            lines.append(f"tracking error: final |e| = {s['final_error_norm']:.3e}, "
                         f"max |e| = {s['max_error_norm']:.3e} "
                         f"(e = [{', '.join(f'{x:.3e}' for x in s['final_error'])}])")
        if self.violations:
            lines.append(f"limit violations: {len(self.violations)}")
            lines += [f"  {v}" for v in self.violations]
        else:
            lines.append("limit violations: none")
        return "\n".join(lines)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i, j] (inclusive) of consecutive True entries."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _bounds(psm: PSM) -> list[tuple[int, str, float]]:
    """``(joint, "lower" | "upper", value)`` of every position limit, in event order."""
    return [(j, b, float(psm.limits.lower[j] if b == "lower" else psm.limits.upper[j]))
            for j in range(N_ACTUATED) for b in ("lower", "upper")]


def _sampled_violations(psm: PSM, t: np.ndarray, qbar: np.ndarray, j: int, bound: str, limit: float,
                        covered: np.ndarray) -> list[LimitViolation]:
    sign = -1.0 if bound == "lower" else 1.0
    ex_s = sign * (qbar[:, j] - limit)
    out = []
    for i, k2 in _runs((ex_s > 0) & ~covered):
        m = i + int(np.argmax(ex_s[i:k2 + 1]))
        out.append(LimitViolation(j, psm.limits.names[j], bound, limit, float(t[i]), float(t[k2]),
                                  bool(k2 == t.size - 1), float(ex_s[m]), float(t[m]), UNITS[j], "samples"))
    return out


def _effort_violations(psm: PSM, t: np.ndarray, tau: np.ndarray) -> list[LimitViolation]:
    out = []
    for j in range(N_ACTUATED):
        limit = float(psm.limits.effort[j])
        ex = np.abs(tau[:, j]) - limit
        for i, k in _runs(ex > 0):
            m = i + int(np.argmax(ex[i:k + 1]))
            out.append(LimitViolation(j, psm.limits.names[j], "effort", limit, float(t[i]), float(t[k]),
                                      bool(k == t.size - 1), float(ex[m]), float(t[m]), EFFORT_UNITS[j], "samples"))
    return out


def result_from_samples(psm: PSM, controller: Callable[[float, np.ndarray, np.ndarray], Any], t: Any, qbar: Any,
                        qbar_d: Any, *, backend: str, method: str = "", work: Any = None, dissipated: Any = None,
                        nfev: int = 0, wall_time: float = 0.0, success: bool = True, message: str = "",
                        rtol: float = math.nan, atol: float = math.nan, transitions: int = 0) -> SimulationResult:
    """A :class:`SimulationResult` from sampled states of another integrator (e.g. MuJoCo).

    ``t`` (M,) increasing [s], ``qbar``, ``qbar_d`` (M, N_ACTUATED). ``τ̄`` is the controller at
    the samples; ``work`` and ``dissipated`` (M,), if not given, are the trapezoid rule on the
    sampled ``τ̄ᵀ q̄̇`` and ``PSM.dissipated_power(q̄̇)`` (second order in the sample period, so
    the power balance then measures the sampling as well as the integration). Limit
    violations come from the samples only (``located="samples"``).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"t must be a 1-d array of at least 2 finite increasing times [s]; got shape {t.shape}")
    q = as_float_array("qbar", qbar, (t.size, N_ACTUATED))
    qd = as_float_array("qbar_d", qbar_d, (t.size, N_ACTUATED))
    tau = np.array([np.asarray(controller(ti, qi, qdi), dtype=float) for ti, qi, qdi in zip(t, q, qd)])
    tau = as_float_array("controller output", tau, (t.size, N_ACTUATED))

    def trapezoid(p: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))])

    W = trapezoid(np.einsum("ij,ij->i", tau, qd)) if work is None else as_float_array("work", work, (t.size,))
    D = (trapezoid(np.asarray(psm.dissipated_power(qd)) + _friction.position_coulomb_power(psm.actuation.extra, q, qd))
         if dissipated is None
         else as_float_array("dissipated", dissipated, (t.size,)))
    ref_fn = getattr(controller, "reference", None)
    ref = None if ref_fn is None else ref_fn(t)
    ref = None if ref is None else np.array(np.broadcast_to(ref, q.shape), dtype=float)
    none = np.zeros(t.size, dtype=bool)
    violations = [v for j, b, lim in _bounds(psm) for v in _sampled_violations(psm, t, q, j, b, lim, none)]
    violations += _effort_violations(psm, t, tau)
    violations.sort(key=lambda v: (v.t_start, v.joint))
    return SimulationResult(
        t=t, qbar=q, qbar_d=qd, tau=tau, kinetic=psm.kinetic_energy(q, qd), potential=psm.potential_energy(q),
        work=W, dissipated=D, offset_work=position_work(psm, q), reference=ref,
        violations=tuple(violations), controller=getattr(controller, "name", type(controller).__name__),
        backend=backend, method=method, rtol=rtol, atol=atol, nfev=int(nfev), wall_time=float(wall_time),
        success=bool(success), message=message, g0=np.array(psm.g0, dtype=float), limits=psm.limits,
        transitions=int(transitions))
