"""MJCF (MuJoCo) model of the PSM without wrist whose dynamics equal the package's: the folded polar tree.

Source: SPEC.md §5–§6 (home offsets; the polar R-R-P chain with the same tool pose), §8
and §12–§13 (reduced dynamics of the tree; bodies that move alike share parameters), §10
(how MuJoCo reads the URDF); the dVRK's conventions: :mod:`dvrk_model.dvrk`. The arm is
read from ``arm.bodies``, ``arm.links``, ``arm.limits``, ``arm.actuation`` (the one
definition, :mod:`dvrk_model.model`); nothing is written down here.

Frames, joints, actuators
-------------------------
MuJoCo's world is ``base_link``, the dVRK PSM base frame (origin at the RCM, ``z`` up with
the default gravity); the package's DH frame 0 is the site ``dh_frame_0`` (rotation ``X``),
gravity is ``X g0``. Joints ``yaw``, ``pitch``, ``insertion`` take the dVRK's values
``u = S (q̄ − s)`` (as the URDF's); their ``ref`` is the home pose (``qpos0`` = q̄ = 0,
insertion 0.0156 m), ranges are ``arm.limits`` in those values. Sites ``tool_tip`` (DH tool
frame T_0^5: ``X · PSM.fk(q̄)`` in the world) and ``rcm`` (on the tool holder, at the RCM).
Three ``<motor>`` actuators, gear 1, ``ctrlrange`` = ``forcerange`` = ± the effort limits:
zero control is zero joint force, and ``ctrl = S τ̄`` (:func:`dvrk_model.dvrk.efforts_to_dvrk`).

The problem (measured)
----------------------
MuJoCo reads ``urdf/psm.urdf`` and turns each ``<mimic>`` into a joint equality, which it
enforces softly: the constraint force is regularised by ``R = (1 − d)/d · Ã`` with impedance
``d ≤ 0.9999`` (mjMAXIMP), so every equality yields in proportion to the force it carries.
In the URDF the heavy tool holder and the insertion hang on mimic joints (pitch_end below
pitch_bottom below pitch_back), so the equalities carry the tool's inertial forces. Measured
on 50 random states within the limits (|q̄̇| ≤ 1 rad/s, 0.2 m/s), MuJoCo 4.0.1, relative error
``|Δq̄̈|∞ / max(|q̄̈|∞, 1)`` against :meth:`PSM.forward_dynamics`, rigid body (no friction), on
the representative arm (``links="representative"``) and, in brackets where measured, the default
identified arm:

=========================================================  ====================  ===============  ================
formulation                                                qacc rel. max         coupled joints'  drift of the
                                                           (median)              qacc violation   equalities, 2 s
=========================================================  ====================  ===============  ================
URDF read by MuJoCo (solref 0.02, solimp 0.9/0.95)          7 (3.5) [33 (14)]     390 [150] rad/s² 0.11 [0.05] rad
URDF, stiffest (solref 0.004 = 2·timestep, solimp 0.9999)   16 (9.2) [19 (10)]    2.4 [2.1] rad/s² 4e-5 [9e-6] rad
URDF, stiffest, solver tolerance 1e-12, 1000 iterations     16 (9.2) [19 (10)]    2.4 [2.1] rad/s² 4e-5 [9e-6] rad
MJCF ``coupled``: polar tree + equalities, MuJoCo defaults  0.11 (0.047) [0.42]   9.9 [11] rad/s²  3e-5 [9e-6] rad
MJCF ``coupled``, stiffest (:data:`EQUALITY_SOLREF`/…IMP)   1.2e-4 (5e-5) [4e-4]  0.01 rad/s²      9e-10 [3e-10] rad
MJCF ``folded`` (default)                                   3e-14 (1e-14) [5e-14] — (none)         0 (none)
=========================================================  ====================  ===============  ================

(Drift: largest ``|y − a1 (x − x0)|`` over a 2 s zero-torque run without gravity at MuJoCo's
default 2 ms step, from a state that stays within the limits; mass matrices and bias forces
projected on the actuated joints agree to 1e-15 in every row: the whole difference is the
constraints. With the identified friction, on the states where MuJoCo's dry friction is
saturated, ``coupled`` stiffest reaches 1.2e-5.) Stiffer settings cut the violation but not
the error: the residual violation sits on joints that carry the tool's inertia. Keeping
only light leaf bodies on equalities (``coupled``) gains five orders of magnitude; no setting
reaches 1e-6, because MuJoCo's impedance cannot exceed 0.9999.

The formulation: fold the tree onto the polar chain
---------------------------------------------------
Only kinetic and potential energy enter the equations of motion, so any set of physically
valid bodies on a 3-joint tree whose total T(q̄, q̄̇) and U(q̄) equal the arm's (U up to a
constant) has exactly the arm's B̄, C̄, ḡ (the base-parameter argument of SPEC §13, made
with whole bodies). The tree is the polar R-R-P chain of SPEC §6, whose frames move like
the tool: three *carriers* turning about the yaw axis, turning about the pitch axis
through the RCM, and sliding along the tool axis. :func:`fold` compares every body's
motion (its DH frame on 25 poses) with the carriers' and places it as one of:

- ``rigid``: it moves with a carrier (yaw_link; pitch_end, pitch_front; insertion);
- ``moved``: it moves like a carrier up to a constant translation in space — same
  velocities, U shifted by a constant — so it is written translated by it (pitch_back turns
  about P1, the carrier about the RCM; both on the yaw axis, 0.516 m apart);
- ``reflected``: it moves like the point reflection of a carrier's body (insertion_stage
  moves −q̄3 along the tool axis through the fixed RCM): its mirrored mass distribution on
  the carrier has velocities −v, the same T, and U negated, which ``gravcomp = 2`` restores
  (a weight of −m g);
- ``rotation`` + ``translation``: it keeps one carrier's orientation while a point of it
  follows another (pitch_bottom and pitch_top translate with the parallelogram): its mass
  distribution turning with the yaw carrier plus its mass as a point on the pitch carrier.
  T splits so only when the cross term ``a · (ω × h̃)`` vanishes (``a`` the point's
  velocity, ``h̃`` the first moment about it), i.e. the body's CoM lies in the plane through
  its link line and the pitch axis (no offset across the link within the parallelogram's
  plane) — true of the representative cylinders and of the identified default parameters
  (identified with that first moment constrained to zero), verified numerically;
- ``coupled``: anything else keeps its own joint on a carrier, held by a joint equality
  (``polycoef``, :data:`EQUALITY_SOLREF`, :data:`EQUALITY_SOLIMP`), like the URDF's mimic.

Every MuJoCo body is a real mass distribution (a body moved, mirrored, or a point mass);
the total mass is larger than the arm's (a translating link counts twice), which changes
no joint dynamics. Folding is exact for both parameter sets of the default geometry (the
committed ``mjcf/psm.xml`` is the identified default) and for any arm with σ = 0 whose
translating links have no first moment across their link line in the parallelogram's plane.
That first moment, ``m c_y`` of pitch_bottom plus pitch_top (their frames), is a base
parameter of its own (rank +1 in the regressor) that gives B̄₁₁ a term in cos q̄₂; no body
turning about axes through the yaw axis produces it, and with σ ≠ 0 pitch_back turns about
a point off the yaw axis. The default identified parameters fold because the identification
constrains it to zero (``symmetric_links`` of :func:`dvrk_model.identify.identify`: ``my = 0``
for the translating links, within its standard deviation on the recording); other identified
sets (``symmetric_links=False``, another recording, a parameter file) may not. Such arms fall
back to ``coupled`` for those bodies (stated on stderr; a coupled body that moves with another
is welded to it): measured 4e-5 relative with ``my = 1e-3 kg·m`` on pitch_bottom, 2e-5 with
σ = 0.0568 (identified inertials), 2e-3 with random inertials.

Friction and rotor inertia
--------------------------
Per actuated joint: ``armature`` = the rotor inertia (added to the diagonal of M, exact),
``damping`` = the viscous coefficient (MuJoCo's passive ``−b q̇``, exact), ``frictionloss``
= the Coulomb coefficient f_c, and for a non-zero offset f_o the joint's motor is a ``<general>``
actuator with gain 1 and constant bias ``−S f_o`` (force = ``ctrl − S f_o``; ``ctrl`` is still the
motor's effort, limited to the effort limits; no force range, the bias is a load, not the motor).
So ``nu = 3`` always and ``d.ctrl[:] = dvrk.efforts_to_dvrk(τ̄)`` drives it.
Units are unchanged by the sign map. ``--rigid`` leaves all of them out.

MuJoCo's dry friction is a constraint, not the model's force ``f_c sign(q̇)``: each step its
solver picks the force in [−f_c, f_c] that best stops the joint, reference acceleration
``−b q̇`` with ``b = 2/(d·timeconst)``. So (1) at rest it holds the joint against any net
force up to f_c (leaving a creep of ``1 − d`` of the free acceleration) where the model's
``sign(0) = 0`` gives no friction at all, and (2) in motion it applies exactly ``−f_c sign(q̇)``
only once saturated, i.e. away from zero velocity: below about ``(|a₀| + f_c A)/b`` (a₀ the
free acceleration) it acts as a stiff damper with a smaller force. This MJCF sets
``solreffriction``/``solimpfriction`` to the stiffest values (:data:`FRICTION_SOLREF`,
d = 0.9999, b = 500 s⁻¹): measured on the default arm (identified f_c = 0.071 N·m, 0.079 N·m,
0.55 N) over 40 random poses with random joint forces |τ̄| ≤ 1, the band is ≲ 0.016 rad/s (yaw,
pitch), 0.007 m/s (insertion); MuJoCo's default (0.02 s, d = 0.9) gives 0.08 rad/s, 0.036 m/s
(representative arm with f_c = (0.1 N·m, 0.15 N·m, 0.5 N): 0.18 rad/s, 0.08 rad/s, 0.01 m/s).
Where saturated the qacc agrees to 2e-14 (:func:`mujoco_rows`: all 50 random states of the
default arm, the slowest at 0.013 rad/s, 0.008 rad/s, 0.009 m/s); the URDF route is compared rigid.

A consequence for controllers: a Coulomb compensation ``f_c sign(q̄̇)`` computed from the
sampled velocity does not pass a velocity reversal where the joint's inertial force is below
f_c — MuJoCo holds the joint until the feedback exceeds the dead band. Measured with
:class:`dvrk_model.simulate.ComputedTorque` (ω = 10 rad/s) on a 0.5 Hz sinusoid, default arm:
the insertion (0.7 kg · 0.2 m/s² < 0.55 N) is held 0.19 s at the reversal, tracking error
4e-3 m, where :func:`dvrk_model.simulate.simulate` (Filippov: plant's and controller's sign
set-valued alike) tracks to 1e-12; yaw and pitch track to 3e-4 rad in both.

Simulation
----------
:func:`simulate_mujoco` (``python -m dvrk_model.simulate --backend mujoco``) steps the MJCF
at MuJoCo's defaults (semi-implicit Euler, 2 ms), against :func:`dvrk_model.simulate.simulate`.
Measured, 2 s:

- the default arm as it is, zero torque, with gravity: it is nearly balanced, its friction
  holds yaw and insertion (MuJoCo creeps 1e-7 in 2 s) while pitch slides 0.4 rad: agreement
  4e-8 rad, 1.8e-4 rad, 9e-8 m. Gravity and friction offsets compensated, coasting from
  (0.5, 0.5, 0.05) until friction stops every joint (by 1.35 s): 4.7e-4 rad, 2.5e-4 rad,
  5e-5 m, Euler's first-order error (4.7e-5 rad at 0.2 ms).
- the rigid export (no friction), zero torque without gravity (the arm coasting, coupled by
  Coriolis and centrifugal forces, within its limits): 2.4e-4 m (identified inertials; without
  the insertion's rotor inertia its light insertion retracts under rotation, so the run starts
  deep), 2e-4 rad (representative). With gravity the rigid arm falls and Euler's error grows
  with the fall: after 0.4 s, 1.8e-3 rad (identified, a slow fall) and 0.08 rad
  (representative: an inverted pendulum with the insertion pulled out; 2.2 rad after 2 s),
  ten times less at 0.2 ms, while MuJoCo's RK4 at the same 2 ms agrees to 4e-11 and 2e-7
  (6e-11 and 6e-7 after 2 s) — the difference is the integrator, not the model.

The folded tree has no equality constraints, hence no drift.

Visuals
-------
Cylinders (contype 0: no contacts) are drawn only for parts that are where the real body
is (rigid and coupled); folded parts carry no geometry. ``--formulation coupled`` draws every
body in place (``docs/mujoco.png`` shows both).

Command line::

    python -m dvrk_model.mjcf -o psm.xml [--params FILE] [--rigid] [--formulation folded|coupled] [--render PNG]

>>> from dvrk_model import PSM
>>> [(p.name, p.kind) for p in fold(PSM()).parts][:3]
[('yaw_link', 'rigid'), ('pitch_back', 'moved'), ('pitch_bottom_rotation', 'rotation')]
>>> '<joint name="insertion" type="slide"' in mjcf_string(PSM())
True
"""

