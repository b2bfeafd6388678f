"""MuJoCo's reading of the MJCF or URDF (:class:`MujocoArm`) and the simulation in MuJoCo."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from ..dvrk import X, affine_map
from ..model import ACTUATED, N_ACTUATED
from ..psm import PSM

from ..sim_result import result_from_samples
from .common import TOOL_SITE
from .writer import mjcf_string

# ---- reading it back in MuJoCo -------------------------------------------------------------------
def _mujoco() -> Any:
    """The ``mujoco`` module, or a one-line :class:`~dvrk_model._cli.MissingDependency` (a ValueError and
    a ModuleNotFoundError) naming the package to install."""
    from .._cli import require

    return require("mujoco", purpose="MuJoCo (simulate --backend mujoco, check --mjcf, mjcf --render)")


#: MuJoCo's warnings that mean the simulation is no longer valid (it resets the state and goes on).
_FATAL_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL", "mjWARN_INERTIA")


def _warnings(mj: Any, d: Any) -> list[str]:
    """Names of the fatal MuJoCo warnings raised so far in ``d``."""
    out = []
    for name in _FATAL_WARNINGS:
        w = getattr(mj.mjtWarning, name, None)
        if w is not None and d.warning[int(w)].number > 0:
            out.append(name.replace("mjWARN_", ""))
    return out


#: Largest |qacc| (rad/s², m/s²) accepted at the start of a MuJoCo run (beyond: a state MuJoCo cannot step).
MAX_QACC = 1e8


class _quiet_warnings:
    """Route MuJoCo's warnings (printed once per kind, up to hundreds of lines) to nowhere while a run
    steps; the run reads ``d.warning`` instead and reports them in one line."""

    def __init__(self, mj: Any) -> None:
        self.mj = mj

    def __enter__(self) -> None:
        get = getattr(self.mj, "get_mju_user_warning", None)
        self.old = get() if get is not None else None
        if hasattr(self.mj, "set_mju_user_warning"):
            self.mj.set_mju_user_warning(lambda msg: None)

    def __exit__(self, *exc: Any) -> None:
        if hasattr(self.mj, "set_mju_user_warning"):
            self.mj.set_mju_user_warning(self.old)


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
    if sample_rate * dt > 1.0 + 1e-9:
        raise ValueError(f"sample_rate {sample_rate:g} Hz exceeds MuJoCo's step rate 1/timestep = {1 / dt:g} Hz "
                         "(one sample per step at most); lower --sample-rate or the timestep")
    steps = max(1, math.ceil(duration / dt - 1e-9))
    every = max(1, round(1.0 / (sample_rate * dt)))
    S = ma.S
    aid = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_ACTUATOR, nm) for nm in ACTUATED]
    if min(aid) < 0:
        raise ValueError(f"the MJCF has no motor named {ACTUATED[aid.index(min(aid))]!r}")
    lo, hi = m.actuator_ctrlrange[aid, 0], m.actuator_ctrlrange[aid, 1]
    ma.set_state(q0, qd0)
    with _quiet_warnings(mj):
        mj.mj_forward(m, d)
    if _warnings(mj, d) or not np.all(np.isfinite(d.qacc)) or np.abs(d.qacc).max(initial=0.0) > MAX_QACC:
        raise ValueError(f"MuJoCo cannot start this run: its accelerations at the initial state are not usable "
                         f"(max |qacc| = {np.abs(d.qacc).max(initial=0.0):.3g}, warnings: "
                         f"{', '.join(_warnings(mj, d)) or 'none'}); check the initial velocity, g0 and the masses")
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
        with _quiet_warnings(mj):
            mj.mj_step(m, d)
        q_new, qd_new = ma.qbar()
        bad = _warnings(mj, d)
        if bad or not (np.all(np.isfinite(q_new)) and np.all(np.isfinite(qd_new))):
            message = (f"MuJoCo became unstable at t = {(n + 1) * dt:g} s ({', '.join(bad)}: it resets the state)"
                       if bad else f"MuJoCo's state became non-finite at t = {(n + 1) * dt:g} s")
            success = False
            break
        work += float((S @ ctrl) @ (q_new - q))
        if (n + 1) % every == 0 or n + 1 == steps:
            t_s.append((n + 1) * dt)
            q_s.append(q_new)
            qd_s.append(qd_new)
            w_s.append(work)
    wall = time.perf_counter() - start
    if not success and len(t_s) < 2:
        raise ValueError(f"{message}; nothing to report (check the initial velocity, g0 and the masses)")
    integrator = mj.mjtIntegrator(m.opt.integrator).name.replace("mjINT_", "")
    return result_from_samples(psm, controller, np.array(t_s), np.array(q_s), np.array(qd_s), backend="mujoco",
                               method=f"MuJoCo {integrator}, timestep {dt:g} s", work=np.array(w_s),
                               nfev=n + 1, wall_time=wall, success=success, message=message)


def track_with_tip_force(psm: PSM, reference: Any, tip_force: Any, duration: float, *, timestep: float = 1e-3,
                         kp: Any = (200.0, 200.0, 2000.0), kd: Any = (20.0, 20.0, 100.0),
                         mjcf_xml: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Track ``reference`` in MuJoCo under the package's feed-forward plus PD, with a known force at the
    tool tip: the validation of :mod:`dvrk_model.estimate`.

    ``reference(t) -> (q̄, q̄̇, q̄̈)`` (each (3,), home coordinates); ``tip_force(t) -> F`` (3,) [N] in
    the dVRK base frame (= MuJoCo's world), applied at the site ``tool_tip`` through ``xfrc_applied``
    on its body (with the moment of the offset to the body's centre of mass). Control at every step
    (``timestep`` [s], MuJoCo's Euler): ``τ̄ = feedforward(q̄_r, q̄̇_r, q̄̈_r) + kp (q̄_r − q̄) + kd (q̄̇_r − q̄̇)``
    (kp N·m/rad, N/m; kd N·m·s/rad, N·s/m), sent as ``ctrl = S τ̄``. Returns ``t`` (N,), and ``q̄``,
    ``q̄̇``, the motors' ``τ̄`` (N, 3) at every step (before it). ValueError if the state becomes non-finite.
    """
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    for name, fn in (("reference", reference), ("tip_force", tip_force)):
        if not callable(fn):
            raise ValueError(f"{name} must be callable t -> ...; got {type(fn).__name__}")
    if not (math.isfinite(duration) and duration > 0) or not (math.isfinite(timestep) and timestep > 0):
        raise ValueError(f"duration and timestep must be > 0 s; got {duration!r}, {timestep!r}")
    ma = load_mjcf(mjcf_string(psm) if mjcf_xml is None else mjcf_xml, psm)
    mj, m, d = ma.mj, ma.model, ma.data
    m.opt.timestep = float(timestep)
    sid = mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, TOOL_SITE)
    if sid < 0:
        raise ValueError(f"the MJCF has no site {TOOL_SITE!r}")
    bid = int(m.site_bodyid[sid])
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    q, qd, _ = (np.asarray(x, dtype=float) for x in reference(0.0))
    ma.set_state(q, qd)
    mj.mj_forward(m, d)
    n = max(1, int(round(duration / timestep)))
    out = np.zeros((3, n, N_ACTUATED))
    for k in range(n):
        t = k * timestep
        q, qd = ma.qbar()
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ValueError(f"MuJoCo's state became non-finite at t = {t:g} s")
        qr, qrd, qrdd = (np.asarray(x, dtype=float) for x in reference(t))
        tau = psm.feedforward(qr, qrd, qrdd) + kp * (qr - q) + kd * (qrd - qd)
        out[:, k] = q, qd, tau
        F = np.asarray(tip_force(t), dtype=float)
        d.ctrl[:] = ma.S @ tau
        d.xfrc_applied[:] = 0.0
        d.xfrc_applied[bid, :3] = F
        d.xfrc_applied[bid, 3:] = np.cross(d.site_xpos[sid] - d.xipos[bid], F)
        mj.mj_step(m, d)
    return np.arange(n) * timestep, out[0], out[1], out[2]
