"""Fit a standard-DH table to a Pinocchio model of a serial arm, and check the DH Newton–Euler against it.

A URDF places a frame on each link wherever its author liked; the DH convention
(docs/model.md §1) puts frame i−1 with ``z_{i-1}`` on the axis of joint i. Both describe
the same rigid links, so for each link i there is a *constant* transform ``X_i``
from the URDF (Pinocchio joint) frame of link i to DH frame i:

    oMi(q) · X_i = B · T_0^i(q_DH),      q_DH = s ⊙ q + o,             (1)

with ``B`` the pose of DH frame 0 in the Pinocchio world, ``oMi`` Pinocchio's
pose of joint frame i, ``T_0^i`` the DH chain (:class:`~dvrk_model.dh.Chain`),
``s`` the joint signs and ``o`` the joint offsets. The tool frame ``E`` (URDF tool
frame in DH frame n) is constant likewise. Writing (1) with the product of
exponentials shows that it holds for all q exactly when ``B`` maps each signed DH
joint axis (the line ``z_{j-1}`` at ``q_DH = o``) onto the URDF's axis of joint j
at q = 0 (a line for a revolute joint, a direction for a prismatic one). So:

1. ``B`` is found by registering lines: Kabsch on the axis directions and the
   common-normal vectors between axes, then least squares for the translation;
   if the lines cannot be registered, the first joint j for which lines 1…j do
   not fit is named — ``z_{j-1}`` of the table (rows 1…j−1) is not the axis of j.
2. Optionally the offsets of joints 2…n−1 are refined locally (Gauss–Newton,
   at most :data:`MAX_OFFSET_REFINEMENT`): it absorbs rounding in the file's
   numbers (e.g. π/2 written as 1.57079632679), never a different zero.
3. ``X_i`` and ``E`` follow from (1) at q = 0 and are verified to be constant on
   random configurations: a table that does not fit the URDF is rejected there,
   the error naming the joint.
4. Each body's inertial (mass, centre of mass, inertia about it; Pinocchio has
   already lumped the bodies of fixed joints into their parent, e.g. ``ee_link``
   and ``tool0`` into the last link) is re-expressed in DH frame i:
   ``r_{i,Ci} = R_Xᵀ (c − p_X)``, ``Ī_i = R_Xᵀ I_c R_X``; gravity in DH frame 0 is
   ``g0 = R_Bᵀ g_world``. The result is a :class:`~dvrk_model.dynamics.TreeModel`.

Joint forces map as ``τ_URDF = s ⊙ τ_DH`` (virtual work), ``B_URDF = S B_DH S``
with ``S = diag(s)``. :func:`compare` checks the hand-written Newton–Euler
(τ, B, g, C q̇) and DH forward kinematics against Pinocchio's ``rnea``, ``crba``,
``computeGeneralizedGravity``, ``nonLinearEffects`` and frame placements.

Pinocchio is imported inside the functions (this is a validation layer; the
core stays numpy-only). Supported joints: 1-DoF revolute and prismatic (any
axis, ``nq = nv = 1``); every joint of the model must be in the chain (lock the
others with ``pinocchio.buildReducedModel``). Units: m, rad, kg, N, N·m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ._report import CheckRow
from .dh import Chain
from .dynamics import TreeModel
from .links import LinkInertial
from .se3 import frame_change, homogeneous, inverse, rotation_angle

__all__ = ["DHFit", "fit_dh", "compare", "MAX_OFFSET_REFINEMENT", "FIT_TOL"]

FIT_TOL = 1e-9                 # m and rad: a table fits if every axis and frame agrees this well
MAX_OFFSET_REFINEMENT = 1e-6   # rad or m: larger offset corrections are not rounding: pass offsets=
_SCREEN = 1e-5                 # m, rad: axes registered before refinement must agree this well
_PARALLEL = 1e-8               # |z_j × z_k| below this: the DH table says the axes are parallel
_FD_STEP = 1e-7                # central differences in the Gauss–Newton refinement


@dataclass(frozen=True, eq=False)
class DHFit:
    """A DH table fitted to a Pinocchio model: constant frames, joint map and the DH dynamic model.

    Frames are 4×4 homogeneous transforms (m): ``base`` is DH frame 0 in the
    Pinocchio world; ``link_frames[i-1]`` is DH frame i in Pinocchio's joint frame
    of link i; ``tool`` is the URDF tool frame in DH frame n (identity if no tool).
    Joint map ``q_DH = signs ⊙ q_URDF + offsets``. ``axis_error`` [rad] and
    ``axis_distance`` [m] per joint: how far the registered DH axis is from the
    URDF's; ``frame_variation`` (n + 1, 2): largest change of each ``X_i`` (and of
    the tool transform, last row) over the random configurations, (m, rad).
    ``dynamics`` is the DH chain with the URDF's inertials and gravity ``g0`` in
    DH frame 0; it takes and returns DH joint quantities.
    """

    chain: Chain
    joint_names: tuple[str, ...]
    joint_ids: tuple[int, ...]
    idx_q: tuple[int, ...]
    idx_v: tuple[int, ...]
    signs: np.ndarray
    offsets: np.ndarray
    base: np.ndarray
    link_frames: np.ndarray
    tool: np.ndarray
    tool_frame: str | None
    dynamics: TreeModel
    axis_error: np.ndarray
    axis_distance: np.ndarray
    frame_variation: np.ndarray

    @property
    def n(self) -> int:
        return self.chain.n

    def to_dh(self, q: Any) -> np.ndarray:
        """DH joint variables ``s ⊙ q + o`` (..., n) from the URDF's chain joint values (..., n)."""
        return self.signs * np.asarray(q, dtype=float) + self.offsets

    def to_urdf(self, q_dh: Any) -> np.ndarray:
        """URDF chain joint values ``(q_DH − o) / s`` (..., n) from DH joint variables (..., n)."""
        return (np.asarray(q_dh, dtype=float) - self.offsets) * self.signs

    def pin_q(self, q: Any, nq: int) -> np.ndarray:
        """Pinocchio configuration vector (nq,) with the chain joints set to ``q`` (n,)."""
        out = np.zeros(nq)
        out[list(self.idx_q)] = q
        return out


