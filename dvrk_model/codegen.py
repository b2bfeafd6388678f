"""Generated code for the PSM's dynamics: a numpy module, C99 source and a CPython extension, from its tree.

Source: SPEC.md §8–§9 (the notes "generate efficient functions from the partition"),
§12–§13 (the tree, the linear parameters, friction). ``python -m dvrk_model.codegen``
takes the trees of :func:`dvrk_model.symbolic.derive` — the package's own Newton–Euler
run on symbols, on the arm read from its one definition
(:func:`dvrk_model.model.psm_bodies` of the body set :data:`TREE`) — eliminates common
subexpressions (``sympy.cse``) and writes into ``dvrk_model/generated/``:

- ``psm_dynamics.py``: plain functions ``rnea``, ``mass_matrix``, ``coriolis``,
  ``gravity``, ``velocity_term`` (rigid body), ``regressor``, ``actuator_forces`` and
  ``forward_dynamics`` (with friction and armature) of ``(state..., params)``: pure
  arithmetic plus cos/sin/sign, run with ``math`` on one state and with numpy on a batch;
- ``psm_dynamics.c`` / ``.h``: the same functions in C99 (``psm_rnea`` …), each with a
  batched loop (``psm_rnea_batch`` …), for embedding in a controller;
- ``psm_dynamics_ext.c``: the CPython extension ``dvrk_model.generated._psm_dynamics``
  around that C (built by ``pip install .`` where a compiler exists, see ``setup.py``):
  one call per batch, a C loop over the states, optional threads.

The parameters are an argument — a flat vector of :func:`parameter_names` (SI units):
the geometry ``b, e, σ, γ``, the arm's p = 10 n + 12 linear parameters in
:attr:`dvrk_model.PSM.parameter_names` order (per body the 10 standard parameters about
the body frame's origin, then per actuated joint coulomb, viscous, offset, armature),
then ``g0`` (3) — so one generated file serves any arm on that tree, and any arm whose
bodies are a prefix of it (the notes' chain is: its missing bodies get zero parameters).
The generated module records what it was generated from (the printed rows of the bodies
and their digest, :data:`FORMAT`): ``--check`` fails after the definition changes, and
:class:`GeneratedDynamics` refuses a stale module. Output is deterministic; the files are
committed and a test regenerates them and compares bytes.

This module imports numpy only at import time (SymPy is loaded by the generation
functions), so :class:`GeneratedDynamics`, the evaluator behind ``PSM(backend="generated")``
(:mod:`dvrk_model.backends`), is cheap to use.

>>> import numpy as np
>>> from dvrk_model import PSM
>>> arm = PSM(backend="newton-euler")
>>> gen = GeneratedDynamics(arm)
>>> q, qd, qdd = np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.1, -0.2]), np.array([1.0, 2.0, 3.0])
>>> bool(np.allclose(gen.rnea(q, qd, qdd), arm.rnea(q, qd, qdd), rtol=1e-12, atol=1e-12))
True
>>> gen.mass_matrix(np.zeros((4, 2, 3))).shape
(4, 2, 3, 3)
"""

from __future__ import annotations

import hashlib
import importlib
import math
import os
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._cli import OneLineParser
from ._io import atomic_write_files
from .model import ACTUATED, EFFORT_UNITS, N_ACTUATED, UNITS, psm_bodies
from .newton_euler import N_BODY_PARAMETERS
from .psm import ACTUATION_TERMS

__all__ = [
    "FORMAT",
    "G0_NAMES",
    "GENERATED_DIR",
    "GENERATED_FILES",
    "GEOMETRY_NAMES",
    "MIN_BATCH_PER_THREAD",
    "TREE",
    "GeneratedDynamics",
    "compiled_status",
    "default_threads",
    "generate",
    "main",
    "parameter_names",
    "parameter_units",
    "params_of",
    "symbol_name",
]

#: The body set the committed code is generated for (:func:`dvrk_model.model.psm_bodies`).
TREE = "dvrk"
#: Layout version of the generated files; a module of another version is stale.
FORMAT = 2
GEOMETRY_NAMES = ("b", "e", "sigma", "gamma")
G0_NAMES = ("g0x", "g0y", "g0z")
GENERATED_DIR = Path(__file__).resolve().parent / "generated"
GENERATED_FILES = ("psm_dynamics.py", "psm_dynamics.c", "psm_dynamics.h", "psm_dynamics_ext.c")
_MODULE = "dvrk_model.generated.psm_dynamics"
_EXTENSION = "dvrk_model.generated._psm_dynamics"
#: Probe geometry (generic: no special angle) at which the recorded rows are compared with the definition.
_PROBE = (0.1234, 0.5678, 0.0912, 0.3456)
_ROW_TOL = 1e-12          # m / rad: recorded rows vs the definition (both are the same float formulas)


def symbol_name(name: str) -> str:
    """The identifier of a parameter in SymPy and in the generated code (``yaw_link.m`` → ``yaw_link_m``)."""
    return name.replace(".", "_")


def parameter_names(bodies: Any = TREE) -> tuple[str, ...]:
    """The generated code's parameter vector: geometry, the arm's linear parameters, g0.

    ``bodies``: a body set name (``"dvrk"``, ``"notes"``) or a :class:`dvrk_model.PSM`. The
    linear part is :attr:`dvrk_model.PSM.parameter_names` (p = 10 n + 12 entries).

    >>> names = parameter_names("notes")
    >>> len(names), names[:5], names[-4:]
    (69, ('b', 'e', 'sigma', 'gamma', 'yaw_link.m'), ('insertion.armature', 'g0x', 'g0y', 'g0z'))
    """
    from .psm import PSM
    arm = bodies if isinstance(bodies, PSM) else PSM(bodies=bodies, backend="newton-euler")
    return GEOMETRY_NAMES + arm.parameter_names + G0_NAMES


def parameter_units(names: Sequence[str]) -> tuple[str, ...]:
    """Unit and meaning of each parameter of :func:`parameter_names` (ASCII)."""
    geometry = {"b": "m, parallelogram short side", "e": "m, parallelogram long side",
                "sigma": "rad, pitch-pivot offset angle", "gamma": "rad, tool-holder triangle angle"}
    body = {"m": "kg, mass", "mx": "kg m, first moment m c_x", "my": "kg m, first moment m c_y",
            "mz": "kg m, first moment m c_z"}
    out = []
    for n in names:
        if n in geometry:
            out.append(geometry[n])
        elif n in G0_NAMES:
            out.append(f"m/s^2, gravity acceleration {n[-1]} in frame 0")
        else:
            owner, term = n.split(".")
            if term in ACTUATION_TERMS:
                j = ACTUATED.index(owner)
                eff = EFFORT_UNITS[j].replace("·", " ")
                unit = UNITS[j]
                out.append({"coulomb": f"{eff}, Coulomb friction of {owner}",
                            "viscous": f"{eff} s/{unit}, viscous friction of {owner}",
                            "offset": f"{eff}, constant force offset of {owner}",
                            "armature": f"{'kg m^2' if unit == 'rad' else 'kg'}, rotor inertia of {owner}"}[term])
            elif term in body:
                out.append(f"{body[term]} of body {owner} (its DH frame)")
            else:
                out.append(f"kg m^2, inertia {term} of body {owner} about its frame origin (its DH frame)")
    return tuple(out)