from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ._cli import OneLineParser, add_arm_arguments, arm_from_args
from ._io import atomic_write_text
from .dh import frame_jacobian
from .dvrk import SIGNS, X, affine_map, tool_length_of
from .model import ACTUATED, N_ACTUATED, STAGE_RANGE, TOOL_BODY
from .psm import POLAR_CHAIN, PSM
from .se3 import inverse, trans

__all__ = [
    "Part", "CoupledJoint", "Folding", "fold", "FORMULATIONS", "mjcf_string", "write_mjcf", "main",
    "MujocoArm", "full_mass_matrix", "load_mjcf", "load_urdf", "mujoco_rows", "mujoco_urdf_rows", "simulate_mujoco", "render_png",
    "ROBOT_NAME", "BASE_BODY", "TOOL_SITE", "RCM_SITE", "FRAME0_SITE", "REFLECTED_GRAVCOMP",
    "EQUALITY_SOLREF", "EQUALITY_SOLIMP", "FRICTION_SOLREF", "FRICTION_SOLIMP", "FOLD_TOL", "DECIMALS",
    "TOL_QACC", "TOL_MASS", "TOL_BIAS", "TOL_POSE", "TOL_LIMITS", "ACC_FLOOR", "RENDER_POSE",
]

ROBOT_NAME = "dvrk_psm"
BASE_BODY = "base_link"          # the dVRK PSM base frame (origin at the RCM), welded to MuJoCo's world
TOOL_SITE = "tool_tip"           # DH tool frame T_0^5: tip position, z along the shaft
RCM_SITE = "rcm"                 # p_4 + (b cos γ) z_4 on the tool holder: stays at the base origin
FRAME0_SITE = "dh_frame_0"       # the package's DH frame 0 in base_link (rotation X)
#: gravcomp of a body folded by point reflection: its weight becomes −m g (potential energy negated back).
REFLECTED_GRAVCOMP = 2.0
#: solref / solimp of the joint equalities that remain (bodies that cannot be folded): the stiffest
#: MuJoCo accepts at its default 2 ms step (time constant 2·timestep, impedance at mjMAXIMP).
EQUALITY_SOLREF = (0.004, 1.0)
EQUALITY_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
#: solref / solimp of the joints' dry friction (frictionloss): as stiff as the equalities' (MuJoCo's
#: default 0.02 s / impedance 0.9 leaves a creep of 10 % of the free acceleration at rest and
#: reaches f_c only above ~0.7 rad/s on this arm; see the module docstring).
FRICTION_SOLREF = EQUALITY_SOLREF
FRICTION_SOLIMP = EQUALITY_SOLIMP
#: m (and dimensionless): a body's motion matches a carrier's to this over the sampled poses.
FOLD_TOL = 1e-9
#: decimals to which the folding offsets (fitted by least squares) are rounded before writing,
#: so that rounding noise of the fit (~1e-15 m) cannot change the file's bytes (1e-14 m: far
#: below anything the dynamics can feel, ~1e-14 relative).
DECIMALS = 14
VISUAL_RADIUS = 0.02             # m, as the URDF's cylinders
SHAFT_RADIUS = 0.004             # m, the instrument's shaft (8 mm)
_TIDY = 1e-14                    # m / dimensionless: pose entries below this are rounding noise, written 0
_SAMPLES = 24                    # poses on which the folding is fitted and verified
_SEED = 14


