"""The dVRK's own joint conventions: joint values, efforts, frames, limits and gravity of a real PSM.

Source: SPEC.md §5, §6, §11, §12; ``ref/dvrk-psm.md`` §1–§2 (sawIntuitiveResearchKit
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
``z_0`` along the yaw axis (SPEC §1). Both sit at the RCM, so the change of frame is the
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

from . import psm as _psm  # a module: psm's DEFAULT_LIMITS are made by limits() below
from ._validate import as_finite_scalar, as_float_array, batch_shape
from .model import ACTUATED

__all__ = [
    "TOOLS", "DEFAULT_TOOL", "L_RCC", "SIGNS", "X", "Y",
    "DVRK_LOWER", "DVRK_UPPER", "DVRK_EFFORT", "DVRK_GRAVITY", "JOINT_NAMES",
    "tool_length_of", "affine_map", "joints_from_dvrk", "joints_to_dvrk", "efforts_from_dvrk", "efforts_to_dvrk",
    "tool_pose", "frames", "limits", "g0_from_dvrk", "g0_to_dvrk",
]


def _frozen(a: Any, dtype: Any = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.flags.writeable = False
    return arr


# Tool name (sawIntuitiveResearchKit share/tool/*.json) → length l_tool [m]: the d of its
# first (roll) row, from the instrument base to the tip.
TOOLS: dict[str, float] = {
    "LARGE_NEEDLE_DRIVER_400006": 0.4162,
}
DEFAULT_TOOL = "LARGE_NEEDLE_DRIVER_400006"

L_RCC = 0.4318      # [m] instrument base to RCM at q3 = 0 (PSM.json insertion offset)

SIGNS = _frozen([-1, -1, 1], int)          # diagonal of S: q̄ = S q + s
_S = _frozen(SIGNS, float)

# dVRK base frame ← package frame 0 (rotation only: both origins at the RCM)
X = _frozen([[0, 1, 0],
             [0, 0, 1],
             [1, 0, 0]], int)
# tool side: dVRK frame 4 = X · T_0^5 · Y, Y = Rot_z(π)
Y = _frozen([[-1, 0, 0],
             [0, -1, 0],
             [0, 0, 1]], int)


def _homogeneous(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    return _frozen(T)


_X4 = _homogeneous(X)
_Y4 = _homogeneous(Y)
_XF = _frozen(X, float)

# Limits in the dVRK's own joint values (PSM.json): rad, rad, m; efforts N·m, N·m, N
DVRK_LOWER = _frozen([-1.588, -0.925025, 0.0])
DVRK_UPPER = _frozen([1.588, 0.925025, 0.24])
DVRK_EFFORT = _frozen([3.316101, 3.316101, 9.877926])
JOINT_NAMES = ACTUATED

# Gravity in the dVRK PSM base frame [m/s²] (the recorded arm, the WPI-AIM model)
DVRK_GRAVITY = _frozen([0.0, 0.0, -9.81])


# ---- tools and the affine map ----------------------------------------------------------------
def tool_length_of(tool: str = DEFAULT_TOOL, *, tool_length: float | None = None) -> float:
    """The tool's length l_tool [m]: ``tool_length`` if given, else ``TOOLS[tool]``.

    An unknown tool name raises ``ValueError`` naming it and the known ones; a length
    must be finite and > 0.

    >>> tool_length_of()
    0.4162
    >>> tool_length_of(tool_length=0.41)
    0.41
    >>> tool_length_of("SCISSORS")
    Traceback (most recent call last):
    ...
    ValueError: unknown dVRK tool 'SCISSORS'; known tools: LARGE_NEEDLE_DRIVER_400006 (or pass tool_length= in m)
    """
    if tool_length is not None:
        length = as_finite_scalar("tool_length", tool_length)
        if length <= 0:
            raise ValueError(f"tool_length must be > 0 m; got {length}")
        return length
    if not isinstance(tool, str) or tool not in TOOLS:
        known = ", ".join(sorted(TOOLS))
        raise ValueError(f"unknown dVRK tool {tool!r}; known tools: {known} (or pass tool_length= in m)")
    return TOOLS[tool]


def affine_map(tool: str = DEFAULT_TOOL, *, tool_length: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(S, s)`` of ``q̄ = S q + s``: S (3, 3) diagonal of ±1, s (3,) = (0, 0, −(L_RCC − l_tool)) [rad, rad, m]."""
    length = _length(tool, tool_length)
    return np.diag(_S), np.array([0.0, 0.0, -(L_RCC - length)])


def _length(tool: str, length: float | None) -> float:
    return tool_length_of(tool, tool_length=length)


def _offset(tool: str, length: float | None) -> np.ndarray:
    return np.array([0.0, 0.0, -(L_RCC - _length(tool, length))])


def _vectors(**arrays: Any) -> dict[str, np.ndarray | None]:
    """Validate (..., 3) arrays (None passes through); their batch shapes must broadcast."""
    out = {k: None if v is None else as_float_array(k, v, (3,), batch=True) for k, v in arrays.items()}
    given = {k: (v, 1) for k, v in out.items() if v is not None}
    if len(given) > 1:
        batch_shape(**given)
    return out


