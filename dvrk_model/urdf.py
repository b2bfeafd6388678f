"""URDF of the PSM without wrist, written from the one definition of the arm, in the dVRK's joint values.

Source: docs/model.md §3–§5 (DH rows, constraints, offsets), §14 (how Pinocchio reads mimic
joints), §11 (limits), §12–§13 (the tree, the linear parameters); the dVRK's joint
conventions: :mod:`dvrk_model.dvrk`. The tree is read from ``arm.bodies``
(:mod:`dvrk_model.model`): one link and one joint per body, nothing written down here.

Frames
------
``base_link``     the dVRK's PSM base frame (the controller's, = ``PSM*_base_link`` of
                  the dVRK URDFs): origin at the RCM.
``dh_frame_0``    the package's DH frame 0 (origin at the RCM, ``z_0`` the yaw axis), fixed
                  to ``base_link`` by the constant rotation ``X`` of :mod:`dvrk_model.dvrk`
                  (``p_base = X p_0``, no translation).
link ``<body>``   one per body, named as the body: ``L_k = T_0^{p(k)} Rot_z(θ_k) Trans_z(d_k)``,
                  body k's parent DH frame carried by body k's joint (θ_k, d_k of the DH row at
                  the current joint value), so the URDF joint's motion about/along the link's
                  ``z`` *is* the DH motion. Body k's DH frame is ``L_k N_k`` with the constant
                  ``N_k = Trans_x(a_k) Rot_x(α_k)`` (:func:`link_offsets`). The link frames are
                  not the DH frames: inertials and standard parameters go through that change
                  of frame (:func:`parameters_in_frame`).
``tool_tip``      fixed on the link of body ``TOOL_BODY`` at ``N``: the DH tool frame (tip position,
                  ``z`` along the shaft).
``rcm``           fixed on that body's parent link at ``N · Trans_z(b cos γ)``: the point
                  ``p_4 + (b cos γ) z_4`` that the parallelogram keeps at the base origin (docs/model.md §4).

Joints and their values
-----------------------
The joint of the body that each actuated joint drives first (the first body whose coupling
is the unit vector e_j: ``yaw_link``, ``pitch_back``, ``insertion``) is named after that
actuated joint (``yaw``, ``pitch``, ``insertion``: the names of the dVRK's ``PSM.json`` and
current URDFs; ``names="outer"`` gives ``outer_yaw``, ``outer_pitch``, ``outer_insertion``). Its
value is the dVRK's measured joint value ``u`` (``measured_js``: rad, rad, m)::

    u = S (q̄ − s),   q̄ = S u + s,   S = diag(−1, −1, +1),   s = (0, 0, −(0.4318 − 0.4162))

(Large Needle Driver; :func:`dvrk_model.dvrk.affine_map`). So the yaw and pitch joints turn
about ``−z`` (axis ``0 0 -1``), and the insertion shift is in the insertion joint's origin.
Every other coupled body k (``A_k = a e_j``) is a ``<mimic>`` joint named ``<body>_joint``
(``outer_<body>`` with ``names="outer"``), axis ``+z``, with
``value = multiplier · u_j + offset``, ``multiplier = a S_jj``, ``offset = 0``; a body fixed
to its parent (``A_k = 0``) is a ``fixed`` joint. In every case the joint's origin holds the
DH row at URDF zero (all values 0, i.e. q̄ = s): ``Rot_z(θ_k + q_k⁰) Trans_z(d_k)`` or
``Rot_z(θ_k) Trans_z(d_k + q_k⁰)`` after the parent's ``N``, with ``q⁰ = A s + c``. Hence:

- read with mimic joints (Pinocchio ``mimic=True``, yourdfpy): ``nq = 3``, configuration ``u``;
- read without (the tag ignored): one joint per coupled body, with value
  ``u_k = σ_k (q_k − q_k⁰) = (A_u)_k · u``, ``σ_k`` the axis sign (``S_jj`` for a driving joint,
  +1 for a mimic), ``A_u = diag(σ) A S`` the matrix of multipliers (:class:`JointLayout`).

Efforts follow the values: ``τ_u = S τ̄`` (and ``σ_k τ_k`` for tree joint k), so the power
is the same. Mimic joints are ``revolute`` or ``prismatic``, never ``continuous`` (Pinocchio
4.1 refuses continuous mimic joints, docs/model.md §14), and are visited after the joint they mimic:
Pinocchio visits the child joints of a link in the order of their names, so a mimic joint
whose name sorts before its driving joint's, on a sibling branch, is refused —
:func:`joint_layout` raises ``ValueError`` for such a tree.

Limits, dynamics
----------------
Position limits: ``arm.limits`` mapped to ``u`` (the dVRK's: yaw ±1.588 rad, pitch
±0.925025 rad, insertion [0, 0.24] m for the default arm), written rounded to
:data:`LIMIT_DECIMALS` decimals (so the float noise of 0.4318 − 0.4162 does not show as
``3.5e-18``); efforts ``arm.limits.effort``; velocities :data:`DEFAULT_VELOCITY`. A mimic joint
gets the image of its driver's range (``multiplier · [lower, upper]``), velocity and effort
scaled by ``|multiplier|``. Each driving joint carries
``<dynamics damping="viscous" friction="coulomb"/>`` from ``arm.actuation`` (N·m·s/rad or
N·s/m; N·m or N: the URDF value has the scale of q̄, so the numbers are unchanged).
What URDF cannot carry: the constant ``offset`` of each joint's friction model, the rotor
``armature`` (URDF has no element for either; both are recorded in the header comment) and
gravity (the model's ``g0`` is recorded there too: in ``base_link`` it is ``X g0``). Pinocchio
4.1 reads ``damping`` and ``friction`` into ``model.damping`` and ``model.friction`` (none of its
dynamics algorithms uses them); it never reads an armature from URDF (``model.armature`` stays
zero; its MJCF parser reads MuJoCo's ``armature`` attribute), though ``rnea`` and ``crba`` add
``model.armature`` once it is set by hand — :mod:`dvrk_model.check` does that.

Inertials: body k's mass, centre of mass and inertia about it (given in its DH frame) are
written in ``L_k``: ``c_L = t_N + R_N c``, ``I_L = R_N I R_Nᵀ`` (inertial origin at the centre
of mass, no rotation). Visual and collision shapes are cylinders of radius 0.02 m from the
parent's origin to the body's (the tool shaft of the tool's length on the tool body, a
0.1 m stage on another sliding body); they carry no dynamics. Floats are written with
``repr`` (round-trip exact); the same model always gives the same bytes.

Command line::

    python -m dvrk_model.urdf -o psm.urdf [--params FILE] [--bodies dvrk|notes] [--names dvrk|outer]

>>> from dvrk_model import PSM
>>> text = urdf_string(PSM())
>>> '<joint name="pitch_bottom_joint" type="revolute">' in text
True
>>> '<mimic joint="pitch" multiplier="1.0" offset="0.0" />' in text
True
>>> [j.name for j in joint_layout(PSM(), names="outer").joints][:3]
['outer_yaw', 'outer_pitch', 'outer_pitch_bottom']
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ._cli import OneLineParser, add_arm_arguments, arm_from_args, checked_output
from ._io import atomic_write_text
from .dh import dh_transforms
from .model import BODY_SETS
from . import dvrk
from .arm import Geometry
from .psm import PSM
from .se3 import rot, trans

__all__ = [
    "urdf_string", "write_urdf", "rpy_from_matrix", "matrix_from_rpy", "joint_layout", "link_offsets",
    "parameters_in_frame", "parameter_frame_matrix", "link_parameters", "UrdfJoint", "JointLayout",
    "NAME_SETS", "BASE_LINK", "FRAME0_LINK", "TOOL_TIP", "RCM_FRAME", "DEFAULT_VELOCITY", "LIMIT_DECIMALS",
    "ROBOT_NAME", "main",
]

ROBOT_NAME = "dvrk_psm"
BASE_LINK = "base_link"
FRAME0_LINK = "dh_frame_0"
TOOL_TIP = "tool_tip"
RCM_FRAME = "rcm"
#: Joint name sets: ``"dvrk"`` (yaw, pitch, insertion; mimics ``<body>_joint``) or ``"outer"``
#: (outer_yaw, outer_pitch, outer_insertion; mimics ``outer_<body>``).
NAME_SETS = ("dvrk", "outer")

# Velocity limits (rad/s, rad/s, m/s), q̄ order: representative dVRK PSM values (not in docs/model.md; URDF requires one).
DEFAULT_VELOCITY = (1.0, 1.0, 0.2)
LIMIT_DECIMALS = 12       # position limits are written rounded to 1e-12 rad or m
VISUAL_RADIUS = 0.02      # m, as the cylinders of docs/model.md §13
_MIN_SEGMENT = 1e-9       # m: a shorter segment gets no cylinder
_LOCK = 1e-12             # |cos pitch| below which an rpy decomposition is treated as gimbal-locked


def matrix_from_rpy(rpy: Sequence[float]) -> np.ndarray:
    """URDF's rotation ``R = Rot_z(yaw) Rot_y(pitch) Rot_x(roll)`` (3, 3) from ``(roll, pitch, yaw)`` [rad]."""
    r, p, y = (float(v) for v in rpy)
    return (rot("z", y) @ rot("y", p) @ rot("x", r))[:3, :3]