# ---- the evaluator ------------------------------------------------------------------------------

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
        _threads_set.add(ext)
        ext.set_num_threads(default_threads())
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

    def __init__(self, arm: Any = None, module: Any = None, *, compiled: bool = True) -> None:
        from .psm import PSM
        if arm is None:
            arm = PSM(backend="newton-euler")
        if not isinstance(arm, PSM):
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
        if compiled:
            ext, why = compiled_status(module)
            if ext is None:
                _say_once("numpy", f"dvrk_model: the generated dynamics run on the numpy path: {why}")
            else:
                cols = None if self._cols is None else self._cols.tolist()
                self._ext = ext.Kernels(np.ascontiguousarray(self.params), cols)
        #: True when the compiled extension evaluates (else the generated numpy/math module)
        self.compiled = self._ext is not None
        #: what PSM.backend reports: "compiled" (the extension) or "generated" (numpy/math)
        self.name = "compiled" if self.compiled else "generated"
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
        bad = getattr(self._ext, name + "_batch")(out, *flat)
        if bad:
            raise ValueError(f"{name}: the mass matrix B̄ + armature is not positive definite at {bad} of "
                             f"{size} states (unphysical parameters)")
        return out.reshape(batch + shape)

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
    from .psm import PSM
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    mod = _load_module(module)
    g = arm.geometry
    values = dict(zip(GEOMETRY_NAMES + arm.parameter_names + G0_NAMES,
                      [g.b, g.e, g.sigma, g.gamma, *arm.parameters.tolist(), *arm.g0.tolist()]))
    missing = set(values) - set(mod.PARAM_NAMES)
    if missing:
        raise ValueError(f"arm has parameters the generated code does not know: {sorted(missing)[:5]}")
    return np.array([values.get(n, 0.0) for n in mod.PARAM_NAMES], dtype=float)


# ---- generation ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Kernel:
    """One generated function: its state arguments, output shape and expressions.

    ``outputs`` are the unique expressions; the flat output (row-major over ``shape``) is
    ``outputs[layout[k]]``. With ``solve``, outputs are the upper triangle of the matrix
    ``M = B̄ + ∂f/∂q̄̈`` and the bias ``τ̄(q̄, q̄̇, 0) + f(q̄̇, 0)``, followed by an LDLᵀ solve of
    ``M q̄̈ = tau − bias``.
    """

    name: str
    args: tuple[str, ...]
    shape: tuple[int, ...]
    outputs: tuple[Any, ...]
    layout: tuple[int, ...]
    doc: str
    solve: bool = False


def _upper(m: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(m) for j in range(i, m)]


def _sym_layout(m: int) -> tuple[int, ...]:
    up = _upper(m)
    return tuple(up.index((min(i, j), max(i, j))) for i in range(m) for j in range(m))


def _actuation_basis(term: str, qd: Any, qdd: Any) -> Any:
    """The function of the state that actuation parameter ``term`` multiplies (SPEC §13; sign(0) = 0)."""
    import sympy as sp
    return {"coulomb": sp.sign(qd), "viscous": qd, "offset": sp.S.One, "armature": qdd}[term]


def _actuation(s: Any, qd: Sequence[Any], qdd: Sequence[Any]) -> list[Any]:
    """``I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` per actuated joint, from the parameter names."""
    import sympy as sp
    forces = [sp.S.Zero] * N_ACTUATED
    for name, sym in _actuation_parameters(s):
        owner, term = name.split(".")
        j = ACTUATED.index(owner)
        forces[j] += sym * _actuation_basis(term, qd[j], qdd[j])
    return forces


def _actuation_parameters(s: Any) -> list[tuple[str, Any]]:
    """``(name, symbol)`` of the actuation parameters (the linear ones after the bodies')."""
    return [(n, p) for n, p in zip(s.names, s.params) if n.partition(".")[2] in ACTUATION_TERMS]


def _kernels(eq: Any) -> list[_Kernel]:
    import sympy as sp
    s, m = eq.symbols, N_ACTUATED
    B, C = eq.mass_matrix, eq.coriolis
    f = _actuation(s, s.qbar_d, s.qbar_dd)
    act_params = [p for _, p in _actuation_parameters(s)]
    # regressor: the rigid-body columns Ȳ, then ∂(actuation forces)/∂(actuation parameter), exact
    Y = [list(eq.regressor.row(i)) + [sp.diff(f[i], p) for p in act_params] for i in range(m)]
    f0 = _actuation(s, s.qbar_d, (0,) * m)                           # f(q̄̇, 0): friction and offset
    M = [[B[i, j] + (sp.diff(f[i], s.qbar_dd[j]) if i == j else 0) for j in range(m)] for i in range(m)]
    up = _upper(m)
    flat = tuple(range(m))
    return [
        _Kernel("rnea", ("qbar", "qbar_d", "qbar_dd"), (m,), tuple(eq.tau), flat,
                "Reduced rigid-body inverse dynamics tau = B(q) qdd + C(q, qd) qd + g(q)."),
        _Kernel("gravity", ("qbar",), (m,), tuple(eq.gravity), flat,
                "Reduced gravity term g(q) = tau(q, 0, 0)."),
        _Kernel("velocity_term", ("qbar", "qbar_d"), (m,), tuple(eq.velocity_term), flat,
                "Velocity term C(q, qd) qd = tau(q, qd, 0) with gravity off."),
        _Kernel("mass_matrix", ("qbar",), (m, m), tuple(B[i, j] for i, j in up), _sym_layout(m),
                "Reduced rigid-body inertia B(q) = d tau / d qdd (row-major, from its upper triangle)."),
        _Kernel("coriolis", ("qbar", "qbar_d"), (m, m), tuple(C), tuple(range(m * m)),
                "Christoffel matrix C(q, qd) (row-major) from exact derivatives of B."),
        _Kernel("regressor", ("qbar", "qbar_d", "qbar_dd"), (m, len(Y[0])), tuple(x for row in Y for x in row),
                tuple(range(m * len(Y[0]))),
                "Regressor Y (row-major, PSM_NQ x PSM_N_LINEAR): actuator_forces = Y p_linear."),
        _Kernel("actuator_forces", ("qbar", "qbar_d", "qbar_dd"), (m,), tuple(eq.tau[i] + f[i] for i in range(m)),
                flat, "What the motors supply: tau + armature qdd + coulomb sign(qd) + viscous qd + offset."),
        _Kernel("forward_dynamics", ("qbar", "qbar_d", "tau"), (m,),
                tuple(M[i][j] for i, j in up) + tuple(eq.bias[i] + f0[i] for i in range(m)), flat,
                "Accelerations qdd = (B + armature)^-1 (tau - friction - C qd - g), LDL^T solve.", solve=True),
    ]


def _ldl_steps(m: int) -> tuple[list[tuple[Any, Any]], list[Any], list[Any]]:
    """LDLᵀ solve ``M a = rhs`` of a symmetric positive definite m×m matrix (upper triangle given).

    Returns ``(steps, inputs, outputs)``: assignments ``(symbol, expr)`` in order, the input
    symbols (the upper triangle ``M{i}_{j}`` row by row, then ``rhs{i}``) and the solution ``a{i}``.
    ``d{j}`` are the pivots (positive iff M is positive definite).
    """
    import sympy as sp

    def S(name: str) -> Any:
        return sp.Symbol(name, real=True)
    Mu = {(i, j): S(f"M{i + 1}_{j + 1}") for i, j in _upper(m)}
    r = [S(f"rhs{i + 1}") for i in range(m)]
    d = [S(f"d{i + 1}") for i in range(m)]
    L = {(i, j): S(f"L{i + 1}_{j + 1}") for i in range(m) for j in range(i)}
    w = [S(f"w{i + 1}") for i in range(m)]
    a = [S(f"a{i + 1}") for i in range(m)]
    steps: list[tuple[Any, Any]] = []
    for j in range(m):
        steps.append((d[j], Mu[j, j] - sp.Add(*[L[j, k] ** 2 * d[k] for k in range(j)])))
        for i in range(j + 1, m):
            steps.append((L[i, j], (Mu[j, i] - sp.Add(*[L[i, k] * L[j, k] * d[k] for k in range(j)])) / d[j]))
    for i in range(m):
        steps.append((w[i], r[i] - sp.Add(*[L[i, k] * w[k] for k in range(i)])))
    for i in reversed(range(m)):
        steps.append((a[i], w[i] / d[i] - sp.Add(*[L[k, i] * a[k] for k in range(i + 1, m)])))
    return steps, [Mu[ij] for ij in _upper(m)] + r, a


