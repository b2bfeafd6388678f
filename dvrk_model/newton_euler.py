"""Recursive Newton–Euler inverse dynamics of a standard-DH tree, in the current frame, and its regressor.

Source: Siciliano et al., *Robotics: Modelling, Planning and Control*, §7.5
(eqs. 7.107–7.111 and 7.114); docs/model.md §8 (the recursion on the tree), §7 (the tree) and §10
(the linear parameters). Nothing else lives here: the partition of the
equations of motion is in :mod:`dvrk_model.dynamics`.

Glossary (every vector is expressed in frame k, the frame of body k)
--------------------------------------------------------------------
``p(k)``    parent of body k (−1: the base, frame 0); parents come first
``R``       ``R_k^{p(k)}``, rotation of frame k in its parent's frame (from ``A_k``)
``t``       position of O_k in the parent's frame (translation of ``A_k``)
``r``       ``r_{p(k),k}`` from O_{p(k)} to O_k, in frame k: ``Rᵀ t = (a_k, d_k sin α_k, d_k cos α_k)``
``w, wd``   angular velocity ω_k and acceleration ω̇_k of body k
``pdd``     linear acceleration p̈_k of the origin O_k (gravity folded in: p̈_0 = −g_0)
``π_k``     the 10 standard parameters of body k (docs/model.md §10), about O_k, in frame k:
            ``(m, m c_x, m c_y, m c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)`` with
            ``I = I_C + m (cᵀc 𝟙 − c cᵀ)``; ``h = m c`` is the first moment
``f, n``    force on body k from its parent and moment about O_k (body k and its subtree)
``z0``      ``(0, 0, 1)``: the joint axis z_{p(k)} in the parent's frame; ``Rᵀ z0`` is it in frame k

Forward (parents first), as docs/model.md §8 with the parent's state in place of link i−1's.
Backward (children first), linear in π (docs/model.md §10)::

    f_k = m p̈_k + ω̇_k × h + ω_k × (ω_k × h)           + Σ_children R_j f_j
    n_k = I ω̇_k + ω_k × (I ω_k) + h × p̈_k             + Σ_children (R_j n_j + t_j × R_j f_j)
    τ_k = (Rᵀ z0) · f_k   (prismatic)      τ_k = (Rᵀ z0) · (n_k + r × f_k)   (revolute)

(``n_k + r × f_k`` is docs/model.md §8's μ_k, the moment about O_{p(k)}; with ``h = m r_{k,Ck}``
and ``I = Ī + m(…)`` the two forms are equal.) Because every term is linear in π,
running the same backward pass on the columns of ``∂(f, n)/∂π_k`` instead of on
(f, n) gives the regressor ``Y`` with ``τ = Y π`` (Atkeson, An, Hollerbach 1986).

Shapes: ``table (..., n, 4)`` of ``(d, θ, a, α)`` at the current q; ``qd, qdd (..., n)``;
``pi (n, 10)``; ``g0 (3,)`` gravity acceleration in frame 0 (m/s², e.g. ``(−9.81, 0, 0)``);
``parents``: n integers, default the chain ``(−1, 0, …, n−2)``. Leading axes broadcast (a
batch of states). Object arrays of SymPy expressions are accepted in every argument.
SI units: m, rad, kg, N, N·m.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .dh import dh_transforms

__all__ = ["rnea", "regressor", "N_BODY_PARAMETERS", "BODY_PARAMETER_NAMES"]

#: The standard parameters of one body, in docs/model.md §10's order.
BODY_PARAMETER_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")
N_BODY_PARAMETERS = len(BODY_PARAMETER_NAMES)

_YZX, _ZXY = np.array([1, 2, 0]), np.array([2, 0, 1])   # cyclic index shifts for the cross product


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (``a_yzx b_zxy − a_zxy b_yzx``); float and object arrays alike."""
    return a.take(_YZX, -1) * b.take(_ZXY, -1) - a.take(_ZXY, -1) * b.take(_YZX, -1)


