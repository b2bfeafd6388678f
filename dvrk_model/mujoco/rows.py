"""The check's rows: MuJoCo's reading of the MJCF (and of the URDF) against the package's model."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..dvrk import X
from ..model import ACTUATED, N_ACTUATED
from ..psm import PSM
from .common import TOOL_SITE
from .writer import _limits_u, mjcf_string
from .runtime import full_mass_matrix, load_mjcf, load_urdf, MujocoArm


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
    from ..actuation import Actuation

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
    from .._report import CheckRow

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