def _state_symbols(s: Any) -> dict[str, tuple[Any, ...]]:
    import sympy as sp
    return {"qbar": s.qbar, "qbar_d": s.qbar_d, "qbar_dd": s.qbar_dd,
            "tau": tuple(sp.Symbol(f"tau{k}", real=True) for k in range(1, N_ACTUATED + 1))}


def _expand_trig(exprs: Sequence[Any], state: set[Any]) -> list[Any]:
    """cos/sin of (state angle + constant) → addition formulas, so that the per-state code calls
    cos/sin of the state angles only (the constant angle's cos/sin are computed once per arm)."""
    import sympy as sp
    memo: dict[Any, Any] = {}

    def trig(fn: Any, u: Any) -> Any:
        terms = sp.Add.make_args(u)
        var = [t for t in terms if t.free_symbols & state]
        if not var or len(var) == len(terms):
            if len(var) > 1:                                   # a sum of state angles: split off the first
                a, rest = var[0], sp.Add(*var[1:])
                return _pair(fn, a, rest)
            return fn(u)
        return _pair(fn, sp.Add(*var), sp.Add(*[t for t in terms if t not in var]))

    def _pair(fn: Any, a: Any, c: Any) -> Any:
        ca, sa = trig(sp.cos, a), trig(sp.sin, a)
        cc, sc = trig(sp.cos, c), trig(sp.sin, c)
        return ca * cc - sa * sc if fn is sp.cos else sa * cc + ca * sc

    def walk(ex: Any) -> Any:
        hit = memo.get(ex)
        if hit is not None:
            return hit
        if ex.is_Atom:
            r = ex
        elif isinstance(ex, (sp.cos, sp.sin)):
            r = trig(type(ex), walk(ex.args[0]))
        else:
            r = ex.func(*[walk(a) for a in ex.args])
        memo[ex] = r
        return r
    return [walk(sp.sympify(ex)) for ex in exprs]


@dataclass(frozen=True)
class _Code:
    """A kernel after cse: assignments computed once per arm (``pre``: parameters only), the values
    handed to the per-state code (``consts``), the per-state assignments and the flat results."""

    kernel: _Kernel
    pre: list[tuple[Any, Any]]
    consts: list[Any]
    body: list[tuple[Any, Any]]
    results: list[Any]
    used: frozenset[Any]


def _cse(k: _Kernel, s: Any) -> _Code:
    import sympy as sp
    states = _state_symbols(s)
    state = {x for a in k.args for x in states[a]}
    outputs = _expand_trig(k.outputs, set(s.qbar))
    repl, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"), order="canonical")
    assignments = list(repl)
    if k.solve:
        steps, inputs, outs = _ldl_steps(N_ACTUATED)
        nu = len(_upper(N_ACTUATED))
        tau = states["tau"]
        rhs = [tau[i] - reduced[nu + i] for i in range(N_ACTUATED)]
        assignments += list(zip(inputs, list(reduced[:nu]) + rhs)) + steps
        results = list(outs)
    else:
        results = []
        named: dict[int, Any] = {}
        for idx in k.layout:                         # name an expression used more than once
            ex = reduced[idx]
            if k.layout.count(idx) > 1 and not ex.is_Atom:
                if idx not in named:
                    named[idx] = sp.Symbol(f"y{idx}")
                    assignments.append((named[idx], ex))
                results.append(named[idx])
            else:
                results.append(sp.sympify(ex))
    _check_atoms(k.name, [ex for _, ex in assignments] + results)
    # split: what depends on parameters only is computed once per arm, the rest per state
    params = set(s.params)
    const_syms: set[Any] = set()
    pre, body = [], []
    for sym, ex in assignments:
        if ex.free_symbols <= params | const_syms:
            pre.append((sym, ex))
            const_syms.add(sym)
        else:
            body.append((sym, ex))
    used_late: set[Any] = set()
    for _, ex in body:
        used_late |= ex.free_symbols
    for ex in results:
        used_late |= ex.free_symbols
    consts = [p for p in s.params if p in used_late] + [sym for sym, _ in pre if sym in used_late]
    used: set[Any] = set(used_late)
    for _, ex in pre:
        used |= ex.free_symbols
    unknown = used - params - const_syms - state - {sym for sym, _ in body}
    if unknown:
        raise RuntimeError(f"codegen: kernel {k.name} uses undefined symbols {sorted(map(str, unknown))}")
    return _Code(k, pre, consts, body, results, frozenset(used))


def _check_atoms(name: str, exprs: Sequence[Any]) -> None:
    """Generated code may contain only + − × ÷, integer powers, cos, sin, sign, symbols and rationals."""
    import sympy as sp
    for ex in exprs:
        for node in sp.preorder_traversal(sp.sympify(ex)):
            ok = (node.is_Symbol or node.is_Rational or node.is_Add or node.is_Mul
                  or (node.is_Pow and node.exp.is_Integer) or isinstance(node, (sp.cos, sp.sin, sp.sign)))
            if not ok:
                raise RuntimeError(f"codegen: kernel {name} contains unsupported {type(node).__name__}: {node}")


def _flops(exprs: Sequence[Any]) -> dict[str, int]:
    """Floating-point operations of the printed code: adds (incl. subtractions), multiplications
    (incl. negations and the products of small powers), divisions, and cos/sin/sign calls."""
    import sympy as sp
    out = {"add": 0, "mul": 0, "div": 0, "trig": 0, "sign": 0}

    def walk(ex: Any) -> None:                         # the tree as printed (cse left no repeats in it)
        if ex.is_Atom:
            return
        if ex.is_Add:
            out["add"] += len(ex.args) - 1
        elif ex.is_Mul:
            out["mul"] += len(ex.args) - 1
        elif ex.is_Pow:
            n = int(ex.exp)
            if n < 0:
                out["div"] += 1
                out["mul"] += -n - 1
            else:
                out["mul"] += n - 1
        elif isinstance(ex, (sp.cos, sp.sin)):
            out["trig"] += 1
        elif isinstance(ex, sp.sign):
            out["sign"] += 1
        for a in ex.args:
            walk(a)
    for ex in exprs:
        walk(sp.sympify(ex))
    return out


def _ops_of(code: _Code) -> dict[str, Any]:
    per_state = _flops([ex for _, ex in code.body] + list(code.results))
    per_arm = _flops([ex for _, ex in code.pre])
    return {"per_state": per_state, "per_arm": per_arm,
            "flops_per_state": per_state["add"] + per_state["mul"] + per_state["div"]}


# ---- the definition the code is generated from --------------------------------------------------

def _definition(s: Any) -> tuple[list[str], str]:
    """The printed rows of the symbolic bodies (one line per body) and their digest."""
    import sympy as sp

    from .symbolic import exact
    lines = []
    for k, b in enumerate(s.bodies):
        lines.append(f"{k} {b.name}: parent {b.parent}, joint {b.joint}, coupling {tuple(int(c) for c in b.coupling)}, "
                     + ", ".join(f"{f} = {sp.sstr(exact(getattr(b, f)))}"
                                 for f in ("d", "theta", "a", "alpha", "offset")))
    digest = hashlib.sha256("\n".join(lines).encode("utf-8")).hexdigest()[:16]
    return lines, digest


# ---- Python printer -----------------------------------------------------------------------------

