"""Names, numerical constants and XML formatting shared by the MJCF writer and the folding."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np


ROBOT_NAME = "dvrk_psm"
BASE_BODY = "base_link"          # the dVRK PSM base frame (origin at the RCM), welded to MuJoCo's world
TOOL_SITE = "tool_tip"           # DH tool frame T_0^5: tip position, z along the shaft
RCM_SITE = "rcm"                 # p_4 + (b cos γ) z_4 on the tool holder: stays at the base origin
FRAME0_SITE = "dh_frame_0"       # the package's DH frame 0 in base_link (rotation X)
#: gravcomp of a body folded by point reflection: its weight becomes −m g (potential energy negated back).
REFLECTED_GRAVCOMP = 2.0
#: solref / solimp of the joint equalities that remain (bodies that cannot be folded): the stiffest
#: MuJoCo accepts at its default 2 ms step (time constant 2·timestep, impedance at mjMAXIMP).
EQUALITY_SOLREF = (0.004, 1.0)
EQUALITY_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
#: solref / solimp of the joints' dry friction (frictionloss): as stiff as the equalities' (MuJoCo's
#: default 0.02 s / impedance 0.9 leaves a creep of 10 % of the free acceleration at rest and
#: reaches f_c only above ~0.7 rad/s on this arm; see the module docstring).
FRICTION_SOLREF = EQUALITY_SOLREF
FRICTION_SOLIMP = EQUALITY_SOLIMP
#: m (and dimensionless): a body's motion matches a carrier's to this over the sampled poses.
FOLD_TOL = 1e-9
#: decimals to which the folding offsets (fitted by least squares) are rounded before writing,
#: so that rounding noise of the fit (~1e-15 m) cannot change the file's bytes (1e-14 m: far
#: below anything the dynamics can feel, ~1e-14 relative).
DECIMALS = 14
VISUAL_RADIUS = 0.02             # m, as the URDF's cylinders
SHAFT_RADIUS = 0.004             # m, the instrument's shaft (8 mm)
_TIDY = 1e-14                    # m / dimensionless: pose entries below this are rounding noise, written 0
_SAMPLES = 24                    # poses on which the folding is fitted and verified
_SEED = 14


# ---- small helpers ---------------------------------------------------------------------------
def _fmt(x: float) -> str:
    """Round-trip exact float text; −0.0 written as 0.0."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"MJCF value must be finite; got {x}")
    return repr(x + 0.0) if x != 0 else "0.0"


def _comment(text: str) -> ET.Element:
    """An XML comment (``--`` is not allowed inside one)."""
    while "--" in text:
        text = text.replace("--", "-")
    return ET.Comment(f" {text.strip()} ")


def _vec(v: Any) -> str:
    return " ".join(_fmt(x) for x in np.ravel(v))


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w ≥ 0, of the rotation matrix R (3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    cand = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    i = int(np.argmax(cand))
    if i == 0:
        w = math.sqrt(1.0 + tr) / 2
        q = np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    else:
        a, b, c = i - 1, i % 3, (i + 1) % 3
        s = math.sqrt(1.0 + R[a, a] - R[b, b] - R[c, c]) * 2
        q = np.empty(4)
        q[0] = (R[c, b] - R[b, c]) / s
        q[1 + a] = s / 4
        q[1 + b] = (R[b, a] + R[a, b]) / s
        q[1 + c] = (R[c, a] + R[a, c]) / s
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


def _clean(x: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(x, dtype=float), DECIMALS) + 0.0

def _tidy(x: Any) -> np.ndarray:
    """Positions [m], axes and quaternion components with rounding noise below 1e-14 set to 0."""
    x = np.array(x, dtype=float)
    x[np.abs(x) < _TIDY] = 0.0
    return x + 0.0
