"""Cross-checks of the hand-written model against Pinocchio, yourdfpy and the identities of docs/model.md.

``python -m dvrk_model.check`` prints one row per comparison (largest error over
the sampled states, the tolerance, pass/FAIL) and exits 0 only if every row
passes (1 if one fails, 2 on bad input). The same functions are used by the tests.
``--bodies dvrk`` (default: the real mechanism's tree) or ``--bodies notes`` (the notes' chain).

States: the home state (q̄ = q̄̇ = q̄̈ = 0) plus ``samples`` random states with q̄
uniform within the joint limits, q̄̇ uniform in ±:data:`VELOCITY_SCALE` and q̄̈
in ±:data:`ACCEL_SCALE` (dVRK-like speeds), drawn with
``np.random.default_rng(seed)``.

The URDF is in the dVRK's joint values and base frame (:mod:`dvrk_model.urdf`); every
Pinocchio and yourdfpy result is brought back to q̄ and DH frame 0 through
:class:`dvrk_model._pin.Readings` (signs, permutations, the rotation X: exact maps), and
compared there. Rows (errors are the largest absolute difference, SI units):

- ``model §…``: identities of the model itself (sections of docs/model.md) (RCM, p5 = p4 + d5 z4, full DH =
  polar DH, home pose), docs/model.md §4–§6;
- ``pin mimic: …``: Pinocchio reading the URDF with ``mimic=True`` (nq = 3, the dVRK's
  joint values): tool-frame pose and Jacobian, the rcm frame, every body's link frame
  (against the DH frames: the geometry, which the tool pose does not depend on, docs/model.md §6),
  ``rnea``, ``crba`` (WORLD convention), ``nonLinearEffects − computeGeneralizedGravity``
  against C̄ q̄̇, gravity, forward dynamics ``solve(M + armature, τ − nle − friction)``,
  joint limits, the URDF's ``damping``/``friction`` against ``arm.actuation``, and ``rnea`` with
  ``model.armature`` set to the arm's (Pinocchio's rnea and crba add it) plus the friction
  Pinocchio read from the URDF (``friction · sign(u̇) + damping · u̇``) against
  ``actuator_forces − offset`` (the offset is the one term neither URDF nor Pinocchio has);
- ``pin tree: …``: the same URDF read without mimic (one joint per coupled body, at
  ``A_u u``): the zero-pose mapping (same tool pose), its dynamics against the tree's
  Newton–Euler and, projected with A, against the mimic reading, ``computeCoriolisMatrix``
  projected with A against :meth:`PSM.coriolis`, and the linear parameters: Pinocchio's
  dynamic parameters against the package's moved into the link frames
  (:func:`dvrk_model.urdf.parameter_frame_matrix`), Pinocchio's regressor times them against
  its ``rnea``, and ``Aᵀ Y`` against the rigid-body columns of :meth:`PSM.regressor`;
- ``friction: …``: ``actuator_forces − rnea`` against armature and friction computed here
  from ``arm.actuation``, and ``regressor @ parameters = actuator_forces`` — both on the arm
  and on the same arm with :data:`PROBE_ACTUATION` (so that they test something when the
  arm has no friction);
- ``yourdfpy: …``: tool-frame and rcm-frame poses with the mimic joints driven from the
  dVRK's joint values;
- ``generated code: …``: the closed forms (:mod:`dvrk_model.generated.psm_dynamics`) against
  the hand-written recursion — skipped, with the reason, when the generated backend cannot
  evaluate the arm (:func:`generated_unavailable`).

The rows against Pinocchio and yourdfpy always use the hand-written Newton–Euler
(``PSM(backend="newton-euler")``), whatever backend the arm passed in uses.

See docs/model.md §14 for the Pinocchio 4.1.0 mimic bugs these rows avoid (:mod:`dvrk_model._pin`).
Gravity ``g0`` (m/s², frame 0) is the model's; the URDF does not carry it (Pinocchio gets
``X g0`` in ``base_link``).
"""

from __future__ import annotations

import io
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ._cli import OneLineParser, add_arm_arguments, arm_from_args, nonneg_int
from ._parse import check_mjcf_size
from ._validate import quote
from ._build import backend_line
from ._report import CheckRow, all_passed, format_table, rows_to_json
from .arm import Geometry
from .model import BODY_SETS
from .psm import PSM, Actuation
from .urdf import (
    BASE_LINK,
    DEFAULT_VELOCITY,
    default_velocity,
    FRAME0_LINK,
    LIMIT_DECIMALS,
    NAME_SETS,
    RCM_FRAME,
    TOOL_TIP,
    JointLayout,
    joint_layout,
    link_offsets,
    urdf_string,
)

__all__ = [
    "States", "UrdfError", "sample_states", "inspect_urdf", "spec_rows", "pinocchio_rows", "friction_rows",
    "yourdfpy_rows", "generated_rows", "generated_unavailable", "hand_written", "run_checks", "main",
    "TOL_KINEMATICS", "TOL_DYNAMICS", "TOL_FORWARD_DYNAMICS", "TOL_LIMITS", "TOL_WRITTEN", "PROBE_ACTUATION",
    "VELOCITY_SCALE", "ACCEL_SCALE", "DEFAULT_SAMPLES",
]