def rpy_from_matrix(R: Any) -> tuple[float, float, float]:
    """``(roll, pitch, yaw)`` [rad] with ``matrix_from_rpy(rpy) == R`` (to rounding), pitch in [−π/2, π/2].

    At gimbal lock (``|cos pitch| < 1e-12``) yaw is set to 0 and roll carries the
    whole rotation about the locked axis.

    >>> R = matrix_from_rpy((0.3, -1.2, 2.5))
    >>> bool(np.allclose(rpy_from_matrix(R), (0.3, -1.2, 2.5), rtol=0, atol=1e-14))
    True
    """
    R = np.asarray(R, dtype=float)
    cp = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cp)
    if cp > _LOCK:
        return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])
    if R[2, 0] < 0:   # pitch = +π/2: R = Ry(π/2) Rx(roll), R01 = sin roll, R02 = cos roll
        return math.atan2(R[0, 1], R[0, 2]), pitch, 0.0
    return math.atan2(-R[0, 1], -R[0, 2]), pitch, 0.0


def _fmt(x: float) -> str:
    """Full-precision, round-trip exact float text; −0.0 written as 0.0."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"URDF value must be finite; got {x}")
    return repr(x + 0.0) if x != 0 else "0.0"


def _vec(v: Sequence[float]) -> str:
    return " ".join(_fmt(x) for x in v)


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    ET.SubElement(parent, "origin", xyz=_vec(T[:3, 3]), rpy=_vec(rpy_from_matrix(T[:3, :3])))


# ---- standard parameters under a change of frame (docs/model.md §10) ----------------------------------
def parameter_frame_matrix(T: Any) -> np.ndarray:
    """The 10×10 matrix Φ with ``π_A = Φ π_B`` for a body whose frame B has pose ``T`` (4, 4) in frame A.

    π in docs/model.md §10's order ``(m, h_x, h_y, h_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)``, h = m c the
    first moment and I the inertia about the frame's origin. With ``T = (R, p)`` (``x_A = R x_B + p``)
    and ``c_A = R c_B + p``, the parallel-axis theorem about both origins gives, linearly in π_B::

        m_A = m,    h_A = R h + m p,
        I_A = R I Rᵀ + 2 (pᵀ R h) 𝟙 − (R h) pᵀ − p (R h)ᵀ + m (pᵀp 𝟙 − p pᵀ)

    (``I_A = R I_C Rᵀ + m (c_Aᵀc_A 𝟙 − c_A c_Aᵀ)`` with ``I_C = I − m (cᵀc 𝟙 − c cᵀ)`` expanded: the
    m|c|² terms cancel, leaving terms linear in h and m).
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"T must be a 4×4 homogeneous transform; got shape {T.shape}")
    R, p = T[:3, :3], T[:3, 3]
    sym = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))   # I6 order: xx, xy, xz, yy, yz, zz
    E = np.zeros((6, 3, 3))                                   # basis of symmetric matrices for I6
    for i, (a, b) in enumerate(sym):
        E[i, a, b] = E[i, b, a] = 1.0
    Phi = np.zeros((10, 10))
    Phi[0, 0] = 1.0
    Phi[1:4, 0], Phi[1:4, 1:4] = p, R
    # I_A as a linear function of (m, h, I6): columns = I_A of each unit parameter, read at `sym`
    Pm = float(p @ p) * np.eye(3) - np.outer(p, p)
    Phi[4:, 0] = [Pm[a, b] for a, b in sym]
    for i in range(3):
        Rh = R[:, i]
        Ih = 2.0 * float(p @ Rh) * np.eye(3) - np.outer(Rh, p) - np.outer(p, Rh)
        Phi[4:, 1 + i] = [Ih[a, b] for a, b in sym]
    for i in range(6):
        Ii = R @ E[i] @ R.T
        Phi[4:, 4 + i] = [Ii[a, b] for a, b in sym]
    return Phi