# ---- joints and efforts ----------------------------------------------------------------------
def joints_from_dvrk(q: Any, qd: Any = None, qdd: Any = None, tool: str = DEFAULT_TOOL, *,
                     tool_length: float | None = None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """dVRK joint values → home coordinates: ``(q̄, q̄̇, q̄̈) = (S q + s, S q̇, S q̈)``.

    ``q`` (..., 3): yaw [rad], pitch [rad], insertion [m] as the controller measures them;
    ``qd``, ``qdd`` their rates (rad/s, m/s; rad/s², m/s²), or None (then None is returned
    in their place). ``tool``/``tool_length`` set the insertion offset (see :func:`tool_length_of`).
    """
    v = _vectors(q=q, qd=qd, qdd=qdd)
    s = _offset(tool, tool_length)
    return (v["q"] * _S + s,
            None if v["qd"] is None else v["qd"] * _S,
            None if v["qdd"] is None else v["qdd"] * _S)


def joints_to_dvrk(qbar: Any, qbar_d: Any = None, qbar_dd: Any = None, tool: str = DEFAULT_TOOL, *,
                   tool_length: float | None = None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Home coordinates → dVRK joint values: ``(q, q̇, q̈) = (S (q̄ − s), S q̄̇, S q̄̈)``; inverse of :func:`joints_from_dvrk`."""
    v = _vectors(qbar=qbar, qbar_d=qbar_d, qbar_dd=qbar_dd)
    s = _offset(tool, tool_length)
    return ((v["qbar"] - s) * _S,
            None if v["qbar_d"] is None else v["qbar_d"] * _S,
            None if v["qbar_dd"] is None else v["qbar_dd"] * _S)


def efforts_from_dvrk(tau: Any) -> np.ndarray:
    """dVRK joint efforts (..., 3) [N·m, N·m, N] → home-coordinate efforts ``τ̄ = S τ`` (power-preserving)."""
    return as_float_array("tau", tau, (3,), batch=True) * _S


def efforts_to_dvrk(tau_bar: Any) -> np.ndarray:
    """Home-coordinate efforts ``τ̄`` (..., 3) [N·m, N·m, N] → dVRK joint efforts ``τ = S τ̄`` (e.g. of ``PSM.rnea``)."""
    return as_float_array("tau_bar", tau_bar, (3,), batch=True) * _S


# ---- frames ----------------------------------------------------------------------------------
def _arm(arm: Any) -> Any:
    if arm is None:
        return _psm.PSM()
    if not isinstance(arm, _psm.PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    return arm


def tool_pose(q: Any, arm: Any = None, tool: str = DEFAULT_TOOL, *,
              tool_length: float | None = None) -> np.ndarray:
    """The controller's frame 4 (tool roll frame at roll = 0) in the dVRK base frame (..., 4, 4).

    Computed through the package: ``X · arm.fk(S q + s) · Y``. Origin the tool tip [m], z along
    the shaft (towards the tip). ``q`` (..., 3) dVRK joint values; ``arm`` a
    :class:`~dvrk_model.PSM` (default ``PSM()``; the tool pose does not depend on its geometry).
    """
    qbar = joints_from_dvrk(q, tool=tool, tool_length=tool_length)[0]
    return _X4 @ _arm(arm).fk(qbar) @ _Y4


def frames(q: Any, arm: Any = None, tool: str = DEFAULT_TOOL, *,
           tool_length: float | None = None) -> np.ndarray:
    """The package's DH frames ``T_0^i``, i = 0…5, at dVRK joint values, in the dVRK base frame (..., 6, 4, 4).

    ``X · arm.frames(S q + s)``: frame 1's origin is the parallelogram's back pivot P1, frame 3's
    the insertion-link pivot P3, frame 5 the tool tip (its z the shaft; the controller's frame 4
    is frame 5 times ``Y``). They depend on ``arm.geometry`` (default ``PSM()``).
    """
    qbar = joints_from_dvrk(q, tool=tool, tool_length=tool_length)[0]
    return _X4 @ _arm(arm).frames(qbar)


# ---- limits and gravity ----------------------------------------------------------------------
def limits(tool: str = DEFAULT_TOOL, *, tool_length: float | None = None) -> Any:
    """The dVRK joint limits (``DVRK_LOWER``, ``DVRK_UPPER``, ``DVRK_EFFORT``) in home coordinates q̄.

    Bounds go through the affine map and are re-sorted per joint (a − sign swaps them);
    effort magnitudes are unchanged. For the Large Needle Driver the insertion range is
    [−0.0156, 0.2244] m.
    """
    s = _offset(tool, tool_length)
    a, b = DVRK_LOWER * _S + s, DVRK_UPPER * _S + s
    return _psm.JointLimits(lower=np.minimum(a, b), upper=np.maximum(a, b), effort=DVRK_EFFORT.copy(), names=JOINT_NAMES)


def g0_from_dvrk(g_dvrk: Any = DVRK_GRAVITY) -> np.ndarray:
    """Gravity (3,) [m/s²] in the dVRK base frame → the package's ``g0`` in frame 0: ``Xᵀ g``."""
    return _XF.T @ as_float_array("g_dvrk", g_dvrk, (3,))


def g0_to_dvrk(g0: Any) -> np.ndarray:
    """The package's ``g0`` (3,) [m/s²] in frame 0 → gravity in the dVRK base frame: ``X g0``."""
    return _XF @ as_float_array("g0", g0, (3,))