# Tolerances: two exact float64 computations of the same quantity (SI units, quantities of order 1–10).
TOL_KINEMATICS = 1e-12        # m and dimensionless: poses, Jacobians, the RCM point
TOL_DYNAMICS = 1e-12          # N·m, N, kg·m², kg, and regressor entries (m/s², m²/s², ...): torques, matrices
TOL_FORWARD_DYNAMICS = 1e-11  # rad/s², m/s²: solving with B̄ amplifies rounding by cond(B̄) (~1e2)
TOL_LIMITS = 10.0 ** -LIMIT_DECIMALS  # rad, m: the URDF's position limits are written rounded to 1e-12
TOL_WRITTEN = 0.0             # numbers the URDF writes round-trip exact (efforts, damping, friction)

VELOCITY_SCALE = DEFAULT_VELOCITY   # rad/s, rad/s, m/s
ACCEL_SCALE = (2.0, 2.0, 0.4)       # rad/s², rad/s², m/s²
DEFAULT_SAMPLES = 100
#: Friction and rotor inertia the friction rows also run with (dVRK-like magnitudes; N·m, N·m·s/rad,
#: kg·m² for yaw and pitch, N, N·s/m, kg for insertion).
PROBE_ACTUATION = Actuation(coulomb=(0.03, 0.05, 0.3), viscous=(0.02, 0.03, 1.5), offset=(0.01, -0.02, 0.4),
                            armature=(0.01, 0.02, 0.2))


class UrdfError(ValueError):
    """The text is not a URDF of this project's PSM (malformed, another robot, or missing pieces)."""


@dataclass(frozen=True)
class States:
    """Home state first, then random states: ``qbar``, ``qbar_d``, ``qbar_dd`` each (n, 3)."""

    qbar: np.ndarray
    qbar_d: np.ndarray
    qbar_dd: np.ndarray

    def __len__(self) -> int:
        return len(self.qbar)