def parameters_in_frame(pi: Any, T: Any) -> np.ndarray:
    """Standard parameters ``pi`` (..., 10) of a body given in frame B, expressed in frame A (..., 10).

    ``T`` (4, 4) is the pose of B in A. See :func:`parameter_frame_matrix`.

    >>> from dvrk_model.links import LinkInertial
    >>> link = LinkInertial(2.0, [0.1, 0.0, 0.0], np.diag([0.01, 0.02, 0.02]))
    >>> pi_A = parameters_in_frame(link.parameters, trans(0.0, 0.5, 0.0))   # B 0.5 m along y_A
    >>> np.round(pi_A[:4], 12).tolist()                                     # m, m c_A
    [2.0, 0.2, 1.0, 0.0]
    """
    return np.asarray(pi, dtype=float) @ parameter_frame_matrix(T).T


# ---- the layout of the tree in URDF ---------------------------------------------------------
@dataclass(frozen=True)
class UrdfJoint:
    """The URDF joint of one body (parent link → the body's link).

    ``kind`` ``"revolute"``, ``"prismatic"`` or ``"fixed"``; ``sign`` σ of the axis ``(0, 0, σ)``;
    ``zero`` the body's joint variable q_k [rad or m] at URDF zero; ``mimic`` the joint it mimics
    (``None`` for a driving or fixed joint) with ``multiplier``; ``coupling`` (3,) the row of
    ``A_u``: its value in the reading without mimic is ``coupling · u``; ``actuated`` the index j
    of the actuated joint it is named after (driving joints only).
    """

    body: str
    name: str
    kind: str
    parent_link: str
    sign: float
    zero: float
    mimic: str | None
    multiplier: float
    coupling: tuple[float, ...]
    actuated: int | None


