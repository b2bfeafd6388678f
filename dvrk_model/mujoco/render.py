"""Offscreen pictures of the arm in MuJoCo (the README's)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..model import N_ACTUATED
from ..psm import PSM
from .fold import FORMULATIONS
from .writer import mjcf_string
from .runtime import load_mjcf, _mujoco


# ---- picture ------------------------------------------------------------------------------------
#: dVRK joint values (rad, rad, m) of the pose in the README picture.
RENDER_POSE = (0.35, 0.5, 0.12)
_CAMERA = {"lookat": (0.0, -0.28, 0.0), "distance": 1.35, "azimuth": 200.0, "elevation": -20.0}
_SCENE = ('<asset><texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.98" rgb2="0.75 0.8 0.88" '
          'width="64" height="64"/><texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" '
          'rgb2="0.9 0.91 0.92" width="256" height="256"/><material name="grid" texture="grid" texrepeat="6 6"/>'
          '</asset>')
_FLOOR = ('<light pos="0.6 -0.8 1.6" dir="-0.3 0.4 -1" diffuse="0.7 0.7 0.7"/>'
          '<geom name="floor" type="plane" pos="0 -0.3 -0.4" size="0.9 0.9 0.01" material="grid" '
          'contype="0" conaffinity="0"/>'
          '<geom name="rcm_marker" type="sphere" pos="0 0 0" size="0.016" rgba="0.85 0.2 0.2 1" '
          'contype="0" conaffinity="0"/>')


def _render_image(xml: str, arm: PSM, qbar: np.ndarray, width: int, height: int) -> np.ndarray:
    mj = _mujoco()
    visual = f'<visual><global offwidth="{width}" offheight="{height}"/></visual>'
    xml = xml.replace("<worldbody>", visual + _SCENE + "<worldbody>" + _FLOOR, 1)
    ma = load_mjcf(xml, arm)
    ma.set_state(qbar, np.zeros(N_ACTUATED))
    mj.mj_forward(ma.model, ma.data)
    cam = mj.MjvCamera()
    cam.type = int(mj.mjtCamera.mjCAMERA_FREE)
    cam.lookat[:] = _CAMERA["lookat"]
    cam.distance, cam.azimuth, cam.elevation = _CAMERA["distance"], _CAMERA["azimuth"], _CAMERA["elevation"]
    try:
        renderer = mj.Renderer(ma.model, height, width)
    except Exception as exc:                       # no OpenGL context: mujoco raises assorted types
        raise RuntimeError(f"MuJoCo cannot render offscreen here ({type(exc).__name__}: "
                           f"{(str(exc).splitlines() or ['no message'])[0]}); set MUJOCO_GL=egl or osmesa "
                           "before importing mujoco") from None
    with renderer as r:
        r.update_scene(ma.data, camera=cam)
        return r.render().copy()


def render_png(path: str | Path, arm: PSM | None = None, *, qbar: Any = None, width: int = 520,
               height: int = 520, q: Any = None, label: str | None = None) -> str:
    """Render the arm in MuJoCo (offscreen) to a PNG: the folded MJCF beside the coupled one.

    The pose: ``q`` (3,) in the dVRK's joint values (rad, rad, m), or ``qbar`` (3,) in home coordinates
    (default :data:`RENDER_POSE`, dVRK values). ``label``: what the left image is (in the title; default
    "the folded MJCF of this arm"). Needs an OpenGL backend
    for MuJoCo (``MUJOCO_GL=egl`` or ``osmesa``, set before MuJoCo is imported); raises
    ``RuntimeError`` naming the problem when there is none. Written atomically.
    """
    from ..draw import new_figure, save_figure
    from ..dvrk import joints_from_dvrk

    from .._validate import as_float_array

    arm = PSM(backend="newton-euler") if arm is None else arm
    if q is not None and qbar is not None:
        raise ValueError("give the pose as q (dVRK values) or qbar (home coordinates), not both")
    u = as_float_array("q", RENDER_POSE if q is None and qbar is None else q, (N_ACTUATED,)) if qbar is None else None
    qb = (joints_from_dvrk(u, arm=arm, tool_length=arm.tool_length)[0] if u is not None   # the arm's own map and tool
          else as_float_array("qbar", qbar, (N_ACTUATED,)))
    images = [_render_image(mjcf_string(arm, formulation=f), arm, qb, width, height) for f in FORMULATIONS]
    fig = new_figure(figsize=(2 * width / 100, height / 100 + 0.6))
    titles = ("folded (default): exact dynamics, 3 joints;\nfolded links are not drawn",
              "--formulation coupled: every body in place,\njoint equalities (qacc ~1e-4 relative)")
    for i, (img, title) in enumerate(zip(images, titles)):
        ax = fig.add_subplot(1, 2, i + 1)
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(title, fontsize=9)
    pose = (f"dVRK q = ({', '.join(f'{x:g}' for x in u)})" if u is not None
            else f"q̄ = ({', '.join(f'{x:g}' for x in qb)})")
    fig.suptitle(f"The PSM rendered by MuJoCo (left: {label or 'the folded MJCF of this arm'}), {pose}; "
                 "red: the RCM", fontsize=10)
    return save_figure(fig, path, dpi=100)