def sample_states(arm: PSM, samples: int = DEFAULT_SAMPLES, seed: int = 0) -> States:
    """Home plus ``samples`` random states within ``arm.limits`` (see the module docstring).

    >>> s = sample_states(PSM(), 4, seed=1)
    >>> len(s), s.qbar.shape, float(np.abs(s.qbar[0]).max())
    (5, (5, 3), 0.0)
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 0:
        raise ValueError(f"samples must be an integer >= 0; got {samples!r}")
    rng = np.random.default_rng(seed)
    lo, hi = arm.limits.lower, arm.limits.upper
    N_ACTUATED = len(lo)
    v, a = _scales(arm, VELOCITY_SCALE), _scales(arm, ACCEL_SCALE)
    z = np.zeros((1, N_ACTUATED))
    q = np.vstack([z, rng.uniform(lo, hi, (samples, N_ACTUATED))])
    qd = np.vstack([z, rng.uniform(-v, v, (samples, N_ACTUATED))])
    qdd = np.vstack([z, rng.uniform(-a, a, (samples, N_ACTUATED))])
    return States(q, qd, qdd)


# ---- is this our URDF? -------------------------------------------------------------------------
def inspect_urdf(text: str, arm: PSM | None = None) -> str:
    """Raise :class:`UrdfError` unless ``text`` is a URDF of ``arm``'s bodies (default ``PSM()``).

    Returns the joint names it uses (``"dvrk"`` or ``"outer"``, :data:`dvrk_model.urdf.NAME_SETS`).
    Checks the name, type, parent and child of every body's joint, which joint each
    ``<mimic>`` follows, and the fixed ``dh_frame_0``, ``tool_tip`` and ``rcm`` frames; every
    *value* (origins, axes, multipliers, inertials, limits) is left to the numerical rows, so a
    wrong value fails a named row instead.
    """
    arm = PSM(backend="newton-euler") if arm is None else arm
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise UrdfError(f"malformed URDF (XML error: {exc})") from None
    if root.tag != "robot":
        raise UrdfError(f"not a URDF: the root element is <{root.tag}>, not <robot>")
    from ._limits import check_limit

    try:
        check_limit("urdf_links", max(len(root.findall("link")), len(root.findall("joint"))), "links of the URDF")
    except ValueError as exc:
        raise UrdfError(str(exc)) from None
    joints = {j.get("name"): j for j in root.findall("joint")}
    robot = root.get("name", "?")

    def fail(reason: str) -> UrdfError:
        found = ", ".join(quote(str(n)) for n in sorted(str(n) for n in joints)[:8]) or "none"   # names may hold newlines
        return UrdfError(f"not a dvrk_model PSM URDF (robot {robot!r}): {reason} (joints found: {found})")

    names = next((n for n in NAME_SETS if joint_layout(arm, n).actuated[0] in joints), None)
    if names is None:
        raise fail(" or ".join(f"no joint {joint_layout(arm, n).actuated[0]!r}" for n in NAME_SETS))
    layout = joint_layout(arm, names)

    def link_of(j: ET.Element, tag: str) -> str | None:
        el = j.find(tag)
        return None if el is None else el.get("link")

    for uj in layout.joints:
        j = joints.get(uj.name)
        if j is None:
            raise fail(f"no joint {uj.name!r} (body {uj.body!r} of the arm's {arm.n} bodies)")
        if j.get("type") != uj.kind:
            raise fail(f"joint {uj.name!r} must be {uj.kind}"
                       + (" (Pinocchio reads mimic joints only if revolute or prismatic)" if uj.mimic else "")
                       + f"; got {j.get('type')!r}")
        if (link_of(j, "parent"), link_of(j, "child")) != (uj.parent_link, uj.body):
            raise fail(f"joint {uj.name!r} must connect {uj.parent_link!r} to {uj.body!r}; "
                       f"got {link_of(j, 'parent')!r} to {link_of(j, 'child')!r}")
        mimic = j.find("mimic")
        if uj.mimic is not None and (mimic is None or mimic.get("joint") != uj.mimic):
            raise fail(f"joint {uj.name!r} must <mimic> {uj.mimic!r}")
        if uj.mimic is None and mimic is not None:
            raise fail(f"joint {uj.name!r} must not be a mimic joint")
    extra = sorted(str(n) for n, j in joints.items() if j.get("type") != "fixed"
                   and n not in {uj.name for uj in layout.joints})
    if extra:
        raise fail(f"joint {extra[0]!r} is none of the arm's {arm.n} bodies ({arm.body_set} bodies: "
                   f"{', '.join(b.name for b in arm.bodies)})")
    frames = [(FRAME0_LINK, BASE_LINK), (TOOL_TIP, arm.bodies[arm.tool_index].name)]
    if arm.rcm_index is not None:
        frames.append((RCM_FRAME, arm.bodies[arm.rcm_index].name))
    for frame, parent in frames:
        fixed = [j for j in joints.values() if j.get("type") == "fixed" and link_of(j, "child") == frame]
        if not fixed or link_of(fixed[0], "parent") != parent:
            raise fail(f"no fixed frame {frame!r} on {parent!r}")
    return names


# ---- rows ---------------------------------------------------------------------------------------
def _row(name: str, errors: Iterable[float], tol: float, detail: str = "") -> CheckRow:
    e = np.asarray(list(errors) if not isinstance(errors, np.ndarray) else errors, dtype=float)
    return CheckRow(name, float(np.max(e)) if e.size else float("nan"), tol, detail)


def _err(a: Any, b: Any) -> np.ndarray:
    """Largest absolute difference per state (leading axis)."""
    d = np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))
    return d.reshape(len(d), -1).max(axis=1)


def spec_rows(arm: PSM, states: States) -> list[CheckRow]:
    """Identities of docs/model.md §4–§6 on the model's own kinematics (no URDF involved)."""
    if arm.rcm_index is None or arm.arm.polar is None:     # the identities of an arm with an RCM and a polar form
        return []
    g = arm.geometry
    tool, holder, path = arm.tool_index, arm.rcm_index, arm.tool_path
    if holder not in path:
        return []
    F = arm.frames(states.qbar)                       # (n, len(path) + 1, 4, 4): frame 0, then the tool's path
    i4, i5 = path.index(holder) + 1, len(path)
    p4, z4, p5 = F[:, i4, :3, 3], F[:, i4, :3, 2], F[:, i5, :3, 3]
    d5 = arm.joint_map(states.qbar)[:, tool]
    home = arm.fk(np.zeros(len(arm.joint_names)))
    distance = g.b * np.cos(g.gamma) if isinstance(g, Geometry) else arm.arm.rcm_distance(g)
    rows = [_row("model §4: RCM p4 + b cosγ z4 = 0", _err(p4 + distance * z4, 0 * p4), TOL_KINEMATICS)]
    if arm.bodies[tool].parent == holder and arm.bodies[tool].joint == "P":
        rows.append(_row("model §4: p5 = p4 + d5 z4", _err(p5, p4 + d5[:, None] * z4), TOL_KINEMATICS))
    return rows + [
        _row("model §6: full DH T05 = polar DH T03", _err(arm.fk(states.qbar), arm.polar_fk(states.qbar)),
             TOL_KINEMATICS),
        _row("model §5: home tip at RCM, z5 = -x0", [np.abs(home[:3, 3]).max(),
                                                     np.abs(home[:3, 2] - (-1, 0, 0)).max()], TOL_KINEMATICS),
    ]


def _scales(arm: PSM, scale: Any) -> np.ndarray:
    """The per-joint sampling scale: the Classic's (rad, rad, m) entries by each joint's unit."""
    if len(arm.joint_names) == len(scale):
        return np.asarray(scale, dtype=float)
    return np.array([scale[2] if u == "m" else scale[0] for u in arm.arm.units], dtype=float)


def _progress(it: Iterable[Any], show: bool, desc: str) -> Iterable[Any]:
    if not show:
        return it
    try:
        from tqdm import tqdm
    except ModuleNotFoundError:
        return it
    return tqdm(it, desc=desc, file=sys.stderr, leave=False)