def _mtv(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Mᵀ v over the last axes (M ``(..., 3, 3)``, v ``(..., 3)``)."""
    return (v[..., None, :] @ M)[..., 0, :]


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]×`` (..., 3, 3) with ``[v]× u = v × u``."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)


def _inertia_map(v: np.ndarray) -> np.ndarray:
    """``L(v)`` (..., 3, 6) with ``I v = L(v) (I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)``."""
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([x, y, z, o, o, o], -1),
                     np.stack([o, x, o, y, z, o], -1),
                     np.stack([o, o, x, o, y, z], -1)], -2)


def _dtype(*arrays: Any) -> type:
    return object if any(np.asarray(x).dtype == object for x in arrays) else float


def _forward(table: np.ndarray, joints: str, qd: np.ndarray, qdd: np.ndarray, g0: Any,
             parents: Sequence[int], dt: type) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray],
                                                         list[np.ndarray]]:
    """Transforms ``A_k`` and ω_k, ω̇_k, p̈_k of every body (parents first; docs/model.md §8 forward pass)."""
    A = dh_transforms(table)
    batch = np.broadcast_shapes(table.shape[:-2], qd.shape[:-1], qdd.shape[:-1])
    z0 = np.array([0, 0, 1], dtype=dt)
    base = (np.zeros(batch + (3,), dtype=dt), np.zeros(batch + (3,), dtype=dt),
            np.broadcast_to(-np.asarray(g0, dtype=dt), batch + (3,)))   # ω_0 = ω̇_0 = 0, p̈_0 = −g_0
    W: list[np.ndarray] = []
    WD: list[np.ndarray] = []
    PDD: list[np.ndarray] = []
    for k, p in enumerate(parents):
        w, wd, pdd = base if p < 0 else (W[p], WD[p], PDD[p])
        R = A[..., k, :3, :3]
        r = _mtv(R, A[..., k, :3, 3])                                   # r_{p,k} in frame k
        qdk, qddk = qd[..., k, None], qdd[..., k, None]
        if joints[k] == "R":
            wd = _mtv(R, wd + qddk * z0 + qdk * _cross(w, np.broadcast_to(z0, w.shape)))
            w = _mtv(R, w + qdk * z0)
            pdd = _mtv(R, pdd) + _cross(wd, r) + _cross(w, _cross(w, r))
        else:
            w, wd = _mtv(R, w), _mtv(R, wd)
            pdd = (_mtv(R, pdd + qddk * z0) + 2 * qdk * _cross(w, R[..., 2, :])
                   + _cross(wd, r) + _cross(w, _cross(w, r)))
        W.append(w), WD.append(wd), PDD.append(pdd)
    return A, W, WD, PDD


def _backward(A: np.ndarray, joints: str, parents: Sequence[int], F: list[np.ndarray],
              N: list[np.ndarray]) -> list[np.ndarray]:
    """Children first: add each body's (f, n) (..., 3, P) into its parent's; joint forces τ_k (..., P).

    ``F[k]``, ``N[k]`` hold body k's own force and moment about O_k on entry (P columns:
    one for τ, the parameters for the regressor); they are accumulated in place.
    """
    n = len(parents)
    tau: list[Any] = [None] * n
    for k in reversed(range(n)):
        R, t = A[..., k, :3, :3], A[..., k, :3, 3]
        axis = A[..., k, 2, :3][..., None]                              # Rᵀ z0 in frame k, (..., 3, 1)
        if joints[k] == "P":
            tau[k] = (F[k] * axis).sum(axis=-2)
        else:
            r = _mtv(R, t)
            tau[k] = ((N[k] + _skew(r) @ F[k]) * axis).sum(axis=-2)
        p = parents[k]
        if p >= 0:
            RF = R @ F[k]
            F[p] = F[p] + RF
            N[p] = N[p] + R @ N[k] + _skew(t) @ RF
    return tau


def rnea(table: Any, joints: str, qd: Any, qdd: Any, pi: Any, g0: Any,
         parents: Sequence[int] | None = None) -> np.ndarray:
    """Joint forces τ (..., n) that produce ``qdd`` at ``(q, qd)`` under gravity ``g0``.

    ``τ = B(q) q̈ + C(q, q̇) q̇ + g(q)`` of the tree evaluated by the forward recursion
    (velocities, accelerations, parents first) and the backward recursion (forces,
    moments, children first), then the projection on the joint axes (N for a
    prismatic joint, N·m for a revolute one). The configuration q enters through
    ``table``, the DH table at q (see :meth:`dvrk_model.dh.Tree.table`); ``pi`` (n, 10)
    holds each body's standard parameters. Inputs are assumed already validated.
    """
    table = np.asarray(table)
    parents = tuple(range(-1, len(joints) - 1)) if parents is None else tuple(parents)
    dt = _dtype(table, qd, qdd, pi, g0)
    qd, qdd, pi = np.asarray(qd, dtype=dt), np.asarray(qdd, dtype=dt), np.asarray(pi, dtype=dt)
    A, W, WD, PDD = _forward(table, joints, qd, qdd, g0, parents, dt)
    F, N = [], []
    for k, (w, wd, pdd) in enumerate(zip(W, WD, PDD)):
        m, h, I6 = pi[k, 0], pi[k, 1:4], pi[k, 4:10]
        F.append((m * pdd + _cross(wd, h) + _cross(w, _cross(w, h)))[..., None])
        Iw = (_inertia_map(w) @ I6[..., None])[..., 0]
        Iwd = (_inertia_map(wd) @ I6[..., None])[..., 0]
        N.append((Iwd + _cross(w, Iw) + _cross(h, pdd))[..., None])
    tau = _backward(A, joints, parents, F, N)
    return np.stack(np.broadcast_arrays(*[t[..., 0] for t in tau]), axis=-1)


def regressor(table: Any, joints: str, qd: Any, qdd: Any, g0: Any,
              parents: Sequence[int] | None = None) -> np.ndarray:
    """The regressor ``Y`` (..., n, 10 n) with ``rnea(…, pi, g0) = Y @ pi.ravel()``.

    Column block k (10 columns) is ``∂τ/∂π_k``: body k's force and moment are linear
    in π_k (``f = [p̈, [ω̇]× + [ω]×[ω]×, 0] π_k``, ``n = [0, −[p̈]×, L(ω̇) + [ω]× L(ω)] π_k``
    with ``I v = L(v) I6``), and the backward pass carries these columns up the tree
    exactly as it carries (f, n) in :func:`rnea`. Independent of π by construction.
    """
    table = np.asarray(table)
    n = len(joints)
    parents = tuple(range(-1, n - 1)) if parents is None else tuple(parents)
    dt = _dtype(table, qd, qdd, g0)
    qd, qdd = np.asarray(qd, dtype=dt), np.asarray(qdd, dtype=dt)
    A, W, WD, PDD = _forward(table, joints, qd, qdd, g0, parents, dt)
    batch = W[0].shape[:-1]
    P = N_BODY_PARAMETERS * n
    F, N = [], []
    for k, (w, wd, pdd) in enumerate(zip(W, WD, PDD)):
        Fk = np.zeros(batch + (3, P), dtype=dt)
        Nk = np.zeros(batch + (3, P), dtype=dt)
        c = N_BODY_PARAMETERS * k
        Sw = _skew(w)
        Fk[..., :, c] = pdd
        Fk[..., :, c + 1:c + 4] = _skew(wd) + Sw @ Sw
        Nk[..., :, c + 1:c + 4] = -_skew(pdd)
        Nk[..., :, c + 4:c + 10] = _inertia_map(wd) + Sw @ _inertia_map(w)
        F.append(Fk), N.append(Nk)
    tau = _backward(A, joints, parents, F, N)
    return np.stack(np.broadcast_arrays(*tau), axis=-2)
