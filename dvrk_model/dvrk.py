"""The dVRK's own joint conventions: joint values, efforts, frames, limits and gravity of a real PSM.

Source: docs/model.md §5, §6, §7, §12, §13; the public dVRK files (sawIntuitiveResearchKit
``share/kinematic/PSM.json`` and ``share/tool/LARGE_NEEDLE_DRIVER_400006.json``; the
dVRK Classic URDF, jhu-dvrk/dvrk_model ``urdf/Classic/PSM1.urdf.xacro``).

Coordinates
-----------
``q = (q1, q2, q3)``   what the dVRK controller measures (``measured_js``): yaw [rad],
                       pitch [rad], insertion [m] (zero with the tool's instrument base
                       at ``L_RCC`` = 0.4318 m from the RCM, i.e. the tip ``L_RCC − l_tool``
                       short of it).
``q̄ = (q̄1, q̄2, q̄3)``   this package's home coordinates (:class:`~dvrk_model.PSM`): yaw [rad],
                       pitch [rad], insertion past the RCM [m].

The map is affine, with a diagonal of signs::

    q̄ = S q + s,   S = diag(−1, −1, +1),   s = (0, 0, −(L_RCC − l_tool))

(``l_tool`` = 0.4162 m for the Large Needle Driver, so s3 = −0.0156 m). Velocities and
accelerations map by S, efforts by Sᵀ = S (S is its own inverse and transpose), so the
power ``τᵀ q̇ = τ̄ᵀ q̄̇`` is the same in both coordinates.

Why these signs: the tool frame alone fits every sign choice once base rotation,
tool-side rotation and offsets are refitted (ref §1); the bodies decide. With
(yaw, pitch) signs (−, −) the package's parallelogram pivots P1 and P3 (origins of DH
frames 1 and 3, σ = 0) land within 2.5 mm and 6.8 mm of the Classic URDF's, in its
pitch plane; every other choice puts P1 or P3 on the wrong side (≥ 0.08 m off).
``tests/test_dvrk.py`` measures this.

Frames
------
dVRK base frame: the controller's PSM base frame (= the URDF's ``PSM_base_link``), origin
at the RCM; at q = 0 the tool points along its −z. Package frame 0: origin at the RCM,
``z_0`` along the yaw axis (docs/model.md §1). Both sit at the RCM, so the change of frame is the
constant rotation ``X`` (dVRK base ← package frame 0), no translation::

    X = [[0, 1, 0],     x_0 = +z_base (up), y_0 = +x_base, z_0 = +y_base,
         [0, 0, 1],     so the home tool axis −x_0 is −z_base (down) and the yaw
         [1, 0, 0]]     axis z_0 is the controller's −z_1 (hence the − sign of yaw).

The controller's tool frame, frame 4 of its modified-DH chain (the tool roll frame at
roll = 0, origin at the tool tip, z along the shaft), is the package's tool frame
``T_0^5 = PSM.fk(q̄)`` turned by π about the shaft::

    F4(q) = X · fk(S q + s) · Y,   Y = Rot_z(π) = diag(−1, −1, +1)   (4×4: no translation)

exactly (a symbolic identity; numerically ~1e-16). The controller's table, modified DH
(Craig) ``T = Rx(α) Tx(a) Rz(θ) Tz(d)`` with θ = θ_table + offset + q or
d = d_table + offset + q: yaw (α +π/2, offset +π/2), pitch (α −π/2, offset −π/2),
insertion (prismatic, α +π/2, offset −L_RCC), tool roll (α 0, d = l_tool).

Gravity: the recorded dVRK arm and the WPI-AIM model use ``(0, 0, −9.81)`` m/s² in the
dVRK base frame (``DVRK_GRAVITY``); in package frame 0 that is ``Xᵀ g = (−9.81, 0, 0)``,
the package's default ``g0`` (tool straight down at home).

Every arm: each function takes ``arm=``, the name of a shipped arm (``"classic"``, the default;
``"si"`` when present) or a :class:`~dvrk_model.PSM`, which carries its own joint map and tool; the
numbers above are the Classic's, read from its description (``dvrk_model/data/arms/classic.toml``,
:mod:`dvrk_model.arm`). ``tool`` names an instrument of the arm's generation (default: the arm's,
or the PSM's); ``tool_length=`` (m) overrides it (and admits an instrument of another generation).

Arrays: ``q``, ``qd``, ``qdd``, ``tau`` and their barred versions have shape ``(3,)`` or
``(..., 3)`` for a batch; poses are ``(..., 4, 4)``. Units: m, rad, N, N·m, m/s².

>>> import numpy as np
>>> from dvrk_model import PSM, Geometry
>>> from dvrk_model import dvrk
>>> qbar, _, _ = dvrk.joints_from_dvrk([0.1, -0.2, 0.05])
>>> np.round(qbar, 12) + 0.0                            # signs flipped, tip 15.6 mm short
array([-0.1   ,  0.2   ,  0.0344])
>>> T = dvrk.tool_pose([0.0, 0.0, 0.1], PSM(geometry=Geometry(sigma=0.0)))
>>> np.round(T[:3, 2], 12) + 0.0                        # at q = 0 the shaft points down
array([ 0.,  0., -1.])
>>> np.round(T[:3, 3], 12) + 0.0                        # tip 0.1 − 0.0156 m below the RCM
array([ 0.    ,  0.    , -0.0844])
>>> dvrk.g0_from_dvrk() + 0.0                           # (0, 0, −9.81) in the dVRK base
array([-9.81,  0.  ,  0.  ])
>>> lim = dvrk.limits()                                 # in q̄: insertion range of the LND
>>> round(float(lim.lower[2]), 12), round(float(lim.upper[2]), 12)
(-0.0156, 0.2244)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validate import as_float_array, batched_states
from .arm import Arm, load_arm
from .psm import PSM

__all__ = [
    "TOOLS", "DEFAULT_TOOL", "L_RCC", "SIGNS", "X", "Y",
    "DVRK_LOWER", "DVRK_UPPER", "DVRK_EFFORT", "DVRK_GRAVITY", "JOINT_NAMES",
    "tool_length_of", "affine_map", "joints_from_dvrk", "joints_to_dvrk", "efforts_from_dvrk", "efforts_to_dvrk",
    "tool_pose", "frames", "limits", "g0_from_dvrk", "g0_to_dvrk",
]

_CLASSIC = load_arm("classic")
_CMAP = _CLASSIC.controller

# The Classic's numbers, read from its description (backward-compatible names).
#: Tool name (sawIntuitiveResearchKit share/tool/*.json) → length l_tool [m], every generation.
TOOLS: dict[str, float] = {name: ins.tool_length for name, ins in _CLASSIC.instruments.items()}
DEFAULT_TOOL = _CLASSIC.default_instrument
L_RCC = float(_CLASSIC.constants["L_RCC"])      # [m] instrument base to RCM at q3 = 0 (PSM.json insertion offset)
SIGNS = _CMAP.signs                              # diagonal of S: q̄ = S q + s
X = _CMAP.base_rotation                          # dVRK base frame ← package frame 0
Y = _CMAP.tool_rotation                          # tool side: dVRK frame 4 = X · T_0^5 · Y, Y = Rot_z(π)
DVRK_LOWER = _CMAP.lower                         # PSM.json limits: rad, rad, m
DVRK_UPPER = _CMAP.upper
DVRK_EFFORT = _CMAP.effort                       # N·m, N·m, N
JOINT_NAMES = _CMAP.joint_names
DVRK_GRAVITY = _CMAP.gravity                     # m/s² in the dVRK PSM base frame


def _homogeneous(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T.flags.writeable = False
    return T


_PSMS: dict[str, Any] = {}


def _resolve(arm: Any) -> tuple[Arm, Any]:
    """``(arm description, the PSM or None)`` of ``arm``: a shipped arm name, an Arm or a PSM."""
    if arm is None:
        return _CLASSIC, None
    if isinstance(arm, (str, Arm)):
        desc = load_arm(arm)
        if desc.controller is None:
            raise ValueError(f"arm {desc.name!r} has no dVRK controller joint map")
        return desc, None
    desc = getattr(arm, "arm", None)
    if not isinstance(desc, Arm) or not hasattr(arm, "fk"):
        raise ValueError(f"arm must be an arm name ('classic', 'si', …) or a dvrk_model.PSM; got {type(arm).__name__}")
    if desc.controller is None:
        raise ValueError(f"arm {desc.name!r} has no dVRK controller joint map")
    return desc, arm


def _model(arm: Any) -> Any:
    """A PSM for kinematics: ``arm`` itself, or the default model of the named arm (cached)."""
    desc, psm = _resolve(arm)
    if psm is not None:
        return psm
    if desc.name not in _PSMS or _PSMS[desc.name].arm is not desc:
        _PSMS[desc.name] = PSM(arm=desc, backend="newton-euler")
    return _PSMS[desc.name]


def _tool_of(arm: Any, tool: str | None, tool_length: float | None) -> tuple[Arm, str | None, float | None]:
    """The arm description and the instrument: the call's, else the PSM's (its tool, or its length)."""
    desc, psm = _resolve(arm)
    if tool is None and tool_length is None and psm is not None:
        tool, tool_length = psm.tool, psm.tool_length
    return desc, tool, tool_length


def _length_of(arm: Any, tool: str | None, tool_length: float | None) -> float:
    desc, tool, tool_length = _tool_of(arm, tool, tool_length)
    return desc.tool_length(tool, tool_length=tool_length)


def _signs(arm: Any) -> np.ndarray:
    return _resolve(arm)[0].controller.signs.astype(float)


def _offset(arm: Any, tool: str | None, length: float | None) -> np.ndarray:
    desc, tool, length = _tool_of(arm, tool, length)
    return desc.controller_offset(tool, tool_length=length)


# ---- tools and the affine map ----------------------------------------------------------------
def tool_length_of(tool: str | None = None, *, tool_length: float | None = None, arm: Any = "classic") -> float:
    """The tool's length l_tool [m]: ``tool_length`` if given, else the length of the instrument ``tool``
    (default: the arm's default instrument, or the PSM's tool).

    An unknown tool name, or one of another arm generation, raises ``ValueError`` naming it and
    the known ones; a length must be finite and > 0.

    >>> tool_length_of()
    0.4162
    >>> tool_length_of(tool_length=0.41)
    0.41
    >>> tool_length_of("SCISSORS")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown dVRK tool 'SCISSORS'; known tools: BOWEL_GRASPER_400127, ... (or give its length: ...)
    """
    return _length_of(arm, tool, tool_length)


def affine_map(tool: str | None = None, *, tool_length: float | None = None,
               arm: Any = "classic") -> tuple[np.ndarray, np.ndarray]:
    """``(S, s)`` of ``q̄ = S q + s``: S (m, m) diagonal of ±1, s (m,) (Classic: (0, 0, −(L_RCC − l_tool)))."""
    return np.diag(_signs(arm)), _offset(arm, tool, tool_length)


def _vectors(what: str, m: int, out: int = 0, **arrays: Any) -> dict[str, np.ndarray | None]:
    """Validate (..., m) arrays (None passes through, except for the first: the positions or efforts
    themselves); their batch shapes must broadcast and the batch be within the batch limits
    (:func:`~dvrk_model._validate.batched_states`, checked before anything is allocated)."""
    return batched_states(f"dvrk.{what}", m, out or m, optional=True, **arrays)


# ---- joints and efforts ----------------------------------------------------------------------
def joints_from_dvrk(q: Any, qd: Any = None, qdd: Any = None, tool: str | None = None, *,
                     tool_length: float | None = None,
                     arm: Any = "classic") -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """dVRK joint values → home coordinates: ``(q̄, q̄̇, q̄̈) = (S q + s, S q̇, S q̈)``.

    ``q`` (..., m): the controller's values (Classic: yaw [rad], pitch [rad], insertion [m]);
    ``qd``, ``qdd`` their rates, or None (then None is returned in their place).
    ``tool``/``tool_length`` set the insertion offset (see :func:`tool_length_of`); ``arm`` a name or a PSM.
    """
    S = _signs(arm)
    v = _vectors("joints_from_dvrk", S.size, q=q, qd=qd, qdd=qdd)
    s = _offset(arm, tool, tool_length)
    return (v["q"] * S + s,
            None if v["qd"] is None else v["qd"] * S,
            None if v["qdd"] is None else v["qdd"] * S)


def joints_to_dvrk(qbar: Any, qbar_d: Any = None, qbar_dd: Any = None, tool: str | None = None, *,
                   tool_length: float | None = None,
                   arm: Any = "classic") -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Home coordinates → dVRK joint values: ``(q, q̇, q̈) = (S (q̄ − s), S q̄̇, S q̄̈)``; inverse of :func:`joints_from_dvrk`."""
    S = _signs(arm)
    v = _vectors("joints_to_dvrk", S.size, qbar=qbar, qbar_d=qbar_d, qbar_dd=qbar_dd)
    s = _offset(arm, tool, tool_length)
    return ((v["qbar"] - s) * S,
            None if v["qbar_d"] is None else v["qbar_d"] * S,
            None if v["qbar_dd"] is None else v["qbar_dd"] * S)