_PY_HEADER = '''\
"""PSM dynamics of the {body_set!r} tree, GENERATED by `python -m dvrk_model.codegen` — do not edit by hand.

Derived by dvrk_model.symbolic from the package's own Newton–Euler (SPEC.md §7–§9,
§12–§13) on the bodies of dvrk_model.model.psm_bodies(geometry, {body_set!r}) (ROWS below),
common subexpressions eliminated with sympy.cse. Regenerate, never edit; a test
checks that regenerating changes nothing, and dvrk_model.codegen.GeneratedDynamics
refuses this module when ROWS no longer match the definition.

Every function takes the state(s) and ``params``, the {n_params} parameters in the
order PARAM_NAMES (SI units; see dvrk_model.codegen.parameter_units and
dvrk_model.codegen.params_of): geometry b, e, sigma, gamma; per body the 10 standard
parameters (m, m c, inertia about the body frame origin, in its DH frame); per
actuated joint coulomb, viscous, offset, armature; gravity acceleration g0 in frame 0
(p̈_0 = −g0). States qbar [rad, rad, m], qbar_d, qbar_dd, tau [N·m, N·m, N]
have shape ({nq},) or (..., {nq}), params ({n_params},) or (..., {n_params}); leading axes broadcast.
One state with one parameter vector runs on Python floats (math.cos); anything
batched runs on numpy arrays (np.cos). sign(0) = 0. Inputs are NOT validated here:
use dvrk_model.PSM for checked calls.
"""

import math

import numpy as np

__all__ = {all_names}

FORMAT = {format}
BODY_SET = {body_set!r}
NQ = {nq}
N_BODIES = {n_bodies}
#: (name, parent, joint, coupling) of every body
BODIES = {bodies}
#: the symbolic rows the code was generated from (d, theta, a, alpha and the joint offset)
ROWS = (
{rows}
)
DEFINITION = {definition!r}
#: sha256 of psm_dynamics.c and psm_dynamics.h (the compiled extension must carry the same)
SOURCE_SHA256 = {source_sha!r}
PARAM_NAMES = {param_names}
N_PARAMS = {n_params}
#: number of linear parameters p (the regressor's columns)
N_LINEAR = {n_linear}
#: floating-point operations of each kernel: per state, and once per arm (parameters only)
OPS = {ops}


_CHUNK = 4096   # states per numpy pass: keeps the temporaries in cache for large batches
_SMALL = 16     # batches up to this size are evaluated state by state with math


def _sign(x):
    return (x > 0) - (x < 0)


def _evaluate(kernel, shape, params, *states):
    """Run ``kernel`` on one state (math, Python floats) or a batch (numpy); output (..., *shape)."""
    p = np.asarray(params, dtype=float)
    xs = [np.asarray(x, dtype=float) for x in states]
    if p.ndim == 1 and all(x.ndim == 1 for x in xs):
        values = kernel(math.cos, math.sin, _sign, *[x.tolist() for x in xs], p.tolist())
        return np.array(values, dtype=float).reshape(shape)
    batch = np.broadcast_shapes(p.shape[:-1], *[x.shape[:-1] for x in xs])
    size, n_out = math.prod(batch), math.prod(shape)
    # flatten the batch: every batched argument becomes (size, k); unbatched ones stay (k,)
    args = [a if a.ndim == 1 else np.broadcast_to(a, batch + a.shape[-1:]).reshape(size, a.shape[-1])
            for a in xs + [p]]
    out = np.empty((size, n_out))
    if size <= _SMALL:   # a few states: one math pass each beats numpy's per-call overhead
        rows = [[a.tolist()] * size if a.ndim == 1 else a.tolist() for a in args]
        for i in range(size):
            out[i] = kernel(math.cos, math.sin, _sign, *[r[i] for r in rows])
        return out.reshape(batch + tuple(shape))
    for start in range(0, size, _CHUNK):
        chunk = [a if a.ndim == 1 else a[start:start + _CHUNK].T.copy() for a in args]
        values = kernel(np.cos, np.sin, np.sign, *chunk)
        for k, v in enumerate(values):
            out[start:start + _CHUNK, k] = v
    return out.reshape(batch + tuple(shape))
'''


def _py_printer() -> Any:
    from sympy.printing.pycode import PythonCodePrinter

    class _Printer(PythonCodePrinter):
        def _print_sign(self, expr: Any) -> str:
            return f"sign({self._print(expr.args[0])})"

        def _print_Pi(self, expr: Any) -> str:
            return "pi"
    return _Printer({"fully_qualified_modules": False})


def _unpack(names: Sequence[Any], used: frozenset[Any] | set[Any]) -> str:
    return ", ".join(str(n) if n in used else "_" for n in names)


def _python_kernel(code: _Code, s: Any) -> str:
    k, pr = code.kernel, _py_printer()
    states = _state_symbols(s)
    lines = [f"def _{k.name}(cos, sin, sign, {', '.join(k.args)}, p):",
             f'    """{k.doc} Kernel: {k.args} unpack on axis 0."""']
    for a in k.args:
        if any(x in code.used for x in states[a]):
            lines.append(f"    {_unpack(states[a], code.used)} = {a}")
    lines.append(f"    ({_unpack(s.params, code.used)}) = p")
    for sym, ex in code.pre + code.body:
        lines.append(f"    {sym} = {pr.doprint(ex)}")
    lines.append("    return (" + ", ".join(pr.doprint(ex) for ex in code.results) + ",)")
    return "\n".join(lines) + "\n"


def _python_public(k: _Kernel) -> str:
    sig = ", ".join(k.args)
    shape = "(NQ, N_LINEAR)" if k.name == "regressor" else ("(NQ, NQ)" if len(k.shape) == 2 else "(NQ,)")
    return (f"def {k.name}({sig}, params):\n"
            f'    """{k.doc} Shape (..., *{shape})."""\n'
            f"    return _evaluate(_{k.name}, {shape}, params, {sig})\n")


def _python_rows(s: Any) -> str:
    pr = _py_printer()
    lines = ["def rows(geometry):",
             '    """The numeric rows (d, theta, a, alpha, offset) of every body at geometry (b, e, sigma, gamma)."""',
             "    b, e, sigma, gamma = (float(x) for x in geometry)",
             "    cos, sin, pi = math.cos, math.sin, math.pi",
             "    return ("]
    for b in s.bodies:
        vals = ", ".join(pr.doprint(_sp_float(getattr(b, f))) for f in ("d", "theta", "a", "alpha", "offset"))
        lines.append(f"        ({vals}),")
    lines.append("    )")
    return "\n".join(lines) + "\n"


def _sp_float(x: Any) -> Any:
    from .symbolic import exact
    return exact(x)


def _python_module(codes: Sequence[_Code], s: Any, source_sha: str) -> str:
    names = [c.kernel.name for c in codes]
    rows, digest = _definition(s)
    bodies = tuple((b.name, b.parent, b.joint, tuple(int(c) for c in b.coupling)) for b in s.bodies)
    ops = {c.kernel.name: _ops_of(c) for c in codes}
    text = _PY_HEADER.format(
        all_names=repr(["PARAM_NAMES", "N_PARAMS", "N_LINEAR", "NQ", "N_BODIES", "BODIES", "ROWS", "rows", *names]),
        format=FORMAT, body_set=s.body_set, nq=N_ACTUATED, n_bodies=s.n, bodies=repr(bodies),
        rows="\n".join(f"    {r!r}," for r in rows), definition=digest, source_sha=source_sha,
        param_names=repr(tuple(s.names)), n_params=len(s.params), n_linear=len(s.linear), ops=repr(ops))
    parts = [text, _python_rows(s)]
    for c in codes:
        parts.append(_python_kernel(c, s))
        parts.append(_python_public(c.kernel))
    return "\n\n".join(parts)


# ---- C printer ----------------------------------------------------------------------------------

_C_RENAME = {"gamma": "gamma_"}    # glibc's math.h declares gamma(); avoid shadowing it
_C_OUT = {"rnea": "tau", "gravity": "g", "velocity_term": "h", "mass_matrix": "B", "coriolis": "C",
          "regressor": "Y", "actuator_forces": "tau", "forward_dynamics": "qbar_dd"}


def _c_printer() -> Any:
    from sympy.printing.c import C99CodePrinter

    class _Printer(C99CodePrinter):
        """C99 with small integer powers as products, exact-ratio constants and sign as comparisons."""

        def _print_Pow(self, expr: Any) -> str:
            n = expr.exp
            if n.is_Integer and 2 <= int(n) <= 4:
                base = self.parenthesize(expr.base, 100)
                return "(" + "*".join([base] * int(n)) + ")"
            if n.is_Integer and int(n) == -1:
                return f"(1.0/{self.parenthesize(expr.base, 100)})"
            return super()._print_Pow(expr)

        def _print_Symbol(self, expr: Any) -> str:
            return _C_RENAME.get(expr.name, expr.name)

        def _print_sign(self, expr: Any) -> str:
            x = self._print(expr.args[0])
            return f"((double)(({x} > 0.0) - ({x} < 0.0)))"

    return _Printer()