# ---- small helpers ---------------------------------------------------------------------------
def _fmt(x: float) -> str:
    """Round-trip exact float text; −0.0 written as 0.0."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"MJCF value must be finite; got {x}")
    return repr(x + 0.0) if x != 0 else "0.0"


def _comment(text: str) -> ET.Element:
    """An XML comment (``--`` is not allowed inside one)."""
    while "--" in text:
        text = text.replace("--", "-")
    return ET.Comment(f" {text.strip()} ")


def _vec(v: Any) -> str:
    return " ".join(_fmt(x) for x in np.ravel(v))


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w ≥ 0, of the rotation matrix R (3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    cand = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    i = int(np.argmax(cand))
    if i == 0:
        w = math.sqrt(1.0 + tr) / 2
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    else:
        a, b, c = i - 1, i % 3, (i + 1) % 3
        s = math.sqrt(1.0 + R[a, a] - R[b, b] - R[c, c]) * 2
        q = np.empty(4)
        q[0] = (R[c, b] - R[b, c]) / s
        q[1 + a] = s / 4
        q[1 + b] = (R[b, a] + R[a, b]) / s
        q[1 + c] = (R[c, a] + R[a, c]) / s
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _clean(x: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(x, dtype=float), DECIMALS) + 0.0


# ---- the folding ------------------------------------------------------------------------------
@dataclass(frozen=True)
class CoupledJoint:
    """A joint that stays a constraint: ``value = coupling · q̄`` (zero at home), MuJoCo ``polycoef``.

    ``kind`` ``"hinge"`` or ``"slide"``; ``axis`` and ``pos`` in the part's frame; ``driver`` the
    index j of the actuated joint and ``multiplier`` the coefficient a1 of ``y = a1 (u_j − u_j⁰)``
    in the dVRK's joint values u.
    """

    name: str
    kind: str
    axis: np.ndarray
    pos: np.ndarray
    driver: int
    multiplier: float


@dataclass(frozen=True)
class Part:
    """One MuJoCo body of the folded tree: all or part of one model body, welded to a carrier.

    ``kind``: ``"rigid"`` (the body moves with the carrier), ``"moved"`` (it moves like the carrier
    up to a constant translation ``offset`` in space: same velocities, potential energy shifted by a
    constant), ``"reflected"`` (it moves like the point reflection of a body of the carrier:
    velocities negated, same kinetic energy; ``gravcomp`` 2 restores its potential energy),
    ``"rotation"`` and ``"translation"`` (a body that translates with one carrier while it turns
    with another, split into its mass distribution turning with the second and a point mass
    following the first), ``"coupled"`` (kept as a body on its own joint, held by a joint equality).
    ``frame`` (4, 4): the part's frame at home in DH frame 0; ``mass`` [kg], ``com`` [m] and
    ``inertia`` [kg·m²] about the CoM in that frame; ``segment`` the visual cylinder's ends [m] in
    that frame (only for parts that are where the real body is); ``attach``: for a coupled part
    hanging from another coupled part rather than from its carrier, that part's name.
    """

    name: str
    source: str
    kind: str
    carrier: int
    frame: np.ndarray
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    gravcomp: float = 0.0
    segment: tuple[np.ndarray, np.ndarray] | None = None
    joint: CoupledJoint | None = None
    offset: np.ndarray | None = None
    note: str = ""
    attach: str = ""


@dataclass(frozen=True)
class Folding:
    """The folded tree of ``arm``: three carriers (the polar R-R-P chain of SPEC §6) and the parts.

    ``carrier_frames`` (3, 4, 4): frame of carrier j at home in DH frame 0; carrier j turns
    (slides) about (along) the polar chain's joint axis j, so its motion is polar frame j's.
    ``carrier_names``: MuJoCo body name of each carrier (the first body rigid on it, else
    ``<joint>_carrier``); ``parts`` in writing order.
    """

    carrier_frames: np.ndarray
    carrier_names: tuple[str, ...]
    parts: tuple[Part, ...]

    @property
    def coupled(self) -> tuple[Part, ...]:
        """The parts on their own joints (held by joint equalities)."""
        return tuple(p for p in self.parts if p.joint is not None)


def _samples(arm: PSM) -> np.ndarray:
    rng = np.random.default_rng(_SEED)
    lo, hi = arm.limits.lower, arm.limits.upper
    return np.vstack([np.zeros(N_ACTUATED), rng.uniform(lo, hi, (_SAMPLES, N_ACTUATED))])


def _fit_on_carrier(Fk: np.ndarray, Pj: np.ndarray, sign: float,
                    translate: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(R_C, c, t)`` with ``R_k = R_j R_C`` and ``sign · p_k = t + p_j + R_j c`` on every sample, or None."""
    Rk, pk, Rj, pj = Fk[:, :3, :3], Fk[:, :3, 3], Pj[:, :3, :3], Pj[:, :3, 3]
    RC = Rj[0].T @ Rk[0]
    if np.abs(Rj @ RC - Rk).max() > FOLD_TOL:
        return None
    y = sign * pk - pj
    if not translate:
        c = Rj[0].T @ y[0]
        if np.abs(np.einsum("sij,j->si", Rj, c) - y).max() > FOLD_TOL:
            return None
        return RC, c, np.zeros(3)
    S = len(y)
    M = np.concatenate([np.broadcast_to(np.eye(3), (S, 3, 3)), Rj], axis=2).reshape(3 * S, 6)
    sol = np.linalg.lstsq(M, y.reshape(-1), rcond=None)[0]
    if np.abs(M @ sol - y.reshape(-1)).max() > FOLD_TOL:
        return None
    return RC, _clean(sol[3:]), _clean(sol[:3])