@dataclass(frozen=True, eq=False)
class JointLayout:
    """How the arm's bodies are written as URDF joints, and the maps between q̄ and URDF values.

    ``joints``: one :class:`UrdfJoint` per body, in body order; ``actuated``: the names of the
    driving joints in q̄ order; ``signs`` S (3,) and ``shift`` s (3,) of ``q̄ = S u + s``.
    """

    joints: tuple[UrdfJoint, ...]
    actuated: tuple[str, ...]
    signs: np.ndarray
    shift: np.ndarray

    @property
    def A_u(self) -> np.ndarray:
        """(n, 3) multipliers: body k's value without mimic is ``A_u[k] · u`` (zero row: fixed body)."""
        return np.array([j.coupling for j in self.joints], dtype=float)

    @property
    def sigma(self) -> np.ndarray:
        """(n,) axis signs σ_k: tree joint value ``u_k = σ_k (q_k − q_k⁰)``, effort ``σ_k τ_k``."""
        return np.array([j.sign for j in self.joints], dtype=float)

    @property
    def moving(self) -> tuple[int, ...]:
        """Indices of the bodies with a moving (non-fixed) joint: the joints of the reading without mimic."""
        return tuple(k for k, j in enumerate(self.joints) if j.kind != "fixed")

    def to_urdf(self, qbar: Any) -> np.ndarray:
        """URDF values (= the dVRK's joint values) of the driving joints (..., 3) at q̄ (..., 3): ``S (q̄ − s)``."""
        return (np.asarray(qbar, dtype=float) - self.shift) * self.signs

    def rates_to_urdf(self, qbar_rate: Any) -> np.ndarray:
        """Velocities or accelerations (..., 3): ``S q̄̇``."""
        return np.asarray(qbar_rate, dtype=float) * self.signs

    def from_urdf(self, u: Any) -> np.ndarray:
        """q̄ (..., 3) from the driving joints' URDF values ``u`` (..., 3): ``S u + s``."""
        return np.asarray(u, dtype=float) * self.signs + self.shift