def _friction(act: Actuation, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Rotor inertia and joint friction (..., 3), written out here from docs/model.md §10 (not psm's code):
    ``I_a q̄̈ + f_c sign(q̄̇) + f_v q̄̇ + f_o`` with sign(0) = 0."""
    out = np.empty(np.broadcast_shapes(np.shape(qd), np.shape(qdd)))
    for j in range(len(act.coulomb)):
        v, a = qd[..., j], qdd[..., j]
        coulomb = np.where(v > 0, act.coulomb[j], np.where(v < 0, -act.coulomb[j], 0.0))
        out[..., j] = act.armature[j] * a + coulomb + act.viscous[j] * v + act.offset[j]
    return out


def _layout_of(arm: PSM, urdf_xml: str) -> JointLayout:
    try:
        return joint_layout(arm, inspect_urdf(urdf_xml, arm))
    except UrdfError:
        raise
    except ValueError as exc:
        raise UrdfError(str(exc)) from None


def _pin_limit_errors(arm: PSM, r: Any, velocity: Sequence[float]) -> tuple[float, float, float, float, float]:
    """What Pinocchio's mimic and tree readings (``r``, :class:`dvrk_model._pin.Readings`) hold of the arm's
    limits and friction, against the model: the largest error of the position, effort and velocity
    limits of the mimic reading, of every tree joint's limits (multiplier × its driver's), and of the
    damping and friction Pinocchio read (viscous, Coulomb)."""
    act = arm.actuation
    m3, mt = r.mimic, r.tree
    lay = r.layout
    lo_u, hi_u = np.sort(np.stack([lay.to_urdf(arm.limits.lower), lay.to_urdf(arm.limits.upper)]), axis=0)
    im = r.idx_mimic
    lim_err = max(np.abs(m3.lowerPositionLimit[im] - lo_u).max(), np.abs(m3.upperPositionLimit[im] - hi_u).max())
    eff_err = np.abs(m3.effortLimit[im] - arm.limits.effort).max()
    vel_err = np.abs(m3.velocityLimit[im] - np.asarray(velocity)).max()
    # every joint of the tree reading (coupled ones too): multiplier × its driver's range, |multiplier| ×
    # its velocity and effort limits (URDF mimic offsets are 0)
    tree_err = 0.0
    for k, it in zip(r.moving, r.idx_tree):
        j = int(np.flatnonzero(lay.A_u[k])[0])
        mult = lay.A_u[k, j]
        lo, hi = sorted((mult * lo_u[j], mult * hi_u[j]))
        iv = mt.joints[mt.getJointId(lay.joints[k].name)].idx_v
        tree_err = max(tree_err, abs(mt.lowerPositionLimit[it] - lo), abs(mt.upperPositionLimit[it] - hi),
                       abs(mt.velocityLimit[iv] - abs(mult) * velocity[j]),
                       abs(mt.effortLimit[iv] - abs(mult) * arm.limits.effort[j]))
    dyn_err = max(np.abs(m3.damping[im] - act.viscous).max(), np.abs(m3.friction[im] - act.coulomb).max())
    return lim_err, eff_err, vel_err, tree_err, dyn_err


def pinocchio_rows(arm: PSM, urdf_xml: str, states: States, progress: bool = False,
                   regressor: Callable[..., Any] | None = None) -> list[CheckRow]:
    """Pinocchio's two readings of ``urdf_xml`` (mimic and tree) against the model, per state.

    ``regressor``: the function that gives Pinocchio's joint torque regressor (default
    ``pinocchio.computeJointTorqueRegressor``; the tests pass a wrong one).
    """
    import pinocchio as pin

    from . import _pin

    try:
        r = _pin.Readings(arm, urdf_xml, _layout_of(arm, urdf_xml))
    except UrdfError:
        raise
    except ValueError as exc:
        raise UrdfError(str(exc)) from None
    regressor = pin.computeJointTorqueRegressor if regressor is None else regressor
    m3, d3, mt, dt = r.mimic, r.mimic_data, r.tree, r.tree_data
    has_rcm = arm.rcm_index is not None
    tip3, tipt = _pin.frame_id(m3, TOOL_TIP), _pin.frame_id(mt, TOOL_TIP)
    rcm3 = _pin.frame_id(m3, RCM_FRAME) if has_rcm else None
    velocity = default_velocity(arm)
    links3 = [_pin.body_frame_id(m3, b.name) for b in arm.bodies]
    A, act = arm.A, arm.actuation
    moving = list(r.moving)
    q, qd, qdd = states.qbar, states.qbar_d, states.qbar_dd

    # the hand-written model, batched; URDF link frame k is L_k = T_0^k N_k^-1 (dvrk_model.urdf)
    T_ref, J_ref = arm.fk(q), arm.jacobian(q)
    L_ref = arm.body_frames(q)[:, 1:] @ np.linalg.inv(link_offsets(arm))
    tau_ref, B_ref = arm.rnea(q, qd, qdd), arm.mass_matrix(q)
    h_ref, g_ref, C_ref = arm.velocity_term(q, qd), arm.gravity(q), arm.coriolis(q, qd)
    qt = arm.joint_map(q)
    taut_ref = arm.tree_model.rnea(qt, qd @ A.T, qdd @ A.T)[:, moving]
    Bt_ref = arm.tree_model.mass_matrix(qt)[:, moving][:, :, moving]
    Y_ref = arm.regressor(q, qd, qdd)[..., :10 * arm.n]
    # forward dynamics: the model's accelerations for a torque the model did not produce
    tau_in = tau_ref + np.linspace(-1.0, 1.0, len(arm.joint_names))
    fd_ref = arm.forward_dynamics(q, qd, tau_in)
    Ia = np.diag(act.armature)
    fric = _friction(act, qd, np.zeros_like(qd))
    M_par = r.parameter_map()
    pin_par = r.pin_parameters()
    # the mimic reading with the arm's rotor inertia in model.armature (Pinocchio's rnea adds armature·a; the
    # URDF cannot carry it), plus the friction Pinocchio read from the URDF: the motors' forces but the offset
    ma = pin.Model(m3)
    ma.armature[r.idx_mimic] = act.armature
    da = ma.createData()
    act_ref = arm.actuator_forces(q, qd, qdd) - act.offset

    n = len(states)
    out: dict[str, np.ndarray] = {k: np.empty(n) for k in (
        "tip", "rcm", "links", "jac", "rnea", "crba", "nle", "grav", "fd", "tree_tip", "tree_rnea", "tree_crba",
        "tree_rnea_projected", "tree_crba_projected", "tree_coriolis_projected", "tree_regressor_pin", "reg", "act")}
    for s in _progress(range(n), progress, "pinocchio"):
        u, v, a = r.mimic_q(q[s]), r.mimic_v(qd[s]), r.mimic_v(qdd[s])
        out["tip"][s] = np.abs(r.pose_frame0(_pin.frame_pose(m3, d3, u, tip3)) - T_ref[s]).max()
        out["rcm"][s] = np.abs(d3.oMf[rcm3].translation).max() if has_rcm else 0.0
        out["links"][s] = max(np.abs(r.pose_frame0(d3.oMf[f].homogeneous) - L_ref[s, k]).max()
                              for k, f in enumerate(links3))
        out["jac"][s] = np.abs(r.jacobian_qbar(_pin.frame_jacobian(m3, d3, u, tip3)) - J_ref[s]).max()
        tau3 = r.qbar_efforts(pin.rnea(m3, d3, u, v, a))
        out["rnea"][s] = np.abs(tau3 - tau_ref[s]).max()
        M3 = r.qbar_matrix(_pin.crba(m3, d3, u))
        out["crba"][s] = np.abs(M3 - B_ref[s]).max()
        nle = r.qbar_efforts(pin.nonLinearEffects(m3, d3, u, v))
        g3 = r.qbar_efforts(pin.computeGeneralizedGravity(m3, d3, u))
        out["nle"][s] = np.abs(nle - g3 - h_ref[s]).max()
        out["grav"][s] = np.abs(g3 - g_ref[s]).max()
        out["fd"][s] = np.abs(np.linalg.solve(M3 + Ia, tau_in[s] - nle - fric[s]) - fd_ref[s]).max()
        friction_u = ma.friction * np.sign(v) + ma.damping * v
        out["act"][s] = np.abs(r.qbar_efforts(pin.rnea(ma, da, u, v, a) + friction_u) - act_ref[s]).max()

        ut, vt, at = r.tree_q(q[s]), r.tree_v(qd[s]), r.tree_v(qdd[s])
        out["tree_tip"][s] = np.abs(r.pose_frame0(_pin.frame_pose(mt, dt, ut, tipt)) - T_ref[s]).max()
        taut_pin = pin.rnea(mt, dt, ut, vt, at)
        taut = r.body_efforts(taut_pin)
        out["tree_rnea"][s] = np.abs(taut - taut_ref[s]).max()
        out["tree_rnea_projected"][s] = np.abs(r.project(taut) - tau3).max()
        Mt = r.body_matrix(_pin.crba(mt, dt, ut))
        out["tree_crba"][s] = np.abs(Mt - Bt_ref[s]).max()
        out["tree_crba_projected"][s] = np.abs(r.project_matrix(Mt) - M3).max()
        Ct = r.body_matrix(pin.computeCoriolisMatrix(mt, dt, ut, vt))
        out["tree_coriolis_projected"][s] = np.abs(r.project_matrix(Ct) - C_ref[s]).max()
        Y = np.array(regressor(mt, dt, ut, vt, at))
        out["tree_regressor_pin"][s] = np.abs(Y @ pin_par - taut_pin).max()
        out["reg"][s] = np.abs(r.regressor_qbar(Y) - Y_ref[s]).max()

    lim_err, eff_err, vel_err, tree_err, dyn_err = _pin_limit_errors(arm, r, velocity)
    par_err = np.abs(pin_par - M_par @ arm.tree_model.parameters.ravel()).max()
    K, D = TOL_KINEMATICS, TOL_DYNAMICS
    rcm_row = [_row("pin mimic: rcm frame at base origin", out["rcm"], K)] if has_rcm else []
    return [
        _row("pin mimic: tool_tip pose = PSM.fk", out["tip"], K),
        *rcm_row,
        _row("pin mimic: link frames = DH frames", out["links"], K),
        _row("pin mimic: tool_tip Jacobian = PSM.jacobian", out["jac"], K),
        _row("pin mimic: rnea = PSM.rnea", out["rnea"], D),
        _row("pin mimic: crba (WORLD) = PSM.mass_matrix", out["crba"], D),
        _row("pin mimic: nle - g = PSM.velocity_term", out["nle"], D),
        _row("pin mimic: gravity = PSM.gravity", out["grav"], D),
        _row("pin mimic: solve(M + Ia, tau - nle - f) = PSM.forward_dynamics", out["fd"], TOL_FORWARD_DYNAMICS),
        _row("pin mimic: position limits = PSM.limits (dVRK values)", [lim_err], TOL_LIMITS),
        _row("pin mimic: effort limits = PSM.limits", [eff_err], TOL_WRITTEN),
        _row("pin mimic: velocity limits = urdf.DEFAULT_VELOCITY", [vel_err], TOL_WRITTEN),
        _row("pin mimic: damping, friction = PSM.actuation viscous, coulomb", [dyn_err], TOL_WRITTEN),
        _row("pin mimic: rnea + armature + URDF friction = PSM.actuator_forces - offset", out["act"], D),
        _row("pin tree: tool_tip pose at A_u u = PSM.fk", out["tree_tip"], K),
        _row("pin tree: every joint's limits = multiplier x its driver's", [tree_err], TOL_LIMITS),
        _row("pin tree: rnea = tree Newton-Euler", out["tree_rnea"], D),
        _row("pin tree: crba = tree B(q)", out["tree_crba"], D),
        _row("pin tree: A^T rnea = pin mimic rnea", out["tree_rnea_projected"], D),
        _row("pin tree: A^T M A = pin mimic crba", out["tree_crba_projected"], D),
        _row("pin tree: A^T C A = PSM.coriolis", out["tree_coriolis_projected"], D),
        _row("pin tree: dynamic parameters = PSM parameters in link frames", [par_err], D),
        _row("pin tree: regressor @ dynamic parameters = pin rnea", out["tree_regressor_pin"], D),
        _row("pin tree: A^T Y M = PSM.regressor (bodies)", out["reg"], D),
    ]


def _with_actuation(arm: PSM, actuation: Actuation) -> PSM:
    bodies = arm.bodies if arm.body_set == "custom" else None
    if actuation.n != len(arm.joint_names):
        actuation = Actuation(**{k: np.resize(v, len(arm.joint_names)) for k, v in actuation.coefficients.items()})
    return PSM(arm.geometry, arm.links, arm.g0, arm.limits, arm=arm.arm, bodies=bodies, actuation=actuation,
               backend="newton-euler", tool=arm.tool, tool_length=arm.tool_length if arm.tool is None else None)


def friction_rows(arm: PSM, states: States) -> list[CheckRow]:
    """``actuator_forces − rnea`` and ``regressor @ parameters`` against ``actuator_forces``, on ``arm``
    and on ``arm`` with :data:`PROBE_ACTUATION`."""
    q, qd, qdd = states.qbar, states.qbar_d, states.qbar_dd
    terms, linear = [], []
    for a in (arm, _with_actuation(arm, PROBE_ACTUATION)):
        forces = a.actuator_forces(q, qd, qdd)
        terms.append(_err(forces - a.rnea(q, qd, qdd), _friction(a.actuation, qd, qdd)))
        linear.append(_err(a.regressor(q, qd, qdd) @ a.parameters, forces))
    return [_row("friction: actuator_forces - rnea = armature, Coulomb, viscous, offset", np.concatenate(terms),
                 TOL_DYNAMICS),
            _row("friction: regressor @ parameters = actuator_forces", np.concatenate(linear), TOL_DYNAMICS)]


def yourdfpy_rows(arm: PSM, urdf_xml: str, states: States, progress: bool = False) -> list[CheckRow]:
    """yourdfpy forward kinematics (mimic joints driven through ``update_cfg``) against the model.

    Only the driving joints' values (the dVRK's joint values) are passed, by name; yourdfpy
    sets each mimic joint to ``multiplier · value + offset``. (Its ``center_cfg`` raises on
    this URDF — a yourdfpy bug with mimic joints, stated in the tests; it is not used here.)
    """
    import logging

    import yourdfpy

    layout = _layout_of(arm, urdf_xml)
    logging.getLogger("yourdfpy").setLevel(logging.ERROR)
    try:
        robot = yourdfpy.URDF.load(io.BytesIO(urdf_xml.encode("utf-8")), build_scene_graph=True,
                                   load_meshes=False, build_collision_scene_graph=False)
    except Exception as exc:  # yourdfpy raises assorted types on bad input
        raise UrdfError(f"yourdfpy cannot read the URDF: {exc}") from None
    if sorted(robot.actuated_joint_names) != sorted(layout.actuated):
        raise UrdfError(f"yourdfpy's actuated joints are {robot.actuated_joint_names}; expected {list(layout.actuated)}")
    X4 = np.eye(4)
    X4[:3, :3] = np.asarray(arm.arm.controller.base_rotation, dtype=float)
    T_ref = X4 @ arm.fk(states.qbar)
    u = layout.to_urdf(states.qbar)
    tip, rcm = np.empty(len(states)), np.empty(len(states))
    for s in _progress(range(len(states)), progress, "yourdfpy"):
        robot.update_cfg(dict(zip(layout.actuated, u[s].tolist())))
        tip[s] = np.abs(robot.get_transform(TOOL_TIP, BASE_LINK) - T_ref[s]).max()
        rcm[s] = np.abs(robot.get_transform(RCM_FRAME, BASE_LINK)[:3, 3]).max() if arm.rcm_index is not None else 0
    return [_row("yourdfpy: tool_tip pose = PSM.fk", tip, TOL_KINEMATICS)] + (
        [_row("yourdfpy: rcm frame at base origin", rcm, TOL_KINEMATICS)] if arm.rcm_index is not None else [])


def run_checks(arm: PSM | None = None, urdf_xml: str | None = None, samples: int = DEFAULT_SAMPLES,
               seed: int = 0, progress: bool = False, names: str = "dvrk", mjcf_xml: str | None = None) -> list[CheckRow]:
    """Every row: the identities of docs/model.md, Pinocchio (two readings), friction, yourdfpy, the generated code and,
    when MuJoCo is installed, the MJCF in MuJoCo (``mjcf_xml``, default :func:`dvrk_model.mjcf.mjcf_string`).

    ``urdf_xml`` defaults to :func:`~dvrk_model.urdf.urdf_string` of ``arm`` with joint names
    ``names``; a given URDF is first checked by :func:`inspect_urdf` (raises :class:`UrdfError`).
    The generated-code rows are absent when :func:`generated_unavailable` gives a reason.
    """
    arm = PSM(backend="newton-euler") if arm is None else arm
    ne = hand_written(arm)
    urdf_xml = urdf_string(ne, names=names) if urdf_xml is None else urdf_xml
    inspect_urdf(urdf_xml, ne)
    states = sample_states(ne, samples, seed)
    return (spec_rows(ne, states) + pinocchio_rows(ne, urdf_xml, states, progress) + friction_rows(ne, states)
            + yourdfpy_rows(ne, urdf_xml, states, progress) + generated_rows(ne, states)
            + mujoco_rows(ne, states, mjcf_xml))


def mujoco_available() -> bool:
    """True if MuJoCo (the ``sim`` extra) is installed."""
    import importlib.util

    return importlib.util.find_spec("mujoco") is not None


def mujoco_rows(arm: PSM, states: States, mjcf_xml: str | None = None) -> list[CheckRow]:
    """MuJoCo's reading of the MJCF (:mod:`dvrk_model.mjcf`) against the model; none without MuJoCo."""
    if not mujoco_available():
        return []
    from .mjcf import mujoco_rows as rows

    return rows(arm, states, mjcf_xml)


