"""The da Vinci Patient Side Manipulator without its wrist: a tree of bodies driven by three joints.

Source: docs/model.md §2–§10, §13 (the class notes' "Kinematics of da Vinci's
links" and "Relation with the reduced links formulation", and the real arm's tree).

Coordinates
-----------
``q̄ = (q̄1, q̄2, q̄3)``   the actuated coordinates, zero at the home pose: yaw [rad],
                        pitch [rad], insertion past the RCM [m] (:data:`~dvrk_model.model.ACTUATED`);
``q = A q̄ + c``          the n joint variables of the bodies (the arm's description,
                        :mod:`dvrk_model.arm` and ``dvrk_model/data/arms/*.toml``; for the Classic
                        the first five are docs/model.md §3's ``(θ1, θ2, θ3, θ4, d5)``).

Frame 0 has its origin at the remote centre of motion (RCM) and ``z_0`` along the yaw
axis; frame 5 (of body ``insertion``) is the tool tip, with ``z_5`` along the tool shaft.
At home (q̄ = 0) the tool axis is ``−x_0`` and the tip is at the RCM. Units: m, rad, kg,
N, N·m. The dVRK's own joint values and base frame: :mod:`dvrk_model.dvrk`.

Dynamics (docs/model.md §7–§10) are those of every body of the tree reduced by virtual
work: ``τ̄ = Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)``, ``B̄ = Aᵀ B A``, ``C̄ = Aᵀ C A``, ``ḡ = Aᵀ g``
(:meth:`PSM.rnea` and friends: rigid body only). What the motors supply adds each
actuated joint's rotor inertia and friction (:class:`Actuation`, :mod:`dvrk_model.actuation`),
added here once, on top of the evaluator's rigid-body terms (:mod:`dvrk_model.evaluators`)::

    actuator_forces = τ̄ + I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o

and everything is linear in the parameters: ``actuator_forces = regressor @ parameters``.
Gravity ``g0`` is the gravity acceleration in frame 0 (default ``(−9.81, 0, 0)`` m/s²:
at home the tool points straight down).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ._validate import SCALE_MAX, as_float_array, batched_states, check_batch, finite_result
from .actuation import ACTUATION_TERMS, TERMS, Actuation, actuation_regressor
from .arm import Arm, ArmGeometry, Body, Geometry, JointLimits, _number, coupling_matrix, evaluate, load_arm, offsets
from .dh import Chain, DHRow, Tree, frame_jacobian
from .dynamics import TreeModel
from .evaluators import select
from .links import LinkInertial, is_physical, load_parameter_set
from .newton_euler import BODY_PARAMETER_NAMES, N_BODY_PARAMETERS

__all__ = ["Geometry", "JointLimits", "Actuation", "PSM", "DEFAULT_G0", "DEFAULT_LIMITS", "POLAR_CHAIN",
           "ACTUATION_TERMS", "actuation_regressor"]

DEFAULT_G0 = (-9.81, 0.0, 0.0)
#: the bodies= names of the shipped PSM arms
_BODY_SETS = {"dvrk": "classic", "notes": "notes"}
_SET_OF_ARM = {"classic": "dvrk", "notes": "notes"}

_CLASSIC = load_arm("classic")
#: The dVRK Classic PSM's limits with the Large Needle Driver, in q̄ (``load_arm("classic").limits()``).
DEFAULT_LIMITS = _CLASSIC.limits()


def _polar_chain(arm: Arm, geometry: Any = None) -> Chain:
    env = arm.env(geometry)
    rows = tuple(DHRow(*(float(_number(evaluate(v, env, f"{arm.name}: polar"), False)) for v in r[:4]), r[4])
                 for r in arm.polar)
    return Chain(rows)


# Polar (R R P) equivalent seen from the RCM, in home coordinates (docs/model.md §6): q = q̄.
POLAR_CHAIN = _polar_chain(_CLASSIC)


class PSM:
    """An arm of the package (default the PSM Classic without wrist): kinematics and reduced dynamics of its
    tree of bodies in home coordinates q̄.

    Parameters
    ----------
    geometry : :class:`Geometry` (default: the arm's; for the Classic docs/model.md §13, σ = 0), or for an
        arm with other geometry names a mapping of them.
    links : one :class:`~dvrk_model.links.LinkInertial` per body, each in its DH frame, or the name
        of a parameter set of the arm (same as ``parameters=``).
    g0 : gravity acceleration (3,) in frame 0, m/s² (default: the arm's controller gravity in frame
        0; ``(−9.81, 0, 0)`` for the Classic).
    limits : :class:`JointLimits` (default: the arm's controller limits for its instrument).
    arm : ``"classic"`` (default), ``"notes"``, another shipped arm name, a path to an arm TOML file or
        a :class:`dvrk_model.arm.Arm` (:mod:`dvrk_model.arm`, ``docs/arms.md``).
    bodies : ``"dvrk"`` (= ``arm="classic"``), ``"notes"`` (= ``arm="notes"``) or a sequence of
        :class:`~dvrk_model.model.Body` (a custom tree on the arm's actuated joints; it must hold the
        arm's tool body).
    parameters : the name of one of the arm's parameter sets (Classic: ``"identified"``, the default,
        identified on a real arm with friction and rotor inertia; ``"representative"``, docs/model.md §13's
        cylinders) or the path of a parameter-set file (:func:`~dvrk_model.links.load_parameter_set`).
    actuation : :class:`Actuation`, friction and rotor inertia per actuated joint (default: the
        parameter set's, else none).
    tool, tool_length : the instrument (a dVRK name of the arm's generation) or its length [m]; they
        set the default limits and the controller's insertion offset (:mod:`dvrk_model.dvrk`).
    backend : how the rigid-body dynamics are evaluated (:mod:`dvrk_model.evaluators`):
        ``"newton-euler"``, ``"generated"``, ``"compiled"``, ``"pinocchio"`` or ``"auto"`` (default).

    States: ``qbar``, ``qbar_d``, ``qbar_dd``, ``tau`` have shape ``(m,)`` (m actuated joints, 3 for a
    PSM), or ``(..., m)`` for a batch; leading axes broadcast. The model is immutable
    (:meth:`with_parameters`, :meth:`with_backend` derive new ones).

    >>> arm = PSM()
    >>> T = arm.fk([0.0, 0.0, 0.1])              # 0.1 m past the RCM, at home angles
    >>> np.round(T[:3, 3], 12) + 0.0              # tool tip along −x0
    array([-0.1,  0. ,  0. ])
    >>> notes = PSM(bodies="notes")
    >>> m5 = notes.links[4].mass                 # at home the shaft hangs along gravity:
    >>> bool(np.isclose(notes.gravity([0, 0, 0])[2], -m5 * 9.81, rtol=1e-12))   # hold it with −m5 g
    True
    """

    def __init__(self, geometry: Any = None, links: Sequence[LinkInertial] | str | None = None,
                 g0: Any = None, limits: JointLimits | None = None, *, arm: Any = None, bodies: Any = None,
                 actuation: Actuation | None = None, backend: str = "auto", parameters: Any = None,
                 tool: str | None = None, tool_length: float | None = None) -> None:
        self.arm = self._arm(arm, bodies)
        named = parameters if parameters is not None else links
        if isinstance(named, str) and named in self.arm.parameter_sets and self.arm.parameter_sets[named].arm:
            self.arm = load_arm(self.arm.parameter_sets[named].arm)   # a set that comes with its own arm
        self.geometry = self._geometry(geometry)
        m = self.arm.n_actuated
        self._m = m
        self.tool = tool
        self.tool_length = (self.arm.tool_length(tool, tool_length=tool_length)
                            if self.arm.instruments and (self.arm.default_instrument or tool or tool_length) else None)
        if limits is None:
            if self.arm.controller is None:
                raise ValueError(f"limits must be given: the arm {self.arm.name!r} has no controller limits")
            limits = (DEFAULT_LIMITS if self.arm is _CLASSIC and tool is None and tool_length is None
                      else self.arm.limits(tool, tool_length=tool_length))
        self.limits = limits
        if not isinstance(self.limits, JointLimits):
            raise ValueError(f"limits must be a dvrk_model.JointLimits; got {type(limits).__name__}")
        if self.limits.lower.shape != (m,):
            raise ValueError(f"limits must be for the {m} actuated joints {self.arm.joint_names}; got "
                             f"{len(self.limits.lower)}")
        if isinstance(bodies, str) or bodies is None:
            self.bodies = self.arm.bodies(self.geometry)
            self.body_set = _SET_OF_ARM.get(self.arm.name, self.arm.name) if self.arm.source.startswith(
                "dvrk_model/data/arms/") else self.arm.name
        else:
            self.bodies = self._custom_bodies(bodies)
            self.body_set = "custom"
        n = len(self.bodies)
        if links is not None and parameters is not None:
            raise ValueError("give links= or parameters=, not both")
        if parameters is not None:
            links = parameters
        if links is None:
            if self.body_set == "custom":
                raise ValueError("links must be given for a custom body tree (one LinkInertial per body)")
            if self.arm.default_parameters is None:
                raise ValueError(f"links or parameters must be given: the arm {self.arm.name!r} has no default "
                                 "parameter set")
            links = self.arm.default_parameters
        self.parameter_set = links if isinstance(links, str) else "custom"
        if isinstance(links, str):
            links, actuation = self._named_parameters(links, actuation)
        self.actuation = Actuation(n=m) if actuation is None else actuation
        if not isinstance(self.actuation, Actuation):
            raise ValueError(f"actuation must be a dvrk_model.Actuation; got {type(actuation).__name__}")
        if self.actuation.n != m:
            raise ValueError(f"actuation must have {m} entries per term (one per actuated joint); got {self.actuation.n}")
        links = tuple(links)
        if len(links) != n:
            raise ValueError(f"links must be {n} LinkInertial objects (one per body: "
                             f"{', '.join(b.name for b in self.bodies)}); got {len(links)}")
        for i, link in enumerate(links):
            if not isinstance(link, LinkInertial):
                raise ValueError(f"links[{i}] must be a dvrk_model.LinkInertial; got {type(link).__name__}")
        if g0 is None:
            g0 = DEFAULT_G0 if self.arm.controller is None else self.arm.g0()
        tree = Tree(tuple(DHRow(b.d, b.theta, b.a, b.alpha, b.joint) for b in self.bodies),
                    tuple(b.parent for b in self.bodies))
        self.tree_model = TreeModel(tree, links, g0)
        self._A = coupling_matrix(self.bodies)
        self._c = offsets(self.bodies)
        self._A.flags.writeable = self._c.flags.writeable = False
        names = [b.name for b in self.bodies]
        self._tool = names.index(self.arm.tool_body) if self.arm.tool_body in names else None
        path, k = [], self._tool
        while k is not None and k >= 0:
            path.append(k)
            k = self.bodies[k].parent
        #: the bodies from the base to the tool body (the serial path of the tool tip)
        self._path = tuple(reversed(path))
        self._rcm_body = (names.index(self.arm.rcm[0]) if self.arm.rcm is not None and self.arm.rcm[0] in names
                          else None)
        self._evaluator = select(self, backend)
        #: the compiled single-state kernels when the extension evaluates (each returns None unless every
        #: argument is one finite state and the result is finite: then the validated path runs), else None
        self._single_state = getattr(self._evaluator, "single", None)
        self._all_finite = getattr(self._evaluator, "all_finite", None)

    # ---- construction helpers -------------------------------------------------------------
    @staticmethod
    def _arm(arm: Any, bodies: Any) -> Arm:
        if isinstance(bodies, str):
            if bodies not in _BODY_SETS:
                raise ValueError(f"bodies must be one of {', '.join(map(repr, _BODY_SETS))} or a sequence of Body; "
                                 f"got {bodies!r}")
            named = load_arm(_BODY_SETS[bodies])
            if arm is not None and load_arm(arm) is not named:
                raise ValueError(f"bodies={bodies!r} is the arm {_BODY_SETS[bodies]!r}; got arm={arm!r} too")
            return named
        return load_arm("classic" if arm is None else arm)

    def _geometry(self, geometry: Any) -> Any:
        if geometry is None:
            return self.arm.default_geometry() if self.arm is not _CLASSIC else Geometry()
        names = set(self.arm.geometry)
        if isinstance(geometry, Geometry):
            if names != {"b", "e", "sigma", "gamma"}:
                raise ValueError(f"geometry: the arm {self.arm.name!r} has the geometry parameters {sorted(names)}; "
                                 "give a mapping of them, not a dvrk_model.Geometry")
            return geometry
        if isinstance(geometry, ArmGeometry):
            geometry = geometry.values()
        if isinstance(geometry, dict):
            unknown = set(geometry) - names
            if unknown:
                raise ValueError(f"geometry: unknown parameter(s) {sorted(unknown)} for the arm {self.arm.name!r} "
                                 f"(its geometry: {sorted(names)})")
            values = {**self.arm.geometry, **geometry}
            return Geometry(**values) if names == {"b", "e", "sigma", "gamma"} else ArmGeometry(values)
        raise ValueError(f"geometry must be a dvrk_model.Geometry or a mapping of the arm's geometry parameters; "
                         f"got {type(geometry).__name__}")

    def _named_parameters(self, name: str, actuation: Any) -> tuple[tuple[LinkInertial, ...], Any]:
        if self.body_set == "custom":
            raise ValueError(f"links={name!r} needs a named arm's bodies; give one LinkInertial per body")
        links, act = load_parameter_set(self.arm, name)
        if tuple(link.name for link in links) != tuple(b.name for b in self.bodies):
            raise ValueError(f"the parameter set {name!r} is for the bodies {[link.name for link in links]}, not "
                             f"{[b.name for b in self.bodies]} (arm {self.arm.name!r})")
        if actuation is None and act is not None:
            actuation = Actuation(**act)
        return links, actuation

    def _custom_bodies(self, bodies: Any) -> tuple[Body, ...]:
        try:
            out = tuple(bodies)
        except TypeError:
            raise ValueError(f"bodies must be one of {', '.join(map(repr, _BODY_SETS))} or a sequence of Body; "
                             f"got {bodies!r}") from None
        if not out or not all(isinstance(b, Body) for b in out):
            raise ValueError("bodies must be a non-empty sequence of dvrk_model.model.Body")
        names = [b.name for b in out]
        if len(set(names)) != len(names):
            raise ValueError(f"body names must be unique; got {names}")
        for k, b in enumerate(out):
            if not -1 <= b.parent < k:
                raise ValueError(f"body {k} ({b.name!r}): parent must be in -1…{k - 1} (parents first); got {b.parent}")
            if len(b.coupling) != self.arm.n_actuated:
                raise ValueError(f"body {k} ({b.name!r}): coupling must have {self.arm.n_actuated} entries (one per "
                                 f"actuated joint {self.arm.joint_names}); got {b.coupling!r}")
        return out

    def __repr__(self) -> str:
        arm = "" if self.arm is _CLASSIC else f"arm={self.arm.name!r}, "
        return (f"PSM({self.geometry!r}, {arm}bodies={self.body_set!r}, g0={self.g0.tolist()}, "
                f"backend={self.backend!r})")

    def _replace(self, **kw: Any) -> "PSM":
        args = dict(geometry=self.geometry, links=self.links, g0=self.g0, limits=self.limits, arm=self.arm,
                    bodies=None if self.body_set != "custom" else self.bodies,
                    actuation=self.actuation, backend=self.backend, tool=self.tool,
                    tool_length=self.tool_length if self.tool is None else None)
        args.update(kw)
        return PSM(**args)

    def with_backend(self, backend: str) -> "PSM":
        """The same arm (geometry, bodies, parameters, g0, limits) with its dynamics evaluated by ``backend``."""
        return self._replace(backend=backend)

    # ---- parameters -------------------------------------------------------------------------
    @property
    def backend(self) -> str:
        """What evaluates the rigid-body dynamics: ``"compiled"`` (the extension), ``"generated"`` (the
        generated numpy/math module), ``"newton-euler"`` (the hand-written recursion) or ``"pinocchio"``."""
        return self._evaluator.name

    @property
    def n(self) -> int:
        """Number of bodies (= tree joints) n."""
        return len(self.bodies)

    @property
    def tool_index(self) -> int:
        """Index of the arm's tool body (its frame is the tool tip) in :attr:`bodies`."""
        return self._tool_index()

    @property
    def tool_path(self) -> tuple[int, ...]:
        """Indices of the bodies from the base to the tool body (the serial path :meth:`frames` follows)."""
        return self._path

    @property
    def rcm_index(self) -> int | None:
        """Index of the body whose frame locates the RCM (:meth:`rcm`), or None if the arm declares none."""
        return self._rcm_body

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The actuated joints, in q̄ order."""
        return self.arm.joint_names

    @property
    def links(self) -> tuple[LinkInertial, ...]:
        """The body inertials, one per body, each in its DH frame."""
        return self.tree_model.links

    @property
    def g0(self) -> np.ndarray:
        """Gravity acceleration in frame 0 (3,), m/s²."""
        return self.tree_model.g0

    @property
    def A(self) -> np.ndarray:
        """Constant n × m matrix of ``q = A q̄ + c`` (docs/model.md §5, §7); also ``q̇ = A q̄̇``."""
        return self._A

    @property
    def c(self) -> np.ndarray:
        """Offset (n,) of ``q = A q̄ + c``; the Classic's first five: ``(π, π + γ, σ − γ − π/2, −σ, b cos γ)``."""
        return self._c

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :attr:`parameters` (p,): ``body.m, body.mx, …, body.Izz`` per body (docs/model.md §10, about
        the body frame's origin), then ``joint.term`` per actuated joint and actuation term."""
        return (tuple(f"{b.name}.{k}" for b in self.bodies for k in BODY_PARAMETER_NAMES)
                + tuple(f"{j}.{t}" for j in self.arm.joint_names for t in ACTUATION_TERMS))

    @property
    def parameters(self) -> np.ndarray:
        """The p = 10 n + 4 m parameters in which the dynamics are linear, :attr:`parameter_names` order.

        SI units: kg, kg·m, kg·m²; N·m (N), N·m·s/rad (N·s/m), N·m (N), kg·m² (kg).
        """
        return np.concatenate([self.tree_model.parameters.ravel(), self.actuation.parameters])

    def with_parameters(self, parameters: Any) -> "PSM":
        """The same arm with other :attr:`parameters` (p,); ValueError unless every body is physically
        consistent (pseudo-inertia positive definite) and coulomb, viscous, armature ≥ 0."""
        names = self.parameter_names
        p = as_float_array("parameters", parameters, (len(names),), max_abs=SCALE_MAX, index_names=names)
        nb = N_BODY_PARAMETERS * self.n
        nonnegative = {t.name for t in TERMS if t.nonnegative}
        for k in range(nb, len(names)):                     # negative friction, named as the user names it
            if names[k].rsplit(".", 1)[1] in nonnegative and p[k] < 0:
                raise ValueError(f"parameters: {names[k]} must be >= 0; got {float(p[k])!r}")
        pi = p[:nb].reshape(self.n, N_BODY_PARAMETERS)
        bad = [b.name for b, ok in zip(self.bodies, np.atleast_1d(is_physical(pi))) if not ok]
        if bad:
            raise ValueError(f"parameters: bodies {bad} are not physically consistent (pseudo-inertia must be "
                             "positive definite: m > 0, inertia about the CoM positive definite, triangle inequality)")
        links = tuple(LinkInertial.from_parameters(pi[k], b.name) for k, b in enumerate(self.bodies))
        act = Actuation.from_parameters(p[nb:], n=self._m)
        if self.actuation.extra:            # the extra friction terms are not in the parameters: kept
            act = act.replace(extra=self.actuation.extra)
        return self._replace(links=links, actuation=act)

    # ---- kinematics -------------------------------------------------------------------------
    def _qbar(self, qbar: Any, name: str = "qbar", what: str = "PSM", out: int = 0) -> np.ndarray:
        """``qbar`` validated as (..., m) by the one batched path (:func:`~dvrk_model._validate.batched_states`):
        its batch is checked against the batch limits before it is converted, with ``out`` result entries
        per state (default: the frames of every body, what the kinematics allocate)."""
        return batched_states(what, self._m, out or 16 * (self.n + 1), **{name: qbar})[name]

    def _tool_index(self) -> int:
        if self._tool is None:
            raise ValueError(f"this tree has no body {self.arm.tool_body!r} (the arm's tool body): no tool frame")
        return self._tool

    def _joint_map(self, q: np.ndarray) -> np.ndarray:
        return q @ self._A.T + self._c

    def _body_frames(self, q: np.ndarray) -> np.ndarray:
        return self.tree_model.tree.frames(self._joint_map(q))

    def joint_map(self, qbar: Any) -> np.ndarray:
        """The n joint variables ``q = A q̄ + c`` (..., n): θ [rad] or d [m] of each body."""
        return self._joint_map(self._qbar(qbar, what="PSM.joint_map", out=self.n))

    def dh_rows(self, qbar: Any) -> np.ndarray:
        """DH table (..., n, 4) of ``(d, θ, a, α)`` of every body at q̄ (constraints and offsets applied)."""
        return self.tree_model.tree.table(self._joint_map(self._qbar(qbar, what="PSM.dh_rows", out=4 * self.n)))

    def body_frames(self, qbar: Any) -> np.ndarray:
        """Frames of frame 0 and every body (..., n + 1, 4, 4), in frame 0 (origin at the RCM)."""
        return self._body_frames(self._qbar(qbar, what="PSM.body_frames"))

    def frames(self, qbar: Any) -> np.ndarray:
        """Frame 0 and the frames of the bodies from the base to the tool body (..., k + 1, 4, 4), in
        frame 0; for the Classic the notes' DH frames ``T_0^i``, i = 0…5."""
        self._tool_index()
        q = self._qbar(qbar, what="PSM.frames")
        return self._body_frames(q)[..., (0,) + tuple(k + 1 for k in self._path), :, :]

    def fk(self, qbar: Any) -> np.ndarray:
        """Tool frame (..., 4, 4) (the frame of the arm's tool body; the Classic's ``T_0^5``): tip
        position [m] and shaft axis ``z``, in frame 0."""
        k = self._tool_index()
        return self._body_frames(self._qbar(qbar, what="PSM.fk"))[..., k + 1, :, :]

    def polar_fk(self, qbar: Any) -> np.ndarray:
        """Tool frame of the polar R-R-P equivalent (docs/model.md §6) (..., 4, 4); equals :meth:`fk`. Only for an
        arm that declares one (``[polar]``)."""
        if self.arm.polar is None:
            raise ValueError(f"the arm {self.arm.name!r} declares no polar equivalent")
        chain = POLAR_CHAIN if self.arm.polar == _CLASSIC.polar and self.arm.env() == _CLASSIC.env() else \
            _polar_chain(self.arm, self.geometry)
        return chain.fk(self._qbar(qbar, what="PSM.polar_fk", out=16 * 4))

    def jacobian(self, qbar: Any) -> np.ndarray:
        """Geometric Jacobian (..., 6, m) of the tool frame w.r.t. q̄: ``J_path(q) A_path`` along the
        bodies from the base to the tool body.

        Rows: linear velocity of the tool tip, then angular velocity, in frame 0.
        """
        path = self._path
        joints = "".join(self.bodies[k].joint for k in path)
        Jf = frame_jacobian(self.frames(self._qbar(qbar, what="PSM.jacobian")), joints, len(path))
        return Jf @ self._A[list(path)]

    def rcm(self, qbar: Any) -> np.ndarray:
        """The arm's remote centre of motion seen from its tool holder (..., 3), in frame 0: for the
        Classic ``p_4 + (b cos γ) z_4``; always ≈ 0 (the RCM is the origin of frame 0). Only for an arm
        that declares one (``[rcm]``)."""
        if self._rcm_body is None:
            raise ValueError(f"the arm {self.arm.name!r} declares no remote centre of motion on these bodies")
        T = self._body_frames(self._qbar(qbar, what="PSM.rcm"))[..., self._rcm_body + 1, :, :]
        return T[..., :3, 3] + self.arm.rcm_distance(self.geometry) * T[..., :3, 2]

    def within_limits(self, qbar: Any) -> np.ndarray | bool:
        """True where ``lower ≤ q̄ ≤ upper`` for all actuated joints (bool, or (...,) for a batch).

        Kinematics and dynamics stay defined outside the limits; only this says so.
        """
        q = self._qbar(qbar, what="PSM.within_limits", out=self._m)
        ok = np.all((q >= self.limits.lower) & (q <= self.limits.upper), axis=-1)
        return bool(ok) if ok.ndim == 0 else ok

    # ---- reduced dynamics (docs/model.md §7–§10) -------------------------------------------------
    def _states(self, what: str, out: int, **arrays: Any) -> dict[str, np.ndarray]:
        """Validate q̄-space arrays (..., m) for the call ``what`` with ``out`` result entries per state: their
        batch shapes must broadcast and the broadcast batch be within the batch limits (ValueError names
        them; :func:`~dvrk_model._validate.batched_states`, checked before anything is allocated).

        The common batch — (N, m) float64 C-contiguous arrays of one shape — is checked finite by the
        compiled extension in one pass (and its size against the limits); anything else, or a non-finite
        entry, takes the general path, which names what is wrong."""
        if self._all_finite is not None:
            vals = tuple(arrays.values())
            v0 = vals[0]
            if (type(v0) is np.ndarray and v0.ndim == 2 and v0.shape[1] == self._m
                    and all(type(x) is np.ndarray and x.shape == v0.shape for x in vals)
                    and self._all_finite(*vals) is True):
                check_batch(what, v0.shape[:1], out)
                return dict(arrays)
        return batched_states(what, self._m, out, **arrays)

    def _finite(self, what: str, compute: Any, states: dict[str, np.ndarray], checked: Any = None) -> np.ndarray:
        """Run ``compute()`` without floating-point warnings; ValueError (naming the inputs) unless finite.

        ``checked()``, if given and true after the computation, says the evaluator's kernel has already
        checked every entry (it raises OverflowError otherwise): no second pass over the result.
        """
        try:
            with np.errstate(all="ignore"):
                out = compute()
        except (OverflowError, FloatingPointError):      # the generated code's math path, or a checking kernel
            out = np.full(self._m, np.inf)
        else:
            if checked is not None and checked():
                return out
            arr = np.asarray(out)
            if arr.dtype != object and np.isfinite(arr).all():   # the common case: no message to build
                return out
        return finite_result(what, out, **states, g0=self.g0, parameters=self.parameters)

    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """Reduced rigid-body inverse dynamics ``τ̄ = Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)`` (..., m): N·m or N.

        Every body of the tree, no armature, no friction (see :meth:`actuator_forces`).
        """
        if self._single_state is not None:         # one state on the compiled extension: ~0.3 µs
            out = self._single_state.rnea(qbar, qbar_d, qbar_dd)
            if out is not None:
                return out
        s = self._states("PSM.rnea", self._m, qbar=qbar, qbar_d=qbar_d, qbar_dd=qbar_dd)
        return self._finite("PSM.rnea", lambda: self._evaluator.rnea(s["qbar"], s["qbar_d"], s["qbar_dd"]), s)

    def gravity(self, qbar: Any) -> np.ndarray:
        """Reduced gravity term ``ḡ = Aᵀ g(A q̄ + c)`` (..., m)."""
        if self._single_state is not None:
            out = self._single_state.gravity(qbar)
            if out is not None:
                return out
        s = self._states("PSM.gravity", self._m, qbar=qbar)
        return self._finite("PSM.gravity", lambda: self._evaluator.gravity(s["qbar"]), s)

    def velocity_term(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Reduced velocity term ``C̄ q̄̇ = Aᵀ C(q, A q̄̇) A q̄̇`` (..., m)."""
        if self._single_state is not None:
            out = self._single_state.velocity_term(qbar, qbar_d)
            if out is not None:
                return out
        s = self._states("PSM.velocity_term", self._m, qbar=qbar, qbar_d=qbar_d)
        return self._finite("PSM.velocity_term", lambda: self._evaluator.velocity_term(s["qbar"], s["qbar_d"]), s)

    def mass_matrix(self, qbar: Any) -> np.ndarray:
        """Reduced rigid-body inertia ``B̄ = Aᵀ B(q) A`` (..., m, m) (without armature)."""
        if self._single_state is not None:
            out = self._single_state.mass_matrix(qbar)
            if out is not None:
                return out
        s = self._states("PSM.mass_matrix", self._m * self._m, qbar=qbar)
        return self._finite("PSM.mass_matrix", lambda: self._evaluator.mass_matrix(s["qbar"]), s)

    def coriolis(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Reduced Christoffel matrix ``C̄ = Aᵀ C(q, A q̄̇) A`` (..., m, m)."""
        if self._single_state is not None:
            out = self._single_state.coriolis(qbar, qbar_d)
            if out is not None:
                return out
        s = self._states("PSM.coriolis", self._m * self._m, qbar=qbar, qbar_d=qbar_d)
        return self._finite("PSM.coriolis", lambda: self._evaluator.coriolis(s["qbar"], s["qbar_d"]), s)

    def regressor(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """``Ȳ`` (..., m, p) with ``regressor @ parameters == actuator_forces`` (docs/model.md §10).

        Columns: ``Aᵀ Y`` of the bodies' standard parameters (Newton–Euler structure,
        :func:`dvrk_model.newton_euler.regressor`; the evaluator's rigid regressor), then per
        actuated joint j and actuation term t ``e_j basis_t(q̄̇_j, q̄̈_j)`` (:mod:`dvrk_model.actuation`).
        Independent of the parameters.
        """
        if self._single_state is not None:         # the compiled kernel: rigid and actuation columns at once
            out = self._single_state.regressor(qbar, qbar_d, qbar_dd)
            if out is not None:
                return out
        s = self._states("PSM.regressor", self._m * len(self.parameter_names), qbar=qbar, qbar_d=qbar_d, qbar_dd=qbar_dd)
        checked = False

        def compute() -> np.ndarray:
            nonlocal checked
            Y = self._evaluator.regressor(s["qbar"], s["qbar_d"], s["qbar_dd"])
            if Y.shape[-1] == len(self.parameter_names):     # the evaluator computed the actuation columns too
                checked = "regressor" in getattr(self._evaluator, "finite_checked", ())
                return Y
            act = actuation_regressor(s["qbar_d"], s["qbar_dd"])
            batch = np.broadcast_shapes(Y.shape[:-2], act.shape[:-2])
            return np.concatenate([np.broadcast_to(Y, batch + Y.shape[-2:]),
                                   np.broadcast_to(act, batch + act.shape[-2:])], axis=-1)

        return self._finite("PSM.regressor", compute, s, checked=lambda: checked)

    def actuator_forces(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """What the motors supply (..., m): ``τ̄ + Σ_t c_t basis_t(q̄̇, q̄̈)`` — today
        ``τ̄ + I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` (N·m or N).

        One state on the compiled extension runs its kernel of the same sum (the generated code packs
        this model's actuation coefficients; it exists only when the actuation terms are the ones it knows).
        """
        extra = bool(self.actuation.extra)   # extra friction terms (Actuation.extra): not in the generated kernels
        if self._single_state is not None and not extra:
            out = self._single_state.actuator_forces(qbar, qbar_d, qbar_dd)
            if out is not None:
                return out
        s = self._states("PSM.actuator_forces", self._m, qbar=qbar, qbar_d=qbar_d, qbar_dd=qbar_dd)
        out = self._finite("PSM.actuator_forces", lambda: self._evaluator.actuator_forces(
            s["qbar"], s["qbar_d"], s["qbar_dd"], self.actuation), s)
        return out + self.actuation.extra_forces(s["qbar"], s["qbar_d"]) if extra else out

    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """Accelerations (..., m) that the actuator forces ``tau`` (..., m) produce: the inverse of
        :meth:`actuator_forces`, ``q̄̈ = (B̄ + I_a)⁻¹ (τ − f(q̄̇) − C̄ q̄̇ − ḡ)``.

        Friction is evaluated at the given velocity, with ``sign(0) = 0`` (no stiction: at exactly
        zero velocity the Coulomb term is zero). The evaluator solves with the armature diagonal
        ``I_a`` and the non-rigid bias ``f(q̄̇)`` of :attr:`actuation` (one state on the compiled
        extension: its LDLᵀ kernel with the same packed coefficients).
        """
        extra = bool(self.actuation.extra)
        if self._single_state is not None and not extra:
            out = self._single_state.forward_dynamics(qbar, qbar_d, tau)
            if out is not None:
                return out
        s = self._states("PSM.forward_dynamics", self._m, qbar=qbar, qbar_d=qbar_d, tau=tau)
        if extra:                            # the extra friction terms are a bias like the others
            s["tau"] = s["tau"] - self.actuation.extra_forces(s["qbar"], s["qbar_d"])
        return self._finite("PSM.forward_dynamics", lambda: self._evaluator.forward_dynamics(
            s["qbar"], s["qbar_d"], s["tau"], self.actuation), s)

    def potential_energy(self, qbar: Any) -> np.ndarray:
        """Potential energy ``U = −Σ m_k g0ᵀ p_Ck`` [J] (...,), zero with every CoM at the origin of frame 0."""
        q = self._qbar(qbar, what="PSM.potential_energy")
        with np.errstate(all="ignore"):
            U = self.tree_model.potential_energy(self._joint_map(q))
        return finite_result("PSM.potential_energy", U, qbar=qbar, g0=self.g0, parameters=self.parameters)

    def kinetic_energy(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """Kinetic energy ``½ q̄̇ᵀ (B̄ + I_a) q̄̇`` [J] (...,) (rotor inertia included)."""
        s = self._states("PSM.kinetic_energy", self._m * self._m, qbar=qbar, qbar_d=qbar_d)
        B = self.mass_matrix(s["qbar"]) + np.diag(self.actuation.armature)
        with np.errstate(all="ignore"):
            T = 0.5 * np.einsum("...i,...ij,...j->...", s["qbar_d"], B, s["qbar_d"])
        return finite_result("PSM.kinetic_energy", T, **s, g0=self.g0, parameters=self.parameters)

    def dissipated_power(self, qbar_d: Any) -> np.ndarray:
        """Power [W] (...,) that joint friction takes out of the arm at ``qbar_d`` (≥ 0)."""
        return self.actuation.dissipation(self._qbar(qbar_d, "qbar_d", what="PSM.dissipated_power", out=self._m))

    # ---- compensation (holding torque, feed-forward) --------------------------------------------
    def holding_forces(self, qbar: Any) -> np.ndarray:
        """What the motors supply to hold the arm still at ``qbar`` (..., 3) [N·m, N·m, N]:
        ``actuator_forces(q̄, 0, 0) = ḡ(q̄) + f_o`` — gravity, the joint offsets (the identified yaw
        offset is ≈ 0.95 N·m, as large as the yaw gravity torque) and every other static term of the
        friction model. :meth:`gravity` alone does not hold the identified arm."""
        q = self._qbar(qbar, what="PSM.holding_forces", out=self._m)
        zero = np.zeros(q.shape)
        return self.actuator_forces(q, zero, zero)

    def feedforward(self, qbar: Any, qbar_d: Any, qbar_dd: Any, *, velocity_scale: Any = None) -> np.ndarray:
        """Feed-forward efforts (..., 3) [N·m, N·m, N] of a commanded trajectory: :meth:`actuator_forces`
        with the Coulomb step ``f_c sign(q̄̇)`` replaced by the smooth ``f_c tanh(q̄̇ / v_s)``.

        ``velocity_scale`` ``v_s`` (3,) [rad/s, rad/s, m/s], > 0: default :data:`VELOCITY_SCALE`
        (0.02 rad/s, 0.02 rad/s, 0.002 m/s); at ``|q̄̇| = 2 v_s`` the term is 96 % of ``f_c``.
        """
        s = self._states("PSM.feedforward", self._m, qbar=qbar, qbar_d=qbar_d, qbar_dd=qbar_dd)
        vs = smooth_velocity_scale(velocity_scale, self.arm.units)
        qd = s["qbar_d"]
        fc = self.actuation.coulomb
        return self.actuator_forces(*s.values()) + fc * (np.tanh(qd / vs) - np.sign(qd))


#: Default velocity scale v_s of the smooth Coulomb term ``f_c tanh(q̄̇ / v_s)`` by joint unit (rad/s, m/s).
VELOCITY_SCALES = {"rad": 0.02, "m": 0.002}
#: ... for the Classic PSM's yaw, pitch, insertion (rad/s, rad/s, m/s).
VELOCITY_SCALE = (0.02, 0.02, 0.002)


def smooth_velocity_scale(velocity_scale: Any = None, units: Sequence[str] = ("rad", "rad", "m")) -> np.ndarray:
    """``velocity_scale`` (one per actuated joint) checked (> 0, finite; rad/s or m/s), or the defaults
    :data:`VELOCITY_SCALES` for the joints' ``units``."""
    default = tuple(VELOCITY_SCALES[u] for u in units)
    vs = as_float_array("velocity_scale", default if velocity_scale is None else velocity_scale, (len(units),))
    if np.any(vs <= 0):
        raise ValueError(f"velocity_scale must be > 0 per joint (rad/s, rad/s, m/s); got {vs.tolist()}")
    return vs
