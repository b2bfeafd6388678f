"""MuJoCo: the MJCF model of the PSM without wrist whose dynamics equal the package's (the folded polar
tree), MuJoCo's reading of it, the check's rows, simulation and rendering.

The modules, each importing only those before it: :mod:`~dvrk_model.mujoco.common` (names, constants,
XML formatting), :mod:`~dvrk_model.mujoco.fold` (the folding), :mod:`~dvrk_model.mujoco.writer`
(:func:`mjcf_string`), :mod:`~dvrk_model.mujoco.runtime` (:class:`MujocoArm`, :func:`simulate_mujoco`;
imports ``mujoco`` when called), :mod:`~dvrk_model.mujoco.rows` (the check's rows),
:mod:`~dvrk_model.mujoco.render` (pictures), :mod:`~dvrk_model.mujoco.cli` (``python -m dvrk_model.mjcf``).
How the folding works and what was measured: ``docs/mujoco.md``.

Driving the exported model: three actuators, the motors, in the dVRK's joint values (``nu = 3``;
a joint's constant friction offset is its motor's bias)::

    d.ctrl[:] = dvrk_model.dvrk.efforts_to_dvrk(tau_bar)      # e.g. PSM().holding_forces(qbar)
"""

from .common import (BASE_BODY, DECIMALS, EQUALITY_SOLIMP, EQUALITY_SOLREF, FOLD_TOL, FRAME0_SITE, FRICTION_SOLIMP,
                     FRICTION_SOLREF, RCM_SITE, REFLECTED_GRAVCOMP, ROBOT_NAME, SHAFT_RADIUS, TOOL_SITE,
                     VISUAL_RADIUS)
from .fold import FORMULATIONS, CoupledJoint, Folding, Part, fold
from .writer import mjcf_string, write_mjcf
from .runtime import MujocoArm, full_mass_matrix, load_mjcf, load_urdf, simulate_mujoco, track_with_tip_force
from .rows import (ACC_FLOOR, TOL_BIAS, TOL_LIMITS, TOL_MASS, TOL_POSE, TOL_QACC, TOL_QACC_COUPLED, mujoco_rows,
                   mujoco_urdf_rows)
from .render import RENDER_POSE, render_png
from .cli import main

__all__ = [
    "Part", "CoupledJoint", "Folding", "fold", "FORMULATIONS", "mjcf_string", "write_mjcf", "main",
    "MujocoArm", "full_mass_matrix", "load_mjcf", "load_urdf", "mujoco_rows", "mujoco_urdf_rows", "simulate_mujoco", "track_with_tip_force",
    "render_png", "ROBOT_NAME", "BASE_BODY", "TOOL_SITE", "RCM_SITE", "FRAME0_SITE", "REFLECTED_GRAVCOMP",
    "EQUALITY_SOLREF", "EQUALITY_SOLIMP", "FRICTION_SOLREF", "FRICTION_SOLIMP", "FOLD_TOL", "DECIMALS",
    "TOL_QACC", "TOL_QACC_COUPLED", "TOL_MASS", "TOL_BIAS", "TOL_POSE", "TOL_LIMITS", "ACC_FLOOR", "RENDER_POSE",
    "VISUAL_RADIUS", "SHAFT_RADIUS",
]