def _single_coupling(body: Any) -> tuple[int, int] | None:
    """``(j, a)`` if the body's coupling is ``a e_j`` (a ≠ 0), None if zero; ValueError otherwise."""
    nz = [(j, c) for j, c in enumerate(body.coupling) if c != 0]
    if not nz:
        return None
    if len(nz) > 1:
        raise ValueError(f"body {body.name!r}: coupling {tuple(body.coupling)} drives it from {len(nz)} actuated "
                         "joints; a URDF <mimic> joint follows one joint")
    return nz[0]


def joint_layout(arm: PSM, names: str = "dvrk", tool: str | None = None) -> JointLayout:
    """The URDF joints of ``arm``'s bodies (see the module docstring) for joint names ``names``.

    ``tool``: the dVRK tool whose length sets the insertion shift (default the Large Needle Driver).
    Raises ``ValueError`` if a body is coupled to more than one actuated joint, if an actuated
    joint has no body with coupling e_j, if a coupled body comes before its driving body, or if
    Pinocchio would visit a mimic joint before the joint it mimics (sibling joints are visited in
    name order).
    """
    if names not in NAME_SETS:
        raise ValueError(f"names must be one of {', '.join(map(repr, NAME_SETS))}; got {names!r}")
    ACTUATED, N_ACTUATED = arm.joint_names, len(arm.joint_names)
    S, s = dvrk.affine_map(tool, arm=arm)
    S = np.diag(S).astype(float)
    bodies = arm.bodies
    coupled = [_single_coupling(b) for b in bodies]
    driver: dict[int, int] = {}
    for k, c in enumerate(coupled):
        if c is not None and c[1] == 1 and c[0] not in driver:
            driver[c[0]] = k
    missing = [ACTUATED[j] for j in range(N_ACTUATED) if j not in driver]
    if missing:
        raise ValueError(f"no body is driven by {', '.join(missing)} alone (coupling e_j): the URDF joint "
                         "named after it needs one")
    actuated = tuple(f"outer_{a}" if names == "outer" else a for a in ACTUATED)
    q0 = arm.joint_map(s)
    out = []
    for k, (b, c) in enumerate(zip(bodies, coupled)):
        parent_link = FRAME0_LINK if b.parent < 0 else bodies[b.parent].name
        kind = "fixed" if c is None else "prismatic" if b.joint == "P" else "revolute"
        if c is None:
            out.append(UrdfJoint(b.name, f"{b.name}_joint" if names == "dvrk" else f"outer_{b.name}", kind,
                                 parent_link, 1.0, float(q0[k]), None, 0.0, (0.0,) * N_ACTUATED, None))
            continue
        j, a = c
        if driver[j] == k:
            e = [0.0] * N_ACTUATED
            e[j] = 1.0
            out.append(UrdfJoint(b.name, actuated[j], kind, parent_link, float(S[j]), float(q0[k]), None, 0.0,
                                 tuple(e), j))
            continue
        if k < driver[j]:
            raise ValueError(f"body {b.name!r} (coupled to {ACTUATED[j]}) comes before {bodies[driver[j]].name!r}, "
                             f"the body {ACTUATED[j]} drives first: a mimic joint must come after the joint it mimics")
        mult = float(a * S[j])
        e = [0.0] * N_ACTUATED
        e[j] = mult
        name = f"{b.name}_joint" if names == "dvrk" else f"outer_{b.name}"
        out.append(UrdfJoint(b.name, name, kind, parent_link, 1.0, float(q0[k]), actuated[j], mult, tuple(e), None))
    layout = JointLayout(tuple(out), actuated, S, np.asarray(s, dtype=float))
    _check_visit_order(layout)
    return layout


def _check_visit_order(layout: JointLayout) -> None:
    """ValueError if a depth-first visit from the base, children in name order (urdfdom's, which
    Pinocchio follows), reaches a mimic joint before the joint it mimics."""
    children: dict[str, list[UrdfJoint]] = {}
    for j in layout.joints:
        children.setdefault(j.parent_link, []).append(j)
    seen: set[str] = set()
    order: list[UrdfJoint] = []

    def visit(link: str) -> None:
        for j in sorted(children.get(link, []), key=lambda j: j.name):
            order.append(j)
            visit(j.body)

    visit(FRAME0_LINK)
    for j in order:
        if j.mimic is not None and j.mimic not in seen:
            raise ValueError(f"joint {j.name!r} mimics {j.mimic!r}, but Pinocchio would reach it first (it visits "
                             "sibling joints in name order): rename the body or hang it elsewhere")
        seen.add(j.name)