def _c_size(k: _Kernel) -> str:
    if k.name == "regressor":
        return "PSM_NQ * PSM_N_LINEAR"
    return "PSM_NQ * PSM_NQ" if len(k.shape) == 2 else "PSM_NQ"


def _c_macro(k: _Kernel, what: str) -> str:
    return f"PSM_{k.name.upper()}_{what}"


def _c_signature(k: _Kernel) -> str:
    args = [f"const double {a}[PSM_NQ]" for a in k.args] + ["const double p[PSM_N_PARAMS]",
                                                             f"double {_C_OUT[k.name]}[{_c_size(k)}]"]
    ret = "int" if k.solve else "void"
    return f"{ret} psm_{k.name}({', '.join(args)})"


def _c_batch_signature(k: _Kernel) -> str:
    args = ["long n"] + [f"const double *{a}, long {a}_step" for a in k.args] + [
        "const double p[PSM_N_PARAMS]", f"double *{_C_OUT[k.name]}"]
    ret = "long" if k.solve else "void"
    return f"{ret} psm_{k.name}_batch({', '.join(args)})"


def _c_kernel(code: _Code, s: Any) -> str:
    k, pr = code.kernel, _c_printer()
    states = _state_symbols(s)
    nk = _c_macro(k, "NK")
    out = _C_OUT[k.name]
    pre_syms = {sym for sym, _ in code.pre}
    lines = [f"#define {nk} {max(1, len(code.consts))}", "",
             f"/* {k.name}: what depends on the parameters only, once per arm */",
             f"static void psm_{k.name}_pre(const double p[PSM_N_PARAMS], double k[{nk}])", "{"]
    pre_used = set().union(*[ex.free_symbols for _, ex in code.pre]) if code.pre else set()
    for i, x in enumerate(s.params):
        if x in pre_used or (x in code.consts and x not in pre_syms):
            lines.append(f"    const double {pr.doprint(x)} = p[{i}];")
    for sym, ex in code.pre:
        lines.append(f"    const double {pr.doprint(sym)} = {pr.doprint(ex)};")
    for i, x in enumerate(code.consts):
        lines.append(f"    k[{i}] = {pr.doprint(x)};")
    if not code.consts:
        lines += ["    (void)p;", "    k[0] = 0.0;"]
    lines += ["}", "",
              f"/* {k.name}: one state */",
              (f"static int psm_{k.name}_eval({', '.join(f'const double {a}[PSM_NQ]' for a in k.args)}, "
              f"const double k[{nk}], double {out}[{_c_size(k)}])"), "{"]
    for a in k.args:
        used = [(i, x) for i, x in enumerate(states[a]) if x in code.used]
        for i, x in used:
            lines.append(f"    const double {pr.doprint(x)} = {a}[{i}];")
        if not used:
            lines.append(f"    (void){a};")
    for i, x in enumerate(code.consts):
        lines.append(f"    const double {pr.doprint(x)} = k[{i}];")
    if not code.consts:
        lines.append("    (void)k;")
    for sym, ex in code.body:
        lines.append(f"    const double {pr.doprint(sym)} = {pr.doprint(ex)};")
        if k.solve and str(sym).startswith("d") and str(sym)[1:].isdigit():
            lines.append(f"    if (!({sym} > 0.0)) return -1;")
    for i, ex in enumerate(code.results):
        lines.append(f"    {out}[{i}] = {pr.doprint(ex)};")
    lines += ["    return 0;", "}", ""]
    call = ", ".join(k.args)
    lines += [_c_signature(k), "{", f"    double k[{nk}];", f"    psm_{k.name}_pre(p, k);",
              f"    {'return ' if k.solve else '(void)'}psm_{k.name}_eval({call}, k, {out});", "}", ""]
    steps = ", ".join(f"{a} + i * {a}_step" for a in k.args)
    lines += [_c_batch_signature(k), "{", f"    double k[{nk}];", "    long i;"]
    if k.solve:
        lines.append("    long bad = 0;")
    lines.append(f"    psm_{k.name}_pre(p, k);")
    lines.append("    for (i = 0; i < n; ++i)")
    if k.solve:
        lines += [f"        bad += psm_{k.name}_eval({steps}, k, {out} + i * ({_c_size(k)})) != 0;", "    return bad;"]
    else:
        lines.append(f"        (void)psm_{k.name}_eval({steps}, k, {out} + i * ({_c_size(k)}));")
    lines += ["}", ""]
    return "\n".join(lines)


def _c_sources(codes: Sequence[_Code], s: Any) -> tuple[str, str]:
    rows, digest = _definition(s)
    params = "\n".join(f" *   p[{i:2d}] {n:<26s} {u}" for i, (n, u) in enumerate(zip(s.names, parameter_units(s.names))))
    header = (
        f"/* PSM dynamics of the '{s.body_set}' tree, GENERATED by `python -m dvrk_model.codegen` -- do not edit by hand.\n"
        " * Derived by dvrk_model.symbolic from the package's Newton-Euler (SPEC.md sections 7-9, 12-13)\n"
        " * on the bodies of dvrk_model.model.psm_bodies, common subexpressions eliminated with sympy.cse.\n"
        " * C99, no allocation, no global state.\n"
        " *\n"
        " * Bodies (symbolic rows; q_k = coupling . qbar + offset is added to theta (R) or d (P)):\n"
        + "".join(f" *   {_ascii(r)}\n" for r in rows)
        + " *\n"
        " * States: qbar = (yaw [rad], pitch [rad], insertion [m]) in home coordinates, qbar_d, qbar_dd;\n"
        " * tau = (N m, N m, N). Matrices are row-major. Gravity g0 is the gravity acceleration in\n"
        " * frame 0 (base acceleration -g0). sign(0) = 0. The _batch functions evaluate n states:\n"
        " * state i of an argument x is x + i * x_step (x_step = PSM_NQ for n states, 0 to repeat one),\n"
        " * output i at out + i * (output size).\n"
        " * Parameter vector p[PSM_N_PARAMS] (SI units):\n"
        f"{params}\n"
        " */\n")
    decls = []
    for c in codes:
        k = c.kernel
        decls.append(f"/* {_ascii(k.doc)} */\n{_c_signature(k)};\n{_c_batch_signature(k)};")
    h = (header + "#ifndef DVRK_PSM_DYNAMICS_H\n#define DVRK_PSM_DYNAMICS_H\n\n"
         "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
         f"#define PSM_NQ {N_ACTUATED}\n#define PSM_N_BODIES {s.n}\n#define PSM_N_LINEAR {len(s.linear)}\n"
         f"#define PSM_N_PARAMS {len(s.params)}\n#define PSM_DEFINITION \"{digest}\"\n\n"
         + "\n\n".join(decls)
         + "\n\n/* psm_forward_dynamics returns 0, or -1 (output untouched) if B + armature is not positive\n"
         " * definite; psm_forward_dynamics_batch returns the number of such states. */\n"
         "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* DVRK_PSM_DYNAMICS_H */\n")
    c = (header + "#include <math.h>\n\n#include \"psm_dynamics.h\"\n\n"
         + "\n".join(_c_kernel(code, s) for code in codes))
    return c, h


_ASCII = {"τ̄": "tau", "B̄": "B", "C̄": "C", "ḡ": "g", "q̄̈": "qbar_dd", "q̄̇": "qbar_d", "q̄": "qbar",
          "∂": "d", "⁻¹": "^-1", "ᵀ": "^T", "×": "x", "·": " ", "…": "...", "−": "-", "π": "pi"}


def _ascii(text: str) -> str:
    for k, v in _ASCII.items():
        text = text.replace(k, v)
    return text.encode("ascii", "replace").decode()