def _velocity_parts(P: np.ndarray, qd: np.ndarray, j: int, point_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angular velocity of polar frame j+1 and velocity of a point fixed in it, for rates qd (S, 3)."""
    J = frame_jacobian(P, POLAR_CHAIN.joints, j + 1)                         # (S, 6, 3)
    tw = np.einsum("sij,sj->si", J, qd)
    v0, w = tw[:, :3], tw[:, 3:]
    r = np.einsum("sij,j->si", P[:, j + 1, :3, :3], point_local)
    return w, v0 + np.cross(w, r)


def _translating(arm: PSM, k: int, F: np.ndarray, P: np.ndarray, qd: np.ndarray) -> tuple[Part, Part] | None:
    """Split a body that turns with carrier jR and translates with a point of carrier jP, if exact."""
    link = arm.links[k]
    m = link.mass
    Rk, pk = F[:, k + 1, :3, :3], F[:, k + 1, :3, 3]
    S = len(pk)
    for jR in (0, 1):                         # carriers whose origin is fixed (the RCM)
        RR = P[:, jR + 1, :3, :3]
        RC = RR[0].T @ Rk[0]
        if np.abs(RR @ RC - Rk).max() > FOLD_TOL:
            continue
        for jP in range(N_ACTUATED):
            if jP == jR:
                continue
            RP, pP = P[:, jP + 1, :3, :3], P[:, jP + 1, :3, 3]
            # p_k = t + p_P + R_P u + R_R c
            M = np.concatenate([np.broadcast_to(np.eye(3), (S, 3, 3)), RP, RR], axis=2).reshape(3 * S, 9)
            y = (pk - pP).reshape(-1)
            sol = np.linalg.lstsq(M, y, rcond=None)[0]
            if np.abs(M @ sol - y).max() > FOLD_TOL:
                continue
            u, c = sol[3:6], sol[6:9]
            # directions d with R_P d_P = R_R d_R on every pose: mass can move between u and c
            N = np.concatenate([RP, -RR], axis=2).reshape(3 * S, 6)
            _, sv, Vt = np.linalg.svd(N)
            D = Vt[sv < FOLD_TOL * max(1.0, sv[0])]
            h_tilde = m * c + RC @ (m * link.com)              # first moment of the turning part about the carrier origin
            if len(D):
                dP, dR = D[:, :3], D[:, 3:]
                delta = np.linalg.lstsq(m * dR.T, h_tilde, rcond=None)[0]
                u, c = u + dP.T @ delta, c - dR.T @ delta
                h_tilde = m * c + RC @ (m * link.com)
            u, c = _clean(u), _clean(c)
            # the kinetic energy's cross term a · (ω_R × R_R h̃) must vanish identically
            wR, _ = _velocity_parts(P, qd, jR, np.zeros(3))
            _, a = _velocity_parts(P, qd, jP, u)
            cross = np.einsum("si,si->s", a, np.cross(wR, np.einsum("sij,j->si", RR, h_tilde)))
            scale = np.linalg.norm(a, axis=1) * np.linalg.norm(wR, axis=1) * (np.linalg.norm(h_tilde) + m)
            if np.any(np.abs(cross) > FOLD_TOL * np.maximum(scale, 1e-300)):
                continue
            name = arm.bodies[k].name
            TR, TP = P[0, jR + 1], P[0, jP + 1]                # carrier frames at home
            f_rot = np.eye(4)
            f_rot[:3, :3], f_rot[:3, 3] = Rk[0], TR[:3, 3] + TR[:3, :3] @ c
            f_pm = TP @ trans(*u)                               # a point: its frame's orientation is irrelevant
            rot = Part(f"{name}_rotation", name, "rotation", jR, f_rot, m, link.com, link.inertia,
                       note=f"{name}: its mass distribution, turning with the {ACTUATED[jR]} carrier "
                            f"(the body translates with the {ACTUATED[jP]} carrier)")
            pm = Part(f"{name}_translation", name, "translation", jP, f_pm, m, np.zeros(3), np.zeros((3, 3)),
                      note=f"{name}: its mass as a point following the {ACTUATED[jP]} carrier")
            return rot, pm
    return None


def _axis_angle(R: np.ndarray) -> tuple[np.ndarray, float]:
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    n = np.linalg.norm(v)
    return (v / n if n > 0 else np.zeros(3)), th


def _one_joint(F: np.ndarray, Pj: np.ndarray, Q: np.ndarray) -> tuple[str, np.ndarray, np.ndarray, np.ndarray] | None:
    """``(kind, axis, pos, w)`` if the motion of frames F relative to frames Pj is one hinge (slide) with
    angle (travel) ``w · q̄``, axis and point in the body's home frame; else None."""
    rel = np.linalg.inv(Pj) @ F
    M = np.linalg.inv(rel[0]) @ rel                              # motion in the body's home frame
    R, t = M[:, :3, :3], M[:, :3, 3]
    if np.abs(R - np.eye(3)).max() <= FOLD_TOL:                  # a slide
        n = np.linalg.svd(t)[2][0]
        value = t @ n
        if np.abs(np.outer(value, n) - t).max() > FOLD_TOL:
            return None
        kind, pos = "slide", np.zeros(3)
    else:
        axes = [_axis_angle(r) for r in R]
        n = axes[int(np.argmax([th for _, th in axes]))][0]
        if any(th > 1e-9 and np.abs(np.cross(a, n)).max() > 1e-9 for a, th in axes):
            return None
        value = np.array([th if a @ n >= 0 else -th for a, th in axes])
        A_ = (np.eye(3) - R).reshape(-1, 3)                      # t = (I − R) p, p a point of the axis
        pos = np.linalg.lstsq(A_, t.reshape(-1), rcond=None)[0]
        if np.abs(A_ @ pos - t.reshape(-1)).max() > FOLD_TOL:
            return None
        kind = "hinge"
    w = np.linalg.lstsq(Q, value, rcond=None)[0]
    if np.abs(Q @ w - value).max() > FOLD_TOL:
        return None
    return kind, n, pos, w


def _coupled(arm: PSM, k: int, F: np.ndarray, P: np.ndarray, Q: np.ndarray, placed: Sequence[Part]) -> Part:
    """Body k on its own joint, on the carrier (or coupled part) relative to which it moves by one joint,
    its value the smallest multiple of one actuated joint."""
    body, link = arm.bodies[k], arm.links[k]
    S_dvrk = np.asarray(SIGNS, dtype=float)
    index = {b.name: i for i, b in enumerate(arm.bodies)}
    hosts = [(j, "", P[:, j + 1]) for j in range(N_ACTUATED)]
    hosts += [(p.carrier, p.name, F[:, index[p.source] + 1]) for p in placed if p.kind == "coupled"]
    best, several = None, False
    for j, attach, frames in hosts:
        fit = _one_joint(F[:, k + 1], frames, Q)
        if fit is None:
            continue
        kind, n, pos, w = fit
        drivers = np.flatnonzero(np.abs(w) > FOLD_TOL)
        if drivers.size == 0 and attach:          # moves with a coupled body: welded to it
            return Part(body.name, body.name, "coupled", j, F[0, k + 1], link.mass, link.com, link.inertia,
                        segment=_segment(arm, k, F[0]), attach=attach, note=f"{body.name}: moves with {attach}")
        if drivers.size != 1:
            several = several or drivers.size > 1
            continue
        jd = int(drivers[0])
        if best is None or abs(w[jd]) < abs(best[4][best[5]]) - FOLD_TOL:
            best = (j, kind, n, pos, w, jd, attach)
    if best is None:
        raise ValueError(f"body {body.name!r} cannot be written to MJCF: its motion is neither one of the polar "
                         "carriers' nor one joint's motion relative to one or to a coupled body"
                         + (" driven by a single actuated joint (a joint equality couples one)" if several else ""))
    j, kind, n, pos, w, jd, attach = best
    wj = float(np.round(w[jd], 12))
    z_dh = (inverse(F[0, k + 1]) @ np.append(F[0, body.parent + 1, :3, 2], 0.0))[:3]
    if n @ z_dh < 0:                            # the DH joint axis z_p(k), so value = A_k q̄ as in the URDF
        n, wj = -n, -wj
    joint = CoupledJoint(f"{body.name}_joint", kind, _clean(n), _clean(pos), jd, float(wj * S_dvrk[jd]))
    return Part(body.name, body.name, "coupled", j, F[0, k + 1], link.mass, link.com, link.inertia,
                segment=_segment(arm, k, F[0]), joint=joint, attach=attach,
                note=f"{body.name}: on its own joint, held to {ACTUATED[jd]} by a joint equality")


def _segment(arm: PSM, k: int, F0: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Visual cylinder of body k in its own frame: parent's origin → its origin (revolute), or along −z
    (prismatic: the tool shaft of the tool's length for the tool body, :data:`STAGE_RANGE` otherwise)."""
    body = arm.bodies[k]
    Tk = F0[k + 1]
    if body.joint == "P":
        length = tool_length_of(arm=arm) if k == TOOL_BODY else STAGE_RANGE
        return np.array([0.0, 0.0, -length]), np.zeros(3)
    start = (inverse(Tk) @ np.append(F0[body.parent + 1][:3, 3], 1.0))[:3]
    if np.linalg.norm(start) < 1e-9:
        return None
    return _tidy(start), np.zeros(3)


FORMULATIONS = ("folded", "coupled")


def fold(arm: PSM, formulation: str = "folded") -> Folding:
    """The folded tree of ``arm``: every body placed on the polar R-R-P chain exactly where it can be.

    Each body's motion (its DH frame over :data:`_SAMPLES` poses within the limits) is compared
    with the three carriers' (the polar chain's frames, SPEC §6), in this order: rigid on a
    carrier; the same up to a constant translation ("moved"); the point reflection of a rigid
    motion ("reflected"); orientation of one carrier and position of a point of another
    ("rotation" + "translation", when the kinetic energy's cross term vanishes); otherwise its own
    joint on a carrier held by a joint equality ("coupled"). ``formulation="coupled"`` skips the
    folding: every body not rigid on a carrier gets its own joint (the URDF's mimic structure,
    with stiff equalities), so every body is where the real one is. See the module docstring.
    """
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {', '.join(FORMULATIONS)}; got {formulation!r}")
    kinds = (("rigid", 1.0, False), ("moved", 1.0, True), ("reflected", -1.0, True))
    if formulation == "coupled":
        kinds = kinds[:1]
    Q = _samples(arm)
    F = arm.body_frames(Q)                      # (S, n+1, 4, 4)
    P = POLAR_CHAIN.frames(Q)                   # (S, 4, 4, 4)
    qd = np.random.default_rng(_SEED + 1).uniform(-1, 1, Q.shape)
    placed: list[Part] = []
    for k, body in enumerate(arm.bodies):
        link = arm.links[k]
        part = None
        for kind, sign, translate in kinds:
            for j in range(N_ACTUATED):
                fit = _fit_on_carrier(F[:, k + 1], P[:, j + 1], sign, translate)
                if fit is None:
                    continue
                _, c, t = fit
                if kind == "moved" and np.abs(t).max() <= FOLD_TOL:
                    continue
                frame = np.eye(4)
                frame[:3, :3] = F[0, k + 1, :3, :3]
                frame[:3, 3] = P[0, j + 1, :3, 3] + P[0, j + 1, :3, :3] @ c
                if kind == "rigid":
                    part = Part(body.name, body.name, "rigid", j, F[0, k + 1], link.mass, link.com, link.inertia,
                                segment=_segment(arm, k, F[0]), note=f"{body.name}: moves with the {ACTUATED[j]} carrier")
                elif kind == "moved":
                    part = Part(body.name, body.name, "moved", j, frame, link.mass, link.com, link.inertia, offset=t,
                                note=f"{body.name}: moves like the {ACTUATED[j]} carrier up to a constant translation "
                                     f"({_vec(t)}) m in frame 0, drawn {_vec(-t)} m from where it is")
                else:
                    part = Part(body.name, body.name, "reflected", j, frame, link.mass, -link.com, link.inertia,
                                gravcomp=REFLECTED_GRAVCOMP, offset=t,
                                note=f"{body.name}: point reflection of a body of the {ACTUATED[j]} carrier "
                                     f"(mass distribution mirrored, gravcomp {_fmt(REFLECTED_GRAVCOMP)})")
                break
            if part is not None:
                break
        if part is not None:
            placed.append(part)
            continue
        split = _translating(arm, k, F, P, qd) if formulation == "folded" else None
        if split is not None:
            placed.extend(split)
            continue
        placed.append(_coupled(arm, k, F, P, Q, placed))
    frames, names = [], []
    for j in range(N_ACTUATED):
        first = next((p for p in placed if p.carrier == j and p.kind == "rigid"), None)
        frames.append(first.frame if first is not None else P[0, j + 1])
        names.append(first.name if first is not None else f"{ACTUATED[j]}_carrier")
    tool = arm.bodies[TOOL_BODY].name
    if not any(p.name == tool and p.kind == "rigid" for p in placed):
        raise ValueError(f"the tool body {tool!r} must move with the insertion carrier (polar frame 3)")
    return Folding(np.array(frames), tuple(names), tuple(placed))


# ---- writing ----------------------------------------------------------------------------------
def _limits_u(arm: PSM) -> tuple[np.ndarray, np.ndarray]:
    """Position limits in the dVRK's joint values u = S (q̄ − s), rounded to 12 decimals."""
    S, s = affine_map(arm=arm)
    a, b = (arm.limits.lower - s) @ S, (arm.limits.upper - s) @ S
    return np.round(np.minimum(a, b), 12) + 0.0, np.round(np.maximum(a, b), 12) + 0.0


def _u_home(arm: Any = "classic") -> np.ndarray:
    """The dVRK joint values at home (q̄ = 0): ``−S s``."""
    S, s = affine_map(arm=arm)
    return np.round(-(S @ s), 12) + 0.0


def _tidy(x: Any) -> np.ndarray:
    """Positions [m], axes and quaternion components with rounding noise below 1e-14 set to 0."""
    x = np.array(x, dtype=float)
    x[np.abs(x) < _TIDY] = 0.0
    return x + 0.0


def _pose_attrs(T: np.ndarray) -> dict[str, str]:
    return {"pos": _vec(_tidy(T[:3, 3])), "quat": _vec(_tidy(_quat(T[:3, :3])))}


def _inertial(parent: ET.Element, part: Part) -> None:
    I = part.inertia
    if not np.any(I):
        ET.SubElement(parent, "inertial", pos=_vec(part.com), mass=_fmt(part.mass), diaginertia="0.0 0.0 0.0")
        return
    ET.SubElement(parent, "inertial", pos=_vec(part.com), mass=_fmt(part.mass),
                  fullinertia=_vec([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]))


def _part_contents(el: ET.Element, part: Part, tool: str) -> None:
    _inertial(el, part)
    if part.segment is not None:
        shaft = part.source == tool
        ET.SubElement(el, "geom", name=f"{part.name}_visual", fromto=_vec(np.concatenate(part.segment)),
                      size=_fmt(SHAFT_RADIUS if shaft else VISUAL_RADIUS), **({"rgba": "0.2 0.2 0.22 1.0"} if shaft else {}))


def mjcf_string(arm: PSM | None = None, *, rigid: bool = False, formulation: str = "folded",
                model_name: str = ROBOT_NAME) -> str:
    """The MJCF (XML text) of ``arm`` (default :class:`~dvrk_model.PSM`), folded as :func:`fold` says.

    ``rigid=True`` leaves out the joint friction and rotor inertia (``damping``, ``frictionloss``,
    ``armature`` and the friction-offset actuators). Deterministic: the same model gives the same text.
    """
    arm = PSM(backend="newton-euler") if arm is None else arm      # kinematics only: any backend
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    fd = fold(arm, formulation)
    g = arm.geometry
    S = np.asarray(SIGNS, dtype=float)
    lower, upper = _limits_u(arm)
    u0 = _u_home(arm)
    act = arm.actuation
    X4 = np.eye(4)
    X4[:3, :3] = X

    root = ET.Element("mujoco", model=model_name)
    kinds = sorted({p.kind for p in fd.parts})
    root.append(_comment(
        "Generated by `python -m dvrk_model.mjcf` from dvrk_model.PSM; do not edit. "
        f"Geometry b={_fmt(g.b)} m, e={_fmt(g.e)} m, sigma={_fmt(g.sigma)} rad, gamma={_fmt(g.gamma)} rad; "
        f"bodies {arm.body_set!r}. World = {BASE_BODY} = the dVRK PSM base frame (origin at the RCM); "
        f"joints yaw, pitch, insertion in the dVRK's values (measured_js), qpos0 = home. "
        "The parallelogram is folded into a 3-DoF polar tree with the same kinetic and potential energy "
        f"(part kinds: {', '.join(kinds)}; see dvrk_model.mjcf). Folded parts are not drawn: they are not "
        "where the real bodies are. " + ("Rigid body only (rigid=True: no friction, no rotor inertia). " if rigid else "")))
    # MuJoCo refuses massless moving bodies and point masses (named sets have them): bound them, only then
    bound = ({"boundmass": "1e-12", "boundinertia": "1e-15"} if any(
        link.mass == 0 or np.linalg.eigvalsh(link.inertia)[0] <= 0 for link in arm.links) else {})
    ET.SubElement(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="false", **bound)
    ET.SubElement(root, "option", gravity=_vec(X @ arm.g0))
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", type="cylinder", contype="0", conaffinity="0", group="1",
                  rgba="0.7 0.7 0.75 1.0")
    ET.SubElement(default, "site", size="0.005", group="3")
    world = ET.SubElement(root, "worldbody")
    base = ET.SubElement(world, "body", name=BASE_BODY)
    ET.SubElement(base, "site", name=FRAME0_SITE, pos="0.0 0.0 0.0", quat=_vec(_quat(X)))

    parent_el, parent_frame = base, inverse(X4)          # base_link's frame expressed in DH frame 0
    carriers: list[ET.Element] = []
    polar = POLAR_CHAIN.frames(np.zeros(N_ACTUATED))
    for j in range(N_ACTUATED):
        Fc = fd.carrier_frames[j]
        el = ET.SubElement(parent_el, "body", name=fd.carrier_names[j], **_pose_attrs(inverse(parent_frame) @ Fc))
        axis = (inverse(Fc) @ np.append(S[j] * polar[j, :3, 2], 0.0))[:3]
        pos = (inverse(Fc) @ np.append(polar[j, :3, 3], 1.0))[:3]
        kind = "slide" if POLAR_CHAIN.joints[j] == "P" else "hinge"
        jattr = {"name": ACTUATED[j], "type": kind}
        if kind == "hinge":
            jattr["pos"] = _vec(_tidy(pos))
        jattr.update(axis=_vec(_tidy(axis)), range=_vec([lower[j], upper[j]]), ref=_fmt(u0[j]))
        if not rigid:
            jattr.update(armature=_fmt(act.armature[j]), damping=_fmt(act.viscous[j]), frictionloss=_fmt(act.coulomb[j]),
                         solreffriction=_vec(FRICTION_SOLREF), solimpfriction=_vec(FRICTION_SOLIMP))
        ET.SubElement(el, "joint", **jattr)
        first = next((p for p in fd.parts if p.carrier == j and p.name == fd.carrier_names[j]), None)
        if first is not None:
            el.append(_comment(first.note))
            _part_contents(el, first, arm.bodies[TOOL_BODY].name)
        carriers.append(el)
        parent_el, parent_frame = el, Fc
    tool_part = next(p for p in fd.parts if p.source == arm.bodies[TOOL_BODY].name)
    ET.SubElement(carriers[tool_part.carrier], "site", name=TOOL_SITE,
                  **_pose_attrs(inverse(fd.carrier_frames[tool_part.carrier]) @ tool_part.frame))
    holder = arm.bodies[TOOL_BODY].parent
    holder_part = next((p for p in fd.parts if p.source == arm.bodies[holder].name and p.kind == "rigid"), None)
    if holder_part is not None:
        T = inverse(fd.carrier_frames[holder_part.carrier]) @ holder_part.frame @ trans(z=g.b * math.cos(g.gamma))
        ET.SubElement(carriers[holder_part.carrier], "site", name=RCM_SITE, pos=_vec(_tidy(T[:3, 3])))

    hosts = {p.name: p for p in fd.parts}
    elements: dict[str, ET.Element] = {}
    for part in fd.parts:
        if part.name in fd.carrier_names:
            continue
        host_el, host_frame = carriers[part.carrier], fd.carrier_frames[part.carrier]
        if part.attach:
            host_el, host_frame = elements[part.attach], hosts[part.attach].frame
        el = ET.SubElement(host_el, "body", name=part.name, **_pose_attrs(inverse(host_frame) @ part.frame))
        elements[part.name] = el
        if part.gravcomp:
            el.set("gravcomp", _fmt(part.gravcomp))
        el.append(_comment(part.note))
        if part.joint is not None:
            jt = part.joint
            attr = {"name": jt.name, "type": jt.kind, "axis": _vec(jt.axis)}
            if jt.kind == "hinge":
                attr["pos"] = _vec(jt.pos)
            attr["limited"] = "false"
            ET.SubElement(el, "joint", **attr)
        _part_contents(el, part, arm.bodies[TOOL_BODY].name)

    if fd.coupled:
        eq = ET.SubElement(root, "equality")
        for part in fd.coupled:
            jt = part.joint
            ET.SubElement(eq, "joint", name=f"{jt.name}_coupling", joint1=jt.name, joint2=ACTUATED[jt.driver],
                          polycoef=_vec([0.0, jt.multiplier, 0.0, 0.0, 0.0]),
                          solref=_vec(EQUALITY_SOLREF), solimp=_vec(EQUALITY_SOLIMP))
    acts = ET.SubElement(root, "actuator")
    for j in range(N_ACTUATED):
        e = arm.limits.effort[j]
        if rigid or act.offset[j] == 0:
            ET.SubElement(acts, "motor", name=ACTUATED[j], joint=ACTUATED[j], gear="1", ctrllimited="true",
                          ctrlrange=_vec([-e, e]), forcelimited="true", forcerange=_vec([-e, e]))
        else:   # the motor and the joint's constant offset load: force = ctrl − S f_o (ctrl = the motor's effort)
            ET.SubElement(acts, "general", name=ACTUATED[j], joint=ACTUATED[j], gear="1", ctrllimited="true",
                          ctrlrange=_vec([-e, e]), gainprm="1.0", biastype="affine",
                          biasprm=_vec([-S[j] * act.offset[j], 0.0, 0.0]))
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_mjcf(path: str | Path, arm: PSM | None = None, **kwargs: Any) -> Path:
    """Write :func:`mjcf_string` of ``arm`` to ``path`` atomically (no partial file on failure)."""
    return atomic_write_text(path, mjcf_string(arm, **kwargs))


# ---- reading it back in MuJoCo -------------------------------------------------------------------
def _mujoco() -> Any:
    try:
        import mujoco
    except ModuleNotFoundError:
        raise ModuleNotFoundError("MuJoCo is not installed: pip install mujoco (or dvrk-model[sim])") from None
    return mujoco


class MujocoArm:
    """An ``MjModel`` of this arm — the MJCF, or MuJoCo's own reading of the URDF — and the map
    between the package's q̄ and MuJoCo's ``qpos``.

    The actuated joints are found by name (:data:`~dvrk_model.model.ACTUATED`), their values are
    the dVRK's ``u = S (q̄ − s)`` (:mod:`dvrk_model.dvrk`); every other joint must be held to one of
    them by a joint equality ``y − y0 = a0 + a1 (x − x0) + …`` (MuJoCo's ``polycoef``, relative to
    ``qpos0``), which sets its value. ``set_gravity``: set the model's gravity to ``X g0`` of
    ``arm`` (the base frame is the dVRK's; a URDF carries no gravity), else keep the file's.
    """

    def __init__(self, model: Any, arm: PSM, set_gravity: bool = False) -> None:
        mj = _mujoco()
        self.mj, self.model, self.arm = mj, model, arm
        self.data = mj.MjData(model)
        if set_gravity:
            model.opt.gravity[:] = X @ arm.g0
        jid = [mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, n) for n in ACTUATED]
        if min(jid) < 0:
            raise ValueError(f"the MuJoCo model has no joint named {ACTUATED[jid.index(min(jid))]!r}")
        self.qadr = np.array([model.jnt_qposadr[i] for i in jid])
        self.vadr = np.array([model.jnt_dofadr[i] for i in jid])
        self.coupled: list[tuple[int, int, int, np.ndarray]] = []     # (qadr, dofadr, driver index, polycoef)
        held = set(jid)
        for e in range(model.neq):
            if model.eq_type[e] != mj.mjtEq.mjEQ_JOINT:
                continue
            y, x = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            if x not in jid:
                raise ValueError(f"joint equality {e} holds joint {model.joint(y).name!r} to "
                                 f"{model.joint(x).name if x >= 0 else 'a constant'!r}, not to an actuated joint")
            self.coupled.append((int(model.jnt_qposadr[y]), int(model.jnt_dofadr[y]), jid.index(x),
                                 np.array(model.eq_data[e, :5])))
            held.add(y)
        free = [model.joint(i).name for i in range(model.njnt) if i not in held]
        if free:
            raise ValueError(f"MuJoCo joints {free} are neither actuated nor held to an actuated joint")
        if model.nq != model.nv:
            raise ValueError(f"expected hinge and slide joints only; got nq = {model.nq}, nv = {model.nv}")
        self.S, self.s = affine_map(arm=arm)

    # state ------------------------------------------------------------------------------------
    def set_state(self, qbar: Any, qbar_d: Any) -> None:
        """``qpos``, ``qvel`` of the state (q̄, q̄̇); coupled joints from their equalities."""
        m, d = self.model, self.data
        u, ud = self.S @ (np.asarray(qbar, float) - self.s), self.S @ np.asarray(qbar_d, float)
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qpos[self.qadr], d.qvel[self.vadr] = u, ud
        for qa, va, j, c in self.coupled:
            x = u[j] - m.qpos0[self.qadr[j]]
            d.qpos[qa] = m.qpos0[qa] + c @ x ** np.arange(5)
            d.qvel[va] = (c[1:] * np.arange(1, 5)) @ x ** np.arange(4) * ud[j]

    def qbar(self) -> tuple[np.ndarray, np.ndarray]:
        """The current ``(q̄, q̄̇)`` read from the actuated joints."""
        d = self.data
        return self.S @ d.qpos[self.qadr] + self.s, self.S @ d.qvel[self.vadr]

    def projection(self) -> np.ndarray:
        """``∂ qvel / ∂ u̇`` (nv, 3) at the current state: the virtual-work map of generalized forces."""
        m, d = self.model, self.data
        A = np.zeros((m.nv, N_ACTUATED))
        A[self.vadr, np.arange(N_ACTUATED)] = 1.0
        for qa, va, j, c in self.coupled:
            x = d.qpos[self.qadr[j]] - m.qpos0[self.qadr[j]]
            A[va, j] = (c[1:] * np.arange(1, 5)) @ x ** np.arange(4)
        return A

    def tool_pose(self) -> np.ndarray:
        """Pose (4, 4) of the site (MJCF) or body (URDF reading) ``tool_tip`` in the base frame."""
        mj, m, d = self.mj, self.model, self.data
        T = np.eye(4)
        i = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, TOOL_SITE)
        if i >= 0:
            T[:3, :3], T[:3, 3] = d.site_xmat[i].reshape(3, 3), d.site_xpos[i]
            return T
        i = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, TOOL_SITE)
        if i < 0:
            raise ValueError(f"the MuJoCo model has no site or body {TOOL_SITE!r}")
        T[:3, :3], T[:3, 3] = d.xmat[i].reshape(3, 3), d.xpos[i]
        return T

    def forward(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """``mj_forward`` at (q̄, q̄̇) with joint forces ``tau`` (q̄ coordinates, on the actuated joints,
        through ``qfrc_applied``; ``ctrl`` = 0): MuJoCo's q̄̈ (3,). Joint-limit constraints are off for
        this call, as in :meth:`PSM.forward_dynamics` (a state outside the limits, e.g. home when the
        limits exclude it, would otherwise get MuJoCo's limit force)."""
        mj, d, opt = self.mj, self.data, self.model.opt
        self.set_state(qbar, qbar_d)
        d.ctrl[:] = 0.0
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.vadr] = self.S @ np.asarray(tau, float)
        flags = opt.disableflags
        opt.disableflags = flags | int(mj.mjtDisableBit.mjDSBL_LIMIT)
        try:
            mj.mj_forward(self.model, d)
        finally:
            opt.disableflags = flags
        return self.S @ d.qacc[self.vadr]