def link_offsets(arm: PSM) -> np.ndarray:
    """``N_k = Trans_x(a_k) Rot_x(α_k)`` (n, 4, 4): body k's DH frame in its URDF link frame ``L_k``."""
    rows = arm.tree_model.tree.rows
    n = len(rows)
    return dh_transforms(np.column_stack([np.zeros(n), np.zeros(n), [r.a for r in rows], [r.alpha for r in rows]]))


def _joint_origins(arm: PSM, layout: JointLayout) -> tuple[np.ndarray, np.ndarray]:
    """Body k's joint origin (n, 4, 4), from its parent link's frame to ``L_k`` at URDF zero, and the d (n,) in it."""
    N = link_offsets(arm)
    rows = arm.tree_model.tree.rows
    out, ds = [], []
    for k, (b, j) in enumerate(zip(arm.bodies, layout.joints)):
        r = rows[k]
        th, d = (r.theta + j.zero, r.d) if r.joint == "R" else (r.theta, r.d + j.zero)
        out.append((np.eye(4) if b.parent < 0 else N[b.parent]) @ rot("z", th) @ trans(z=d))
        ds.append(d)
    return np.array(out), np.array(ds)


def link_parameters(arm: PSM) -> np.ndarray:
    """Each body's standard parameters (n, 10) in its URDF link frame ``L_k`` (docs/model.md §10 order, about L_k's origin)."""
    N = link_offsets(arm)
    return np.array([parameters_in_frame(pi, Nk) for pi, Nk in zip(arm.tree_model.parameters, N)])


# ---- writing --------------------------------------------------------------------------------
def _limit(x: float) -> str:
    return _fmt(round(float(x), LIMIT_DECIMALS))


