"""The da Vinci Patient Side Manipulator without its wrist: a tree of bodies driven by three joints.

Source: SPEC.md §2–§6, §8, §11–§13 (the class notes' "Kinematics of da Vinci's
links" and "Relation with the reduced links formulation", and the real arm's tree).

Coordinates
-----------
``q̄ = (q̄1, q̄2, q̄3)``   the actuated coordinates, zero at the home pose: yaw [rad],
                        pitch [rad], insertion past the RCM [m] (:data:`~dvrk_model.model.ACTUATED`);
``q = A q̄ + c``          the n joint variables of the bodies (:mod:`dvrk_model.model`, the one
                        definition of the arm; the first five are SPEC §3's ``(θ1, θ2, θ3, θ4, d5)``).

Frame 0 has its origin at the remote centre of motion (RCM) and ``z_0`` along the yaw
axis; frame 5 (of body ``insertion``) is the tool tip, with ``z_5`` along the tool shaft.
At home (q̄ = 0) the tool axis is ``−x_0`` and the tip is at the RCM. Units: m, rad, kg,
N, N·m. The dVRK's own joint values and base frame: :mod:`dvrk_model.dvrk`.

Dynamics (SPEC §8, §12, §13) are those of every body of the tree reduced by virtual
work: ``τ̄ = Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)``, ``B̄ = Aᵀ B A``, ``C̄ = Aᵀ C A``, ``ḡ = Aᵀ g``
(:meth:`PSM.rnea` and friends: rigid body only). What the motors supply adds each
actuated joint's rotor inertia and friction (:class:`Actuation`)::

    actuator_forces = τ̄ + I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o

and everything is linear in the parameters: ``actuator_forces = regressor @ parameters``.
Gravity ``g0`` is the gravity acceleration in frame 0 (default ``(−9.81, 0, 0)`` m/s²:
at home the tool points straight down).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from ._validate import SCALE_MAX, as_finite_scalar, as_float_array, as_scale, batch_shape, finite_result
from . import friction as _friction
from .dh import Chain, DHRow, Tree, frame_jacobian
from .dynamics import TreeModel
from .links import IDENTIFIED_FILE, PARAMETER_SETS, LinkInertial, default_links, identified_defaults, is_physical
from .model import (
    ACTUATED,
    BODY_SETS,
    EFFORT_UNITS,
    N_ACTUATED,
    N_CHAIN,
    TOOL_BODY,
    UNITS,
    Body,
    coupling_matrix,
    offsets,
    psm_bodies,
)
from .newton_euler import BODY_PARAMETER_NAMES, N_BODY_PARAMETERS

__all__ = ["Geometry", "JointLimits", "Actuation", "PSM", "DEFAULT_G0", "DEFAULT_LIMITS", "POLAR_CHAIN",
           "ACTUATION_TERMS"]

DEFAULT_G0 = (-9.81, 0.0, 0.0)
#: The actuation parameters of each actuated joint, in the order of :attr:`PSM.parameters`.
ACTUATION_TERMS = ("coulomb", "viscous", "offset", "armature")
_QQQ = ("qbar", "qbar_d", "qbar_dd")
#: the arguments of PSM's dynamics methods, by method (their names in validation messages)
_ARGUMENTS = {"rnea": _QQQ, "regressor": _QQQ, "actuator_forces": _QQQ, "gravity": _QQQ[:1],
              "mass_matrix": _QQQ[:1], "velocity_term": _QQQ[:2], "coriolis": _QQQ[:2],
              "forward_dynamics": ("qbar", "qbar_d", "tau")}


@dataclass(frozen=True)
class Geometry:
    """The four parameters of the arm (SPEC §2), defaults of SPEC §11.

    ``b`` [m] short side of the parallelogram (P1P2, P3P0); ``e`` [m] long side
    (P0P1, P2P3); ``sigma`` [rad] in-plane pitch-pivot offset angle (0 on the dVRK: SPEC §11);
    ``gamma`` [rad] angle of the tool-holder triangle P3 P4 P0 (|P3P4| = b sin γ, |P4P0| = b cos γ).

    >>> Geometry().b
    0.15
    >>> Geometry(b=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: Geometry.b must be > 0 m (length of the parallelogram's short side); got -1.0
    """

    b: float = 0.150
    e: float = 0.516
    sigma: float = 0.0
    gamma: float = 0.2706

    def __post_init__(self) -> None:
        object.__setattr__(self, "b", as_scale("Geometry.b", self.b, unit="m",
                                               what="length of the parallelogram's short side"))
        object.__setattr__(self, "e", as_scale("Geometry.e", self.e, unit="m",
                                               what="length of the parallelogram's long side"))
        object.__setattr__(self, "sigma", as_finite_scalar("Geometry.sigma", self.sigma, max_abs=SCALE_MAX))
        gamma = as_finite_scalar("Geometry.gamma", self.gamma)
        if not 0 < gamma < np.pi / 2:
            raise ValueError(f"Geometry.gamma must be in (0, π/2) rad (angle of a right triangle); got {gamma}")
        object.__setattr__(self, "gamma", as_scale("Geometry.gamma", gamma, unit="rad",
                                                   what="angle of the tool-holder triangle"))


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Position limits (home coordinates q̄) and effort limits of the actuated joints.

    ``lower``, ``upper``: rad, rad, m. ``effort``: N·m, N·m, N. :data:`DEFAULT_LIMITS`: the
    dVRK Classic PSM (sawIntuitiveResearchKit ``PSM.json``, SPEC §11) passed through the dVRK's
    joint map for the Large Needle Driver (:func:`dvrk_model.dvrk.limits`): insertion
    [0, 0.24] m of the dVRK is [−0.0156, 0.2244] m past the RCM.
    """

    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    names: tuple[str, ...] = ACTUATED

    def __post_init__(self) -> None:
        for name in ("lower", "upper", "effort"):
            arr = as_float_array(f"JointLimits.{name}", getattr(self, name), (N_ACTUATED,), max_abs=SCALE_MAX).copy()
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        names = tuple(self.names)
        if len(names) != N_ACTUATED or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"JointLimits.names must be {N_ACTUATED} non-empty strings; got {self.names!r}")
        object.__setattr__(self, "names", names)
        bad = np.flatnonzero(self.lower > self.upper)
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"JointLimits: lower[{i}] = {self.lower[i]} exceeds upper[{i}] = {self.upper[i]} ({self.names[i]!r})")
        if np.any(self.effort <= 0):
            raise ValueError(f"JointLimits.effort must be > 0; got {self.effort.tolist()}")

    def __str__(self) -> str:
        return "\n".join(
            f"{n}: [{lo:g}, {hi:g}] {u}, effort {ef:g} {e}"
            for n, lo, hi, u, ef, e in zip(self.names, self.lower, self.upper, UNITS, self.effort, EFFORT_UNITS))