def full_mass_matrix(ma: MujocoArm, out: np.ndarray | None = None) -> np.ndarray:
    """MuJoCo's joint-space inertia matrix (nv, nv) at the current state (``mj_fullM``; its signature is
    ``(m, d, dst)`` in MuJoCo 4 and ``(m, dst, qM)`` in MuJoCo 3)."""
    m, d = ma.model, ma.data
    out = np.zeros((m.nv, m.nv)) if out is None else out
    try:
        ma.mj.mj_fullM(m, d, out)
    except TypeError:                                      # MuJoCo 3.x
        ma.mj.mj_fullM(m, out, d.qM)
    return out


def load_mjcf(xml: str, arm: PSM) -> MujocoArm:
    """MuJoCo's model of the MJCF text ``xml`` (:func:`mjcf_string`)."""
    mj = _mujoco()
    try:
        model = mj.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ValueError(f"MuJoCo cannot read the MJCF: {str(exc).splitlines()[0]}") from None
    return MujocoArm(model, arm)


def load_urdf(urdf_xml: str, arm: PSM) -> MujocoArm:
    """MuJoCo's own reading of a URDF: each ``<mimic>`` becomes a joint equality (``eq_type`` 2).

    A ``<mujoco><compiler fusestatic="false"/></mujoco>`` element is added so that the fixed
    ``tool_tip`` link stays a body (MuJoCo fuses fixed links by default).
    """
    mj = _mujoco()
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise ValueError(f"malformed URDF (XML error: {exc})") from None
    ext = ET.Element("mujoco")
    ET.SubElement(ext, "compiler", fusestatic="false", discardvisual="true")
    root.insert(0, ext)
    try:
        model = mj.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    except ValueError as exc:
        raise ValueError(f"MuJoCo cannot read the URDF: {str(exc).splitlines()[0]}") from None
    return MujocoArm(model, arm, set_gravity=True)