def urdf_string(arm: PSM | None = None, *, names: str = "dvrk", velocity: Sequence[float] = DEFAULT_VELOCITY,
                robot_name: str = ROBOT_NAME, tool: str | None = None) -> str:
    """The URDF (XML text) of ``arm`` (default :class:`~dvrk_model.PSM`: the dVRK bodies, docs/model.md §13 parameters).

    ``names``: ``"dvrk"`` or ``"outer"`` (:data:`NAME_SETS`); ``velocity``: velocity limits of the
    actuated joints (rad/s, rad/s, m/s); ``tool``: the dVRK tool (insertion shift, drawn shaft).
    Deterministic: the same model gives the same text.
    """
    arm = PSM(backend="newton-euler") if arm is None else arm    # the URDF does not depend on the backend
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    N_ACTUATED = len(arm.joint_names)
    if velocity is DEFAULT_VELOCITY:
        velocity = default_velocity(arm)
    vel = np.asarray(velocity, dtype=float)
    if vel.shape != (N_ACTUATED,) or not np.all(np.isfinite(vel)) or np.any(vel <= 0):
        raise ValueError(f"velocity must be {N_ACTUATED} positive finite limits (rad/s, rad/s, m/s); got {velocity!r}")
    layout = joint_layout(arm, names, tool)
    has_tool = arm.arm.default_instrument is not None or tool is not None or arm.tool_length is not None
    tool_length = dvrk.tool_length_of(tool, arm=arm) if has_tool else arm.arm.stage_range
    g = arm.geometry
    N = link_offsets(arm)
    origins, d_zero = _joint_origins(arm, layout)
    lim = arm.limits
    lo_u, hi_u = np.sort(np.stack([layout.to_urdf(lim.lower), layout.to_urdf(lim.upper)]), axis=0)
    act = arm.actuation
    X4 = np.eye(4)
    X4[:3, :3] = np.asarray(arm.arm.controller.base_rotation, dtype=float)
    if isinstance(g, Geometry):
        geometry = (f"b={_fmt(g.b)} m, e={_fmt(g.e)} m, sigma={_fmt(g.sigma)} rad, gamma={_fmt(g.gamma)} rad")
    else:
        geometry = ", ".join(f"{k}={_fmt(v)}" for k, v in g.values().items())
    units = dict(zip(arm.joint_names, arm.arm.units))
    joint_map = ", ".join(
        f"{name} = {'-' if S < 0 else ''}qbar{j + 1}"
        + (f" {'+' if -S * sh >= 0 else '-'} {_fmt(abs(S * sh))} {units[arm.joint_names[j]]}" if sh else "")
        for j, (name, S, sh) in enumerate(zip(arm.arm.controller.joint_names, layout.signs, layout.shift)))
    dvrk_arm = arm.arm.generation is not None
    base = "the dVRK PSM base frame" if dvrk_arm else "the controller's base frame"
    if arm.rcm_index is not None:
        base += " (origin at the RCM)"
    values = "the dVRK's measured joint values" if dvrk_arm else "the controller's joint values"

    from . import friction as _friction

    note = _friction.not_carried_note("URDF", act.extra)       # every extra term: URDF has damping and friction only
    if note:
        import warnings

        warnings.warn(note, stacklevel=2)
    robot = ET.Element("robot", name=robot_name)
    robot.append(ET.Comment(
        " Generated by `python -m dvrk_model.urdf` from dvrk_model.PSM; do not edit. "
        f"Bodies: {arm.body_set} ({arm.n}). Geometry {geometry}. {BASE_LINK} = {base}; {FRAME0_LINK} = "
        f"DH frame 0. Joint values = {values} ({joint_map}). Gravity is not part of URDF: the model uses g0 = ({_vec(arm.g0)}) "
        f"m/s^2 in {FRAME0_LINK}, ({_vec(X4[:3, :3] @ arm.g0)}) in {BASE_LINK}. Friction offset and armature "
        f"are not in URDF: offset ({_vec(act.offset)}), armature ({_vec(act.armature)}). " + (f"{note}. " if note else "")))
    material = ET.SubElement(robot, "material", name="psm_grey")
    ET.SubElement(material, "color", rgba="0.7 0.7 0.75 1.0")

    ET.SubElement(robot, "link", name=BASE_LINK)
    ET.SubElement(robot, "link", name=FRAME0_LINK)
    for k in range(arm.n):
        _link(robot, arm, k, N[k], d_zero[k], tool_length)

    _fixed(robot, f"{FRAME0_LINK}_joint", BASE_LINK, FRAME0_LINK, X4)
    for k, j in enumerate(layout.joints):
        joint = ET.SubElement(robot, "joint", name=j.name, type=j.kind)
        _origin(joint, origins[k])
        ET.SubElement(joint, "parent", link=j.parent_link)
        ET.SubElement(joint, "child", link=j.body)
        if j.kind == "fixed":
            continue
        ET.SubElement(joint, "axis", xyz=f"0.0 0.0 {_fmt(j.sign)}")
        if j.mimic is None:
            i = j.actuated
            ET.SubElement(joint, "limit", lower=_limit(lo_u[i]), upper=_limit(hi_u[i]),
                          effort=_fmt(lim.effort[i]), velocity=_fmt(vel[i]))
            ET.SubElement(joint, "dynamics", damping=_fmt(act.viscous[i]), friction=_fmt(act.coulomb[i]))
        else:
            i = layout.actuated.index(j.mimic)
            lo, hi = sorted((j.multiplier * lo_u[i], j.multiplier * hi_u[i]))
            ET.SubElement(joint, "limit", lower=_limit(lo), upper=_limit(hi),
                          effort=_fmt(abs(j.multiplier) * lim.effort[i]), velocity=_fmt(abs(j.multiplier) * vel[i]))
            ET.SubElement(joint, "mimic", joint=j.mimic, multiplier=_fmt(j.multiplier), offset="0.0")

    TOOL_BODY = arm.tool_index
    tool_body = arm.bodies[TOOL_BODY]
    _fixed(robot, f"{TOOL_TIP}_joint", tool_body.name, TOOL_TIP, N[TOOL_BODY], frame=True)
    if arm.rcm_index is not None:
        k = arm.rcm_index
        _fixed(robot, f"{RCM_FRAME}_joint", arm.bodies[k].name, RCM_FRAME,
               N[k] @ trans(z=arm.arm.rcm_distance(arm.geometry)), frame=True)

    ET.indent(robot, space="  ")
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def _link(robot: ET.Element, arm: PSM, k: int, Nk: np.ndarray, d_zero: float, tool_length: float) -> None:
    """Body k's link in frame ``L_k``: inertial mapped from its DH frame through ``N_k``, plus a cylinder."""
    body = arm.bodies[k]
    link = ET.SubElement(robot, "link", name=body.name)
    li = arm.links[k]
    R, t = Nk[:3, :3], Nk[:3, 3]
    com = t + R @ li.com
    I = R @ li.inertia @ R.T
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_vec(com), rpy="0.0 0.0 0.0")
    ET.SubElement(inertial, "mass", value=_fmt(li.mass))
    ET.SubElement(inertial, "inertia", ixx=_fmt(I[0, 0]), ixy=_fmt(I[0, 1]), ixz=_fmt(I[0, 2]),
                  iyy=_fmt(I[1, 1]), iyz=_fmt(I[1, 2]), izz=_fmt(I[2, 2]))
    if body.joint == "P":
        length = tool_length if k == arm.tool_index else arm.arm.stage_range
        start, end = t - length * Nk[:3, 2], t
    else:
        start, end = np.array([0.0, 0.0, -d_zero]), t      # the parent's origin O_p, in L_k, to O_k
    if float(np.linalg.norm(end - start)) < _MIN_SEGMENT:
        return
    for tag in ("visual", "collision"):
        shape = ET.SubElement(link, tag)
        _cylinder(shape, start, end, with_material=tag == "visual")


