"""The closed loop, its Coulomb discontinuities (Filippov), and :func:`simulate`."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._limits import check_limit, limit_value
from .._validate import as_finite_scalar, as_float_array
from ..model import N_ACTUATED, UNITS
from ..psm import PSM
from ..sim_result import LimitViolation, SimulationResult, _bounds, _effort_violations, _sampled_violations, position_work
from .common import BACKENDS, _D, MAX_TRANSITIONS, METHODS, N, _ONE_SIDED, _Q, STICK_TOL, _V, _W
from .backends import Dynamics, dynamics_backend, _mujoco_simulator, _zeros


def _position_violations(psm: PSM, sol: Any, t: np.ndarray, qbar: np.ndarray,
                         t_events: Sequence[Any]) -> list[LimitViolation]:
    """Intervals outside ``psm.limits`` from the located crossings, the dense output and the samples."""
    from scipy.optimize import minimize_scalar

    t0, t1 = float(t[0]), float(t[-1])
    out = []
    for k, (j, bound, limit) in enumerate(_bounds(psm)):
        sign = -1.0 if bound == "lower" else 1.0

        def excess(tt, j=j, sign=sign, limit=limit):
            return sign * (sol(tt)[j] - limit)

        cuts = np.unique(np.concatenate([[t0], np.asarray(t_events[k], dtype=float), [t1]]))
        intervals = []
        for a, b in zip(cuts[:-1], cuts[1:]):          # between two crossings the side is constant
            if b > a and excess(0.5 * (a + b)) > 0:
                if intervals and intervals[-1][1] == a:
                    intervals[-1][1] = b
                else:
                    intervals.append([a, b])
        for a, b in intervals:
            grid = np.linspace(a, b, 129)
            ex = excess(grid)
            i = int(np.argmax(ex))
            lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
            tm, em = grid[i], ex[i]
            if hi > lo:
                r = minimize_scalar(lambda s: -excess(s), bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-9 * max(1.0, abs(t1))})
                if -r.fun > em:
                    tm, em = float(r.x), float(-r.fun)
            out.append(LimitViolation(j, psm.limits.names[j], bound, limit, float(a), float(b), bool(b == t1),
                                      float(em), float(tm), UNITS[j]))
        # excursions inside one solver step (no sign change at step ends): from the samples
        covered = np.zeros(t.size, dtype=bool)
        for a, b in intervals:
            covered |= (t >= a) & (t <= b)
        out += _sampled_violations(psm, t, qbar, j, bound, limit, covered)
    return out


# ---------------------------------------------------------------------------------------------
# The closed loop, its Coulomb discontinuities, and the integration
# ---------------------------------------------------------------------------------------------
class _Crawling(Exception):
    """The solver needed more evaluations than the limit ``evaluations_per_second`` allows, at time ``t``."""

    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


class _ClosedLoop:
    """The closed-loop vector field ``q̄̈ = FD(q̄, q̄̇, u(t, q̄, q̄̇))`` and its sticking modes.

    ``held`` (sorted joint indices) are joints stuck at ``q̄̇_j = 0``. The field is affine in
    the Coulomb sign values ``σ`` of those joints (plant and controller alike), so with
    ``f0`` the field at ``q̄̇_held = 0`` (``sign(0) = 0``) and ``G`` its one-sided differences,
    ``f(σ) = f0 + G σ``; Filippov's sliding field takes the σ that makes ``q̄̈_held = 0``.

    ``sides`` maps each moving joint with Coulomb friction to the sign of its velocity in the
    current piece. Past ``q̄̇_j = 0`` (inside the solver step that the event then truncates)
    the field is continued smoothly: the plant's Coulomb force keeps ``f_c,j · side_j`` (the
    difference is added to the actuator forces given to ``forward_dynamics``, which is
    affine in them) and the controller sees ``q̄̇_j`` held at ``side_j · 0⁺``. Without this the
    solver would reject every step that crosses the discontinuity and stall in front of it.
    """

    def __init__(self, psm: PSM, dyn: Any, control: Callable[[float, np.ndarray, np.ndarray], np.ndarray]) -> None:
        self.dyn, self.control = dyn, control
        from .. import friction as _friction

        self.coulomb = np.array(psm.actuation.coulomb, dtype=float)
        # the extra terms with a step at q̄̇_j = 0 (stribeck: c; coulomb_position, coulomb_quadratic: c q̄^k)
        ex = psm.actuation.extra
        self._jump_terms = [(np.asarray(ex[t], dtype=float), 0) for t in ("stribeck",) if t in ex] + [
            (np.asarray(ex[t], dtype=float), k) for t, k in _friction.POSITION_COULOMB.items() if t in ex]
        steps = self.coulomb > 0
        for c, _ in self._jump_terms:
            steps = steps | (c != 0)
        self.sticky = tuple(int(j) for j in np.flatnonzero(steps))
        self.sides: dict[int, float] = {}
        self.evaluations = 0
        #: evaluations after which the run is stopped (:class:`_Crawling`); set by :func:`_integrate`
        self.max_evaluations = math.inf
        self._cache: dict[tuple, tuple] = {}

    def jump(self, q: np.ndarray) -> np.ndarray:
        """(3,) the step of each joint's friction force at q̄̇_j = 0 (its value at 0⁺): ``f_c`` plus the extra
        terms with a step (``stribeck``, ``coulomb_position`` and ``coulomb_quadratic`` at q̄)."""
        out = self.coulomb
        for c, k in self._jump_terms:
            out = out + c * q ** k
        return out

    def accel(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q̄̈, τ̄)`` of the unconstrained closed loop (continued past zero for :attr:`sides`)."""
        seen, push = qd, None
        for j, side in self.sides.items():
            if qd[j] * side <= 0:                               # past the zero the event will locate
                if push is None:
                    seen, push = qd.copy(), np.zeros(N_ACTUATED)
                seen[j] = side * _ONE_SIDED
                push[j] = self.jump(q)[j] * (np.sign(qd[j]) - side)
        tau = self.control(t, q, seen)
        qdd = np.asarray(self.dyn.forward_dynamics(q, qd, tau if push is None else tau + push), dtype=float)
        self.evaluations += 1
        if self.evaluations > self.max_evaluations:
            raise _Crawling(t)
        if qdd.shape != (N_ACTUATED,) or not np.all(np.isfinite(qdd)):
            raise FloatingPointError(f"forward dynamics gave non-finite accelerations {qdd} at t = {t:g} s, q̄ = {q}")
        return qdd, tau

    def excess_dissipation(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Friction power of the continuation minus :meth:`PSM.dissipated_power` (zero before a zero)."""
        if not self.sides:
            return 0.0
        f = self.jump(q)
        return float(sum(f[j] * (side * qd[j] - abs(qd[j])) for j, side in self.sides.items()))

    def _one_sided(self, t: float, q: np.ndarray, qd: np.ndarray, j: int, side: float,
                   held: Sequence[int]) -> np.ndarray:
        v = qd.copy()
        v[j] = side * _ONE_SIDED
        return self.sliding(t, q, v, held)[0] if held else self.accel(t, q, v)[0]

    def sliding(self, t: float, q: np.ndarray, qd: np.ndarray,
                held: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        """``(q̄̈, τ̄, σ, G_held)`` with the joints ``held`` at zero velocity; σ None if it has no solution.

        Results are cached per point: the solver's right-hand side and the breakaway events are
        evaluated at the same step ends.
        """
        held = list(held)
        qd = qd.copy()
        qd[held] = 0.0
        key = (t, q.tobytes(), qd.tobytes(), tuple(held), tuple(sorted(self.sides.items())))
        if key in self._cache:
            return self._cache[key]
        if len(self._cache) > 16:
            self._cache.clear()
        out = self._sliding(t, q, qd, held)
        self._cache[key] = out
        return out

    def _sliding(self, t: float, q: np.ndarray, qd: np.ndarray,
                 held: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        f0, tau = self.accel(t, q, qd)
        G = np.zeros((N_ACTUATED, len(held)))
        if not held:
            return f0, tau, np.zeros(0), G
        for i, j in enumerate(held):
            up, dn = qd.copy(), qd.copy()
            up[j], dn[j] = _ONE_SIDED, -_ONE_SIDED
            G[:, i] = 0.5 * (self.accel(t, q, up)[0] - self.accel(t, q, dn)[0])
        try:
            sigma = np.linalg.solve(G[held, :], -f0[held])
        except np.linalg.LinAlgError:
            return f0, tau, None, G
        if not np.all(np.isfinite(sigma)):
            return f0, tau, None, G
        qdd = f0 + G @ sigma
        qdd[held] = 0.0
        return qdd, tau, sigma, G

    def classify(self, t: float, q: np.ndarray, qd: np.ndarray, candidates: Sequence[int]) -> list[int]:
        """The joints among ``candidates`` (at zero velocity) that stick: the largest set whose sliding
        field exists with attracting sides (``G_jj < 0``) and ``|σ_j| ≤ 1``; the others slip."""
        held = sorted(candidates)
        while held:
            _, _, sigma, G = self.sliding(t, q, qd, held)
            diag = G[held, np.arange(len(held))]
            if sigma is None:
                score = diag                                     # drop the least attracting
            else:
                score = np.where(diag < 0, np.abs(sigma) - (1.0 + STICK_TOL), np.inf)
            if sigma is not None and np.all(score <= 0):
                break
            held.pop(int(np.argmax(score)))
        return held

    def direction(self, t: float, q: np.ndarray, qd: np.ndarray, j: int, held: Sequence[int]) -> float:
        """+1 or −1: the side to which joint ``j`` (at zero velocity, not held) moves off."""
        a_up = self._one_sided(t, q, qd, j, +1.0, held)[j]
        a_dn = self._one_sided(t, q, qd, j, -1.0, held)[j]
        if a_up > 0 and a_dn >= 0:
            return 1.0
        if a_dn < 0 and a_up <= 0:
            return -1.0
        if a_up > 0 and a_dn < 0:                            # repelling: the stronger side
            return 1.0 if a_up >= -a_dn else -1.0
        return 1.0 if a_up + a_dn >= 0 else -1.0             # both sides attract (borderline sticking)


class _Piecewise:
    """Dense output of consecutive solver segments: ``sol(t)`` (dim,) or (dim, M)."""

    def __init__(self, pieces: Sequence[tuple[float, Any]]) -> None:
        self.starts = np.array([p[0] for p in pieces])
        self.fns = [p[1] for p in pieces]

    def __call__(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t)
        k = np.clip(np.searchsorted(self.starts, tt, side="right") - 1, 0, len(self.fns) - 1)
        out = None
        for i in np.unique(k):
            m = k == i
            part = np.asarray(self.fns[i](tt[m]))
            if out is None:
                out = np.empty((part.shape[0], tt.size))
            out[:, m] = part
        return out[:, 0] if t.ndim == 0 else out


def _check_positive(name: str, value: Any) -> float:
    x = as_finite_scalar(name, value)
    if x <= 0:
        raise ValueError(f"{name} must be > 0; got {x}")
    return x


STIFFNESS_STEP = 1e-7      # relative step of the finite-difference Jacobian of the closed loop
STIFFNESS_SPEED = 1e-3     # rad/s, m/s: |q̄̇| below which the Jacobian is taken at this speed (off Coulomb's step)


def _check_stiffness(loop: Any, q0: np.ndarray, qd0: np.ndarray, duration: float, method: str) -> None:
    """Refuse, up front, a run that would not finish: the closed loop's fastest rate
    λ = max |eig ∂(q̄̇, q̄̈)/∂(q̄, q̄̇)| at the start (central differences, at a velocity off
    Coulomb friction's step) needs about ``duration · λ / 4`` steps of an explicit Runge–Kutta method
    (its stability limit; the implicit ones, which scipy drives from Python, are no faster here),
    e.g. PD gains of 1e12. The limit is ``integration_steps`` (README "Input limits")."""
    n = len(q0)
    qd = np.where(np.abs(qd0) < STIFFNESS_SPEED, STIFFNESS_SPEED, qd0)
    y = np.concatenate([q0, qd])

    def f(v: np.ndarray) -> np.ndarray:
        return np.concatenate([v[n:], loop.accel(0.0, v[:n], v[n:])[0]])

    J = np.empty((2 * n, 2 * n))
    for i in range(2 * n):
        h = STIFFNESS_STEP * max(1.0, abs(y[i]))
        e = np.zeros(2 * n)
        e[i] = h
        J[:, i] = (f(y + e) - f(y - e)) / (2 * h)
    if not np.all(np.isfinite(J)):
        return
    rate = float(np.max(np.abs(np.linalg.eigvals(J))))
    steps = duration * rate / 4
    if steps > limit_value("integration_steps"):
        check_limit("integration_steps", math.ceil(steps),
                    f"the closed loop is stiff (fastest rate {rate:.3g} 1/s; lower the gains): {method} needs "
                    "a number of steps")


#: the largest initial |q̄| [rad, m] a run starts from: far outside any joint's range (±1.6 rad, 0.24 m), and small
#: enough that a step still moves the angle (at 1e308, q + dq = q and the energy balance is meaningless)
QBAR0_MAX = 1e4


def simulate(psm: PSM, controller: Callable[[float, np.ndarray, np.ndarray], Any], qbar0: Any,
             qbar_d0: Any = None, duration: float = 1.0, *, backend: str | Dynamics | None = None,
             method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12, max_step: float = math.inf,
             sample_rate: float = 200.0, progress: bool | None = None) -> SimulationResult:
    """Integrate ``(B̄ + I_a) q̄̈ = τ̄ − f(q̄̇) − C̄ q̄̇ − ḡ`` (``psm``'s forward dynamics) with ``τ̄ = controller(t, q̄, q̄̇)``.

    Parameters
    ----------
    psm : the plant (geometry, bodies, inertials, actuation, gravity ``g0`` in frame 0, limits).
    controller : callable ``(t [s], q̄ (N_ACTUATED,), q̄̇ (N_ACTUATED,)) -> τ̄ (N_ACTUATED,)``
        [N·m, N]; a :class:`Controller` also provides the reference for the tracking error.
    qbar0, qbar_d0 : initial state (N_ACTUATED,) [rad, m] and [rad/s, m/s] (default at rest).
    duration : simulated time [s] (> 0).
    backend : None (default: ``psm`` itself, its own evaluator, :attr:`PSM.backend`), a name in
        :data:`BACKENDS`, or an object with ``forward_dynamics``. ``"mujoco"``
        hands the run to ``dvrk_model.mjcf.simulate_mujoco(psm, controller, qbar0, qbar_d0,
        duration, sample_rate=, progress=)``, which returns a :class:`SimulationResult`
        (``method``, ``rtol``, ``atol``, ``max_step`` do not apply to it).
    method, rtol, atol, max_step : passed to :func:`scipy.integrate.solve_ivp`
        (``method`` in :data:`METHODS`; the default DOP853 is 8th-order explicit,
        apt for this non-stiff system at tight tolerances).
    sample_rate : output samples per second [Hz] (from the solver's dense output).
    progress : show a tqdm bar on stderr (None: only on a terminal, after 2 s).

    Returns a :class:`SimulationResult`. Joint-limit violations are reported in
    it; they do not change the motion. Coulomb friction: see the module docstring
    (velocity zeros located as events, sticking by Filippov's sliding field).

    >>> from dvrk_model.simulate import ZeroTorque
    >>> arm = PSM(g0=(0, 0, 0))
    >>> r = simulate(arm, ZeroTorque(), [0, 0, 0.1], [0.5, 0, 0], duration=0.2, progress=False)
    >>> bool(r.energy_drift < 1e-10), r.violations
    (True, ())
    """
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    if not callable(controller):
        raise ValueError(f"controller must be callable (t, qbar, qbar_d) -> tau; got {type(controller).__name__}")
    q0 = as_float_array("qbar0", qbar0, (N_ACTUATED,), max_abs=QBAR0_MAX)
    qd0 = _zeros() if qbar_d0 is None else as_float_array("qbar_d0", qbar_d0, (N_ACTUATED,))
    duration = _check_positive("duration", duration)
    rtol, atol = _check_positive("rtol", rtol), _check_positive("atol", atol)
    sample_rate = _check_positive("sample_rate", sample_rate)
    check_limit("duration", duration, "duration")
    check_limit("output_samples", math.ceil(duration * sample_rate) + 1, "output samples (duration × sample_rate + 1)")
    if not (isinstance(max_step, (int, float)) and max_step > 0):
        raise ValueError(f"max_step must be > 0 s; got {max_step!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if backend is None:
        backend_name, dyn = psm.backend, psm
    elif isinstance(backend, str):
        if backend == "mujoco":
            return _mujoco_simulator()(psm, controller, q0, qd0, duration, sample_rate=sample_rate, progress=progress)
        dyn = dynamics_backend(psm, backend)
        backend_name = dyn.backend if isinstance(dyn, PSM) else backend
    elif hasattr(backend, "forward_dynamics"):
        backend_name, dyn = type(backend).__name__, backend
    else:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)} or have forward_dynamics; got {backend!r}")

    from tqdm import tqdm

    bar = tqdm(total=duration, unit="s", desc="simulating", file=sys.stderr, leave=False,
               disable=(None if progress is None else not progress), delay=2.0 if progress is None else 0.0,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]")
    reached = [0.0]

    def on_time(t: float) -> None:
        if t > reached[0]:
            bar.update(min(t, duration) - reached[0])
            reached[0] = min(t, duration)

    loop = _ClosedLoop(psm, dyn, _checked_controller(controller))
    _check_stiffness(loop, q0, qd0, duration, method)
    start = time.perf_counter()
    try:
        run = _integrate(loop, psm, q0, qd0, duration, dict(method=method, rtol=rtol, atol=atol, max_step=max_step),
                         on_time)
    finally:
        bar.close()
    wall = time.perf_counter() - start
    return _sampled_result(psm, controller, loop, run, sample_rate, backend=backend_name, method=method, rtol=rtol,
                           atol=atol, wall_time=wall)


def _checked_controller(controller: Callable[[float, np.ndarray, np.ndarray], Any]
                        ) -> Callable[[float, np.ndarray, np.ndarray], np.ndarray]:
    def control(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        tau = np.asarray(controller(t, q, qd), dtype=float)
        if tau.shape != (N_ACTUATED,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"controller must return {N_ACTUATED} finite joint forces; got {tau!r} at t = {t:g} s")
        return tau

    return control


def _segment(loop: "_ClosedLoop", psm: PSM, bounds: list[tuple[int, str, float]], held: list[int],
             moving: dict[int, float], on_time: Callable[[float], None]) -> tuple[Callable, list, list]:
    """RHS and events of one smooth piece: ``held`` joints stuck, ``moving`` sticky joints → their side.
    The state is ``(q̄, q̄̇, W, D)``; events: the position limits, each moving sticky joint's stop and each
    held joint's breakaway (terminal)."""

    from .. import friction as _friction

    extra = {t: c for t, c in psm.actuation.extra.items() if t in _friction.POSITION_COULOMB}
    extra_power = ((lambda q, qd: float(_friction.position_coulomb_power(extra, q, qd))) if extra
                   else (lambda q, qd: 0.0))

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, qd = y[_Q], y[_V].copy()
        if held:
            qd[held] = 0.0
            qdd, tau, _, _ = loop.sliding(t, q, qd, held)
        else:
            qdd, tau = loop.accel(t, q, qd)
        on_time(t)
        power = float(psm.dissipated_power(qd)) + loop.excess_dissipation(q, qd) + extra_power(q, qd)
        return np.concatenate([qd, qdd, [tau @ qd, power]])

    events: list[Callable] = [lambda t, y, j=j, lim=lim: y[j] - lim for j, _, lim in bounds]
    kinds: list[tuple[str, int]] = []
    for j, side in moving.items():                   # a sliding joint's velocity reaches zero
        def stop(t: float, y: np.ndarray, j: int = j) -> float:
            return y[N + j]

        stop.terminal, stop.direction = True, -side
        events.append(stop)
        kinds.append(("stop", j))
    for i, j in enumerate(held):                     # a stuck joint's friction saturates

        def slip(t: float, y: np.ndarray, i: int = i) -> float:
            sigma = loop.sliding(t, y[_Q], y[_V], held)[2]
            return 1.0 if sigma is None else abs(sigma[i]) - (1.0 + STICK_TOL)

        slip.terminal, slip.direction = True, 1.0
        events.append(slip)
        kinds.append(("slip", j))
    return rhs, events, kinds


def _sides(loop: "_ClosedLoop", t: float, y: np.ndarray, held: list[int]) -> dict[int, float]:
    """The side (sign of q̄̇) of each sticky joint that is not held, looking ahead at rest."""
    qd = y[_V]
    return {j: (float(np.sign(qd[j])) if qd[j] != 0 else loop.direction(t, y[_Q], qd, j, held))
            for j in loop.sticky if j not in held}


@dataclass
class _Run:
    """What the piecewise integration produced: the dense pieces, the position-limit crossings per bound,
    the Coulomb transitions, the solver's status and message, and the first and last states."""

    pieces: list[tuple[float, Any]]
    limit_times: list[list[float]]
    transitions: int
    status: int
    message: str
    t_end: float
    y_first: np.ndarray
    y_end: np.ndarray


def _integrate(loop: "_ClosedLoop", psm: PSM, q0: np.ndarray, qd0: np.ndarray, duration: float,
               solver: dict[str, Any], on_time: Callable[[float], None]) -> _Run:
    """Integrate piece by piece between Coulomb transitions (``solve_ivp`` with ``solver``'s method,
    tolerances and max_step), classifying stuck joints at each transition (the module docstring)."""
    from scipy.integrate import solve_ivp

    bounds = _bounds(psm)
    loop.max_evaluations = limit_value("evaluations_per_second") * max(duration, 1.0)
    y0 = np.concatenate([q0, qd0, [0.0, 0.0]])
    t0, y_first = 0.0, y0.copy()
    pieces: list[tuple[float, Any]] = []
    limit_times: list[list[float]] = [[] for _ in bounds]
    transitions, status, message = 0, 0, ""
    held = loop.classify(t0, y0[_Q], y0[_V], [j for j in loop.sticky if y0[N + j] == 0])
    while True:
        loop.sides = {}
        moving = _sides(loop, t0, y0, held)
        rhs, events, kinds = _segment(loop, psm, bounds, held, moving, on_time)
        loop.sides = moving
        try:
            sol = solve_ivp(rhs, (t0, duration), y0, dense_output=True, events=events, **solver)
        except _Crawling as exc:
            status, message = -1, (f"more than {loop.max_evaluations:g} evaluations of the dynamics by t = {exc.t:.6g} s "
                                   "(the solver is crawling: stiff, or sliding on a friction discontinuity; limit "
                                   "DVRK_MODEL_MAX_EVALUATIONS_PER_SECOND)")
            break
        if sol.t.size >= 2 and sol.t[-1] > sol.t[0]:
            pieces.append((float(sol.t[0]), sol.sol))
        for k in range(len(bounds)):
            limit_times[k] += [float(x) for x in sol.t_events[k]]
        status, message = int(sol.status), str(sol.message)
        t0, y0 = float(sol.t[-1]), sol.y[:, -1].copy()
        loop.sides = {}
        if status != 1:                                  # end reached (0) or the solver failed (−1)
            break
        transitions += 1
        candidates, forced = set(held), set()
        for (kind, j), te in zip(kinds, sol.t_events[len(bounds):]):
            if len(te):
                if kind == "stop":
                    candidates.add(j)
                else:                                    # breakaway: it slips, whatever rounding says
                    candidates.discard(j)
                    forced.add(j)
        y0[[N + j for j in sorted(candidates | forced)]] = 0.0
        if t0 >= duration:
            status, message = 0, "The solver successfully reached the end of the integration interval."
            break
        if transitions >= MAX_TRANSITIONS:
            status, message = -1, (f"more than {MAX_TRANSITIONS} Coulomb transitions (stick-slip chatter) by "
                                   f"t = {t0:.6g} s")
            break
        held = loop.classify(t0, y0[_Q], y0[_V], sorted(candidates))
    if not pieces:
        raise FloatingPointError(f"the solver made no step from t = 0: {message}")
    return _Run(pieces, limit_times, transitions, status, message, t0, y_first, y0)


def _sampled_result(psm: PSM, controller: Any, loop: "_ClosedLoop", run: _Run, sample_rate: float, *,
                    backend: str, method: str, rtol: float, atol: float, wall_time: float) -> SimulationResult:
    """The :class:`SimulationResult` at ``sample_rate`` from the dense pieces (exact end points)."""
    dense = _Piecewise(run.pieces)
    n = max(2, int(math.ceil(run.t_end * sample_rate)) + 1)
    t = np.linspace(0.0, run.t_end, n)
    y = dense(t).T
    y[0], y[-1] = run.y_first, run.y_end                  # exact end points, not interpolated
    q, qd = y[:, _Q], y[:, _V]
    tau = np.array([loop.control(ti, qi, qdi) for ti, qi, qdi in zip(t, q, qd)])
    ref_fn = getattr(controller, "reference", None)
    ref = None if ref_fn is None else ref_fn(t)
    ref = None if ref is None else np.array(np.broadcast_to(ref, q.shape), dtype=float)
    violations = _position_violations(psm, dense, t, q, run.limit_times) + _effort_violations(psm, t, tau)
    violations.sort(key=lambda v: (v.t_start, v.joint))
    return SimulationResult(
        t=t, qbar=q, qbar_d=qd, tau=tau, kinetic=psm.kinetic_energy(q, qd), potential=psm.potential_energy(q),
        work=y[:, _W], dissipated=y[:, _D], offset_work=position_work(psm, q), reference=ref,
        violations=tuple(violations), controller=getattr(controller, "name", type(controller).__name__),
        backend=backend, method=method, rtol=rtol, atol=atol, nfev=loop.evaluations, wall_time=wall_time,
        success=run.status == 0, message=run.message, g0=np.array(psm.g0, dtype=float), limits=psm.limits,
        transitions=run.transitions)