# ---- the check's rows -------------------------------------------------------------------------
TOL_QACC = 1e-9           # relative (|Δq̄̈|∞ / max(|q̄̈|∞, ACC_FLOOR)): two exact float64 computations
TOL_QACC_COUPLED = 1e-3   # relative: --formulation coupled, soft joint equalities (measured 1e-5 to 1e-4)
ACC_FLOOR = 1.0           # rad/s², m/s²: accelerations below this are compared absolutely
TOL_MASS = 1e-12          # kg·m², kg
TOL_BIAS = 1e-11          # N·m, N
TOL_POSE = 1e-12          # m, dimensionless
TOL_LIMITS = 1e-12        # rad, m, N·m, N (limits are written rounded to 1e-12)
def _rel(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.abs(a - ref).max() / max(np.abs(ref).max(), ACC_FLOOR))


def _rigid(arm: PSM) -> PSM:
    from .psm import Actuation

    return arm if arm.actuation.is_zero else arm._replace(actuation=Actuation())


def _friction_saturated(ma: MujocoArm, joints: np.ndarray) -> bool:
    """True if MuJoCo's dry-friction force on every joint in ``joints`` (actuated indices) is at its bound
    against the joint's velocity (``∓frictionloss`` for q̇ ≷ 0: the joint slides, and MuJoCo then applies the
    model's Coulomb force ``−f_c sign(q̇)`` exactly; at q̇ = 0 never, where the model's is 0). Read from the
    forces, not ``efc_state``: the Newton solver labels friction rows in its smooth band "linear" too."""
    mj, d = ma.mj, ma.data
    friction = int(mj.mjtConstraint.mjCNSTR_FRICTION_DOF)
    sat = set()
    for r in range(d.nefc):
        dof = int(d.efc_id[r])
        if (int(d.efc_type[r]) == friction and abs(d.efc_force[r]) >= d.efc_frictionloss[r] * (1.0 - 1e-12)
                and d.efc_force[r] * d.qvel[dof] < 0):
            sat.add(dof)
    return all(int(ma.vadr[j]) in sat for j in joints)


