"""The PSM's bodies for the package's two shipped PSM arm descriptions, and the Classic's named constants.

The arm itself is data: ``dvrk_model/data/arms/classic.toml`` and ``notes.toml``, read by
:mod:`dvrk_model.arm`; this module keeps the names the rest of the package and its users
knew (:func:`psm_bodies`, :data:`ACTUATED`, :data:`PITCH_AXIS_OFFSET`, …), all read from
that data.

Source: docs/model.md §2–§5 (the notes' chain), §7 (the tree of the real mechanism),
the public dVRK files (sawIntuitiveResearchKit's PSM.json, jhu-dvrk's Classic URDF,
WPI-AIM's dvrk_psm tree: where the real bodies are). Every layer — the numeric
Newton–Euler (:class:`dvrk_model.PSM`), the symbolic derivation
(:mod:`dvrk_model.symbolic`), the generated code, the URDF, the check, the drawing,
the parameter files and the simulation — reads the arm from :func:`psm_bodies`;
nothing else writes down a DH row, a coupling or the number of joints.

The arm is a kinematic tree of bodies. Body k has a parent (``-1``: DH frame 0, origin
at the RCM, ``z_0`` the yaw axis), a constant standard-DH row ``(d, θ, a, α)`` and a
joint variable that is an affine function of the actuated coordinates q̄ (docs/model.md §5, §7)::

    q_k = A_k · q̄ + c_k        added to θ (revolute) or to d (prismatic)

with ``A_k`` the body's :attr:`Body.coupling` (a row of the n×3 matrix A; zero for a body
fixed to its parent) and ``c_k`` its :attr:`Body.offset`. q̄ = (yaw [rad], pitch [rad],
insertion past the RCM [m]) is zero at the home pose (docs/model.md §5).

Body sets
---------
``"notes"``  the notes' serial chain of five links (docs/model.md §3–§5), exactly;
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

from typing import Any

from .arm import Body, coupling_matrix, load_arm, offsets

__all__ = ["Body", "psm_bodies", "coupling_matrix", "offsets", "BODY_SETS", "ACTUATED", "N_ACTUATED",
           "UNITS", "EFFORT_UNITS", "N_CHAIN", "TOOL_BODY", "PITCH_AXIS_OFFSET", "STAGE_RANGE"]

_CLASSIC = load_arm("classic")
#: The actuated joints, in q̄ order (the dVRK's names).
ACTUATED: tuple[str, ...] = _CLASSIC.joint_names
N_ACTUATED = len(ACTUATED)
UNITS = _CLASSIC.units
EFFORT_UNITS = _CLASSIC.effort_units
#: The notes' chain is the first N_CHAIN bodies; the tool tip is the frame of body TOOL_BODY (the Classic's).
N_CHAIN = len(load_arm("notes").body_rows)
TOOL_BODY = _CLASSIC.tool_index()
#: m, offset of the second parallelogram loop along the pitch axis (the 0.0295 m of the dVRK
#: Classic URDF, ref §2, which lies along the pitch axis and is not σ).
PITCH_AXIS_OFFSET = float(_CLASSIC.constants["pitch_axis_offset"])
#: m, travel of the insertion stage drawn in pictures (its frame is at the RCM at home).
STAGE_RANGE = _CLASSIC.stage_range
#: the body sets of ``PSM(bodies=...)`` → the arm names they stand for
BODY_SETS = ("dvrk", "notes")
_ARM_OF = {"dvrk": "classic", "notes": "notes"}


def psm_bodies(geometry: Any, which: str = "dvrk") -> tuple[Body, ...]:
    """The bodies of the arm for ``geometry`` (an object with ``b, e, sigma, gamma``; SymPy symbols allowed).

    ``which`` is ``"dvrk"`` (the Classic's real mechanism, default: ``arm="classic"``) or
    ``"notes"`` (the five links of docs/model.md §3–§5: ``arm="notes"``). The first five bodies are the
    notes' chain in both, with docs/model.md §4's constraints and §5's offsets as couplings:
    ``q = A q̄ + c``, ``c = (π, π + γ, σ − γ − π/2, −σ, b cos γ)``.
    """
    if which not in BODY_SETS:
        raise ValueError(f"bodies must be one of {', '.join(map(repr, BODY_SETS))} or a sequence of Body; "
                         f"got {which!r}")
    return load_arm(_ARM_OF[which]).bodies(geometry)
