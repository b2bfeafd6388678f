"""The runtime side of the generated dynamics: :class:`GeneratedDynamics` (the evaluator behind
``PSM(backend="generated" | "compiled")``), the compiled extension's status, threads and SIMD path.

Imports numpy only (no SymPy): the generated module :mod:`dvrk_model.generated.psm_dynamics`
and, where it was built, the extension :mod:`dvrk_model.generated._psm_dynamics` are loaded on
first use. The generator is :mod:`dvrk_model.codegen.generator`.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..model import N_ACTUATED, psm_bodies
from ..newton_euler import N_BODY_PARAMETERS
from ..parameter_layout import G0_NAMES, GEOMETRY_NAMES

__all__ = ["FORMAT", "GENERATED_DIR", "GENERATED_FILES", "MIN_BATCH_PER_THREAD", "MIN_BATCH_PER_THREAD_OF", "SIMD_PATHS", "TREE",
           "GeneratedDynamics", "compiled_status", "default_threads", "params_of", "simd_path"]

#: The body set the committed code is generated for (:func:`dvrk_model.model.psm_bodies`).
TREE = "dvrk"
#: Layout version of the generated files; a module of another version is stale.
FORMAT = 2
GENERATED_DIR = Path(__file__).resolve().parent.parent / "generated"
GENERATED_FILES = ("psm_dynamics.py", "psm_dynamics.c", "psm_dynamics.h", "psm_dynamics_ext.c", "psm_dynamics_simd.c")
#: default states per thread before a batch is split: threads from 2 × this many states (the measured
#: crossover of scripts/bench_dynamics.py's "Threads" part, docs/benchmark.md: with the vector kernels a
#: second thread pays for rnea only from ~16 000 states, for the regressor, whose output is 2.2 KB per state,
#: from 2 000–4 000), per kernel in :data:`MIN_BATCH_PER_THREAD_OF`, this value for the others
MIN_BATCH_PER_THREAD = 8192
MIN_BATCH_PER_THREAD_OF = {"regressor": 2048}
_MODULE = "dvrk_model.generated.psm_dynamics"
_EXTENSION = "dvrk_model.generated._psm_dynamics"
#: Probe geometry (generic: no special angle) at which the recorded rows are compared with the definition.
_PROBE = (0.1234, 0.5678, 0.0912, 0.3456)
_ROW_TOL = 1e-12          # m / rad: recorded rows vs the definition (both are the same float formulas)


def _is_arm(arm: Any) -> bool:
    return all(hasattr(arm, a) for a in ("bodies", "geometry", "parameters", "parameter_names", "g0", "n"))


def _load_module(module: Any = None) -> Any:
    return importlib.import_module(_MODULE) if module is None else module


def _rows_of(bodies: Sequence[Any]) -> list[tuple[float, ...]]:
    return [(float(b.d), float(b.theta), float(b.a), float(b.alpha), float(b.offset)) for b in bodies]


def _same_rows(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]]) -> bool:
    return all(math.isclose(x, y, rel_tol=0.0, abs_tol=_ROW_TOL) for ra, rb in zip(a, b) for x, y in zip(ra, rb))


def _structure(bodies: Sequence[Any]) -> tuple[tuple[Any, ...], ...]:
    return tuple((b.name, b.parent, b.joint, tuple(int(c) for c in b.coupling)) for b in bodies)


class _Geometry:
    def __init__(self, b: float, e: float, sigma: float, gamma: float) -> None:
        self.b, self.e, self.sigma, self.gamma = b, e, sigma, gamma


_fresh: dict[Any, str] = {}


def _stale_reason(mod: Any, geometry: Any) -> str:
    """Why ``mod`` does not match the current definition of its tree ("" if it does)."""
    if getattr(mod, "FORMAT", None) != FORMAT:
        return f"it has format {getattr(mod, 'FORMAT', None)!r}, this package writes {FORMAT}"
    geoms = [_PROBE, (geometry.b, geometry.e, geometry.sigma, geometry.gamma)]
    key = (id(mod), mod.DEFINITION, *(tuple(g) for g in geoms))
    current = [psm_bodies(_Geometry(*g), mod.BODY_SET) for g in geoms]
    key = key + (tuple(current[0]),)
    hit = _fresh.get(key)
    if hit is not None:
        return hit
    reason = ""
    if _structure(current[0]) != tuple(mod.BODIES):
        reason = "the bodies' names, parents, joints or couplings differ"
    else:
        for g, cur in zip(geoms, current):
            if not _same_rows(_rows_of(cur), mod.rows(g)):
                reason = f"the DH rows differ at geometry (b, e, sigma, gamma) = {tuple(g)}"
                break
    _fresh[key] = reason
    return reason


_said: set[str] = set()


def _say_once(key: str, text: str) -> None:
    if key not in _said:
        _said.add(key)
        warnings.warn(text, RuntimeWarning, stacklevel=4)


def compiled_status(module: Any = None) -> tuple[Any, str]:
    """``(extension, "")`` when the compiled extension is importable and built from ``module``'s C,
    else ``(None, why not)``. ``DVRK_MODEL_NO_EXTENSION=1`` in the environment disables it (the numpy
    path, e.g. to run the tests on it)."""
    mod = _load_module(module)
    if os.environ.get("DVRK_MODEL_NO_EXTENSION", "").strip() not in ("", "0"):
        return None, "the compiled extension is disabled (DVRK_MODEL_NO_EXTENSION is set)"
    if module is not None and module is not sys.modules.get(_MODULE):
        return None, "the compiled extension belongs to the installed module, not to this one"
    try:
        ext = importlib.import_module(_EXTENSION)
    except ImportError as exc:
        return None, f"{_EXTENSION} is not built ({exc})"
    if getattr(ext, "SOURCE_SHA256", None) != getattr(mod, "SOURCE_SHA256", ""):
        return None, (f"{_EXTENSION} was built from other generated C than {_MODULE} "
                      "(rebuild it: `pip install .`)")
    if ext not in _threads_set:
        threads, path = default_threads(), simd_path()
        if hasattr(ext, "set_simd"):
            try:
                ext.set_simd(path)
            except ValueError as exc:
                raise ValueError(f"DVRK_MODEL_SIMD={path!r}: {exc}") from None
        ext.set_num_threads(threads)
        _threads_set.add(ext)
    return ext, ""


_threads_set: set[Any] = set()


def default_threads() -> int:
    """Threads the compiled extension uses for large batches: ``DVRK_MODEL_THREADS`` if set, else the
    cores this process may run on."""
    env = os.environ.get("DVRK_MODEL_THREADS", "")
    if env.strip():
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"DVRK_MODEL_THREADS must be a positive integer; got {env!r}") from None
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


#: the paths of the compiled batched kernels, slowest first ("auto": the best this CPU runs): "scalar" is the
#: one-state-at-a-time loop (today's single-call kernel), the others the vectorised kernels
SIMD_PATHS = ("scalar", "baseline", "avx2", "avx512")


def simd_path() -> str:
    """The path asked for by ``DVRK_MODEL_SIMD`` (``auto`` when unset): ``auto``, ``scalar`` (no
    vectorisation), ``baseline`` (SSE2 on x86-64, the portable vector code elsewhere), ``avx2``
    (AVX2 + FMA instructions) or ``avx512`` (AVX-512F)."""
    env = os.environ.get("DVRK_MODEL_SIMD", "").strip().lower()
    if env in ("", "auto"):
        return "auto"
    if env not in SIMD_PATHS:
        raise ValueError(f"DVRK_MODEL_SIMD must be one of auto, {', '.join(SIMD_PATHS)}; "
                         f"got {os.environ.get('DVRK_MODEL_SIMD')!r}")
    return env


class GeneratedDynamics:
    """The arm's dynamics evaluated by the generated code: the :class:`dvrk_model.backends.Evaluator` interface.

    ``arm``: a :class:`dvrk_model.PSM` whose bodies are the generated tree or a prefix of it
    (:meth:`unsupported`); its geometry, parameters and g0 are packed once into the
    generated layout (:func:`params_of`; missing bodies get zero parameters). Methods take
    validated q̄-space arrays (..., 3) whose batch shapes broadcast and return what the
    :class:`~dvrk_model.PSM` methods of the same names return. A single state runs in the
    compiled extension when it is built (:attr:`compiled`), else on Python floats with
    ``math``; a batch runs in the extension's C loop, else on numpy arrays.

    ``module``: the generated Python module (default :mod:`dvrk_model.generated.psm_dynamics`);
    ``compiled``: use the extension if it is available (default True). Raises
    ``RuntimeError`` if the module is stale (generated from another definition of the arm)
    and ``ValueError`` if it cannot evaluate ``arm``.
    """

    name = "generated"

    @staticmethod
    def unsupported(arm: Any, module: Any = None) -> str:
        """Why the generated module cannot evaluate ``arm`` ("" if it can).

        It can when ``arm``'s bodies are the generated tree or its first ``arm.n`` bodies,
        with the same names, parents, joints, couplings and rows at the arm's geometry.
        Raises ``RuntimeError`` when the module is stale w.r.t. the current definition.
        """
        mod = _load_module(module)
        stale = _stale_reason(mod, arm.geometry)
        if stale:
            raise RuntimeError(f"{getattr(mod, '__name__', 'the generated module')} is stale: {stale}; it was "
                               f"generated from another definition of the arm (dvrk_model.model). Regenerate it "
                               "with `python -m dvrk_model.codegen`")
        if arm.n > mod.N_BODIES:
            return f"the arm has {arm.n} bodies, the generated tree {mod.N_BODIES}"
        if _structure(arm.bodies) != tuple(mod.BODIES[:arm.n]):
            return (f"the arm's bodies are not the generated tree {mod.BODY_SET!r} or a prefix of it "
                    "(names, parents, joints or couplings differ)")
        g = arm.geometry
        if not _same_rows(_rows_of(arm.bodies), mod.rows((g.b, g.e, g.sigma, g.gamma))[:arm.n]):
            return f"the arm's DH rows differ from the generated tree {mod.BODY_SET!r} at its geometry"
        return ""

    def __init__(self, arm: Any, module: Any = None, *, compiled: bool = True) -> None:
        if not _is_arm(arm):
            raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
        mod = _load_module(module)
        reason = self.unsupported(arm, mod)
        if reason:
            raise ValueError(f"the generated code cannot evaluate this arm: {reason}")
        self.arm, self._gen = arm, mod
        self.params = params_of(arm, mod)
        self.params.flags.writeable = False
        self._p = self.params.tolist()
        nl = N_BODY_PARAMETERS * arm.n
        self._cols = (None if arm.n == mod.N_BODIES else
                      np.r_[np.arange(nl), N_BODY_PARAMETERS * mod.N_BODIES + np.arange(len(arm.parameters) - nl)])
        self._ext = None
        #: ``all_finite(*arrays)``: True/False for exact C-contiguous float64 arrays (one C pass), None for other
        #: inputs (validate them the general way); None without the extension
        self.all_finite = None
        if compiled:
            ext, why = compiled_status(module)
            if ext is None:
                _say_once("numpy", f"dvrk_model: the generated dynamics run on the numpy path: {why}")
            else:
                cols = None if self._cols is None else self._cols.tolist()
                self._ext = ext.Kernels(np.ascontiguousarray(self.params), cols)
                self.all_finite = ext.all_finite_arrays
        #: True when the compiled extension evaluates (else the generated numpy/math module)
        self.compiled = self._ext is not None
        #: what PSM.backend reports: "compiled" (the extension) or "generated" (numpy/math)
        self.name = "compiled" if self.compiled else "generated"
        #: the functions whose batched kernel checks its own result (a non-finite entry raises OverflowError),
        #: so that their callers need no second pass over it: the regressor's 3 p entries per state
        self.finite_checked = frozenset({"regressor"}) if self.compiled else frozenset()
        #: the compiled single-state functions (``single.rnea(qbar, qbar_d, qbar_dd)`` …): each returns the
        #: result, or None unless every argument is one finite state (3,) and the result is finite; or None
        self.single = self._ext

    def __repr__(self) -> str:
        return f"GeneratedDynamics({self.arm!r}, compiled={self.compiled})"

    # -- evaluation: a single state in C (or math), a batch in C (or numpy) --
    def _run(self, name: str, shape: tuple[int, ...], *states: Any) -> np.ndarray:
        if self._ext is not None:
            one = getattr(self._ext, name)(*states)          # None unless every state is one finite (3,)
            if one is not None:
                return one
            return self._batch(name, shape, states)
        return self._gen._evaluate(getattr(self._gen, "_" + name), shape, self._p, *states)

    def _batch(self, name: str, shape: tuple[int, ...], states: Sequence[Any]) -> np.ndarray:
        s0 = states[0]
        if (type(s0) is np.ndarray and s0.ndim == 2 and s0.dtype == np.float64 and s0.flags.c_contiguous
                and all(type(x) is np.ndarray and x.shape == s0.shape and x.dtype == np.float64
                        and x.flags.c_contiguous for x in states)):   # the common case: (N, 3) arrays as they are
            out = np.empty((s0.shape[0], math.prod(shape)))
            return self._checked(name, getattr(self._ext, name + "_batch")(out, *states), out, s0.shape[0]).reshape(
                s0.shape[:1] + shape)
        xs = [np.asarray(s, dtype=float) for s in states]
        shapes = [x.shape[:-1] for x in xs]
        batch = shapes[0] if all(b == shapes[0] for b in shapes) else np.broadcast_shapes(*shapes)
        size = math.prod(batch)
        flat = []
        for x, b in zip(xs, shapes):
            if x.ndim == 1:                                                   # one state for all: step 0
                flat.append(np.ascontiguousarray(x).reshape(1, N_ACTUATED))
            elif b == batch:
                flat.append(np.ascontiguousarray(x).reshape(size, N_ACTUATED))
            else:
                flat.append(np.ascontiguousarray(np.broadcast_to(x, batch + (N_ACTUATED,))).reshape(size, N_ACTUATED))
        out = np.empty((size, math.prod(shape)))
        return self._checked(name, getattr(self._ext, name + "_batch")(out, *flat), out, size).reshape(batch + shape)

    def _checked(self, name: str, bad: int, out: np.ndarray, size: int) -> np.ndarray:
        """``out``, or the error its kernel's count of failed states means."""
        if bad and name in self.finite_checked:     # the kernel counted its states with a non-finite output
            raise OverflowError(f"{name}: a non-finite result at {bad} of {size} states")
        if bad:
            raise ValueError(f"{name}: the mass matrix B̄ + armature is not positive definite at {bad} of "
                             f"{size} states (unphysical parameters)")
        return out

    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """Reduced rigid-body inverse dynamics ``τ̄ = B̄ q̄̈ + C̄ q̄̇ + ḡ`` (..., 3): N·m, N·m, N."""
        return self._run("rnea", (N_ACTUATED,), qbar, qbar_d, qbar_dd)

    def gravity(self, qbar: Any) -> np.ndarray:
        """Reduced gravity term ``ḡ(q̄)`` (..., 3) for g0 in frame 0."""
        return self._run("gravity", (N_ACTUATED,), qbar)

    def velocity_term(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Coriolis and centrifugal term ``C̄(q̄, q̄̇) q̄̇`` (..., 3)."""
        return self._run("velocity_term", (N_ACTUATED,), qbar, qbar_d)

    def mass_matrix(self, qbar: Any) -> np.ndarray:
        """Reduced rigid-body inertia ``B̄(q̄)`` (..., 3, 3), symmetric positive definite (no armature)."""
        return self._run("mass_matrix", (N_ACTUATED, N_ACTUATED), qbar)

    def coriolis(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Christoffel matrix ``C̄(q̄, q̄̇)`` (..., 3, 3): ``C̄ q̄̇`` is the velocity term, ``Ḃ − 2C̄`` is skew."""
        return self._run("coriolis", (N_ACTUATED, N_ACTUATED), qbar, qbar_d)

    def regressor(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """``Ȳ`` (..., 3, p) with ``Ȳ @ arm.parameters == actuator_forces`` (the arm's p columns)."""
        if self._ext is not None:                          # the extension selects the arm's columns
            return self._run("regressor", (N_ACTUATED, len(self.arm.parameters)), qbar, qbar_d, qbar_dd)
        Y = self._run("regressor", (N_ACTUATED, self._gen.N_LINEAR), qbar, qbar_d, qbar_dd)
        return Y if self._cols is None else Y[..., self._cols]

    def actuator_forces(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """``τ̄ + I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` (..., 3)."""
        return self._run("actuator_forces", (N_ACTUATED,), qbar, qbar_d, qbar_dd)

    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """``q̄̈ = (B̄ + I_a)⁻¹ (τ − f(q̄̇) − C̄ q̄̇ − ḡ)`` (..., 3), an LDLᵀ solve in the generated code."""
        return self._run("forward_dynamics", (N_ACTUATED,), qbar, qbar_d, tau)


def params_of(arm: Any, module: Any = None) -> np.ndarray:
    """``arm``'s parameters in the generated module's layout (its ``PARAM_NAMES``): geometry, the
    linear parameters of the generated tree's bodies (zero for bodies the arm does not have), g0.

    >>> from dvrk_model import PSM
    >>> p = params_of(PSM(bodies="notes"))
    >>> p.shape, float(p[0]), float(p[-3])
    ((99,), 0.15, -9.81)
    """
    if not _is_arm(arm):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    mod = _load_module(module)
    g = arm.geometry
    values = dict(zip(GEOMETRY_NAMES + arm.parameter_names + G0_NAMES,
                      [g.b, g.e, g.sigma, g.gamma, *arm.parameters.tolist(), *arm.g0.tolist()]))
    missing = set(values) - set(mod.PARAM_NAMES)
    if missing:
        raise ValueError(f"arm has parameters the generated code does not know: {sorted(missing)[:5]}")
    return np.array([values.get(n, 0.0) for n in mod.PARAM_NAMES], dtype=float)


