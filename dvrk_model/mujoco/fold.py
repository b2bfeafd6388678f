"""The folding: the arm's tree of bodies as a 3-joint polar tree with the same energies (docs/mujoco.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..dh import frame_jacobian
from ..dvrk import SIGNS, tool_length_of
from ..model import ACTUATED, N_ACTUATED, STAGE_RANGE, TOOL_BODY
from ..psm import POLAR_CHAIN, PSM
from ..se3 import inverse, trans
from .common import _clean, _fmt, FOLD_TOL, REFLECTED_GRAVCOMP, _SAMPLES, _SEED, _tidy, _vec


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
    """The folded tree of ``arm``: three carriers (the polar R-R-P chain of docs/model.md §6) and the parts.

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
    with the three carriers' (the polar chain's frames, docs/model.md §6), in this order: rigid on a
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
