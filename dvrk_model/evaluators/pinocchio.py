"""Pinocchio as an evaluator (``backend="pinocchio"``): its RNEA, CRBA, gravity, Coriolis matrix and joint
torque regressor on the arm's tree, reduced with A like the hand-written recursion.

The Pinocchio model is built here from the arm's description (one ``JointModelRZ``/``PZ`` per body
of the tree, placed by the bodies' DH rows; each body's inertial moved from its DH frame to its
joint frame), with every body as an independent joint — no mimic joints, so none of Pinocchio
4.1's mimic bugs (docs/model.md §14) apply — and the couplings applied outside:
``τ̄ = Aᵀ τ(A q̄ + c, A q̄̇, A q̄̈)``. The URDF export and its mimic reading are compared in
:mod:`dvrk_model.check` (its Pinocchio rows). Needs ``pin`` (``pip install pin``); a missing
package is said in one line. One Python call per state: a reference, not a fast path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._actuated import ActuatedFromRigid
from ..se3 import rot, trans

__all__ = ["PinocchioEvaluator", "evaluator", "parameters_in_joint_frame"]

_PIN_ORDER = (0, 1, 2, 3, 4, 5, 7, 6, 8, 9)   # package (…, Ixx, Ixy, Ixz, Iyy, Iyz, Izz) → pin (…, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)


def _import_pin() -> Any:
    try:
        import pinocchio as pin
    except ModuleNotFoundError:
        raise ValueError("backend='pinocchio' needs the Python package 'pin' (pip install pin)") from None
    return pin


def parameters_in_joint_frame(pi: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Standard parameters π (10,) of a body in frame B → in frame A, ``T = A_T_B`` (4, 4): linear in π.

    ``h_A = R h + m p``; second moments ``S = Σ m r rᵀ = ½ tr(I) 𝟙 − I``,
    ``S_A = R S_B Rᵀ + (R h) pᵀ + p (R h)ᵀ + m p pᵀ``, ``I_A = tr(S_A) 𝟙 − S_A``.
    """
    R, p = T[:3, :3], T[:3, 3]
    m, h = pi[0], pi[1:4]
    I = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
    S = 0.5 * np.trace(I) * np.eye(3) - I
    Rh = R @ h
    SA = R @ S @ R.T + np.outer(Rh, p) + np.outer(p, Rh) + m * np.outer(p, p)
    IA = np.trace(SA) * np.eye(3) - SA
    return np.array([m, *(Rh + m * p), IA[0, 0], IA[0, 1], IA[0, 2], IA[1, 1], IA[1, 2], IA[2, 2]])