# ---- the CPython extension ----------------------------------------------------------------------

_EXT_HEAD = r'''/* CPython extension dvrk_model.generated._psm_dynamics, GENERATED by `python -m dvrk_model.codegen`
 * -- do not edit by hand. Built by setup.py (optional: without a compiler the package runs on
 * the numpy path). It compiles psm_dynamics.c into the module and exposes, per function F:
 *
 *   Kernels(p)            the parameters p (float64, PSM_N_PARAMS) and what depends on them only;
 *   Kernels.F(x, ...)     one state: each x a float64 array of shape (PSM_NQ,) or a list/tuple of
 *                         PSM_NQ numbers, all finite. Returns a new float64 array, or None when an
 *                         argument is not such a state or the result is not finite (the caller
 *                         then takes the validated batched path, which reports the error);
 *   Kernels.F_batch(out, x, ...)  n states: out C-contiguous float64 (n, size), each x C-contiguous
 *                         float64 (n, PSM_NQ) or (1, PSM_NQ) (one state for all). A C loop, without
 *                         the GIL, split over threads for large n (each state is computed by the same
 *                         code whatever the split: results are bitwise the same). Returns the number
 *                         of states that failed (forward_dynamics: B + armature not positive definite).
 *
 * set_num_threads(k), get_num_threads(), set_min_batch_per_thread(n): threads are used when
 * n >= 2 * min_batch_per_thread (then at most n / min_batch_per_thread of them).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <math.h>
#include <string.h>

#if !defined(_WIN32)
#include <pthread.h>
#define PSM_HAVE_THREADS 1
#else
#define PSM_HAVE_THREADS 0
#endif

#include "psm_dynamics.c"

#define PSM_MAX_THREADS 256

static int n_threads = 1;
static long min_batch_per_thread = MIN_BATCH_DEFAULT;

/* 1: x holds one finite state read from o; 0: o is not one finite state. */
static int read_state(PyObject *o, double x[PSM_NQ])
{
    int i;
    if (PyArray_Check(o)) {
        PyArrayObject *a = (PyArrayObject *)o;
        const char *data;
        npy_intp stride;
        if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || PyArray_NDIM(a) != 1
            || PyArray_DIM(a, 0) != PSM_NQ)
            return 0;
        data = PyArray_BYTES(a);
        stride = PyArray_STRIDE(a, 0);
        for (i = 0; i < PSM_NQ; ++i)
            memcpy(&x[i], data + i * stride, sizeof(double));
    } else if (PyList_CheckExact(o) || PyTuple_CheckExact(o)) {
        PyObject **items;
        if (PySequence_Fast_GET_SIZE(o) != PSM_NQ)
            return 0;
        items = PySequence_Fast_ITEMS(o);
        for (i = 0; i < PSM_NQ; ++i) {
            if (PyFloat_Check(items[i]))              /* floats and numpy float64 scalars */
                x[i] = PyFloat_AS_DOUBLE(items[i]);
            else if (PyLong_CheckExact(items[i])) {
                x[i] = PyLong_AsDouble(items[i]);
                if (x[i] == -1.0 && PyErr_Occurred()) {
                    PyErr_Clear();
                    return 0;
                }
            } else
                return 0;
        }
    } else
        return 0;
    for (i = 0; i < PSM_NQ; ++i)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

static int all_finite(const double *x, long n)
{
    long i;
    for (i = 0; i < n; ++i)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

/* A C-contiguous float64 array of shape (rows, cols) with rows in {1, n} (or exactly n if
 * exact); sets *step to cols (n rows) or 0 (one row). NULL with an exception otherwise. */
static double *batch_array(PyObject *o, const char *what, npy_intp n, npy_intp cols, int exact, long *step)
{
    PyArrayObject *a;
    if (!PyArray_Check(o)) {
        PyErr_Format(PyExc_TypeError, "%s must be a numpy array", what);
        return NULL;
    }
    a = (PyArrayObject *)o;
    if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_ISNOTSWAPPED(a) || !PyArray_ISALIGNED(a)
        || PyArray_NDIM(a) != 2 || !PyArray_IS_C_CONTIGUOUS(a)
        || PyArray_DIM(a, 1) != cols || !(PyArray_DIM(a, 0) == n || (!exact && PyArray_DIM(a, 0) == 1))) {
        PyErr_Format(PyExc_ValueError, "%s must be a C-contiguous, aligned, native float64 array of shape (%ld, %ld)%s",
                     what, (long)n, (long)cols, exact ? "" : " or (1, cols)");
        return NULL;
    }
    if (exact && !PyArray_ISWRITEABLE(a)) {
        PyErr_Format(PyExc_ValueError, "%s must be writeable", what);
        return NULL;
    }
    *step = PyArray_DIM(a, 0) == 1 && n != 1 ? 0 : (long)cols;
    return (double *)PyArray_DATA(a);
}

typedef struct {
    PyObject_HEAD
    double p[PSM_N_PARAMS];
    int all_columns;                /* the regressor returns all PSM_N_LINEAR columns, else ncols of them */
    int ncols;
    int cols[PSM_N_LINEAR];
KERNEL_CONSTANTS
} Kernels;

/* the regressor's selected columns (a prefix tree's bodies and the actuation) */
static int regressor_select(const double *s0, const double *s1, const double *s2, const Kernels *self, double *out)
{
    double full[PSM_NQ * PSM_N_LINEAR];
    int r, c;
    if (self->all_columns)
        return psm_regressor_eval(s0, s1, s2, self->k_regressor, out);
    (void)psm_regressor_eval(s0, s1, s2, self->k_regressor, full);
    for (r = 0; r < PSM_NQ; ++r)
        for (c = 0; c < self->ncols; ++c)
            out[r * self->ncols + c] = full[r * PSM_N_LINEAR + self->cols[c]];
    return 0;
}

typedef struct {
    const Kernels *self;
    int kernel;
    long i0, i1;
    const double *s[3];
    long step[3];
    double *out;
    long bad;
} Job;

static void run_range(Job *j)
{
    long i;
    switch (j->kernel) {
KERNEL_CASES
    default:
        break;
    }
}

#if PSM_HAVE_THREADS
static void *worker(void *arg)
{
    run_range((Job *)arg);
    return NULL;
}
#endif

static int threads_for(long n)
{
    long t = n / (min_batch_per_thread > 0 ? min_batch_per_thread : 1);
    if (!PSM_HAVE_THREADS || n_threads <= 1 || n < 2 * min_batch_per_thread)
        return 1;
    return (int)(t < n_threads ? t : n_threads);
}

/* Evaluate states [0, n) of job, on threads_for(n) threads (contiguous blocks, joined in order). */
static long run_batch(Job *job, long n)
{
    int t = threads_for(n), w;
    long bad = 0;
    if (t <= 1) {
        job->i0 = 0;
        job->i1 = n;
        job->bad = 0;
        run_range(job);
        return job->bad;
    }
#if PSM_HAVE_THREADS
    {
        Job jobs[PSM_MAX_THREADS];
        pthread_t tid[PSM_MAX_THREADS];
        int started[PSM_MAX_THREADS];
        long chunk = (n + t - 1) / t;
        for (w = 0; w < t; ++w) {
            jobs[w] = *job;
            jobs[w].i0 = w * chunk < n ? w * chunk : n;
            jobs[w].i1 = (w + 1) * chunk < n ? (w + 1) * chunk : n;
            jobs[w].bad = 0;
            started[w] = w > 0 && pthread_create(&tid[w], NULL, worker, &jobs[w]) == 0;
        }
        run_range(&jobs[0]);
        for (w = 1; w < t; ++w) {
            if (started[w])
                pthread_join(tid[w], NULL);
            else
                run_range(&jobs[w]);           /* no thread could be started: run it here */
        }
        for (w = 0; w < t; ++w)
            bad += jobs[w].bad;
    }
#endif
    return bad;
}

/* the batched call: args = (out, states...) */
static PyObject *call_batch(Kernels *self, int kernel, int nstates, npy_intp nout, PyObject *const *args,
                            Py_ssize_t nargs, const char *name)
{
    static const char *names[3] = {"state 1", "state 2", "state 3"};
    Job job;
    npy_intp n;
    long bad, ostep;
    int i;
    if (nargs != nstates + 1) {
        PyErr_Format(PyExc_TypeError, "%s_batch takes %d arguments (out and %d states); got %zd", name,
                     nstates + 1, nstates, nargs);
        return NULL;
    }
    if (!PyArray_Check(args[0]) || PyArray_NDIM((PyArrayObject *)args[0]) != 2) {
        PyErr_Format(PyExc_ValueError, "%s_batch: out must be a 2-d numpy array", name);
        return NULL;
    }
    n = PyArray_DIM((PyArrayObject *)args[0], 0);
    memset(&job, 0, sizeof job);
    job.self = self;
    job.kernel = kernel;
    job.out = batch_array(args[0], "out", n, nout, 1, &ostep);
    if (!job.out)
        return NULL;
    for (i = 0; i < nstates; ++i) {
        job.s[i] = batch_array(args[i + 1], names[i], n, PSM_NQ, 0, &job.step[i]);
        if (!job.s[i])
            return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    bad = run_batch(&job, (long)n);
    Py_END_ALLOW_THREADS
    return PyLong_FromLong(bad);
}
'''