def efforts_from_dvrk(tau: Any, *, arm: Any = "classic") -> np.ndarray:
    """dVRK joint efforts (..., m) [N·m or N] → home-coordinate efforts ``τ̄ = S τ`` (power-preserving)."""
    S = _signs(arm)
    return _vectors("efforts_from_dvrk", S.size, tau=tau)["tau"] * S


def efforts_to_dvrk(tau_bar: Any, *, arm: Any = "classic") -> np.ndarray:
    """Home-coordinate efforts ``τ̄`` (..., m) → dVRK joint efforts ``τ = S τ̄`` (e.g. of ``PSM.rnea``)."""
    S = _signs(arm)
    return _vectors("efforts_to_dvrk", S.size, tau_bar=tau_bar)["tau_bar"] * S


# ---- frames ----------------------------------------------------------------------------------
def tool_pose(q: Any, arm: Any = None, tool: str | None = None, *,
              tool_length: float | None = None) -> np.ndarray:
    """The controller's tool frame (Classic: frame 4, the tool roll frame at roll = 0) in the dVRK base
    frame (..., 4, 4).

    Computed through the package: ``X · arm.fk(S q + s) · Y``. Origin the tool tip [m], z along
    the shaft (towards the tip). ``q`` (..., m) dVRK joint values; ``arm`` an arm name or a
    :class:`~dvrk_model.PSM` (default ``"classic"``; the tool pose does not depend on its geometry).
    """
    desc, _ = _resolve(arm)
    model = _model(arm)
    q = _vectors("tool_pose", len(model.joint_names), 16 * (model.n + 1), q=q)["q"]
    qbar = joints_from_dvrk(q, tool=tool, tool_length=tool_length, arm=arm)[0]
    c = desc.controller
    return _homogeneous(c.base_rotation) @ model.fk(qbar) @ _homogeneous(c.tool_rotation)