def _model_rows(label: str, ma: MujocoArm, arm: PSM, states: Any, *, actuators: bool) -> list[Any]:
    """Rows comparing MuJoCo's model ``ma`` with ``arm`` on ``states`` (qbar, qbar_d, qbar_dd (n, 3)).

    With Coulomb friction in ``arm``, qacc is compared on the states where MuJoCo's frictionloss of
    every joint with friction is saturated (away from zero velocity; the row says how many and the
    slowest joint speed among them).
    """
    from ._report import CheckRow

    mj, m, d = ma.mj, ma.model, ma.data
    S = ma.S
    q, qd, qdd = (np.asarray(x, float) for x in (states.qbar, states.qbar_d, states.qbar_dd))
    tau_in = arm.rnea(q, qd, qdd) + np.linspace(-1.0, 1.0, N_ACTUATED)     # not the model's own output
    fd_ref = arm.forward_dynamics(q, qd, tau_in)
    B_ref = arm.mass_matrix(q) + np.diag(arm.actuation.armature)
    h_ref = arm.rnea(q, qd, np.zeros_like(q))
    X4 = np.eye(4)
    X4[:3, :3] = X
    T_ref = X4 @ arm.fk(q)
    dry = np.flatnonzero(arm.actuation.coulomb > 0)
    n = len(q)
    moving = np.ones(n, dtype=bool)
    err = {k: np.zeros(n) for k in ("qacc", "coupled", "M", "bias", "tool")}
    M = np.zeros((m.nv, m.nv))
    for i in range(n):
        a = ma.forward(q[i], qd[i], tau_in[i])
        moving[i] = _friction_saturated(ma, dry) if dry.size else True
        err["qacc"][i] = _rel(a, fd_ref[i]) if moving[i] else 0.0
        A = ma.projection()
        err["coupled"][i] = max([abs(d.qacc[va] - A[va] @ (S @ a)) for _, va, _, _ in ma.coupled], default=0.0)
        full_mass_matrix(ma, M)
        err["M"][i] = np.abs(S @ A.T @ M @ A @ S - B_ref[i]).max()
        err["bias"][i] = np.abs(S @ A.T @ (d.qfrc_bias - d.qfrc_gravcomp) - h_ref[i]).max()
        err["tool"][i] = np.abs(ma.tool_pose() - T_ref[i]).max()
    lower, upper = _limits_u(arm)
    jnt = [m.joint(nm).id for nm in ACTUATED]
    lim = max(np.abs(m.jnt_range[jnt, 0] - lower).max(), np.abs(m.jnt_range[jnt, 1] - upper).max(),
              0.0 if all(m.jnt_limited[jnt]) else math.inf, np.abs(m.opt.gravity - X @ arm.g0).max())
    fr = ""
    if dry.size:
        slow = np.abs(qd[moving][:, dry]).min(axis=0) if moving.any() else np.full(dry.size, np.nan)
        fr = (f"on the {int(moving.sum())} of {n} states where MuJoCo's dry friction is saturated; slowest "
              + ", ".join(f"|{ACTUATED[j]} rate| {v:.3g}" for j, v in zip(dry, slow)))
        if not moving.any():             # e.g. home only: every state at rest, where dry friction holds
            fr = ("no state away from zero velocity, where MuJoCo's dry friction (a constraint) and the model's "
                  "f_c sign(q̇) can be compared: not compared (the --rigid rows compare qacc)")
    tol_qacc = TOL_QACC_COUPLED if ma.coupled else TOL_QACC
    if ma.coupled:
        fr = "soft joint equalities" + (f"; {fr}" if fr else "")
    rows = [
        CheckRow(f"{label}: qacc (mj_forward) = PSM.forward_dynamics, relative", float(err["qacc"].max()), tol_qacc, fr),
        CheckRow(f"{label}: mj_fullM projected = PSM.mass_matrix + armature", float(err["M"].max()), TOL_MASS),
        CheckRow(f"{label}: qfrc_bias - qfrc_gravcomp projected = PSM.rnea(q, qd, 0)", float(err["bias"].max()), TOL_BIAS),
        CheckRow(f"{label}: {TOOL_SITE} pose = X PSM.fk", float(err["tool"].max()), TOL_POSE),
        CheckRow(f"{label}: joint ranges = PSM.limits (dVRK values), gravity = X g0", float(lim), TOL_LIMITS),
    ]
    if ma.coupled:
        rows.insert(1, CheckRow(f"{label}: coupled joints' qacc = multiplier x driver's", float(err["coupled"].max()),
                                tol_qacc * max(1.0, float(np.abs(fd_ref).max())), "soft joint equalities"))
    if actuators:
        aid = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, nm) for nm in ACTUATED]
        if min(aid) < 0:
            e = math.inf
        else:
            eff = arm.limits.effort
            lim_f = np.asarray(m.actuator_forcelimited[aid], dtype=bool)
            off = np.asarray(m.actuator_biasprm[aid, 0]) != 0
            e = max(np.abs(m.actuator_ctrlrange[aid] - np.c_[-eff, eff]).max(),
                    np.abs(m.actuator_forcerange[aid] - np.c_[-eff, eff])[lim_f].max(initial=0.0),
                    np.abs(m.actuator_gear[aid, 0] - 1.0).max(), np.abs(m.actuator_gainprm[aid, 0] - 1.0).max(),
                    np.abs(m.actuator_gear[aid, 1:]).max(), 0.0 if all(m.actuator_ctrllimited[aid]) else math.inf,
                    0.0 if all(lim_f | off) else math.inf, 0.0 if m.nu == N_ACTUATED else math.inf,
                    0.0 if all(m.actuator_trnid[aid, 0] == jnt) else math.inf)
        rows.append(CheckRow(f"{label}: motors (gear 1, ctrl/force range = effort limits)", float(e), TOL_LIMITS,
                             "3 actuators; a joint's offset is its motor's bias"))
    return rows


def mujoco_rows(arm: PSM, states: Any, mjcf_xml: str | None = None) -> list[Any]:
    """The check's MuJoCo rows (:class:`dvrk_model._report.CheckRow`): the MJCF against the model.

    ``states`` has ``qbar``, ``qbar_d``, ``qbar_dd`` (n, 3) (:func:`dvrk_model.check.sample_states`).
    Without ``mjcf_xml``: :func:`mjcf_string` of ``arm`` with ``rigid=True`` against the rigid arm
    (rigid body only) and, if ``arm`` has friction or rotor inertia, the full export against ``arm``
    (qacc where MuJoCo's dry friction is saturated, i.e. away from zero velocity). A given
    ``mjcf_xml`` is compared with ``arm`` as it is. Raises ``ModuleNotFoundError`` without MuJoCo.
    """
    if mjcf_xml is not None:
        ma = load_mjcf(mjcf_xml, arm)
        m = ma.model
        if not arm.actuation.is_zero and not (np.any(m.dof_damping) or np.any(m.dof_armature)
                                              or np.any(m.dof_frictionloss)):
            rigid = _rigid(arm)              # a --rigid export: compare it with the rigid arm, and say so
            return _model_rows("MuJoCo MJCF (a --rigid export)", load_mjcf(mjcf_xml, rigid), rigid, states,
                               actuators=True)
        return _model_rows("MuJoCo MJCF", ma, arm, states, actuators=True)
    rigid = _rigid(arm)
    rows = _model_rows("MuJoCo MJCF --rigid", load_mjcf(mjcf_string(arm, rigid=True), rigid), rigid, states,
                       actuators=True)
    if not arm.actuation.is_zero:
        rows += _model_rows("MuJoCo MJCF", load_mjcf(mjcf_string(arm), arm), arm, states, actuators=True)
    return rows


def mujoco_urdf_rows(arm: PSM, urdf_xml: str, states: Any) -> list[Any]:
    """The same rows on MuJoCo's own reading of the URDF ``urdf_xml`` — EXPECTED TO FAIL (known limitation).

    MuJoCo turns each ``<mimic>`` into a soft joint equality; the qacc rows then fail by orders of
    magnitude (module docstring). Compared with the rigid arm (MuJoCo also reads the URDF's
    ``<dynamics>`` damping and friction, which changes only the qacc row, failing anyway).
    """
    rigid = _rigid(arm)
    return _model_rows("MuJoCo URDF (known limitation)", load_urdf(urdf_xml, rigid), rigid, states, actuators=False)