_EXT_TAIL = r'''
static int Kernels_init(Kernels *self, PyObject *args, PyObject *kwds)
{
    PyObject *o, *columns = Py_None;
    PyArrayObject *a;
    int c;
    static char *kwlist[] = {"params", "columns", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O|O", kwlist, &o, &columns))
        return -1;
    self->all_columns = 1;
    self->ncols = PSM_N_LINEAR;
    for (c = 0; c < PSM_N_LINEAR; ++c)
        self->cols[c] = c;
    if (columns != Py_None) {
        PyObject *seq = PySequence_Fast(columns, "columns must be a sequence of integers");
        Py_ssize_t n;
        if (!seq)
            return -1;
        n = PySequence_Fast_GET_SIZE(seq);
        if (n < 1 || n > PSM_N_LINEAR) {
            PyErr_Format(PyExc_ValueError, "columns must have 1..%d entries; got %zd", PSM_N_LINEAR, n);
            Py_DECREF(seq);
            return -1;
        }
        for (c = 0; c < (int)n; ++c) {
            long v = PyLong_AsLong(PySequence_Fast_GET_ITEM(seq, c));
            if ((v == -1 && PyErr_Occurred()) || v < 0 || v >= PSM_N_LINEAR) {
                if (!PyErr_Occurred())
                    PyErr_Format(PyExc_ValueError, "columns[%d] must be in 0..%d; got %ld", c, PSM_N_LINEAR - 1, v);
                Py_DECREF(seq);
                return -1;
            }
            self->cols[c] = (int)v;
        }
        Py_DECREF(seq);
        self->ncols = (int)n;
        self->all_columns = 0;
    }
    a = (PyArrayObject *)PyArray_FROMANY(o, NPY_DOUBLE, 1, 1, NPY_ARRAY_C_CONTIGUOUS | NPY_ARRAY_ALIGNED);
    if (!a)
        return -1;
    if (PyArray_DIM(a, 0) != PSM_N_PARAMS) {
        PyErr_Format(PyExc_ValueError, "params must have shape (%d,); got (%ld,)", PSM_N_PARAMS,
                     (long)PyArray_DIM(a, 0));
        Py_DECREF(a);
        return -1;
    }
    memcpy(self->p, PyArray_DATA(a), sizeof self->p);
    Py_DECREF(a);
    if (!all_finite(self->p, PSM_N_PARAMS)) {
        PyErr_SetString(PyExc_ValueError, "params must be finite");
        return -1;
    }
KERNEL_PRE
    return 0;
}

static PyObject *Kernels_params(Kernels *self, void *closure)
{
    npy_intp dims[1] = {PSM_N_PARAMS};
    PyObject *out = PyArray_SimpleNew(1, dims, NPY_DOUBLE);
    (void)closure;
    if (out)
        memcpy(PyArray_DATA((PyArrayObject *)out), self->p, sizeof self->p);
    return out;
}

static PyMethodDef Kernels_methods[] = {
KERNEL_METHODS
    {NULL, NULL, 0, NULL}
};

static PyGetSetDef Kernels_getset[] = {
    {"params", (getter)Kernels_params, NULL, "the parameter vector (a copy)", NULL},
    {NULL, NULL, NULL, NULL, NULL}
};

static PyTypeObject KernelsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "dvrk_model.generated._psm_dynamics.Kernels",
    .tp_basicsize = sizeof(Kernels),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Kernels(params): the generated PSM dynamics for one parameter vector.",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)Kernels_init,
    .tp_methods = Kernels_methods,
    .tp_getset = Kernels_getset,
};

static PyObject *set_num_threads(PyObject *mod, PyObject *arg)
{
    long k = PyLong_AsLong(arg);
    (void)mod;
    if (k == -1 && PyErr_Occurred())
        return NULL;
    if (k < 1 || k > PSM_MAX_THREADS) {
        PyErr_Format(PyExc_ValueError, "threads must be in 1..%d; got %ld", PSM_MAX_THREADS, k);
        return NULL;
    }
    n_threads = PSM_HAVE_THREADS ? (int)k : 1;
    Py_RETURN_NONE;
}

static PyObject *get_num_threads(PyObject *mod, PyObject *unused)
{
    (void)mod;
    (void)unused;
    return PyLong_FromLong(n_threads);
}

static PyObject *set_min_batch_per_thread(PyObject *mod, PyObject *arg)
{
    long k = PyLong_AsLong(arg);
    (void)mod;
    if (k == -1 && PyErr_Occurred())
        return NULL;
    if (k < 1) {
        PyErr_Format(PyExc_ValueError, "min_batch_per_thread must be >= 1; got %ld", k);
        return NULL;
    }
    min_batch_per_thread = k;
    Py_RETURN_NONE;
}

static PyMethodDef module_methods[] = {
    {"set_num_threads", set_num_threads, METH_O, "Threads for large batches (1: none)."},
    {"get_num_threads", get_num_threads, METH_NOARGS, "Threads for large batches."},
    {"set_min_batch_per_thread", set_min_batch_per_thread, METH_O, "States per thread at least."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module_def = {
    PyModuleDef_HEAD_INIT, "_psm_dynamics",
    "Compiled PSM dynamics (GENERATED by dvrk_model.codegen; see psm_dynamics_ext.c).", -1, module_methods,
    NULL, NULL, NULL, NULL
};

PyMODINIT_FUNC PyInit__psm_dynamics(void)
{
    PyObject *m;
    import_array();
    if (PyType_Ready(&KernelsType) < 0)
        return NULL;
    m = PyModule_Create(&module_def);
    if (!m)
        return NULL;
    Py_INCREF(&KernelsType);
    if (PyModule_AddObject(m, "Kernels", (PyObject *)&KernelsType) < 0) {
        Py_DECREF(&KernelsType);
        Py_DECREF(m);
        return NULL;
    }
    if (PyModule_AddStringConstant(m, "SOURCE_SHA256", PSM_SOURCE_SHA256) < 0
        || PyModule_AddStringConstant(m, "DEFINITION", PSM_DEFINITION) < 0
        || PyModule_AddIntConstant(m, "NQ", PSM_NQ) < 0
        || PyModule_AddIntConstant(m, "N_PARAMS", PSM_N_PARAMS) < 0
        || PyModule_AddIntConstant(m, "N_LINEAR", PSM_N_LINEAR) < 0
        || PyModule_AddIntConstant(m, "HAVE_THREADS", PSM_HAVE_THREADS) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
'''

#: default states per thread before a batch is split (the measured crossover, docs/benchmark.md)
MIN_BATCH_PER_THREAD = 1024