def frames(q: Any, arm: Any = None, tool: str | None = None, *,
           tool_length: float | None = None) -> np.ndarray:
    """The package's DH frames along the tool's path (Classic: ``T_0^i``, i = 0…5) at dVRK joint values,
    in the dVRK base frame (..., k + 1, 4, 4).

    ``X · arm.frames(S q + s)``: for the Classic frame 1's origin is the parallelogram's back pivot
    P1, frame 3's the insertion-link pivot P3, frame 5 the tool tip (its z the shaft; the
    controller's frame 4 is frame 5 times ``Y``). They depend on the arm's geometry.
    """
    desc, _ = _resolve(arm)
    model = _model(arm)
    q = _vectors("frames", len(model.joint_names), 16 * (model.n + 1), q=q)["q"]
    qbar = joints_from_dvrk(q, tool=tool, tool_length=tool_length, arm=arm)[0]
    return _homogeneous(desc.controller.base_rotation) @ model.frames(qbar)


# ---- limits and gravity ----------------------------------------------------------------------
def limits(tool: str | None = None, *, tool_length: float | None = None, arm: Any = "classic") -> Any:
    """The controller's joint limits (Classic: ``DVRK_LOWER``, ``DVRK_UPPER``, ``DVRK_EFFORT``) in home
    coordinates q̄ (a :class:`~dvrk_model.JointLimits`).

    Bounds go through the affine map and are re-sorted per joint (a − sign swaps them);
    effort magnitudes are unchanged. For the Classic with the Large Needle Driver the insertion
    range is [−0.0156, 0.2244] m.
    """
    desc, tool, tool_length = _tool_of(arm, tool, tool_length)
    return desc.limits(tool, tool_length=tool_length)


def g0_from_dvrk(g_dvrk: Any = None, *, arm: Any = "classic") -> np.ndarray:
    """Gravity (3,) [m/s²] in the dVRK base frame (default: the arm's) → the package's ``g0`` in frame 0: ``Xᵀ g``."""
    c = _resolve(arm)[0].controller
    g = c.gravity if g_dvrk is None else g_dvrk
    return c.base_rotation.astype(float).T @ as_float_array("g_dvrk", g, (3,))


def g0_to_dvrk(g0: Any, *, arm: Any = "classic") -> np.ndarray:
    """The package's ``g0`` (3,) [m/s²] in frame 0 → gravity in the dVRK base frame: ``X g0``."""
    return _resolve(arm)[0].controller.base_rotation.astype(float) @ as_float_array("g0", g0, (3,))