def known_limitation_rows(arm: PSM, urdf_xml: str | None = None, samples: int = DEFAULT_SAMPLES,
                          seed: int = 0) -> list[CheckRow]:
    """MuJoCo's own reading of the URDF (soft mimic equalities): rows EXPECTED to fail, reported apart
    and not counted in the exit code — the MJCF is the answer (README "Simulating in MuJoCo")."""
    if not mujoco_available():
        return []
    from .mjcf import mujoco_urdf_rows

    ne = hand_written(arm)
    urdf_xml = urdf_string(ne) if urdf_xml is None else urdf_xml
    return mujoco_urdf_rows(ne, urdf_xml, sample_states(ne, samples, seed))


def hand_written(arm: PSM) -> PSM:
    """The same arm evaluated by the hand-written Newton–Euler (``backend="newton-euler"``)."""
    return arm if arm.backend == "newton-euler" else arm.with_backend("newton-euler")


def generated_unavailable(arm: PSM) -> str:
    """Why the generated backend cannot evaluate ``arm`` ("" if it can): the generated-code rows are then skipped."""
    try:
        arm.with_backend("generated")
    except (ValueError, RuntimeError, ImportError) as exc:
        return str(exc)
    return ""


def generated_rows(arm: PSM, states: States, generated: Any = None) -> list[CheckRow]:
    """The generated closed forms against the hand-written recursion; [] if they are unavailable.

    ``generated``: the arm evaluated by the generated code (default ``arm.with_backend("generated")``;
    the tests pass a wrong one).
    """
    if generated is None:
        if generated_unavailable(arm):
            return []
        generated = arm.with_backend("generated")
    ne = hand_written(arm)
    q, qd, qdd = states.qbar, states.qbar_d, states.qbar_dd
    tau = ne.actuator_forces(q, qd, qdd) + np.linspace(-1.0, 1.0, len(ne.joint_names))
    calls = [("rnea", (q, qd, qdd), TOL_DYNAMICS), ("mass_matrix", (q,), TOL_DYNAMICS),
             ("coriolis", (q, qd), TOL_DYNAMICS), ("gravity", (q,), TOL_DYNAMICS),
             ("regressor", (q, qd, qdd), TOL_DYNAMICS), ("actuator_forces", (q, qd, qdd), TOL_DYNAMICS),
             ("forward_dynamics", (q, qd, tau), TOL_FORWARD_DYNAMICS)]
    return [_row(f"generated code: {name} = Newton-Euler",
                 _err(getattr(generated, name)(*args), getattr(ne, name)(*args)), tol)
            for name, args, tol in calls]


