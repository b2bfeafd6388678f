"""The one definition of the arm: its bodies, their DH rows, parents and joint couplings.

Source: SPEC.md §2–§5 (the notes' chain), §12 (the tree of the real mechanism),
``ref/dvrk-psm.md`` §1–§3 (where the real bodies are). Every layer — the numeric
Newton–Euler (:class:`dvrk_model.PSM`), the symbolic derivation
(:mod:`dvrk_model.symbolic`), the generated code, the URDF, the check, the drawing,
the parameter files and the simulation — reads the arm from :func:`psm_bodies`;
nothing else writes down a DH row, a coupling or the number of joints.

The arm is a kinematic tree of bodies. Body k has a parent (``-1``: DH frame 0, origin
at the RCM, ``z_0`` the yaw axis), a constant standard-DH row ``(d, θ, a, α)`` and a
joint variable that is an affine function of the actuated coordinates q̄ (SPEC §5, §12)::

    q_k = A_k · q̄ + c_k        added to θ (revolute) or to d (prismatic)

with ``A_k`` the body's :attr:`Body.coupling` (a row of the n×3 matrix A; zero for a body
fixed to its parent) and ``c_k`` its :attr:`Body.offset`. q̄ = (yaw [rad], pitch [rad],
insertion past the RCM [m]) is zero at the home pose (SPEC §5).

Body sets
---------
``"notes"``  the notes' serial chain of five links (SPEC §3–§5), exactly;
``"dvrk"``   (default) those five first, then the bodies of the real mechanism that the
             chain does not have (mapped from the WPI-AIM tree, ref §3):

=====  ================  ========  =================  ==========================================
 k      name              parent    coupling (q̄)      what it is
=====  ================  ========  =================  ==========================================
 0      yaw_link          base      yaw                P1 (back pivot) → P0, rotates about z_0
 1      pitch_back        0         +pitch             P1 → P2, rotates with pitch about P1
 2      pitch_bottom      1         −pitch             P2 → P3 (long side), translates
 3      pitch_end         2         +pitch             P3 → P4, the tool holder; z_4 is the tool axis
 4      insertion         3         +insertion         the tool carriage and shaft; frame 5 = tool tip
 5      pitch_top         1         −pitch             second long link, parallel to pitch_bottom and
                                                       :data:`PITCH_AXIS_OFFSET` along the pitch axis
                                                       (the real double parallelogram): translates
 6      pitch_front       5         +pitch             the front side P3 → P0 of that second loop:
                                                       rotates with pitch
 7      insertion_stage   3         −insertion         the stage that moves opposite to insertion
                                                       along z_4 (WPI's L31)
=====  ================  ========  =================  ==========================================

Geometry parameters may be SymPy symbols (the symbolic derivation passes them): the
rows are then SymPy expressions with exact π.

>>> from dvrk_model.psm import Geometry
>>> [b.name for b in psm_bodies(Geometry(), "notes")]
['yaw_link', 'pitch_back', 'pitch_bottom', 'pitch_end', 'insertion']
>>> coupling_matrix(psm_bodies(Geometry())).shape
(8, 3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np

__all__ = ["Body", "psm_bodies", "coupling_matrix", "offsets", "BODY_SETS", "ACTUATED", "N_ACTUATED",
           "UNITS", "EFFORT_UNITS", "N_CHAIN", "TOOL_BODY", "PITCH_AXIS_OFFSET", "STAGE_RANGE"]

#: The actuated joints, in q̄ order (the dVRK's names).
ACTUATED: tuple[str, ...] = ("yaw", "pitch", "insertion")
N_ACTUATED = len(ACTUATED)
UNITS = ("rad", "rad", "m")
EFFORT_UNITS = ("N·m", "N·m", "N")
#: The notes' chain is the first N_CHAIN bodies; the tool tip is the frame of body TOOL_BODY.
N_CHAIN = 5
TOOL_BODY = N_CHAIN - 1
#: m, offset of the second parallelogram loop along the pitch axis (the 0.0295 m of the dVRK
#: Classic URDF, ref §2, which lies along the pitch axis and is not σ).
PITCH_AXIS_OFFSET = 0.0295
#: m, travel of the insertion stage drawn in pictures (its frame is at the RCM at home).
STAGE_RANGE = 0.1
BODY_SETS = ("dvrk", "notes")


@dataclass(frozen=True)
class Body:
    """One body of the tree: name, parent, constant DH row, joint type and joint coupling.

    ``d`` [m], ``theta`` [rad], ``a`` [m], ``alpha`` [rad]: the constant parts of the
    standard DH row from the parent's frame to this body's; the joint variable
    ``q_k = coupling · q̄ + offset`` is added to ``theta`` (``joint="R"``) or ``d`` (``"P"``).
    ``coupling`` has one exact number per actuated joint (:data:`ACTUATED`).
    """

    name: str
    parent: int
    joint: Literal["R", "P"]
    d: Any
    theta: Any
    a: Any
    alpha: Any
    coupling: tuple[int, ...]
    offset: Any
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"Body.name must be an identifier; got {self.name!r}")
        if self.joint not in ("R", "P"):
            raise ValueError(f"Body {self.name!r}: joint must be 'R' or 'P'; got {self.joint!r}")
        if len(tuple(self.coupling)) != N_ACTUATED:
            raise ValueError(f"Body {self.name!r}: coupling must have {N_ACTUATED} entries (one per "
                             f"actuated joint {ACTUATED}); got {self.coupling!r}")
        object.__setattr__(self, "coupling", tuple(self.coupling))


def _math(g: Any) -> tuple[Any, Any, Any]:
    """``(cos, sin, π)`` for the geometry's numbers: SymPy's if any is symbolic, else math's."""
    vals = (g.b, g.e, g.sigma, g.gamma)
    if any(type(v).__module__.startswith("sympy") for v in vals):
        import sympy  # lazy: symbolic use only

        return sympy.cos, sympy.sin, sympy.pi
    return math.cos, math.sin, math.pi