# --- small SE(3) helpers ---------------------------------------------------------------------------

def _rodrigues(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K


# --- reading the Pinocchio model -------------------------------------------------------------------

def _chain_joints(model: Any, joints: Sequence[str], chain: Chain) -> tuple[list[int], list[str]]:
    """Pinocchio joint ids of ``joints`` (chain order), checked: 1-DoF, serial, the whole model, types."""
    names = [str(j) for j in joints]
    if len(names) != chain.n:
        raise ValueError(f"joints must name the chain's {chain.n} joints in order; got {len(names)}: {names}")
    ids = []
    for name in names:
        if not model.existJointName(name):
            known = [model.names[i] for i in range(1, model.njoints)]
            raise ValueError(f"joints: the model has no joint {name!r}; its joints are {known}")
        ids.append(int(model.getJointId(name)))
    if model.njoints - 1 != chain.n:
        extra = [model.names[i] for i in range(1, model.njoints) if i not in ids]
        raise ValueError(f"the model has joints outside the chain {extra}; lock them first "
                         f"(pinocchio.buildReducedModel)")
    parent = 0
    for k, (jid, name) in enumerate(zip(ids, names), start=1):
        jm = model.joints[jid]
        if jm.nq != 1 or jm.nv != 1:
            raise ValueError(f"joint {k} ({name}): {jm.shortname()} has nq={jm.nq}, nv={jm.nv}; only 1-DoF "
                             f"revolute or prismatic joints with nq = nv = 1 are supported")
        if model.parents[jid] != parent:
            raise ValueError(f"joint {k} ({name}): its parent is joint {model.names[model.parents[jid]]!r}, "
                             f"not the previous joint of the chain; the chain must be serial, base first")
        parent = jid
    return ids, names


def _urdf_axes(model: Any, ids: list[int], names: list[str], chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    """Joint axes at q = 0 in the world: directions (n, 3) and points on them (n, 3)."""
    import pinocchio as pin

    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    u, c = np.zeros((len(ids), 3)), np.zeros((len(ids), 3))
    for k, jid in enumerate(ids):
        col = pin.getJointJacobian(model, data, jid, pin.ReferenceFrame.WORLD)[:, model.joints[jid].idx_v]
        v, w = col[:3], col[3:]
        kind = "R" if np.linalg.norm(w) > 0.5 else "P"
        if kind != chain.rows[k].joint:
            what = {"R": "revolute", "P": "prismatic"}
            raise ValueError(f"joint {k + 1} ({names[k]}): the URDF joint is {what[kind]}, "
                             f"the DH row is {what[chain.rows[k].joint]}")
        u[k] = w if kind == "R" else v
        c[k] = np.array(data.oMi[jid].translation)
        if kind == "R" and np.linalg.norm(v - np.cross(c[k], w)) > FIT_TOL:
            raise ValueError(f"joint {k + 1} ({names[k]}): not a pure rotation about an axis (helical?)")
    return u, c


def _body_name(model: Any, jid: int) -> str:
    """Name of the first body frame carried by joint ``jid`` (the URDF child link), else the joint's name."""
    import pinocchio as pin

    for f in model.frames:
        if f.parentJoint == jid and f.type == pin.FrameType.BODY:
            return str(f.name)
    return str(model.names[jid])


def _dh_axes(chain: Chain, signs: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed DH joint axes ``s_j z_{j-1}`` (n, 3) and origins ``O_{j-1}`` (n, 3) in frame 0, at q_DH = o."""
    F = chain.frames(offsets)
    return signs[:, None] * F[:-1, :3, 2], F[:-1, :3, 3]


# --- registration of the DH axes onto the URDF axes ------------------------------------------------

def _normal(c1: np.ndarray, d1: np.ndarray, c2: np.ndarray, d2: np.ndarray, parallel: bool) -> np.ndarray:
    """Common-normal vector from line 1 to line 2 (zero if they intersect)."""
    w = c2 - c1
    if parallel:
        return w - (w @ d1) * d1
    nrm = np.cross(d1, d2)
    nrm /= np.linalg.norm(nrm)
    return (w @ nrm) * nrm


def _register(zd: np.ndarray, od: np.ndarray, u: np.ndarray, c: np.ndarray, kinds: str,
              upto: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigid ``B`` mapping DH axes 1…upto onto URDF axes 1…upto; returns (B, angle errors, distances).

    Rotation: Kabsch on axis directions and common normals between revolute axes;
    translation: least squares on the revolute axes (minimum norm where free).
    """
    rev = [j for j in range(upto) if kinds[j] == "R"]
    P, Q = [zd[j] for j in range(upto)], [u[j] for j in range(upto)]
    for a in rev:
        for b in rev:
            if a < b:
                par = np.linalg.norm(np.cross(zd[a], zd[b])) < _PARALLEL
                P.append(_normal(od[a], zd[a], od[b], zd[b], par))
                Q.append(_normal(c[a], u[a], c[b], u[b], par))
    H = np.array(P).T @ np.array(Q)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.linalg.det(Vt.T @ U.T)])
    R = Vt.T @ D @ U.T
    if rev:
        proj = [np.eye(3) - np.outer(u[j], u[j]) for j in rev]
        A = np.concatenate(proj)
        y = np.concatenate([Pj @ (c[j] - R @ od[j]) for Pj, j in zip(proj, rev)])
        p = np.linalg.lstsq(A, y, rcond=1e-10)[0]
    else:
        p = np.zeros(3)
    B = homogeneous(R, p)
    return B, *_axis_errors(B, zd, od, u, c, kinds, upto)


def _axis_errors(B: np.ndarray, zd: np.ndarray, od: np.ndarray, u: np.ndarray, c: np.ndarray, kinds: str,
                 upto: int) -> tuple[np.ndarray, np.ndarray]:
    """Angle [rad] between each registered DH axis and the URDF axis; distance [m] (revolute)."""
    R, p = B[:3, :3], B[:3, 3]
    ang, dist = np.zeros(upto), np.zeros(upto)
    for j in range(upto):
        z = R @ zd[j]
        ang[j] = np.arctan2(np.linalg.norm(np.cross(z, u[j])), z @ u[j])
        if kinds[j] == "R":
            w = R @ od[j] + p - c[j]
            dist[j] = np.linalg.norm(w - (w @ u[j]) * u[j])
    return ang, dist


def _refine(chain: Chain, signs: np.ndarray, offsets: np.ndarray, B: np.ndarray, u: np.ndarray, c: np.ndarray,
            free: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton on (B, offsets[free]) minimising the axis residuals; returns (B, offsets)."""
    kinds = chain.joints

    def residual(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        Bx = homogeneous(_rodrigues(x[:3]) @ B[:3, :3], B[:3, 3] + x[3:6])
        o = offsets.copy()
        o[free] += x[6:]
        zd, od = _dh_axes(chain, signs, o)
        r = [(zd @ Bx[:3, :3].T - u).ravel()]
        for j in range(chain.n):
            if kinds[j] == "R":
                w = Bx[:3, :3] @ od[j] + Bx[:3, 3] - c[j]
                r.append(w - (w @ u[j]) * u[j])
        return np.concatenate(r), Bx, o

    x = np.zeros(6 + len(free))
    best = residual(x)
    for _ in range(4):
        J = np.stack([(residual(x + h)[0] - residual(x - h)[0]) / (2 * _FD_STEP)
                      for h in np.eye(x.size) * _FD_STEP], axis=1)
        x_new = x - np.linalg.lstsq(J, best[0], rcond=1e-10)[0]
        trial = residual(x_new)
        if np.abs(trial[0]).max() >= np.abs(best[0]).max():
            break
        x, best = x_new, trial
    if len(free) and np.abs(x[6:]).max() > MAX_OFFSET_REFINEMENT:
        return B, offsets
    return best[1], best[2]


# --- the fit ---------------------------------------------------------------------------------------

def _random_q(model: Any, ids: list[int], chain: Chain, rng: np.random.Generator, samples: int) -> np.ndarray:
    """Random chain joint values (samples, n): within the limits, at most ±π rad or ±0.5 m."""
    lo = np.array([model.lowerPositionLimit[model.joints[j].idx_q] for j in ids])
    hi = np.array([model.upperPositionLimit[model.joints[j].idx_q] for j in ids])
    span = np.array([np.pi if k == "R" else 0.5 for k in chain.joints])
    lo, hi = np.maximum(lo, -span), np.minimum(hi, span)
    bad = ~(lo < hi)
    lo[bad], hi[bad] = -span[bad], span[bad]
    return rng.uniform(lo, hi, (samples, len(ids)))


def _pin_frames(model: Any, ids: list[int], idx_q: list[int], q: np.ndarray,
                tool_id: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio joint frames (S, n, 4, 4) and tool frame (S, 4, 4) at chain values q (S, n)."""
    import pinocchio as pin

    data = model.createData()
    Ts, Tt = np.zeros(q.shape + (4, 4)), np.tile(np.eye(4), (len(q), 1, 1))
    for s, qs in enumerate(q):
        full = pin.neutral(model)
        full[idx_q] = qs
        pin.forwardKinematics(model, data, full)
        for k, jid in enumerate(ids):
            Ts[s, k] = data.oMi[jid].homogeneous
        if tool_id is not None:
            Tt[s] = pin.updateFramePlacement(model, data, tool_id).homogeneous
    return Ts, Tt


def _signs(signs: Any, n: int) -> np.ndarray | str:
    if signs is None:
        return np.ones(n)
    if isinstance(signs, str):
        if signs != "auto":
            raise ValueError(f"signs must be None, 'auto' or {n} values ±1; got {signs!r}")
        return signs
    s = np.asarray(signs, dtype=float)
    if s.shape != (n,) or not np.all(np.abs(s) == 1):
        raise ValueError(f"signs must be {n} values ±1 (q_DH = signs·q + offsets); got {signs!r}")
    return s


def fit_dh(model: Any, chain: Chain, joints: Sequence[str], tool: str | None = None, *,
           signs: Any = None, offsets: Any = None, refine_offsets: bool = True,
           samples: int = 32, seed: int = 0, tol: float = FIT_TOL) -> DHFit:
    """Fit the DH table ``chain`` to the Pinocchio ``model`` (a ``pinocchio.Model``) of a serial arm.

    ``joints``: the model's joint names, in chain order (joint 1 first);
    ``tool``: name of a frame on the last link (its pose in DH frame n is fitted);
    ``signs``: ±1 per joint (default all +1), or ``"auto"`` (joint 1 keeps +1, each
    other sign is chosen to fit); ``offsets`` (default 0): ``q_DH = signs ⊙ q_URDF +
    offsets``, in rad (revolute) or m (prismatic). ``refine_offsets`` lets joints
    2…n−1 move by at most :data:`MAX_OFFSET_REFINEMENT` to absorb rounding.
    The transforms are verified constant to ``tol`` (m, rad) on ``samples`` random
    configurations (seeded). Raises ``ValueError`` naming the joint where the table
    does not fit, e.g. ``"joint 3 (elbow_joint): DH row does not fit the URDF: …"``.
    """
    if not isinstance(chain, Chain):
        raise ValueError(f"chain must be a dvrk_model.dh.Chain; got {type(chain).__name__}")
    n, kinds = chain.n, chain.joints
    if not (isinstance(samples, (int, np.integer)) and samples >= 1):
        raise ValueError(f"samples must be an integer ≥ 1; got {samples!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a finite number > 0 (m and rad); got {tol!r}")
    ids, names = _chain_joints(model, joints, chain)
    sg = _signs(signs, n)
    o = np.zeros(n) if offsets is None else np.array(offsets, dtype=float)   # a copy: made read-only below
    if o.shape != (n,) or not np.all(np.isfinite(o)):
        raise ValueError(f"offsets must be {n} finite numbers (rad or m); got {offsets!r}")
    if np.any(np.asarray(model.armature) != 0):
        raise ValueError(f"model.armature must be zero (the DH Newton–Euler has no rotor inertia); "
                         f"got {np.asarray(model.armature).tolist()}")
    tool_id = None
    if tool is not None:
        if not model.existFrame(tool):
            raise ValueError(f"tool: the model has no frame {tool!r}")
        tool_id = int(model.getFrameId(tool))
        if model.frames[tool_id].parentJoint != ids[-1]:
            raise ValueError(f"tool frame {tool!r} is not on the last link of the chain (joint {names[-1]!r})")
    u, c = _urdf_axes(model, ids, names, chain)

    # 1. signs and base B: register the axes of joints 1…k for growing k (depth-first over the signs
    #    when signs="auto"); the deepest k that cannot be registered is the joint named. Rounding-level
    #    misfits pass this screen; steps 2–3 then decide at ``tol``.
    s, fail = _search_signs(chain, sg, o, u, c, max(tol, _SCREEN))
    if s is None:
        k, s_fail, ang_k, dist_k = fail
        raise ValueError(_misfit(model, chain, names, ids, k, s_fail, o, u, c, samples, seed, ang_k, dist_k))
    zd, od = _dh_axes(chain, s, o)
    B, ang, dist = _register(zd, od, u, c, kinds, n)

    # 2. local refinement of the offsets of joints 2…n−1 (joint 1 trades with B, joint n moves no axis).
    if refine_offsets and n > 2:
        B, o = _refine(chain, s, o, B, u, c, list(range(1, n - 1)))
        zd, od = _dh_axes(chain, s, o)
        ang, dist = _axis_errors(B, zd, od, u, c, kinds, n)

    # 3. constant frames X_i and E from (1) at q = 0, verified on random configurations.
    idx_q = [int(model.joints[j].idx_q) for j in ids]
    idx_v = [int(model.joints[j].idx_v) for j in ids]
    T0, Tt0 = _pin_frames(model, ids, idx_q, np.zeros((1, n)), tool_id)
    F0 = chain.frames(o)
    X = inverse(T0[0]) @ B @ F0[1:]
    E = inverse(B @ F0[-1]) @ Tt0[0] if tool_id is not None else np.eye(4)
    rng = np.random.default_rng(seed)
    q = _random_q(model, ids, chain, rng, samples)
    Ts, Tt = _pin_frames(model, ids, idx_q, q, tool_id)
    F = chain.frames(s * q + o)
    var = np.zeros((n + 1, 2))
    for i in range(n):
        var[i] = frame_change(inverse(Ts[:, i]) @ B @ F[:, i + 1], X[i])
    if tool_id is not None:
        var[n] = frame_change(inverse(B @ F[:, -1]) @ Tt, E)
    if var.max() > tol or max(ang.max(), dist.max()) > tol:
        s_ok, fail = _search_signs(chain, s, o, u, c, tol)
        if s_ok is None:
            k, s_fail, ang_k, dist_k = fail
            raise ValueError(_misfit(model, chain, names, ids, k, s_fail, o, u, c, samples, seed, ang_k, dist_k))
    for i in range(n + 1):
        if var[i].max() > tol:
            what = f"joint {i + 1} ({names[i]})" if i < n else f"tool frame {tool!r}"
            raise ValueError(f"{what}: DH row does not fit the URDF: the transform to DH frame "
                             f"{min(i + 1, n)} varies by {var[i, 0]:.3g} m / {var[i, 1]:.3g} rad over "
                             f"{samples} random configurations")

    # 4. inertials in DH frames, gravity in DH frame 0.
    links = []
    for i, jid in enumerate(ids):
        Y = model.inertias[jid]
        R, p = X[i, :3, :3], X[i, :3, 3]
        links.append(LinkInertial(float(Y.mass), R.T @ (np.array(Y.lever) - p),
                                  R.T @ np.array(Y.inertia) @ R, name=f"link {i + 1} ({_body_name(model, jid)})"))
    g0 = B[:3, :3].T @ np.array(model.gravity.linear)
    for arr in (s, o, B, X, E, ang, dist, var):
        arr.flags.writeable = False
    return DHFit(chain=chain, joint_names=tuple(names), joint_ids=tuple(ids), idx_q=tuple(idx_q),
                 idx_v=tuple(idx_v), signs=s, offsets=o, base=B, link_frames=X, tool=E, tool_frame=tool,
                 dynamics=TreeModel(chain, tuple(links), g0), axis_error=ang, axis_distance=dist,
                 frame_variation=var)


def _search_signs(chain: Chain, sg: np.ndarray | str, o: np.ndarray, u: np.ndarray, c: np.ndarray,
                  tol: float) -> tuple[np.ndarray | None, tuple]:
    """Signs for which the DH axes register onto the URDF axes, or ``(None, failure)``.

    Depth first over joints; with ``sg == "auto"`` joint 1 keeps +1 (a mirror gauge) and both signs of
    every later joint are tried, +1 first. ``failure = (k, signs, angle k, distance k)`` for the deepest
    joint k (1-based) whose axis could not be registered with axes 1…k−1.
    """
    n, auto = chain.n, isinstance(sg, str)
    start = np.ones(n) if auto else np.array(sg, dtype=float)
    deepest: list[tuple] = [(0, start, 0.0, 0.0)]

    def dfs(k: int, s: np.ndarray) -> np.ndarray | None:
        if k == n:
            return s
        for sk in ((1.0, -1.0) if auto and k > 0 else (start[k],)):
            s2 = s.copy()
            s2[k] = sk
            zd, od = _dh_axes(chain, s2, o)
            _, ang, dist = _register(zd, od, u, c, chain.joints, k + 1)
            if max(ang.max(), dist.max()) <= tol:
                found = dfs(k + 1, s2)
                if found is not None:
                    return found
            elif k + 1 > deepest[0][0]:
                deepest[0] = (k + 1, s2, float(ang[k]), float(dist[k]))
        return None

    return dfs(0, start.copy()), deepest[0]


def _misfit(model: Any, chain: Chain, names: list[str], ids: list[int], k: int, s: np.ndarray, o: np.ndarray,
            u: np.ndarray, c: np.ndarray, samples: int, seed: int, ang: float, dist: float) -> str:
    """Message for the first joint k whose axis does not fit: how much X_k varies, B from axes 1…k−1."""
    zd, od = _dh_axes(chain, s, o)
    B = _register(zd, od, u, c, chain.joints, k - 1)[0] if k > 1 else np.eye(4)
    idx_q = [int(model.joints[j].idx_q) for j in ids]
    q = np.concatenate([np.zeros((1, chain.n)),
                        _random_q(model, ids, chain, np.random.default_rng(seed), samples)])
    Ts, _ = _pin_frames(model, ids, idx_q, q, None)
    Xk = inverse(Ts[:, k - 1]) @ B @ chain.frames(s * q + o)[:, k]
    dm, dr = frame_change(Xk[1:], Xk[0])
    return (f"joint {k} ({names[k - 1]}): DH row does not fit the URDF: the transform to DH frame {k} "
            f"varies by {dm:.3g} m / {dr:.3g} rad over {samples} random configurations "
            f"(the axis of joint {k} is {ang:.3g} rad / {dist:.3g} m away from z_{k - 1} of DH rows 1…{k - 1}; "
            f"signs {s[:k].astype(int).tolist()})")


# --- the cross-check against Pinocchio -------------------------------------------------------------

def compare(fit: DHFit, model: Any, *, samples: int = 100, seed: int = 0, tolerance: float = 1e-10,
            prefix: str = "") -> list[CheckRow]:
    """Hand-written Newton–Euler and DH FK of ``fit`` against Pinocchio on random states.

    States: q within the limits (≤ π), q̇, q̈ uniform in [−2, 2] (seeded). Rows (largest
    absolute error over all states and entries, in N·m / N, kg·m², m, rad):
    τ vs ``rnea``; B vs ``crba`` (upper triangle, symmetrised); g vs
    ``computeGeneralizedGravity``; C q̇ vs ``nonLinearEffects − g``; tool position
    and orientation of ``B T_0^n(q_DH) E`` vs Pinocchio's frame placement; the
    frame-constancy of every ``X_i``. Each row's detail gives the reference's size.
    """
    import pinocchio as pin

    from ._pin import crba

    rng = np.random.default_rng(seed)
    n, s = fit.n, fit.signs
    tool_id = int(model.getFrameId(fit.tool_frame)) if fit.tool_frame is not None else None
    ids = list(fit.joint_ids)
    q = _random_q(model, ids, fit.chain, rng, samples)
    qd, qdd = rng.uniform(-2, 2, (2, samples, n))
    v = list(fit.idx_v)
    ref = {k: np.zeros((samples, n)) for k in ("tau", "g", "h")}
    ref["B"] = np.zeros((samples, n, n))
    data = model.createData()
    for k in range(samples):
        qf = fit.pin_q(q[k], model.nq)
        vf, af = np.zeros(model.nv), np.zeros(model.nv)
        vf[v], af[v] = qd[k], qdd[k]
        ref["tau"][k] = pin.rnea(model, data, qf, vf, af)[v]
        ref["B"][k] = crba(model, data, qf)[np.ix_(v, v)]
        ref["g"][k] = pin.computeGeneralizedGravity(model, data, qf)[v]
        ref["h"][k] = pin.nonLinearEffects(model, data, qf, vf)[v] - ref["g"][k]
    dyn, qh = fit.dynamics, fit.to_dh(q)
    ours = {"tau": s * dyn.rnea(qh, s * qd, s * qdd),
            "B": s[:, None] * dyn.mass_matrix(qh) * s,
            "g": s * dyn.gravity(qh),
            "h": s * dyn.velocity_term(qh, s * qd)}
    label = {"tau": ("τ = B q̈ + C q̇ + g vs pin.rnea", "N·m"),
             "B": ("B(q) vs pin.crba", "kg·m²"),
             "g": ("g(q) vs pin.computeGeneralizedGravity", "N·m"),
             "h": ("C(q, q̇) q̇ vs pin.nonLinearEffects − g", "N·m")}
    rows = []
    for key, (name, unit) in label.items():
        err = float(np.abs(ours[key] - ref[key]).max())
        rows.append(CheckRow(prefix + name, err, tolerance,
                             f"{samples} states, max |reference| {np.abs(ref[key]).max():.3g} {unit}"))
    Ts, Tt = _pin_frames(model, ids, list(fit.idx_q), q, tool_id)
    T_dh = fit.base @ fit.chain.frames(qh)
    if tool_id is not None:
        fk = T_dh[:, -1] @ fit.tool
        rows.append(CheckRow(prefix + f"FK position of {fit.tool_frame!r} vs Pinocchio",
                             float(np.abs(fk[:, :3, 3] - Tt[:, :3, 3]).max()), tolerance, "m"))
        rows.append(CheckRow(prefix + f"FK orientation of {fit.tool_frame!r} vs Pinocchio",
                             float(rotation_angle(inverse(Tt)[:, :3, :3] @ fk[:, :3, :3]).max()), tolerance, "rad"))
    var = max(max(frame_change(inverse(Ts[:, i]) @ T_dh[:, i + 1], fit.link_frames[i])) for i in range(n))
    rows.append(CheckRow(prefix + "URDF link frame → DH frame i constant", var, tolerance,
                         f"all {n} links, m / rad"))
    return rows