def _ext_source(codes: Sequence[_Code], source_sha: str) -> str:
    consts, cases, pre, methods, funcs = [], [], [], [], []
    for i, code in enumerate(codes):
        k = code.kernel
        name, na = k.name, len(k.args)
        reg = name == "regressor"
        size = "PSM_NQ * self->ncols" if reg else _c_size(k)
        consts.append(f"    double k_{name}[{_c_macro(k, 'NK')}];")
        call = ", ".join(f"j->s[{a}] + i * j->step[{a}]" for a in range(na))
        ev, kk = ("regressor_select", "j->self") if reg else (f"psm_{name}_eval", f"j->self->k_{name}")
        cases += [f"    case {i}:",
                  "        for (i = j->i0; i < j->i1; ++i)",
                  f"            j->bad += {ev}({call}, {kk}, j->out + i * ({size.replace('self', 'j->self')})) != 0;",
                  "        break;"]
        pre.append(f"    psm_{name}_pre(self->p, self->k_{name});")
        ndim = len(k.shape)
        dims = "PSM_NQ" if ndim == 1 else ("PSM_NQ, self->ncols" if reg else "PSM_NQ, PSM_NQ")
        ev1, k1 = ("regressor_select", "self") if reg else (f"psm_{name}_eval", f"self->k_{name}")
        sargs = ", ".join(f"s{a}" for a in range(na))
        funcs += [
            f"static PyObject *K_{name}(Kernels *self, PyObject *const *args, Py_ssize_t nargs)", "{",
            f"    double {', '.join(f's{a}[PSM_NQ]' for a in range(na))};",
            f"    npy_intp dims[{ndim}] = {{{dims}}};",
            "    PyObject *out;",
            "    double *y;",
            f"    if (nargs != {na}) {{",
            f'        PyErr_Format(PyExc_TypeError, "{name} takes {na} arguments; got %zd", nargs);',
            "        return NULL;", "    }",
            "    if (" + " || ".join(f"!read_state(args[{a}], s{a})" for a in range(na)) + ")",
            "        Py_RETURN_NONE;",
            f"    out = PyArray_SimpleNew({ndim}, dims, NPY_DOUBLE);",
            "    if (!out)", "        return NULL;",
            "    y = (double *)PyArray_DATA((PyArrayObject *)out);",
            f"    if ({ev1}({sargs}, {k1}, y) != 0 || !all_finite(y, {size})) {{",
            "        Py_DECREF(out);", "        Py_RETURN_NONE;", "    }",
            "    return out;", "}", "",
            f"static PyObject *K_{name}_batch(Kernels *self, PyObject *const *args, Py_ssize_t nargs)", "{",
            f'    return call_batch(self, {i}, {na}, {size}, args, nargs, "{name}");', "}", ""]
        methods += [(f'    {{"{name}", (PyCFunction)(void (*)(void))K_{name}, METH_FASTCALL, '
                    f'"{_ascii(k.doc)} One state (None if not one finite state)."}},'),
                    (f'    {{"{name}_batch", (PyCFunction)(void (*)(void))K_{name}_batch, METH_FASTCALL, '
                    f'"{name} on a batch: (out, states...)."}},')]
    head = (_EXT_HEAD.replace("KERNEL_CONSTANTS", "\n".join(consts)).replace("KERNEL_CASES", "\n".join(cases))
            .replace("MIN_BATCH_DEFAULT", str(MIN_BATCH_PER_THREAD)))
    head = head.replace('#include "psm_dynamics.c"\n',
                        f'#include "psm_dynamics.c"\n\n#define PSM_SOURCE_SHA256 "{source_sha}"\n')
    tail = _EXT_TAIL.replace("KERNEL_PRE", "\n".join(pre)).replace("KERNEL_METHODS", "\n".join(methods))
    return head + "\n" + "\n".join(funcs) + tail


# ---- driver -------------------------------------------------------------------------------------

_cache: dict[Any, tuple[dict[str, str], dict[str, Any]]] = {}


def generate(*, progress: bool = False, bodies: str = TREE) -> tuple[dict[str, str], dict[str, Any]]:
    """Generate the files' text for a body set: ``({file name: text}, stats)``.

    ``stats`` holds the timings [s] of the derivation, of each kernel's cse and of printing,
    and the operation counts of each kernel after cse. Cached per definition of the arm
    (the symbolic bodies): a changed :mod:`dvrk_model.model` is generated afresh.
    """
    from tqdm import tqdm

    from . import symbolic
    s = symbolic.make_symbols(bodies)
    hit = _cache.get(s)
    if hit is not None:
        return dict(hit[0]), {**hit[1], "cached": True}
    stats: dict[str, Any] = {"timings": {}, "ops": {}}
    steps = ["derive"] + [f"cse {name}" for name in _C_OUT] + ["print"]
    with tqdm(total=len(steps), desc="codegen", unit="step", disable=not progress, file=sys.stderr) as bar:
        bar.set_postfix_str("derive")
        t = time.perf_counter()
        eq = symbolic.derive(bodies)
        stats["timings"]["derive"] = time.perf_counter() - t
        bar.update()
        codes = []
        for k in _kernels(eq):
            bar.set_postfix_str(f"cse {k.name}")
            t = time.perf_counter()
            codes.append(_cse(k, s))
            stats["timings"][f"cse {k.name}"] = time.perf_counter() - t
            stats["ops"][k.name] = _ops_of(codes[-1])["flops_per_state"]
            bar.update()
        bar.set_postfix_str("print")
        t = time.perf_counter()
        c, h = _c_sources(codes, s)
        sha = hashlib.sha256((c + "\0" + h).encode("utf-8")).hexdigest()
        py = _python_module(codes, s, sha)
        ext = _ext_source(codes, sha)
        stats["timings"]["print"] = time.perf_counter() - t
        bar.update()
    files = dict(zip(GENERATED_FILES, (py, c, h, ext)))
    _cache[s] = (dict(files), dict(stats))
    return files, stats


def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.codegen [--out-dir DIR] [--check] [--quiet]``."""
    ap = OneLineParser(prog="python -m dvrk_model.codegen", description=(
        f"Generate the PSM's dynamics ({TREE!r} tree, read from dvrk_model.model) as a numpy module, C99 source "
        f"and a CPython extension ({', '.join(GENERATED_FILES)})."))
    ap.add_argument("--out-dir", default=str(GENERATED_DIR),
                    help="folder to write into (default: the package's dvrk_model/generated)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the files in --out-dir differ from a fresh generation")
    ap.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    if not out.is_dir():
        print(f"error: --out-dir {str(out)!r} is not an existing folder", file=sys.stderr)
        return 2
    t = time.perf_counter()
    files, stats = generate(progress=not args.quiet and sys.stderr.isatty())
    total = time.perf_counter() - t
    if args.check:
        stale = [n for n, text in files.items()
                 if not (out / n).is_file() or (out / n).read_bytes() != text.encode("utf-8")]
        if stale:
            print(f"stale generated files in {out}: {', '.join(stale)} "
                  "(the arm's definition or the generator changed; regenerate with `python -m dvrk_model.codegen`)",
                  file=sys.stderr)
            return 1
    else:
        try:       # the set is replaced as a whole or not at all (rolled back on failure or Ctrl-C)
            atomic_write_files({out / name: text for name, text in files.items()})
        except (OSError, ValueError) as exc:
            print(f"error: cannot write into {str(out)!r}: {exc}", file=sys.stderr)
            return 2
    if not args.quiet:
        for k, v in stats["timings"].items():
            print(f"{k:>24s}: {v:7.3f} s", file=sys.stderr)
        print(f"{'total':>24s}: {total:7.3f} s" + (" (cached)" if stats.get("cached") else ""), file=sys.stderr)
        for k, v in stats["ops"].items():
            print(f"{'flops/state ' + k:>32s}: {v}", file=sys.stderr)
        for name, text in files.items():
            print(f"{name:>24s}: {text.count(chr(10))} lines, {len(text.encode('utf-8'))} bytes"
                  + ("" if args.check else f" -> {out / name}"), file=sys.stderr)
    return 0


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