def psm_bodies(geometry: Any, which: str = "dvrk") -> tuple[Body, ...]:
    """The bodies of the arm for ``geometry`` (an object with ``b, e, sigma, gamma``).

    ``which`` is ``"dvrk"`` (the real mechanism, default) or ``"notes"`` (the five links of
    SPEC §3–§5). The first five bodies are the notes' chain in both, with SPEC §4's
    constraints and §5's offsets as couplings: ``q = A q̄ + c``,
    ``c = (π, π + γ, σ − γ − π/2, −σ, b cos γ)``.
    """
    if which not in BODY_SETS:
        raise ValueError(f"bodies must be one of {', '.join(map(repr, BODY_SETS))} or a sequence of Body; "
                         f"got {which!r}")
    b, e, s, g = geometry.b, geometry.e, geometry.sigma, geometry.gamma
    cos, sin, pi = _math(geometry)
    notes = (
        Body("yaw_link", -1, "R", -e * cos(s), 0, e * sin(s), pi / 2, (1, 0, 0), pi,
             "outer yaw link: back pivot P1 to the RCM P0"),
        Body("pitch_back", 0, "R", 0, 0, b, 0, (0, 1, 0), pi + g,
             "parallelogram back link P1 → P2 (outer pitch)"),
        Body("pitch_bottom", 1, "R", 0, 0, e, 0, (0, -1, 0), s - g - pi / 2,
             "parallelogram long link P2 → P3 (θ3 = −θ2 + σ + π/2)"),
        Body("pitch_end", 2, "R", 0, 0, b * sin(g), pi / 2, (0, 1, 0), -s,
             "tool holder P3 → P4 (θ4 = θ2 − σ − γ − π); z_4 is the tool axis"),
        Body("insertion", 3, "P", 0, 0, 0, 0, (0, 0, 1), b * cos(g),
             "tool carriage and shaft; its frame is the tool tip (d5 = q̄3 + b cos γ)"),
    )
    if which == "notes":
        return notes
    extra = (
        Body("pitch_top", 1, "R", PITCH_AXIS_OFFSET, 0, e, 0, (0, -1, 0), s - g - pi / 2,
             "second long link of the double parallelogram, parallel to pitch_bottom, "
             "offset along the pitch axis: translates"),
        Body("pitch_front", 5, "R", 0, 0, b, 0, (0, 1, 0), pi / 2 + g - s + pi,
             "front side of the second loop, from P3 towards the RCM: rotates with pitch"),
        Body("insertion_stage", 3, "P", 0, 0, 0, 0, (0, 0, -1), b * cos(g),
             "insertion stage moving opposite to the tool along z_4 (WPI's L31); at the RCM at home"),
    )
    return notes + extra


def coupling_matrix(bodies: Sequence[Body]) -> np.ndarray:
    """The n×3 matrix A of ``q = A q̄ + c`` (floats)."""
    return np.array([b.coupling for b in bodies], dtype=float).reshape(len(bodies), N_ACTUATED)


def offsets(bodies: Sequence[Body]) -> np.ndarray:
    """The n-vector c of ``q = A q̄ + c`` (floats)."""
    return np.array([float(b.offset) for b in bodies])