@dataclass(frozen=True, eq=False)
class Actuation:
    """Rotor inertia and friction of each actuated joint, in home coordinates (SPEC §13).

    Per joint j the motor supplies, on top of the rigid-body force τ̄_j,
    ``armature_j q̄̈_j + coulomb_j sign(q̄̇_j) + viscous_j q̄̇_j + offset_j``. Units per joint:
    ``coulomb`` and ``offset`` N·m, N·m, N; ``viscous`` N·m·s/rad, N·m·s/rad, N·s/m;
    ``armature`` kg·m², kg·m², kg. ``coulomb``, ``viscous``, ``armature`` ≥ 0. Zero by default.
    ``sign(0) = 0``: at exactly zero velocity the Coulomb term is zero (no stiction model).
    ``extra``: optional friction terms beyond these (:data:`dvrk_model.friction.EXTRA_TERMS`, name →
    coefficients (3,), e.g. ``{"coulomb_smooth": ..., "drag": ...}``), added by
    :meth:`PSM.actuator_forces`; they are not in :attr:`parameters` (:func:`dvrk_model.friction.columns`
    gives their regressor columns).
    """

    coulomb: np.ndarray = field(default_factory=lambda: np.zeros(N_ACTUATED))
    viscous: np.ndarray = field(default_factory=lambda: np.zeros(N_ACTUATED))
    offset: np.ndarray = field(default_factory=lambda: np.zeros(N_ACTUATED))
    armature: np.ndarray = field(default_factory=lambda: np.zeros(N_ACTUATED))
    extra: Any = field(default_factory=dict)

    def __post_init__(self) -> None:
        extra = self.extra
        for name in ACTUATION_TERMS:
            arr = as_float_array(f"Actuation.{name}", getattr(self, name), (N_ACTUATED,), max_abs=SCALE_MAX).copy()
            if name != "offset" and np.any(arr < 0):
                j = int(np.flatnonzero(arr < 0)[0])
                raise ValueError(f"Actuation.{name}[{j}] ({ACTUATED[j]}) must be >= 0; got {arr[j]}")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "extra", _friction_extra(extra, self))

    @property
    def parameters(self) -> np.ndarray:
        """The 4 × 3 numbers in :attr:`PSM.parameters` order: per joint (coulomb, viscous, offset, armature)."""
        return np.stack([getattr(self, t) for t in ACTUATION_TERMS], axis=-1).ravel()

    @classmethod
    def from_parameters(cls, p: Any) -> "Actuation":
        p = as_float_array("actuation parameters", p, (N_ACTUATED * len(ACTUATION_TERMS),)).reshape(N_ACTUATED, -1)
        return cls(*(p[:, i] for i in range(len(ACTUATION_TERMS))))

    @property
    def is_zero(self) -> bool:
        return not np.any(self.parameters)

    def forces(self, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        """``I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` (..., 3)."""
        return self.armature * qbar_dd + self.friction(qbar_d)

    def friction(self, qbar_d: np.ndarray) -> np.ndarray:
        """``f_c sign(q̄̇) + f_v q̄̇ + f_o`` (..., 3)."""
        return self.coulomb * np.sign(qbar_d) + self.viscous * qbar_d + self.offset

    def dissipation(self, qbar_d: np.ndarray) -> np.ndarray:
        """Power that Coulomb and viscous friction take out of the arm, ``Σ (f_c |q̄̇| + f_v q̄̇²)`` [W] (...,)
        (and the velocity-only extra terms: ``coulomb_smooth``, ``viscous_positive``, ``drag``, ``stribeck``)."""
        out = np.sum(self.coulomb * np.abs(qbar_d) + self.viscous * qbar_d**2, axis=-1)
        vel = {t: c for t, c in self.extra.items() if t in _VELOCITY_TERMS}
        return out + _friction.extra_dissipation(vel, np.zeros_like(qbar_d), qbar_d) if vel else out

    def extra_forces(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        """The forces (..., 3) of the :attr:`extra` friction terms (zero without them)."""
        return _friction.extra_forces(self.extra, qbar, qbar_d)


_VELOCITY_TERMS = ("coulomb_smooth", "viscous_positive", "drag", "stribeck")


def _friction_extra(extra: Any, actuation: Any) -> Any:
    """Validated read-only ``{term: coefficients (3,)}`` of extra friction terms (zeros dropped); the
    joint's whole velocity law (with coulomb and viscous) must dissipate (:func:`dvrk_model.friction.dissipates`)."""
    from types import MappingProxyType

    if not hasattr(extra, "items"):
        raise ValueError(f"Actuation.extra must be a mapping of friction term names to (3,) coefficients; "
                         f"got {type(extra).__name__}")
    out = {}
    for name, value in extra.items():
        if name not in _friction.EXTRA_TERMS:
            raise ValueError(f"Actuation.extra: friction term must be one of {', '.join(_friction.EXTRA_TERMS)}; "
                             f"got {name!r}")
        arr = as_float_array(f"Actuation.extra[{name!r}]", value, (N_ACTUATED,), max_abs=SCALE_MAX).copy()
        if np.any(arr):
            arr.flags.writeable = False
            out[name] = arr
    ok = _friction.dissipates({"coulomb": actuation.coulomb, "viscous": actuation.viscous, **out})
    if not np.all(ok):
        j = int(np.flatnonzero(~ok)[0])
        raise ValueError(f"Actuation.extra: the friction law of joint {j} ({ACTUATED[j]}) must dissipate "
                         f"(f(v)·v ≥ 0 up to {_friction.DISSIPATION_VELOCITY[j]:g} per s); got "
                         + ", ".join(f"{t} {c[j]:g}" for t, c in out.items()))
    return MappingProxyType(out)


def actuation_regressor(qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
    """The columns (..., 3, 12) of the actuation parameters: joint j's block is
    ``e_j (sign q̄̇_j, q̄̇_j, 1, q̄̈_j)`` (:data:`ACTUATION_TERMS` order)."""
    batch = np.broadcast_shapes(qbar_d.shape[:-1], qbar_dd.shape[:-1])
    terms = np.stack(np.broadcast_arrays(np.sign(qbar_d), qbar_d, np.ones_like(qbar_d), qbar_dd), axis=-1)
    out = np.zeros(batch + (N_ACTUATED, N_ACTUATED, len(ACTUATION_TERMS)))
    j = np.arange(N_ACTUATED)
    out[..., j, j, :] = np.broadcast_to(terms, batch + terms.shape[-2:])
    return out.reshape(batch + (N_ACTUATED, N_ACTUATED * len(ACTUATION_TERMS)))


from .dvrk import limits as _dvrk_limits  # noqa: E402  (dvrk.py reads JointLimits from this module)

DEFAULT_LIMITS = _dvrk_limits()

# Polar (R R P) equivalent seen from the RCM, in home coordinates (SPEC §6): q = q̄.
POLAR_CHAIN = Chain((DHRow(0, np.pi, 0, np.pi / 2, "R"),
                     DHRow(0, np.pi / 2, 0, np.pi / 2, "R"),
                     DHRow(0, 0, 0, 0, "P")))

class PSM:
    """The PSM without wrist: kinematics and reduced dynamics of its tree of bodies in home coordinates q̄.

    Parameters
    ----------
    geometry : :class:`Geometry` (default: SPEC §11, σ = 0).
    links : one :class:`~dvrk_model.links.LinkInertial` per body, each in its DH frame, or the name
        of a parameter set: ``"identified"`` (the default for the ``"dvrk"`` bodies: identified from a
        real dVRK Classic PSM, :func:`~dvrk_model.links.identified_defaults`, friction and rotor
        inertia included) or ``"representative"`` (SPEC §11's cylinders, no friction; the default for
        ``"notes"``). Both are for the default geometry — pass your own with another geometry.
    g0 : gravity acceleration (3,) in frame 0, m/s² (default ``(−9.81, 0, 0)``).
    limits : :class:`JointLimits` (default: the dVRK Classic PSM with the Large Needle Driver).
    bodies : ``"dvrk"`` (default: the real mechanism's eight bodies), ``"notes"`` (the notes'
        five-link chain alone) or a sequence of :class:`~dvrk_model.model.Body` whose first five
        are the notes' chain for ``geometry`` (:func:`~dvrk_model.model.psm_bodies`).
    actuation : :class:`Actuation`, friction and rotor inertia per actuated joint (default: the
        identified ones with ``links="identified"``, else none).
    backend : how the dynamics are evaluated (:mod:`dvrk_model.backends`): ``"newton-euler"``,
        the hand-written recursion (the reference); ``"generated"``, the closed forms generated
        from it (:mod:`dvrk_model.codegen`); ``"auto"`` (default), ``"generated"`` when it
        is installed and covers this tree, else ``"newton-euler"`` (:attr:`backend` says which).

    States: ``qbar``, ``qbar_d``, ``qbar_dd``, ``tau`` have shape ``(3,)``, or ``(..., 3)`` for a
    batch; leading axes broadcast. The model is immutable (:meth:`with_parameters`,
    :meth:`with_backend` derive new ones).

    >>> arm = PSM()
    >>> T = arm.fk([0.0, 0.0, 0.1])              # 0.1 m past the RCM, at home angles
    >>> np.round(T[:3, 3], 12) + 0.0              # tool tip along −x0
    array([-0.1,  0. ,  0. ])
    >>> notes = PSM(bodies="notes")
    >>> m5 = notes.links[4].mass                 # at home the shaft hangs along gravity:
    >>> bool(np.isclose(notes.gravity([0, 0, 0])[2], -m5 * 9.81, rtol=1e-12))   # hold it with −m5 g
    True
    """

    def __init__(self, geometry: Geometry | None = None, links: Sequence[LinkInertial] | None = None,
                 g0: Any = DEFAULT_G0, limits: JointLimits | None = None, *, bodies: Any = "dvrk",
                 actuation: Actuation | None = None, backend: str = "auto") -> None:
        self.geometry = Geometry() if geometry is None else geometry
        if not isinstance(self.geometry, Geometry):
            raise ValueError(f"geometry must be a dvrk_model.Geometry; got {type(geometry).__name__}")
        self.limits = DEFAULT_LIMITS if limits is None else limits
        if not isinstance(self.limits, JointLimits):
            raise ValueError(f"limits must be a dvrk_model.JointLimits; got {type(limits).__name__}")
        self.bodies = self._bodies(bodies)
        self.body_set = bodies if isinstance(bodies, str) else "custom"
        n = len(self.bodies)
        if links is None:
            if self.body_set == "custom":
                raise ValueError("links must be given for a custom body tree (one LinkInertial per body)")
            links = "identified" if self.body_set == "dvrk" else "representative"
        self.parameter_set = links if isinstance(links, str) else "custom"
        if isinstance(links, str):
            links, actuation = self._named_parameters(links, actuation)
        self.actuation = Actuation() if actuation is None else actuation
        if not isinstance(self.actuation, Actuation):
            raise ValueError(f"actuation must be a dvrk_model.Actuation; got {type(actuation).__name__}")
        links = tuple(links)
        if len(links) != n:
            raise ValueError(f"links must be {n} LinkInertial objects (one per body: "
                             f"{', '.join(b.name for b in self.bodies)}); got {len(links)}")
        for i, link in enumerate(links):
            if not isinstance(link, LinkInertial):
                raise ValueError(f"links[{i}] must be a dvrk_model.LinkInertial; got {type(link).__name__}")
        tree = Tree(tuple(DHRow(b.d, b.theta, b.a, b.alpha, b.joint) for b in self.bodies),
                    tuple(b.parent for b in self.bodies))
        self.full = TreeModel(tree, links, g0)
        self._A = coupling_matrix(self.bodies)
        self._c = offsets(self.bodies)
        self._A.flags.writeable = self._c.flags.writeable = False
        self._chain = Chain(tree.rows[:N_CHAIN])
        from .backends import select  # the evaluators import this module
        self._ev = select(self, backend)
        #: the compiled single-state functions, when the extension evaluates: each returns None unless
        #: every argument is one finite state (3,) and the result is finite (then the validated path runs)
        self._one = getattr(self._ev, "single", None)

    def _named_parameters(self, name: str, actuation: Any) -> tuple[tuple[LinkInertial, ...], Any]:
        if name not in PARAMETER_SETS:
            raise ValueError(f"links must be LinkInertial objects or one of {', '.join(map(repr, PARAMETER_SETS))}; "
                             f"got {name!r}")
        if self.body_set == "custom":
            raise ValueError(f"links={name!r} needs a named body set ('dvrk' or 'notes'); give one LinkInertial per body")
        if name == "representative":
            return default_links(self.body_set), actuation
        if self.body_set != "dvrk":
            raise ValueError("links='identified' is for the 'dvrk' bodies (the parameters were identified on that "
                             f"tree); got bodies={self.body_set!r}")
        links, act, _ = identified_defaults()
        if tuple(link.name for link in links) != tuple(b.name for b in self.bodies):
            raise ValueError(f"the identified parameters ({IDENTIFIED_FILE}) are for the bodies "
                             f"{[link.name for link in links]}, not {[b.name for b in self.bodies]}: regenerate them "
                             "with scripts/identify_dvrk.py --write-defaults")
        return links, Actuation(**act) if actuation is None else actuation

    def _bodies(self, bodies: Any) -> tuple[Body, ...]:
        if isinstance(bodies, str):
            return psm_bodies(self.geometry, bodies)
        try:
            out = tuple(bodies)
        except TypeError:
            raise ValueError(f"bodies must be one of {', '.join(map(repr, BODY_SETS))} or a sequence of Body; "
                             f"got {bodies!r}") from None
        if not all(isinstance(b, Body) for b in out):
            raise ValueError("bodies must be a sequence of dvrk_model.model.Body")
        notes = psm_bodies(self.geometry, "notes")
        if out[:N_CHAIN] != notes:
            raise ValueError(f"the first {N_CHAIN} bodies must be the notes' chain for this geometry "
                             "(dvrk_model.model.psm_bodies(geometry, 'notes')); extra bodies hang off it")
        names = [b.name for b in out]
        if len(set(names)) != len(names):
            raise ValueError(f"body names must be unique; got {names}")
        for k, b in enumerate(out):
            if not -1 <= b.parent < k:
                raise ValueError(f"body {k} ({b.name!r}): parent must be in -1…{k - 1} (parents first); got {b.parent}")
        return out

    def __repr__(self) -> str:
        return f"PSM({self.geometry!r}, bodies={self.body_set!r}, g0={self.g0.tolist()}, backend={self.backend!r})"

    def _replace(self, **kw: Any) -> "PSM":
        args = dict(geometry=self.geometry, links=self.links, g0=self.g0, limits=self.limits,
                    bodies=self.body_set if self.body_set != "custom" else self.bodies,
                    actuation=self.actuation, backend=self.backend)
        args.update(kw)
        return PSM(**args)

    def with_backend(self, backend: str) -> "PSM":
        """The same arm (geometry, bodies, parameters, g0, limits) with its dynamics evaluated by ``backend``."""
        return self._replace(backend=backend)

    # ---- parameters -------------------------------------------------------------------------
    @property
    def backend(self) -> str:
        """``"compiled"``, ``"generated"`` or ``"newton-euler"``: what the dynamics methods evaluate
        (the compiled extension, the generated numpy/math module, the hand-written recursion)."""
        return self._ev.name

    @property
    def n(self) -> int:
        """Number of bodies (= tree joints) n."""
        return len(self.bodies)

    @property
    def links(self) -> tuple[LinkInertial, ...]:
        """The body inertials, one per body, each in its DH frame."""
        return self.full.links

    @property
    def g0(self) -> np.ndarray:
        """Gravity acceleration in frame 0 (3,), m/s²."""
        return self.full.g0

    @property
    def A(self) -> np.ndarray:
        """Constant n×3 matrix of ``q = A q̄ + c`` (SPEC §5, §12); also ``q̇ = A q̄̇``."""
        return self._A

    @property
    def c(self) -> np.ndarray:
        """Offset (n,) of ``q = A q̄ + c``; the first five: ``(π, π + γ, σ − γ − π/2, −σ, b cos γ)``."""
        return self._c

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :attr:`parameters` (p,): ``body.m, body.mx, …, body.Izz`` per body (SPEC §13, about
        the body frame's origin), then ``joint.coulomb, joint.viscous, joint.offset, joint.armature``."""
        return (tuple(f"{b.name}.{k}" for b in self.bodies for k in BODY_PARAMETER_NAMES)
                + tuple(f"{j}.{t}" for j in ACTUATED for t in ACTUATION_TERMS))

    @property
    def parameters(self) -> np.ndarray:
        """The p = 10 n + 12 parameters in which the dynamics are linear, :attr:`parameter_names` order.

        SI units: kg, kg·m, kg·m²; N·m (N), N·m·s/rad (N·s/m), N·m (N), kg·m² (kg).
        """
        return np.concatenate([self.full.parameters.ravel(), self.actuation.parameters])

    def with_parameters(self, parameters: Any) -> "PSM":
        """The same arm with other :attr:`parameters` (p,); ValueError unless every body is physically
        consistent (pseudo-inertia positive definite) and coulomb, viscous, armature ≥ 0."""
        p = as_float_array("parameters", parameters, (len(self.parameter_names),))
        nb = N_BODY_PARAMETERS * self.n
        pi = p[:nb].reshape(self.n, N_BODY_PARAMETERS)
        bad = [b.name for b, ok in zip(self.bodies, np.atleast_1d(is_physical(pi))) if not ok]
        if bad:
            raise ValueError(f"parameters: bodies {bad} are not physically consistent (pseudo-inertia must be "
                             "positive definite: m > 0, inertia about the CoM positive definite, triangle inequality)")
        links = tuple(LinkInertial.from_parameters(pi[k], b.name) for k, b in enumerate(self.bodies))
        act = Actuation.from_parameters(p[nb:])
        if self.actuation.extra:
            from dataclasses import replace as _dc_replace
            act = _dc_replace(act, extra=self.actuation.extra)
        return self._replace(links=links, actuation=act)

    # ---- kinematics -------------------------------------------------------------------------
    def _qbar(self, qbar: Any, name: str = "qbar") -> np.ndarray:
        return as_float_array(name, qbar, (N_ACTUATED,), batch=True)

    def joint_map(self, qbar: Any) -> np.ndarray:
        """The n joint variables ``q = A q̄ + c`` (..., n): θ [rad] or d [m] of each body."""
        return self._qbar(qbar) @ self._A.T + self._c

    def dh_rows(self, qbar: Any) -> np.ndarray:
        """DH table (..., n, 4) of ``(d, θ, a, α)`` of every body at q̄ (constraints and offsets applied)."""
        return self.full.chain.table(self.joint_map(qbar))

    def body_frames(self, qbar: Any) -> np.ndarray:
        """Frames of frame 0 and every body (..., n + 1, 4, 4), in frame 0 (origin at the RCM)."""
        return self.full.chain.frames(self.joint_map(qbar))

    def frames(self, qbar: Any) -> np.ndarray:
        """The notes' DH frames ``T_0^i``, i = 0…5 (..., 6, 4, 4), in frame 0 (origin at the RCM)."""
        return self.body_frames(qbar)[..., :N_CHAIN + 1, :, :]

    def fk(self, qbar: Any) -> np.ndarray:
        """Tool frame ``T_0^5`` (..., 4, 4): tip position [m] and shaft axis ``z_5``, in frame 0."""
        return self.body_frames(qbar)[..., TOOL_BODY + 1, :, :]

    def polar_fk(self, qbar: Any) -> np.ndarray:
        """Tool frame ``T_0^3`` of the polar R-R-P equivalent (SPEC §6) (..., 4, 4); equals :meth:`fk`."""
        return POLAR_CHAIN.fk(self._qbar(qbar))

    def jacobian(self, qbar: Any) -> np.ndarray:
        """Geometric Jacobian (..., 6, 3) of the tool frame w.r.t. q̄: ``J_chain(q) A_chain``.

        Rows: linear velocity of the tool tip, then angular velocity, in frame 0.
        """
        Jf = frame_jacobian(self.frames(qbar), self._chain.joints, TOOL_BODY + 1)
        return Jf @ self._A[:N_CHAIN]

    def rcm(self, qbar: Any) -> np.ndarray:
        """The point ``p_4 + (b cos γ) z_4`` (..., 3), in frame 0: the RCM, so always ≈ 0."""
        T4 = self.frames(qbar)[..., TOOL_BODY, :, :]
        return T4[..., :3, 3] + self.geometry.b * np.cos(self.geometry.gamma) * T4[..., :3, 2]

    def within_limits(self, qbar: Any) -> np.ndarray | bool:
        """True where ``lower ≤ q̄ ≤ upper`` for all actuated joints (bool, or (...,) for a batch).

        Kinematics and dynamics stay defined outside the limits; only this says so.
        """
        q = self._qbar(qbar)
        ok = np.all((q >= self.limits.lower) & (q <= self.limits.upper), axis=-1)
        return bool(ok) if ok.ndim == 0 else ok

    # ---- reduced dynamics (SPEC §8, §12, §13) -------------------------------------------------
    def _states(self, **arrays: Any) -> dict[str, np.ndarray]:
        """Validate q̄-space arrays (..., 3); their batch shapes must broadcast (ValueError names them)."""
        out = {k: self._qbar(v, k) for k, v in arrays.items()}
        if len(out) > 1:
            batch_shape(**{k: (v, 1) for k, v in out.items()})
        return out

    def _call(self, name: str, *args: Any) -> np.ndarray:
        """Evaluate ``name`` on the evaluator: one state straight on the compiled extension when it is
        in use (it returns None for anything it cannot vouch for: not one finite state, a non-finite
        result); otherwise validate the states, evaluate, and raise ValueError on a non-finite result."""
        if self._one is not None:                     # one state on the compiled extension: ~0.3 µs
            out = getattr(self._one, name)(*args)
            if out is not None:
                return out
        s = self._states(**dict(zip(_ARGUMENTS[name], args)))
        try:
            with np.errstate(all="ignore"):
                out = getattr(self._ev, name)(*s.values())
        except (OverflowError, FloatingPointError):      # the generated code's math path
            out = np.full(N_ACTUATED, np.inf)
        return finite_result(f"PSM.{name}", out, **s, g0=self.g0, parameters=self.parameters)

    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """Reduced rigid-body inverse dynamics ``τ̄ = Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)`` (..., 3): N·m, N·m, N.

        Every body of the tree, no armature, no friction (see :meth:`actuator_forces`).
        """
        return self._call("rnea", qbar, qbar_d, qbar_dd)

    def gravity(self, qbar: Any) -> np.ndarray:
        """Reduced gravity term ``ḡ = Aᵀ g(A q̄ + c)`` (..., 3)."""
        return self._call("gravity", qbar)

    def velocity_term(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Reduced velocity term ``C̄ q̄̇ = Aᵀ C(q, A q̄̇) A q̄̇`` (..., 3)."""
        return self._call("velocity_term", qbar, qbar_d)

    def mass_matrix(self, qbar: Any) -> np.ndarray:
        """Reduced rigid-body inertia ``B̄ = Aᵀ B(q) A`` (..., 3, 3) (without armature)."""
        return self._call("mass_matrix", qbar)

    def coriolis(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Reduced Christoffel matrix ``C̄ = Aᵀ C(q, A q̄̇) A`` (..., 3, 3)."""
        return self._call("coriolis", qbar, qbar_d)

    def regressor(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """``Ȳ`` (..., 3, p) with ``regressor @ parameters == actuator_forces`` (SPEC §13).

        Columns: ``Aᵀ Y`` of the bodies' standard parameters (Newton–Euler structure,
        :func:`dvrk_model.newton_euler.regressor`), then per actuated joint j
        ``e_j (sign q̄̇_j, q̄̇_j, 1, q̄̈_j)``. Independent of the parameters.
        """
        return self._call("regressor", qbar, qbar_d, qbar_dd)

    def actuator_forces(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """What the motors supply (..., 3): ``τ̄ + I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` (N·m, N·m, N),
        plus the :attr:`Actuation.extra` friction terms if any."""
        out = self._call("actuator_forces", qbar, qbar_d, qbar_dd)
        if self.actuation.extra:
            s = self._states(qbar=qbar, qbar_d=qbar_d)
            out = out + self.actuation.extra_forces(s["qbar"], s["qbar_d"])
        return out

    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """Accelerations (..., 3) that the actuator forces ``tau`` (..., 3) produce: the inverse of
        :meth:`actuator_forces`, ``q̄̈ = (B̄ + I_a)⁻¹ (τ − f(q̄̇) − C̄ q̄̇ − ḡ)``.

        Friction is evaluated at the given velocity, with ``sign(0) = 0`` (no stiction: at exactly
        zero velocity the Coulomb term is zero).
        """
        if self.actuation.extra:
            s = self._states(qbar=qbar, qbar_d=qbar_d, tau=tau)
            tau = s["tau"] - self.actuation.extra_forces(s["qbar"], s["qbar_d"])
        return self._call("forward_dynamics", qbar, qbar_d, tau)

    def potential_energy(self, qbar: Any) -> np.ndarray:
        """Potential energy ``U = −Σ m_k g0ᵀ p_Ck`` [J] (...,), zero with every CoM at the RCM."""
        with np.errstate(all="ignore"):
            U = self.full.potential_energy(self.joint_map(qbar))
        return finite_result("PSM.potential_energy", U, qbar=qbar, g0=self.g0, parameters=self.parameters)

    def kinetic_energy(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Kinetic energy ``½ q̄̇ᵀ (B̄ + I_a) q̄̇`` [J] (...,) (rotor inertia included)."""
        s = self._states(qbar=qbar, qbar_d=qbar_d)
        B = self.mass_matrix(s["qbar"]) + np.diag(self.actuation.armature)
        with np.errstate(all="ignore"):
            T = 0.5 * np.einsum("...i,...ij,...j->...", s["qbar_d"], B, s["qbar_d"])
        return finite_result("PSM.kinetic_energy", T, **s, g0=self.g0, parameters=self.parameters)

    def dissipated_power(self, qbar_d: Any) -> np.ndarray:
        """Power [W] (...,) that joint friction takes out of the arm at ``qbar_d`` (≥ 0)."""
        return self.actuation.dissipation(self._qbar(qbar_d, "qbar_d"))
