"""What the motors add to the rigid body: rotor inertia and friction, as a list of named terms.

Bottom layer (numpy only). Per actuated joint j the motor supplies, on top of the rigid-body
force τ̄_j (docs/model.md §10)::

    actuator_force_j = τ̄_j + Σ_t  coefficient_{t,j} · basis_t(q̄̇_j, q̄̈_j)

Each term :class:`Term` is linear in its coefficient, so the whole model stays linear in its
parameters (the regressor's actuation columns are the bases). The terms, in :data:`TERMS`
order (the order of :attr:`dvrk_model.PSM.parameters` per joint)::

    coulomb   sign(q̄̇)   ≥ 0   Coulomb friction (sign(0) = 0: no stiction)
    viscous   q̄̇         ≥ 0   viscous friction
    offset    1               a constant force (cable, spring or sensor offset)
    armature  q̄̈         ≥ 0   rotor inertia reflected to the joint (adds to the mass matrix diagonal)

A new friction model is a new :class:`Term` entry of :data:`TERMS` (a basis function of
the joint's velocity — and acceleration only for inertial terms); nothing else changes:
:class:`Actuation` holds one coefficient vector per term, :meth:`Actuation.forces`,
:meth:`Actuation.friction` (the non-inertial terms: the "bias" of forward dynamics),
:attr:`Actuation.armature` (the inertial terms: the armature diagonal) and
:func:`actuation_regressor` all loop over :data:`TERMS`. Units: coefficients in N·m (N),
N·m·s/rad (N·s/m), N·m (N), kg·m² (kg) for a revolute (prismatic) joint.

>>> act = Actuation(coulomb=[0.1, 0, 0], viscous=[0, 0.2, 0])
>>> act.forces(np.array([1.0, 1.0, 0.0]), np.zeros(3)).tolist()
[0.1, 0.2, 0.0]
>>> [t.name for t in TERMS]
['coulomb', 'viscous', 'offset', 'armature']
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from . import friction as _friction
from ._validate import SCALE_MAX, as_float_array

__all__ = ["Term", "TERMS", "ACTUATION_TERMS", "Actuation", "actuation_regressor"]

_CLASSIC_JOINTS = ("yaw", "pitch", "insertion")


@dataclass(frozen=True)
class Term:
    """One actuation term: ``coefficient · basis(q̄̇, q̄̈)`` per joint.

    ``basis`` maps the joint velocities and accelerations (..., n) to (..., n); ``nonnegative``:
    the coefficient must be ≥ 0 (a passive, dissipative or inertial term); ``inertial``: the term
    is ``coefficient · q̄̈`` and belongs to the mass matrix (armature), not to the velocity bias;
    ``dissipative``: ``coefficient · basis · q̄̇`` is power taken out of the arm.
    """

    name: str
    basis: Callable[[np.ndarray, np.ndarray], np.ndarray]
    nonnegative: bool = True
    inertial: bool = False
    dissipative: bool = False
    description: str = ""


def _sign(qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    return np.sign(qd)


def _velocity(qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    return qd


def _one(qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    return np.ones_like(qd)


def _acceleration(qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    return qdd


#: The actuation terms, in parameter order (per joint).
TERMS: tuple[Term, ...] = (
    Term("coulomb", _sign, dissipative=True, description="Coulomb friction f_c sign(q̄̇)"),
    Term("viscous", _velocity, dissipative=True, description="viscous friction f_v q̄̇"),
    Term("offset", _one, nonnegative=False, description="constant force f_o"),
    Term("armature", _acceleration, inertial=True, description="rotor inertia I_a q̄̈"),
)
ACTUATION_TERMS: tuple[str, ...] = tuple(t.name for t in TERMS)


class Actuation:
    """Rotor inertia and friction of each actuated joint, in home coordinates (docs/model.md §10).

    One coefficient vector (n,) per term of :data:`TERMS`, by keyword (``Actuation(coulomb=…,
    viscous=…, offset=…, armature=…)``) or positionally in :data:`TERMS` order; omitted terms
    are zero. ``n`` (default 3, or the length of the given vectors) is the number of actuated
    joints. Immutable; ``act.coulomb`` etc. are read-only arrays.

    ``extra``: optional friction terms beyond these (:data:`dvrk_model.friction.EXTRA_TERMS`: name →
    coefficients (3,), e.g. ``{"coulomb_smooth": …, "spring": …}``; functions of q̄ and q̄̇), chosen by the
    identification (``identify fit --friction``); :meth:`PSM.actuator_forces` adds :meth:`extra_forces`.
    They are not in :attr:`parameters` (:func:`dvrk_model.friction.columns` gives their regressor
    columns); each joint's whole velocity law (with ``coulomb`` and ``viscous``) must dissipate.
    """

    __slots__ = ("_c", "n", "_extra")

    def __init__(self, *args: Any, n: int | None = None, extra: Any = None, **terms: Any) -> None:
        if len(args) > len(TERMS):
            raise ValueError(f"Actuation takes at most {len(TERMS)} positional term vectors ({', '.join(ACTUATION_TERMS)}); "
                             f"got {len(args)}")
        given = dict(zip(ACTUATION_TERMS, args))
        unknown = set(terms) - set(ACTUATION_TERMS)
        if unknown:
            raise ValueError(f"Actuation: unknown term(s) {sorted(unknown)}; the terms are {', '.join(ACTUATION_TERMS)}")
        dup = set(given) & set(terms)
        if dup:
            raise ValueError(f"Actuation: term(s) {sorted(dup)} given twice")
        given.update({k: v for k, v in terms.items()})
        given = {k: v for k, v in given.items() if v is not None}
        if n is None:
            lengths = {np.size(v) for v in given.values()}
            n = lengths.pop() if len(lengths) == 1 else 3
        coefficients = {}
        names = _CLASSIC_JOINTS if n == 3 else tuple(f"joint {j}" for j in range(n))
        for t in TERMS:
            arr = as_float_array(f"Actuation.{t.name}", given.get(t.name, np.zeros(n)), (n,), max_abs=SCALE_MAX).copy()
            if t.nonnegative and np.any(arr < 0):
                j = int(np.flatnonzero(arr < 0)[0])
                raise ValueError(f"Actuation.{t.name}[{j}] ({names[j]}) must be >= 0; got {arr[j]}")
            arr.flags.writeable = False
            coefficients[t.name] = arr
        object.__setattr__(self, "_c", coefficients)
        object.__setattr__(self, "n", int(n))
        object.__setattr__(self, "_extra", _validated_extra({} if extra is None else extra, coefficients, int(n)))

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return object.__getattribute__(self, "_c")[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Actuation is immutable (build a new one)")

    def __reduce__(self) -> tuple[Any, ...]:          # pickle and copy: rebuild from the coefficients
        return (_rebuild, (tuple(self._c[t] for t in ACTUATION_TERMS), self.n, dict(self._extra)))

    def __repr__(self) -> str:
        extra = "".join(f", extra[{k!r}]={v.tolist()}" for k, v in self._extra.items())
        return "Actuation(" + ", ".join(f"{k}={v.tolist()}" for k, v in self._c.items()) + extra + ")"

    @property
    def extra(self) -> Any:
        """The optional friction terms, a read-only ``{name: (3,) coefficients}`` (zero terms dropped)."""
        return self._extra

    def replace(self, *, extra: Any = None, **terms: Any) -> "Actuation":
        """A copy with some term vectors (and/or ``extra``) replaced."""
        values = {**self._c, **terms}
        return Actuation(n=self.n, extra=dict(self._extra) if extra is None else extra, **values)

    def extra_forces(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        """The forces (..., n) of the :attr:`extra` friction terms at (q̄, q̄̇) (zero without them)."""
        if not self._extra:
            return np.zeros(np.broadcast_shapes(np.shape(qbar), np.shape(qbar_d)))
        return _friction.extra_forces(self._extra, qbar, qbar_d)

    @classmethod
    def zeros(cls, n: int) -> "Actuation":
        return cls(n=n)

    @property
    def coefficients(self) -> dict[str, np.ndarray]:
        """``{term name: (n,) coefficients}`` in :data:`TERMS` order."""
        return dict(self._c)

    @property
    def parameters(self) -> np.ndarray:
        """The n × len(TERMS) numbers in :attr:`PSM.parameters` order: per joint, one per term."""
        return np.stack([self._c[t] for t in ACTUATION_TERMS], axis=-1).ravel()

    @classmethod
    def from_parameters(cls, p: Any, n: int | None = None) -> "Actuation":
        """The inverse of :attr:`parameters` (n · len(TERMS),)."""
        k = len(TERMS)
        flat = np.asarray(p, dtype=float).ravel() if n is None else None
        n = (flat.size // k if flat is not None and flat.size % k == 0 and flat.size else 3) if n is None else n
        p = as_float_array("actuation parameters", p, (n * k,)).reshape(n, k)
        return cls(*(p[:, i] for i in range(k)), n=n)

    @property
    def is_zero(self) -> bool:
        return not np.any(self.parameters) and not self._extra

    @property
    def armature(self) -> np.ndarray:
        """The armature diagonal (n,): the sum of the inertial terms' coefficients (kg·m², kg)."""
        inertial = [self._c[t.name] for t in TERMS if t.inertial]
        if len(inertial) == 1:
            return inertial[0]
        return np.sum(inertial, axis=0) if inertial else np.zeros(self.n)

    def forces(self, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        """``Σ_t c_t basis_t(q̄̇, q̄̈)`` (..., n): the rotor inertia and friction forces."""
        return self.armature * qbar_dd + self.friction(qbar_d)

    def friction(self, qbar_d: np.ndarray) -> np.ndarray:
        """The non-inertial terms at ``q̄̇`` (..., n) (today ``f_c sign(q̄̇) + f_v q̄̇ + f_o``)."""
        out = None
        for t in TERMS:
            if t.inertial:
                continue
            v = self._c[t.name] * t.basis(qbar_d, qbar_d)
            out = v if out is None else out + v
        return out

    def dissipation(self, qbar_d: np.ndarray) -> np.ndarray:
        """Power that the dissipative terms take out of the arm, ``Σ c_t basis_t q̄̇`` [W] (...,) (≥ 0)."""
        out = 0.0
        for t in TERMS:
            if t.dissipative:
                b = t.basis(qbar_d, qbar_d)
                out = out + self._c[t.name] * (np.abs(qbar_d) if t.basis is _sign else b * qbar_d)
        out = np.sum(out, axis=-1) if np.ndim(out) else out * 0.0 + np.zeros(np.shape(qbar_d)[:-1])
        vel = {t: c for t, c in self._extra.items() if t in _friction.VELOCITY_LAW}
        if vel:                   # the velocity-only extra terms (dissipative as a whole law, checked at construction)
            out = out + _friction.extra_dissipation(vel, np.zeros_like(qbar_d), qbar_d)   # already summed over joints
        return out


def actuation_regressor(qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
    """The columns (..., n, n · len(TERMS)) of the actuation parameters: joint j's block is
    ``e_j (basis_t(q̄̇_j, q̄̈_j) for t in TERMS)``."""
    n = qbar_d.shape[-1]
    batch = np.broadcast_shapes(qbar_d.shape[:-1], qbar_dd.shape[:-1])
    qd, qdd = np.broadcast_arrays(qbar_d, qbar_dd)
    terms = np.stack([np.broadcast_to(t.basis(qd, qdd), qd.shape) for t in TERMS], axis=-1)
    out = np.zeros(batch + (n, n, len(TERMS)))
    j = np.arange(n)
    out[..., j, j, :] = np.broadcast_to(terms, batch + terms.shape[-2:])
    return out.reshape(batch + (n, n * len(TERMS)))


def _rebuild(coefficients: tuple[np.ndarray, ...], n: int, extra: dict[str, np.ndarray]) -> Actuation:
    return Actuation(*coefficients, n=n, extra=extra)


def _validated_extra(extra: Any, coefficients: dict[str, np.ndarray], n: int) -> Any:
    """Validated read-only ``{term: coefficients (n,)}`` of extra friction terms (zero ones dropped); the
    joint's whole velocity law (with coulomb and viscous) must dissipate (:func:`dvrk_model.friction.dissipates`)."""
    from types import MappingProxyType

    if not hasattr(extra, "items"):
        raise ValueError(f"Actuation.extra must be a mapping of friction term names to ({n},) coefficients; "
                         f"got {type(extra).__name__}")
    out = {}
    for name, value in extra.items():
        if name not in _friction.EXTRA_TERMS:
            raise ValueError(f"Actuation.extra: friction term must be one of {', '.join(_friction.EXTRA_TERMS)}; "
                             f"got {name!r}")
        arr = as_float_array(f"Actuation.extra[{name!r}]", value, (n,), max_abs=SCALE_MAX).copy()
        if np.any(arr):
            arr.flags.writeable = False
            out[name] = arr
    if out:
        if n != 3:
            raise ValueError(f"Actuation.extra: the extra friction terms are defined for three actuated joints; got {n}")
        ok = _friction.dissipates({"coulomb": coefficients["coulomb"], "viscous": coefficients["viscous"], **out})
        if not np.all(ok):
            j = int(np.flatnonzero(~ok)[0])
            raise ValueError(f"Actuation.extra: the friction law of joint {j} ({_CLASSIC_JOINTS[j]}) must dissipate "
                             f"(f(v)·v ≥ 0 up to {_friction.DISSIPATION_VELOCITY[j]:g} per s); got "
                             + ", ".join(f"{t} {c[j]:g}" for t, c in out.items()))
    return MappingProxyType(out)