# ---- simulation -------------------------------------------------------------------------------
def simulate_mujoco(psm: PSM, controller: Any, qbar0: Any, qbar_d0: Any = None, duration: float = 1.0, *,
                    sample_rate: float = 200.0, progress: bool | None = None, mjcf_xml: str | None = None,
                    timestep: float | None = None, joint_limits: bool = True) -> Any:
    """Run the MJCF of ``psm`` in MuJoCo under ``controller`` (the package's controllers) and return a
    :class:`dvrk_model.simulate.SimulationResult` (``backend="mujoco"``).

    At every MuJoCo step (``mj_step``, the model's integrator and ``timestep``: MuJoCo's defaults,
    semi-implicit Euler at 2 ms, unless ``timestep`` [s] is given) the controller gets the time and
    the state (q̄, q̄̇) read from the actuated joints and its ``τ̄`` (N·m, N·m, N) is applied through
    the motors, ``ctrl = S τ̄`` (:func:`dvrk_model.dvrk.efforts_to_dvrk`), held over the step — so
    MuJoCo clips it to the effort limits (``ctrlrange``); the result's effort violations come from
    the controller's unclipped output, its ``work`` from the forces applied. ``joint_limits=False``
    disables MuJoCo's joint-limit constraints (the package's integrator only reports crossings).
    ``mjcf_xml``: run that MJCF instead of :func:`mjcf_string` of ``psm``. Samples every
    ``round(1 / (sample_rate · timestep))`` steps and the last one; ``progress`` is accepted for
    the interface of :func:`dvrk_model.simulate.simulate` and ignored.
    """
    import time

    from .simulate import result_from_samples

    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    if not callable(controller):
        raise ValueError(f"controller must be callable (t, qbar, qbar_d) -> tau; got {type(controller).__name__}")
    q0 = np.asarray(qbar0, dtype=float)
    qd0 = np.zeros(N_ACTUATED) if qbar_d0 is None else np.asarray(qbar_d0, dtype=float)
    for name, v in (("qbar0", q0), ("qbar_d0", qd0)):
        if v.shape != (N_ACTUATED,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be {N_ACTUATED} finite numbers; got {v!r}")
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s; got {duration!r}")
    if not (math.isfinite(sample_rate) and sample_rate > 0):
        raise ValueError(f"sample_rate must be > 0 Hz; got {sample_rate!r}")
    ma = load_mjcf(mjcf_string(psm) if mjcf_xml is None else mjcf_xml, psm)
    mj, m, d = ma.mj, ma.model, ma.data
    if timestep is not None:
        if not (math.isfinite(timestep) and timestep > 0):
            raise ValueError(f"timestep must be > 0 s; got {timestep!r}")
        m.opt.timestep = float(timestep)
    if not joint_limits:
        m.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_LIMIT)
    dt = float(m.opt.timestep)
    steps = max(1, math.ceil(duration / dt - 1e-9))
    every = max(1, round(1.0 / (sample_rate * dt)))
    S = ma.S
    aid = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, nm) for nm in ACTUATED]
    if min(aid) < 0:
        raise ValueError(f"the MJCF has no motor named {ACTUATED[aid.index(min(aid))]!r}")
    lo, hi = m.actuator_ctrlrange[aid, 0], m.actuator_ctrlrange[aid, 1]
    ma.set_state(q0, qd0)
    mj.mj_forward(m, d)
    t_s, q_s, qd_s, w_s = [0.0], [q0.copy()], [qd0.copy()], [0.0]
    work, message, success = 0.0, "MuJoCo reached the end of the run.", True
    start = time.perf_counter()
    for n in range(steps):
        q, qd = ma.qbar()
        tau = np.asarray(controller(n * dt, q, qd), dtype=float)
        if tau.shape != (N_ACTUATED,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"controller must return {N_ACTUATED} finite joint forces; got {tau!r} at t = {n * dt:g} s")
        ctrl = np.clip(S @ tau, lo, hi)
        d.ctrl[aid] = ctrl
        mj.mj_step(m, d)
        q_new, qd_new = ma.qbar()
        if not (np.all(np.isfinite(q_new)) and np.all(np.isfinite(qd_new))):
            message, success = f"MuJoCo's state became non-finite at t = {(n + 1) * dt:g} s", False
            break
        work += float((S @ ctrl) @ (q_new - q))
        if (n + 1) % every == 0 or n + 1 == steps:
            t_s.append((n + 1) * dt)
            q_s.append(q_new)
            qd_s.append(qd_new)
            w_s.append(work)
    wall = time.perf_counter() - start
    integrator = mj.mjtIntegrator(m.opt.integrator).name.replace("mjINT_", "")
    return result_from_samples(psm, controller, np.array(t_s), np.array(q_s), np.array(qd_s), backend="mujoco",
                               method=f"MuJoCo {integrator}, timestep {dt:g} s", work=np.array(w_s),
                               nfev=n + 1, wall_time=wall, success=success, message=message)


# ---- picture ------------------------------------------------------------------------------------
#: dVRK joint values (rad, rad, m) of the pose in the README picture.
RENDER_POSE = (0.35, 0.5, 0.12)
_CAMERA = {"lookat": (0.0, -0.28, 0.0), "distance": 1.35, "azimuth": 200.0, "elevation": -20.0}
_SCENE = ('<asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.98" rgb2="0.75 0.8 0.88" '
          'width="64" height="64"/><texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" '
          'rgb2="0.9 0.91 0.92" width="256" height="256"/><material name="grid" texture="grid" texrepeat="6 6"/>'
          '</asset>')
_FLOOR = ('<light pos="0.6 -0.8 1.6" dir="-0.3 0.4 -1" diffuse="0.7 0.7 0.7"/>'
          '<geom name="floor" type="plane" pos="0 -0.3 -0.4" size="0.9 0.9 0.01" material="grid" '
          'contype="0" conaffinity="0"/>'
          '<geom name="rcm_marker" type="sphere" pos="0 0 0" size="0.016" rgba="0.85 0.2 0.2 1" '
          'contype="0" conaffinity="0"/>')


def _render_image(xml: str, arm: PSM, qbar: np.ndarray, width: int, height: int) -> np.ndarray:
    mj = _mujoco()
    visual = f'<visual><global offwidth="{width}" offheight="{height}"/></visual>'
    xml = xml.replace("<worldbody>", visual + _SCENE + "<worldbody>" + _FLOOR, 1)
    ma = load_mjcf(xml, arm)
    ma.set_state(qbar, np.zeros(N_ACTUATED))
    mj.mj_forward(ma.model, ma.data)
    cam = mj.MjvCamera()
    cam.type = int(mj.mjtCamera.mjCAMERA_FREE)
    cam.lookat[:] = _CAMERA["lookat"]
    cam.distance, cam.azimuth, cam.elevation = _CAMERA["distance"], _CAMERA["azimuth"], _CAMERA["elevation"]
    try:
        renderer = mj.Renderer(ma.model, height, width)
    except Exception as exc:                       # no OpenGL context: mujoco raises assorted types
        raise RuntimeError(f"MuJoCo cannot render offscreen here ({type(exc).__name__}: "
                           f"{(str(exc).splitlines() or ['no message'])[0]}); set MUJOCO_GL=egl or osmesa "
                           "before importing mujoco") from None
    with renderer as r:
        r.update_scene(ma.data, camera=cam)
        return r.render().copy()


def render_png(path: str | Path, arm: PSM | None = None, *, qbar: Any = None, width: int = 520,
               height: int = 520) -> str:
    """Render the arm in MuJoCo (offscreen) to a PNG: the folded MJCF beside the coupled one.

    ``qbar`` (3,): the pose (default :data:`RENDER_POSE` in dVRK values). Needs an OpenGL backend
    for MuJoCo (``MUJOCO_GL=egl`` or ``osmesa``, set before MuJoCo is imported); raises
    ``RuntimeError`` naming the problem when there is none. Written atomically.
    """
    from .draw import new_figure, save_figure
    from .dvrk import joints_from_dvrk

    arm = PSM(backend="newton-euler") if arm is None else arm
    q = joints_from_dvrk(RENDER_POSE)[0] if qbar is None else np.asarray(qbar, dtype=float)
    images = [_render_image(mjcf_string(arm, formulation=f), arm, q, width, height) for f in FORMULATIONS]
    fig = new_figure(figsize=(2 * width / 100, height / 100 + 0.6))
    titles = ("folded (default): exact dynamics, 3 joints;\nfolded links are not drawn",
              "--formulation coupled: every body in place,\njoint equalities (qacc ~1e-4 relative)")
    for i, (img, title) in enumerate(zip(images, titles)):
        ax = fig.add_subplot(1, 2, i + 1)
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(title, fontsize=9)
    u = np.asarray(RENDER_POSE) if qbar is None else None
    pose = (f"dVRK q = ({', '.join(f'{x:g}' for x in u)})" if u is not None
            else f"q̄ = ({', '.join(f'{x:g}' for x in q)})")
    fig.suptitle(f"The PSM rendered by MuJoCo (left: mjcf/psm.xml), {pose}; red: the RCM", fontsize=10)
    return save_figure(fig, path, dpi=100)


# ---- command line -------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.mjcf -o PATH [--params FILE] [--rigid] [--formulation F] [--render PNG]``.

    Exit 0 on success, 2 on bad input (one line on stderr).
    """
    import os

    parser = OneLineParser(prog="python -m dvrk_model.mjcf",
                           description="Write the MJCF (MuJoCo) model of the dVRK PSM without wrist, folded so that "
                                       "MuJoCo's dynamics equal the package's.")
    parser.add_argument("-o", "--output", help="MJCF file to write (atomically)")
    add_arm_arguments(parser)   # --arm, --params, --tool, --tool-length
    parser.add_argument("--rigid", action="store_true",
                        help="leave out joint friction and rotor inertia (damping, frictionloss, armature, offsets)")
    parser.add_argument("--formulation", choices=FORMULATIONS, default="folded",
                        help="folded (default): 3 joints, exact dynamics; coupled: every body in place on its own "
                             "joint, held by joint equalities (MuJoCo's soft constraints: ~1e-4 relative error)")
    parser.add_argument("--render", metavar="PNG", help="also render the arm offscreen to this PNG (needs OpenGL: "
                                                        "MUJOCO_GL=egl or osmesa; egl by default)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help (0) or a bad argument (2): return the code, as main() promises
        return int(exc.code or 0)
    if not args.output and not args.render:
        print(f"{parser.prog}: error: give -o/--output PATH (and/or --render PNG) (see --help)", file=sys.stderr)
        return 2
    try:
        from ._io import IMAGE_SUFFIXES, check_outputs

        check_outputs(("-o", args.output, None), ("--render", args.render, IMAGE_SUFFIXES), inputs=[args.params])
        arm = arm_from_args(args, backend="newton-euler")
        if args.output:
            fd = fold(arm, args.formulation)
            path = write_mjcf(args.output, arm, rigid=args.rigid, formulation=args.formulation)
            print(f"wrote {path}")
            if args.formulation == "folded" and any(p.kind == "coupled" for p in fd.parts):
                print(f"note: {', '.join(p.source for p in fd.parts if p.kind == 'coupled')} cannot be folded exactly for these parameters "
                      "(see dvrk_model.mjcf); they keep their own joints, held by joint equalities that MuJoCo "
                      "enforces softly (qacc error ~1e-4 to 1e-3 relative)", file=sys.stderr)
        if args.render:
            os.environ.setdefault("MUJOCO_GL", "egl")
            print(f"wrote {render_png(args.render, arm)}")
    except (ValueError, OSError, RuntimeError, ModuleNotFoundError) as exc:
        print(f"{parser.prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