# ---- command line -------------------------------------------------------------------------------
def _read_urdf(path: str, what: str = "URDF") -> str:
    """The text of a URDF (or MJCF) file, at most the ``urdf_bytes`` limit (README "Input limits")."""
    from ._io import read_text_limited

    try:
        return read_text_limited(path, "urdf_bytes", what=what)
    except ValueError as exc:
        raise UrdfError(str(exc)) from None


def _robot_rows(name: str, samples: int, seed: int) -> list[CheckRow]:
    try:
        from .robots import robot_report
    except ImportError as exc:
        raise ValueError(f"--robot needs dvrk_model.robots, which is not available ({exc})") from None
    try:
        return robot_report(name, samples, seed)
    except ModuleNotFoundError as exc:      # example-robot-data not installed: say how to get it
        raise ValueError(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    """Run the cross-checks; exit 0 if all pass, 1 if any fails, 2 on bad arguments or files."""
    parser = OneLineParser(
        prog="python -m dvrk_model.check",
        description="Cross-check the hand-written PSM model against its URDF read by Pinocchio "
                    "(with and without mimic joints) and yourdfpy, and against the identities of docs/model.md.")
    parser.add_argument("--samples", type=nonneg_int, default=DEFAULT_SAMPLES,
                        help=f"random states within the limits, besides home (default {DEFAULT_SAMPLES})")
    parser.add_argument("--seed", type=nonneg_int, default=0, help="seed of np.random.default_rng (default 0)")
    parser.add_argument("--bodies", choices=BODY_SETS, default=None,
                        help="the arm's bodies: dvrk (default, the real mechanism's tree) or notes (the notes' chain)")
    parser.add_argument("--names", choices=NAME_SETS, default="dvrk",
                        help="joint names of the generated URDF: dvrk (yaw, pitch, insertion; default) or outer")
    parser.add_argument("--urdf", metavar="PATH", help="check this URDF file (default: generate it from the model)")
    add_arm_arguments(parser)
    parser.add_argument("--mjcf", metavar="PATH", help="check this MJCF file in MuJoCo (default: generate it)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    parser.add_argument("--robot", metavar="NAME", help="instead, run dvrk_model.robots' checks for robot NAME")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help (0) or a bad argument (2): return the code, as main() promises
        return int(exc.code or 0)
    progress = not args.quiet and sys.stderr.isatty()
    skipped: dict[str, str] = {}
    from ._cli import require
    from ._limits import check_limit

    try:
        check_limit("samples", args.samples, "--samples")
        require("pinocchio", package="pin", purpose=parser.prog)
        require("yourdfpy", purpose=parser.prog)
    except ValueError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    limitations: list[CheckRow] = []
    try:
        if args.robot is not None:
            if args.urdf or args.params or args.bodies or args.mjcf or args.arm:
                raise ValueError("--robot cannot be combined with --urdf, --params, --bodies or --mjcf (or --arm)")
            rows = _robot_rows(args.robot, args.samples, args.seed)
            title = f"dvrk_model.check --robot {args.robot}: {args.samples} random states, seed {args.seed}"
            meta: dict[str, Any] = {"robot": args.robot}
        else:
            if args.arm and args.bodies:
                raise ValueError("--bodies cannot be combined with --arm (use --arm notes for the notes' chain)")
            arm = arm_from_args(args, backend="newton-euler", bodies=args.bodies or (None if args.arm else "dvrk"))
            if args.params and args.bodies and arm.body_set != args.bodies:
                raise ValueError(f"--bodies {args.bodies}: {args.params} describes the {arm.body_set!r} bodies")
            urdf_xml = _read_urdf(args.urdf) if args.urdf else None
            if args.mjcf and not mujoco_available():   # a requested file that cannot be checked: refused, exit 2
                raise ValueError(f"--mjcf {args.mjcf!r} needs MuJoCo: the Python package 'mujoco' (pip install 'dvrk-model[sim]')")
            mjcf_xml = _read_urdf(args.mjcf, "MJCF") if args.mjcf else None
            if mjcf_xml is not None:        # nested <replicate>s: refused before MuJoCo expands them
                check_mjcf_size(mjcf_xml, quote(args.mjcf))
            rows = run_checks(arm, urdf_xml, args.samples, args.seed, progress, names=args.names, mjcf_xml=mjcf_xml)
            reason = generated_unavailable(arm)
            if reason:
                skipped["generated code"] = reason
            if not mujoco_available():
                skipped["MuJoCo"] = "mujoco is not installed: pip install 'dvrk-model[sim]'"
            else:
                try:
                    limitations = known_limitation_rows(arm, urdf_xml, args.samples, args.seed)
                except ValueError as exc:          # MuJoCo refuses this URDF: nothing to report apart
                    skipped["MuJoCo's reading of the URDF"] = str(exc).splitlines()[0]
            source = args.urdf or "URDF generated from the model"
            title = (f"dvrk_model.check: {source} vs model ({args.params or 'default parameters'}, "
                     f"{arm.body_set} bodies, n = {arm.n}); home + {args.samples} random states, seed {args.seed}")
            backend = backend_line()        # which code ran, and why not the compiled extension
            title += "\n" + backend
            meta = {"urdf": args.urdf, "params": args.params, "bodies": arm.body_set,
                    "backend": backend.removeprefix("backend: ")}
    except (ValueError, OSError, RuntimeError) as exc:     # RuntimeError: e.g. a stale generated module
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(rows_to_json(rows, samples=args.samples, seed=args.seed, skipped=skipped, **meta,
                           known_limitations=[{"name": r.name, "error": r.error, "tolerance": r.tolerance,
                                               "passed": r.passed} for r in limitations]))
    else:
        print(format_table(rows, title))
        for what, reason in skipped.items():
            print(f"skipped: {what} rows ({reason})")
        if limitations:
            print()
            table = format_table(limitations, "Known limitation, not counted: MuJoCo's own reading of the URDF "
                                              "(soft mimic equalities; use mjcf/psm.xml)").splitlines()
            n_lim = sum(r.passed for r in limitations)
            table[-1] = f"known-limitation rows: {n_lim} of {len(limitations)} pass (not counted)"
            print("\n".join(line.replace("  FAIL", "  fail (expected)") for line in table))
            n_ok = sum(r.passed for r in rows)
            print(f"\nresult: {n_ok} of {len(rows)} counted checks pass"
                  + ("" if n_ok == len(rows) else f", {len(rows) - n_ok} FAIL"))
    return 0 if all_passed(rows) else 1


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