class PinocchioEvaluator(ActuatedFromRigid):
    """Pinocchio on ``arm``'s tree (any object with ``tree_model``, ``A``, ``c``, ``g0``)."""

    name = "pinocchio"
    single = None

    def __init__(self, arm: Any) -> None:
        pin = _import_pin()
        self._pin = pin
        tree = arm.tree_model.tree
        rows, parents = tree.rows, tree.parents
        model = pin.Model()
        n = len(rows)
        ids, post, const = [0] * n, [np.eye(4)] * n, [0.0] * n
        children: dict[int, list[int]] = {}
        for k, parent in enumerate(parents):
            children.setdefault(parent, []).append(k)
        order: list[int] = []                        # depth first: Pinocchio needs each subtree contiguous

        def visit(k: int) -> None:
            for c in children.get(k, []):
                order.append(c)
                visit(c)

        visit(-1)
        for k in order:
            r, parent = rows[k], parents[k]
            before = np.eye(4) if parent < 0 else post[parent]
            if r.joint == "R":
                placement, joint, after = before, pin.JointModelRZ(), trans(z=r.d) @ trans(x=r.a) @ rot("x", r.alpha)
                const[k] = r.theta
            else:
                placement, joint, after = before @ rot("z", r.theta), pin.JointModelPZ(), trans(x=r.a) @ rot("x", r.alpha)
                const[k] = r.d
            jid = model.addJoint(0 if parent < 0 else ids[parent], joint, pin.SE3(placement[:3, :3], placement[:3, 3]),
                                 f"joint_{k}")
            pi = parameters_in_joint_frame(arm.tree_model.parameters[k], after)
            model.appendBodyToJoint(jid, pin.Inertia.FromDynamicParameters(pi[list(_PIN_ORDER)]), pin.SE3.Identity())
            ids[k], post[k] = jid, after
        model.gravity.linear = np.asarray(arm.g0, dtype=float)
        self._model, self._data = model, model.createData()
        self._idx = [model.joints[j].idx_q for j in ids]
        self._const = np.array(const, dtype=float)
        self._A, self._c = np.asarray(arm.A, dtype=float), np.asarray(arm.c, dtype=float)
        # package parameters (DH frames) → pin's (joint frames, pin's order): block-diagonal, linear
        self._M = np.zeros((10 * n, 10 * n))
        for k in range(n):
            for i in range(10):
                e = np.zeros(10)
                e[i] = 1.0
                self._M[10 * (ids[k] - 1):10 * ids[k], 10 * k + i] = parameters_in_joint_frame(e, post[k])[list(_PIN_ORDER)]

    # -- per state, in pin's joint order --
    def _q(self, qbar: np.ndarray) -> np.ndarray:
        q = np.empty(self._model.nq)
        q[self._idx] = qbar @ self._A.T + self._c + self._const
        return q

    def _v(self, qbar_d: np.ndarray) -> np.ndarray:
        v = np.empty(self._model.nv)
        v[self._idx] = qbar_d @ self._A.T
        return v

    def _vec(self, tau: np.ndarray) -> np.ndarray:
        return np.asarray(tau)[self._idx] @ self._A

    def _mat(self, M: np.ndarray) -> np.ndarray:
        M = np.asarray(M)[np.ix_(self._idx, self._idx)]
        return self._A.T @ M @ self._A

    def _each(self, f: Any, shape: tuple[int, ...], *states: np.ndarray) -> np.ndarray:
        batch = np.broadcast_shapes(*(s.shape[:-1] for s in states))
        flat = [np.broadcast_to(s, batch + s.shape[-1:]).reshape(-1, s.shape[-1]) for s in states]
        out = np.array([f(*(x[i] for x in flat)) for i in range(flat[0].shape[0])]).reshape(batch + shape)
        return out

    def rnea(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self._model, self._data
        return self._each(lambda q, v, a: self._vec(pin.rnea(m, d, self._q(q), self._v(v), self._v(a))),
                          (self._A.shape[1],), qbar, qbar_d, qbar_dd)

    def gravity(self, qbar: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self._model, self._data
        return self._each(lambda q: self._vec(pin.computeGeneralizedGravity(m, d, self._q(q))),
                          (self._A.shape[1],), qbar)

    def velocity_term(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self._model, self._data

        def h(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            u = self._q(q)
            return self._vec(pin.nonLinearEffects(m, d, u, self._v(v))) - self._vec(pin.computeGeneralizedGravity(m, d, u))

        return self._each(h, (self._A.shape[1],), qbar, qbar_d)

    def mass_matrix(self, qbar: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self._model, self._data

        def B(q: np.ndarray) -> np.ndarray:
            M = np.array(pin.crba(m, d, self._q(q), pin.Convention.WORLD))
            return self._mat(np.triu(M) + np.triu(M, 1).T)

        n = self._A.shape[1]
        return self._each(B, (n, n), qbar)

    def coriolis(self, qbar: np.ndarray, qbar_d: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self._model, self._data
        n = self._A.shape[1]
        return self._each(lambda q, v: self._mat(pin.computeCoriolisMatrix(m, d, self._q(q), self._v(v))),
                          (n, n), qbar, qbar_d)

    def regressor(self, qbar: np.ndarray, qbar_d: np.ndarray, qbar_dd: np.ndarray) -> np.ndarray:
        pin, m, d = self._pin, self._model, self._data
        n = self._A.shape[1]

        def Y(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
            Yp = np.array(pin.computeJointTorqueRegressor(m, d, self._q(q), self._v(v), self._v(a)))
            return self._A.T @ Yp[self._idx] @ self._M

        return self._each(Y, (n, self._M.shape[1]), qbar, qbar_d, qbar_dd)


def evaluator(arm: Any, backend: str = "pinocchio") -> PinocchioEvaluator:
    return PinocchioEvaluator(arm)
