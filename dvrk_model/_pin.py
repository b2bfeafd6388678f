"""Pinocchio helpers for the cross-checks: two readings of one URDF, the maps to the package's coordinates,
and the pin 4.1.0 mimic workarounds.

Source: docs/model.md §7–§10, §14; the URDF's layout and values: :mod:`dvrk_model.urdf`.
One URDF with ``<mimic>`` joints is read twice:

- ``mimic=True``: every coupled body but the three driving ones becomes ``JointModelMimic``;
  ``nq = nv = 3`` and the configuration is the dVRK's joint values ``u = S (q̄ − s)``;
- ``mimic=False`` (the tag ignored): one joint per coupled body (the tree), configuration
  ``u_k = σ_k (q_k − q_k⁰) = A_u u``.

:class:`Readings` holds both with the maps between them and the package: q̄ → configurations,
efforts and matrices back to q̄ (``τ̄ = S τ_u``, ``B̄ = S M_u S``) or to the package's tree
joints (``τ_k = σ_k τ_{u,k}``), poses and Jacobians from ``base_link`` (the dVRK base frame)
back to DH frame 0 (``T_0 = Xᵀ T_base``), and the body parameters from the DH frames to
Pinocchio's joint frames (the URDF link frames; :func:`dvrk_model.urdf.parameter_frame_matrix`,
then Pinocchio's order m, h, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz). Every map is a permutation,
a sign or a constant linear change of frame, so comparisons through them stay exact.

Workarounds for pin 4.1.0 with mimic joints (each stated by a test in
``tests/test_pinocchio_bugs.py``):

- :func:`crba` always passes ``Convention.WORLD`` (the default LOCAL convention is
  right only on the first call with a fresh ``Data``) and fills the lower triangle;
- the Coriolis matrix is taken from the tree reading and projected with A
  (``computeCoriolisMatrix`` is wrong on the mimic model);
- ``aba``, ``computeJointTorqueRegressor`` raise on mimic models: forward dynamics is
  ``solve(M, τ − nle)``, the regressor comes from the tree reading.

Pinocchio is imported inside the functions, so importing this module is cheap.
Gravity: ``model.gravity.linear`` is gravity in the URDF's base link; :class:`Readings` sets it
to ``X g0`` from the arm's ``g0`` (frame 0), the same physical gravity as :class:`~dvrk_model.PSM`.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

__all__ = ["build_models", "Readings", "crba", "frame_id", "body_frame_id", "frame_pose", "frame_jacobian",
           "PIN_ORDER", "to_pin_order"]

#: Pinocchio's ``toDynamicParameters`` order as indices into docs/model.md §10's
#: (m, h_x, h_y, h_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz): m, h, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz.
PIN_ORDER = np.array([0, 1, 2, 3, 4, 5, 7, 6, 8, 9])


def to_pin_order(pi: Any) -> np.ndarray:
    """Standard parameters (..., 10) in docs/model.md §10's order → Pinocchio's ``toDynamicParameters`` order."""
    return np.asarray(pi, dtype=float)[..., PIN_ORDER]


def build_models(urdf_xml: str, g_base: Any) -> tuple[Any, Any]:
    """``(mimic_model, tree_model)`` read from the URDF text, both with gravity ``g_base`` (3,) m/s²
    in the URDF's base link.

    Raises ``ValueError`` with urdfdom's or Pinocchio's first complaint if Pinocchio cannot
    read the text (urdfdom prints its errors on the C-level stderr; they are captured here).
    """
    import pinocchio as pin

    models = {}
    for mimic in (False, True):        # the plain reading first: its complaint is about the file itself
        with _capture_c_stderr() as log:
            try:
                model = pin.buildModelFromXML(urdf_xml, mimic=mimic)
            except (RuntimeError, ValueError) as exc:
                model, error = None, str(exc).strip().splitlines()[0]
        if model is None:
            reason = next((ln.split("Error:", 1)[1].strip() for ln in log.text().splitlines() if "Error:" in ln), error)
            raise ValueError(f"Pinocchio cannot read the URDF{' with mimic=True' if mimic else ''}: {reason}")
        model.gravity.linear = np.asarray(g_base, dtype=float)
        models[mimic] = model
    return models[True], models[False]


class _capture_c_stderr:
    """Context manager: redirect file descriptor 2 to a temporary file; ``.text()`` afterwards."""

    def __enter__(self) -> "_capture_c_stderr":
        import tempfile

        sys.stderr.flush()
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        try:
            self._saved = os.dup(2)
            os.dup2(self._tmp.fileno(), 2)
        except OSError:          # no usable fd 2: leave stderr alone
            self._saved = None
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
        self._tmp.seek(0)
        self._text = self._tmp.read().decode("utf-8", "replace")
        self._tmp.close()

    def text(self) -> str:
        return self._text


class Readings:
    """Both Pinocchio readings of a URDF of ``arm`` and the maps between them and the package.

    ``arm``: a :class:`~dvrk_model.PSM`; ``urdf_xml``: the URDF text (default
    :func:`dvrk_model.urdf.urdf_string` of ``arm`` with ``names``); ``layout``: the
    :class:`dvrk_model.urdf.JointLayout` the URDF was written with (default
    :func:`dvrk_model.urdf.joint_layout` of ``arm`` with ``names``). Raises ``ValueError`` if
    Pinocchio cannot read the URDF or its joints are not the layout's.

    Attributes: ``mimic``, ``tree`` (pin models), ``mimic_data``, ``tree_data``, ``layout``,
    ``idx_mimic`` (3,) the configuration index of each driving joint (q̄ order), ``moving``
    the bodies with a tree joint and ``idx_tree`` their configuration indices.
    """

    def __init__(self, arm: Any, urdf_xml: str | None = None, layout: Any = None, names: str = "dvrk") -> None:
        from . import urdf

        self.arm = arm
        self.layout = urdf.joint_layout(arm, names) if layout is None else layout
        self.X = np.asarray(arm.arm.controller.base_rotation, dtype=float)
        xml = urdf.urdf_string(arm, names=names) if urdf_xml is None else urdf_xml
        self.mimic, self.tree = build_models(xml, self.X @ arm.g0)
        self.mimic_data, self.tree_data = self.mimic.createData(), self.tree.createData()
        lay = self.layout
        self.moving = lay.moving
        n_act = len(lay.actuated)
        if (self.mimic.nq, self.mimic.nv) != (n_act, n_act) or (self.tree.nq, self.tree.nv) != (len(self.moving),) * 2:
            raise ValueError(f"Pinocchio reads nq = {self.mimic.nq} (mimic) and {self.tree.nq} (tree); expected "
                             f"{n_act} and {len(self.moving)} for the arm's bodies")
        self.idx_mimic = np.array([self._idx(self.mimic, name) for name in lay.actuated])
        self.idx_tree = np.array([self._idx(self.tree, lay.joints[k].name) for k in self.moving])
        self._S = lay.signs
        self._A = np.asarray(arm.A, dtype=float)[list(self.moving)]
        self._sigma = lay.sigma[list(self.moving)]
        self._X4 = np.eye(4)
        self._X4[:3, :3] = self.X

    @staticmethod
    def _idx(model: Any, name: str) -> int:
        if not model.existJointName(name):
            names = [model.names[i] for i in range(1, model.njoints)]
            raise ValueError(f"the URDF read by Pinocchio has no joint {name!r} (joints: {', '.join(names)})")
        return int(model.joints[model.getJointId(name)].idx_q)

    # ---- states ----------------------------------------------------------------------------
    def mimic_q(self, qbar: Any) -> np.ndarray:
        """Configuration (3,) of the mimic reading at q̄: the dVRK's joint values in Pinocchio's order."""
        out = np.zeros(self.mimic.nq)
        out[self.idx_mimic] = self.layout.to_urdf(qbar)
        return out

    def mimic_v(self, qbar_rate: Any) -> np.ndarray:
        """Velocity or acceleration (3,) of the mimic reading: ``S q̄̇`` in Pinocchio's order."""
        out = np.zeros(self.mimic.nv)
        out[self.idx_mimic] = self.layout.rates_to_urdf(qbar_rate)
        return out

    def tree_q(self, qbar: Any) -> np.ndarray:
        """Configuration of the tree reading at q̄: ``A_u u`` (one value per moving body) in Pinocchio's order."""
        out = np.zeros(self.tree.nq)
        out[self.idx_tree] = (self.layout.A_u @ self.layout.to_urdf(qbar))[list(self.moving)]
        return out

    def tree_v(self, qbar_rate: Any) -> np.ndarray:
        """Velocity or acceleration of the tree reading: ``A_u S q̄̇`` in Pinocchio's order."""
        out = np.zeros(self.tree.nv)
        out[self.idx_tree] = (self.layout.A_u @ self.layout.rates_to_urdf(qbar_rate))[list(self.moving)]
        return out

    # ---- back to the package ---------------------------------------------------------------
    def qbar_efforts(self, tau: Any) -> np.ndarray:
        """Mimic-reading efforts (nv,) → τ̄ (3,): ``S τ_u``."""
        return np.asarray(tau, dtype=float)[self.idx_mimic] * self._S

    def qbar_matrix(self, M: Any) -> np.ndarray:
        """Mimic-reading matrix (nv, nv) (inertia, Coriolis) → q̄ coordinates (3, 3): ``S M_u S``."""
        i = self.idx_mimic
        return self._S[:, None] * np.asarray(M, dtype=float)[np.ix_(i, i)] * self._S

    def body_efforts(self, tau: Any) -> np.ndarray:
        """Tree-reading efforts (nv,) → the package's joint forces τ_k of the moving bodies: ``σ_k τ_{u,k}``."""
        return np.asarray(tau, dtype=float)[self.idx_tree] * self._sigma

    def body_matrix(self, M: Any) -> np.ndarray:
        """Tree-reading matrix (nv, nv) → the package's tree joints of the moving bodies: ``σ_k σ_l M_{kl}``."""
        i = self.idx_tree
        return self._sigma[:, None] * np.asarray(M, dtype=float)[np.ix_(i, i)] * self._sigma

    def project(self, tau_bodies: Any) -> np.ndarray:
        """Joint forces of the moving bodies (..., m) → τ̄ = Aᵀ τ (..., 3) (a fixed body's row of A is 0)."""
        return np.asarray(tau_bodies, dtype=float) @ self._A

    def project_matrix(self, M_bodies: Any) -> np.ndarray:
        """(m, m) on the moving bodies' joints → Aᵀ M A (3, 3)."""
        return self._A.T @ np.asarray(M_bodies, dtype=float) @ self._A

    def pose_frame0(self, T_base: Any) -> np.ndarray:
        """A pose (4, 4) in ``base_link`` (the dVRK base frame) → in DH frame 0: ``Xᵀ T``."""
        return self._X4.T @ np.asarray(T_base, dtype=float)

    def jacobian_qbar(self, J: Any) -> np.ndarray:
        """Mimic-reading Jacobian (6, nv) in base-link axes → frame-0 axes, columns ∂/∂q̄ (6, 3)."""
        J = np.asarray(J, dtype=float)[:, self.idx_mimic] * self._S
        return np.vstack([self.X.T @ J[:3], self.X.T @ J[3:]])

    # ---- parameters and the regressor (tree reading) ---------------------------------------
    def parameter_map(self) -> np.ndarray:
        """``M`` (10 (njoints − 1), 10 n): Pinocchio's dynamic parameters of the tree reading's joints
        (``model.inertias[i].toDynamicParameters()`` stacked) = ``M π`` with π the package's body
        parameters (docs/model.md §10, each about its DH frame's origin).

        Body k's block is Pinocchio's order of ``parameter_frame_matrix(T)``, ``T`` its DH frame in
        the frame of the joint that carries it: its own link frame ``L_k`` (``T = N_k``) for a moving
        body; for a fixed body, the link frame of its nearest moving ancestor (Pinocchio merges fixed
        links into it); a body fixed to the base carries no column (it moves no joint).
        """
        from .urdf import link_offsets, parameter_frame_matrix

        arm, lay = self.arm, self.layout
        N = link_offsets(arm)
        F = arm.body_frames(np.zeros(len(lay.actuated)))[1:]          # DH frames k in frame 0
        L = F @ np.linalg.inv(N)                                       # link frames L_k in frame 0
        M = np.zeros((10 * (self.tree.njoints - 1), 10 * arm.n))
        for k in range(arm.n):
            j = k
            while j >= 0 and lay.joints[j].kind == "fixed":
                j = arm.bodies[j].parent
            if j < 0:
                continue
            jid = self.tree.getJointId(lay.joints[j].name)
            T = np.linalg.solve(L[j], F[k])                            # DH frame k in link frame L_j
            M[10 * (jid - 1):10 * jid, 10 * k:10 * (k + 1)] = parameter_frame_matrix(T)[PIN_ORDER]
        return M

    def pin_parameters(self) -> np.ndarray:
        """Pinocchio's dynamic parameters of the tree reading, stacked (10 (njoints − 1),)."""
        return np.concatenate([np.asarray(self.tree.inertias[i].toDynamicParameters())
                               for i in range(1, self.tree.njoints)])

    def regressor_qbar(self, Y: Any) -> np.ndarray:
        """Pinocchio's joint torque regressor of the tree reading (nv, 10 (njoints − 1)) → the rigid-body
        columns of :meth:`dvrk_model.PSM.regressor` (3, 10 n): ``Aᵀ diag(σ) Y M``."""
        rows = np.asarray(Y, dtype=float)[self.idx_tree] * self._sigma[:, None]
        return self._A.T @ rows @ self.parameter_map()

    # ---- the reduced dynamics in q̄ from the mimic reading (single states) -------------------
    def rnea(self, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
        """τ̄ (3,) from ``pin.rnea`` on the mimic reading."""
        import pinocchio as pin

        return self.qbar_efforts(pin.rnea(self.mimic, self.mimic_data, self.mimic_q(qbar), self.mimic_v(qbar_d),
                                          self.mimic_v(qbar_dd)))

    def gravity(self, qbar: Any) -> np.ndarray:
        """ḡ (3,) from ``computeGeneralizedGravity`` on the mimic reading."""
        import pinocchio as pin

        return self.qbar_efforts(pin.computeGeneralizedGravity(self.mimic, self.mimic_data, self.mimic_q(qbar)))

    def nle(self, qbar: Any, qbar_d: Any) -> np.ndarray:
        """``C̄ q̄̇ + ḡ`` (3,) from ``nonLinearEffects`` on the mimic reading."""
        import pinocchio as pin

        return self.qbar_efforts(pin.nonLinearEffects(self.mimic, self.mimic_data, self.mimic_q(qbar),
                                                      self.mimic_v(qbar_d)))

    def mass_matrix(self, qbar: Any) -> np.ndarray:
        """B̄ (3, 3) from :func:`crba` (WORLD convention) on the mimic reading."""
        return self.qbar_matrix(crba(self.mimic, self.mimic_data, self.mimic_q(qbar)))

    def forward_dynamics(self, qbar: Any, qbar_d: Any, tau: Any) -> np.ndarray:
        """q̄̈ (3,) = ``solve(B̄, τ̄ − nle)`` (``aba`` refuses mimic joints)."""
        return np.linalg.solve(self.mass_matrix(qbar), np.asarray(tau, dtype=float) - self.nle(qbar, qbar_d))


def crba(model: Any, data: Any, q: Any) -> np.ndarray:
    """Joint-space inertia ``M(q)`` (nv, nv), symmetric, by CRBA in the WORLD convention.

    The workaround for pin 4.1.0: with mimic joints, ``crba`` in the default LOCAL
    convention accumulates error over calls on the same ``Data``.
    """
    import pinocchio as pin

    M = np.array(pin.crba(model, data, np.asarray(q, dtype=float), pin.Convention.WORLD))
    return np.triu(M) + np.triu(M, 1).T


def frame_id(model: Any, name: str) -> int:
    """Index of the (first) frame ``name``; ``ValueError`` if the model has none."""
    if not model.existFrame(name):
        raise ValueError(f"the URDF has no frame {name!r}")
    return int(model.getFrameId(name))


def body_frame_id(model: Any, name: str) -> int:
    """Index of the BODY frame of link ``name`` (a joint may have the same name); ``ValueError`` if none."""
    import pinocchio as pin

    if not model.existFrame(name, pin.FrameType.BODY):
        raise ValueError(f"the URDF has no link {name!r}")
    return int(model.getFrameId(name, pin.FrameType.BODY))


def frame_pose(model: Any, data: Any, q: Any, fid: int) -> np.ndarray:
    """Pose (4, 4) of frame ``fid`` in the base frame at configuration ``q``."""
    import pinocchio as pin

    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return np.array(data.oMf[fid].homogeneous)


def frame_jacobian(model: Any, data: Any, q: Any, fid: int) -> np.ndarray:
    """Geometric Jacobian (6, nv) of frame ``fid``: rows (v of its origin; ω), in base-frame axes."""
    import pinocchio as pin

    q = np.asarray(q, dtype=float)
    return np.array(pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED))