def _cylinder(parent: ET.Element, start: np.ndarray, end: np.ndarray, with_material: bool) -> None:
    axis = end - start
    length = float(np.linalg.norm(axis))
    u = axis / length
    # Rot_z(yaw) Rot_y(pitch) maps the cylinder's z axis onto u.
    rpy = (0.0, math.atan2(math.hypot(u[0], u[1]), u[2]), math.atan2(u[1], u[0]))
    ET.SubElement(parent, "origin", xyz=_vec((start + end) / 2), rpy=_vec(rpy))
    geometry = ET.SubElement(parent, "geometry")
    ET.SubElement(geometry, "cylinder", radius=_fmt(VISUAL_RADIUS), length=_fmt(length))
    if with_material:
        ET.SubElement(parent, "material", name="psm_grey")


def _fixed(robot: ET.Element, name: str, parent: str, child: str, T: np.ndarray, frame: bool = False) -> None:
    if frame:
        ET.SubElement(robot, "link", name=child)
    joint = ET.SubElement(robot, "joint", name=name, type="fixed")
    _origin(joint, T)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)


def default_velocity(arm: PSM) -> tuple[float, ...]:
    """The velocity limits :func:`urdf_string` writes by default: :data:`DEFAULT_VELOCITY` for a three-joint
    arm, else its revolute (rad/s) or prismatic (m/s) entry per joint."""
    units = arm.arm.units
    if len(units) == len(DEFAULT_VELOCITY):
        return tuple(DEFAULT_VELOCITY)
    return tuple(DEFAULT_VELOCITY[2] if u == "m" else DEFAULT_VELOCITY[0] for u in units)


def write_urdf(path: str | Path, arm: PSM | None = None, **kwargs: Any) -> Path:
    """Write :func:`urdf_string` of ``arm`` to ``path`` atomically (no partial file on failure)."""
    return atomic_write_text(path, urdf_string(arm, **kwargs))


def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.urdf -o PATH [--params FILE] [--bodies B] [--names N]``: write the URDF; exit 2 on bad input."""
    parser = OneLineParser(prog="python -m dvrk_model.urdf",
                           description="Write the URDF (with mimic joints, in the dVRK's joint values) of the "
                                       "dVRK PSM without wrist.")
    parser.add_argument("-o", "--output", required=True, help="URDF file to write (atomically)")
    add_arm_arguments(parser)
    parser.add_argument("--bodies", choices=BODY_SETS, default=None,
                        help="body set of the default arm: dvrk (default, the real mechanism) or notes (5 links)")
    parser.add_argument("--names", choices=NAME_SETS, default="dvrk",
                        help="joint names: dvrk (yaw, pitch, insertion; default) or outer (outer_yaw, ...)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help (0) or a bad argument (2): return the code, as main() promises
        return int(exc.code or 0)
    try:
        if args.params and args.bodies:
            raise ValueError("--bodies cannot be combined with --params (the file describes the arm)")
        if args.arm and args.bodies:
            raise ValueError("--bodies cannot be combined with --arm (use --arm notes for the notes' chain)")
        checked_output(args.output, inputs=[args.params] if args.params else [])
        arm = arm_from_args(args, backend="newton-euler", bodies=args.bodies)
        path = write_urdf(args.output, arm, names=args.names, tool=args.tool)
    except (ValueError, OSError, RuntimeError) as exc:     # RuntimeError: e.g. a stale generated module
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
