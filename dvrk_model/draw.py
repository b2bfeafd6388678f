"""A drawing of the PSM (without wrist) at a configuration q̄: every body of its tree, DH frames, RCM, tool axis.

Source: docs/model.md §2–§5, §7. Every point comes from :meth:`dvrk_model.PSM.body_frames`
(frame 0 and the DH frame of each body of ``arm.bodies``, in frame 0, metres): P0 = O0 is
the remote centre of motion (RCM). Body k is drawn as its DH row, from its parent's frame
origin along the parent's z by ``d_k`` and then along its own x by ``a_k`` to its own frame
origin (a straight segment when one of the two is zero), solid, in its own colour
(:func:`body_colors`, in the order of the body list), labelled with its name, joint type and
coupling. On the notes' chain (the first five bodies) P1…P4 are the origins of frames 1…4 and
the tool tip is O5 = P4 + d5 z4; the side P3–P0 that closes the parallelogram P0 P1 P2 P3 (no
body of the notes' chain: the RCM constraint of docs/model.md §4 stands for it) is dashed; the tool
axis (the line of z4 = z5, which passes through the RCM) is dash-dotted. Each frame is a
triad x (red), y (green), z (blue), numbered as in ``body_frames``.

Views: ``3d`` (perspective), ``side`` (orthographic, on the parallelogram's
plane: the one spanned by z0 and x0 turned by q̄1 about z0, so the
parallelogram is seen in true shape at any yaw), or an orthographic
projection on a plane of frame 0 (``xz``, ``xy``, ``yz``). The in-plane axis
closest to gravity is drawn vertical with gravity pointing down (with the
default ``g0 = (−9.81, 0, 0)``, up is +x0).

Command line::

    python -m dvrk_model.draw --qbar 0.5 -0.4 0.12 -o arm.png --view 3d side [--bodies notes]

This module also holds the small plotting helpers :mod:`dvrk_model.simulate`
uses: :func:`new_figure` (a headless Agg figure, no pyplot state),
:func:`save_figure` (atomic write).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ._cli import OneLineParser, add_arm_arguments, arm_from_args, finite_float, positive_float
from ._io import atomic_open
from ._validate import as_float_array
from .model import ACTUATED, BODY_SETS, N_ACTUATED, N_CHAIN, TOOL_BODY, UNITS, Body
from .psm import DEFAULT_G0, PSM, Geometry

__all__ = ["VIEWS", "PALETTE", "body_colors", "body_label", "draw_arm", "new_figure", "save_figure", "main"]

VIEWS = ("3d", "side", "xz", "xy", "yz")
_AXIS = {"x": 0, "y": 1, "z": 2}
_TRIAD_COLORS = ("tab:red", "tab:green", "tab:blue")
#: Body colours, taken in the order of the body list (cycled); none is a triad colour.
PALETTE = ("0.25", "tab:purple", "tab:brown", "tab:olive", "tab:cyan", "tab:pink", "tab:orange", "goldenrod",
           "teal", "slateblue")
_LEGEND_COLUMNS = 4


# ---------------------------------------------------------------------------------------------
# Plotting helpers
# ---------------------------------------------------------------------------------------------
def new_figure(figsize: tuple[float, float] = (8.0, 6.0)) -> Any:
    """A matplotlib ``Figure`` on the Agg canvas (headless; not registered with pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = 110) -> str:
    """Write ``fig`` to ``path`` atomically (temporary file in the same folder, then ``os.replace``).

    The format follows the suffix (``.png``, ``.pdf``, ``.svg``); raises
    ``ValueError`` for a missing folder, a directory, or an unknown suffix.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(f"output file {str(path)!r} must end in one of "
                         f"{', '.join('.' + k for k in sorted(supported))}; got suffix {path.suffix!r}")
    with atomic_open(path, "wb") as fh:
        # no "Software" stamp in PNGs, so the same figure gives the same bytes across matplotlib versions
        fig.savefig(fh, format=fmt, dpi=dpi, metadata={"Software": None} if fmt == "png" else None)
    return str(path)


# ---------------------------------------------------------------------------------------------
# Drawing
# ---------------------------------------------------------------------------------------------
def _up_axis(g0: np.ndarray, candidates: Sequence[int] = (0, 1, 2)) -> tuple[int, bool]:
    """The candidate axis most aligned with gravity and whether +axis points down (to flip it)."""
    g = np.asarray(g0, dtype=float)
    if not np.any(g[list(candidates)]):
        return candidates[0], False
    k = max(candidates, key=lambda i: abs(g[i]))
    return k, bool(g[k] > 0)


def _plane(view: str, qbar: np.ndarray, g0: np.ndarray) -> tuple[np.ndarray, np.ndarray, str, str]:
    """Horizontal and vertical unit vectors (in frame 0) and axis labels of a 2-d view.

    The in-plane axis closest to gravity is vertical, oriented so that gravity points down.
    """
    E = np.eye(3)
    if view == "side":                       # the plane of z0 and x0 turned by q̄1 about z0
        c, s = np.cos(qbar[0]), np.sin(qbar[0])
        a, b, a_lab = np.array([c, s, 0.0]), E[2], "x0 turned by q̄1"
        b_lab = "z0"
    else:
        a, b = E[_AXIS[view[0]]], E[_AXIS[view[1]]]
        a_lab, b_lab = f"{view[0]}0", f"{view[1]}0"
    g = np.asarray(g0, dtype=float)
    if abs(g @ b) > abs(g @ a):
        a, b, a_lab, b_lab = b, a, b_lab, a_lab
    v, v_lab = (-a, f"−{a_lab}") if g @ a > 0 else (a, a_lab)
    return b, v, f"{b_lab} [m]", f"{v_lab} [m]"


def body_colors(bodies: Sequence[Body]) -> tuple[str, ...]:
    """One matplotlib colour per body, in the order of ``bodies`` (:data:`PALETTE`, cycled)."""
    return tuple(PALETTE[k % len(PALETTE)] for k in range(len(bodies)))


def body_label(bodies: Sequence[Body], k: int) -> str:
    """Legend text of body ``k``: name, joint type and coupling, e.g. ``"pitch_top (R, −pitch)"``."""
    b = bodies[k]
    terms = [("+" if c > 0 else "−") + ("" if abs(c) == 1 else f"{float(abs(c)):g}·") + ACTUATED[j]
             for j, c in enumerate(b.coupling) if c != 0]
    return f"{b.name} ({b.joint}, {' '.join(terms) if terms else 'fixed'})"


def _points(psm: PSM, qbar: np.ndarray) -> dict[str, Any]:
    """Frames, their origins and each body's drawn polyline (parent origin, DH elbow, own origin)."""
    F = psm.body_frames(qbar)
    O = F[:, :3, 3]
    rows = psm.dh_rows(qbar)                                   # (n, 4): d, θ, a, α
    paths = []
    for k, b in enumerate(psm.bodies):
        p = b.parent + 1                                       # index of the parent's frame
        paths.append(np.array([O[p], O[p] + rows[k, 0] * F[p, :3, 2], O[k + 1]]))
    holder = psm.bodies[TOOL_BODY].parent                      # the body whose frame is P4
    closing = psm.bodies[holder].parent                        # ... and P3
    return {"frames": F, "O": O, "paths": paths, "tip": O[TOOL_BODY + 1], "P4": O[holder + 1],
            "P3": O[closing + 1], "z4": F[TOOL_BODY + 1, :3, 2], "rcm": psm.rcm(qbar)}


def _draw_on(ax: Any, psm: PSM, qbar: np.ndarray, view: str, triad: float, elev: float, azim: float) -> None:
    from matplotlib.ticker import MaxNLocator

    P = _points(psm, qbar)
    O, F, z4, P4, tip = P["O"], P["frames"], P["z4"], P["P4"], P["tip"]
    is3d = view == "3d"
    if is3d:
        proj = lambda pts: tuple(np.atleast_2d(pts).T)               # noqa: E731
        h_lab = v_lab = None
    else:
        h, v, h_lab, v_lab = _plane(view, qbar, psm.g0)
        proj = lambda pts: (np.atleast_2d(pts) @ h, np.atleast_2d(pts) @ v)   # noqa: E731

    def line(pts, **kw):
        ax.plot(*proj(np.asarray(pts)), **kw)

    def text(p, s, **kw):
        ax.text(*[c[0] for c in proj(p)], s, **kw)

    # tool axis: the line of z4 through P4, the RCM and the tip, a little beyond both ends
    reach = max(float(np.max((O - P4) @ z4)), psm.geometry.b * np.cos(psm.geometry.gamma)) + 0.06
    line([P4 - 0.04 * z4, P4 + reach * z4], color="k", lw=0.9, ls="-.", label="tool axis (z4 = z5)")
    # every body, in the order of the body list; the notes' chain drawn heavier
    colors = body_colors(psm.bodies)
    for k, path in enumerate(P["paths"]):
        line(path, color=colors[k], lw=3.0 if k < N_CHAIN else 2.2, solid_capstyle="round",
             label=body_label(psm.bodies, k))
    line([P["P3"], O[0]], color="tab:gray", lw=2.0, ls="--", label="closing side P3–P0 (constraint)")
    line([P4, O[0]], color="tab:gray", lw=1.0, ls=":", label="P4–P0 (b cos γ)")
    # joints, RCM, tip
    ax.plot(*proj(np.delete(O[1:], TOOL_BODY, axis=0)), "o", color="k", ms=4)
    ax.plot(*proj(P["rcm"]), "*", color="tab:red", ms=16, label="RCM (P0)", zorder=5)
    ax.plot(*proj(tip), "v", color="k", ms=7, label=f"tool tip (O{TOOL_BODY + 1})")
    for i in range(1, TOOL_BODY + 1):
        text(O[i], f"  P{i}", fontsize=9)
    text(O[0], "  RCM", fontsize=9, color="tab:red")
    # frame triads: frame 0 and every body's DH frame
    for i in range(O.shape[0]):
        for k in range(3):
            line([O[i], O[i] + triad * F[i, :3, k]], color=_TRIAD_COLORS[k], lw=1.4)
        text(O[i] + triad * (F[i, :3, 0] + F[i, :3, 1] + F[i, :3, 2]) / 2.5, f"{i}", fontsize=8, color="0.3")
    # gravity
    g = np.asarray(psm.g0, dtype=float)
    if np.any(g):
        lo, hi = O.min(axis=0), O.max(axis=0)
        start, arrow = np.array([hi[0], lo[1], hi[2]]) + 0.05, 0.1 * g / np.linalg.norm(g)
        if is3d:
            ax.quiver(*start, *arrow, color="tab:gray", lw=2, arrow_length_ratio=0.3)
        else:
            ax.annotate("", xy=[c[0] for c in proj(start + arrow)], xytext=[c[0] for c in proj(start)],
                        arrowprops={"arrowstyle": "-|>", "color": "tab:gray", "lw": 2})
        text(start + arrow, " g", fontsize=10, color="tab:gray")

    pts = np.vstack([O, P4 + reach * z4, P4 - 0.04 * z4] + ([start, start + arrow] if np.any(g) else []))
    if is3d:
        up, flip = _up_axis(psm.g0)
        lo, hi = pts.min(0) - 0.04, pts.max(0) + 0.04
        span = np.maximum(hi - lo, 0.3)
        lo = (lo + hi) / 2 - span / 2
        for k, setter in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
            setter(lo[k], lo[k] + span[k])
            if k == up and flip:
                (ax.invert_xaxis, ax.invert_yaxis, ax.invert_zaxis)[k]()
        ax.view_init(elev=elev, azim=azim, vertical_axis="xyz"[up])
        ax.set_box_aspect(tuple(span))                      # equal scale (after view_init: it rolls axes)
        ax.set_xlabel("x0 [m]")
        ax.set_ylabel("y0 [m]")
        ax.set_zlabel("z0 [m]")
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(4))
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(h_lab)
        ax.set_ylabel(v_lab)
        ax.grid(True, alpha=0.3)
        ax.set_title("side view: the parallelogram's plane (z0 and x0 turned by q̄1 about z0)" if view == "side"
                     else f"projection on the {view[0]}0–{view[1]}0 plane", fontsize=10)


def draw_arm(psm: PSM, qbar: Any, *, views: Sequence[str] = ("3d",), triad: float = 0.05,
             elev: float = 20.0, azim: float = 35.0, title: str | None = None) -> Any:
    """A figure of ``psm`` at ``qbar`` (N_ACTUATED,) [rad, rad, m], one panel per view in :data:`VIEWS`.

    Every body of ``psm.bodies`` is drawn (see the module docstring). Returns the matplotlib
    ``Figure`` (write it with :func:`save_figure`). ``triad`` is the length of the drawn frame
    axes [m]; ``elev``, ``azim`` [deg] set the 3d camera (about the vertical axis, the one along
    gravity).

    >>> fig = draw_arm(PSM(), [0.2, -0.3, 0.1], views=("3d", "side"))
    >>> len(fig.axes)
    2
    >>> draw_arm(PSM(), [0, 0, 0], views=("top",))
    Traceback (most recent call last):
    ...
    ValueError: views must be among 3d, side, xz, xy, yz; got ['top']
    """
    if not isinstance(psm, PSM):
        raise ValueError(f"psm must be a dvrk_model.PSM; got {type(psm).__name__}")
    qbar = as_float_array("qbar", qbar, (N_ACTUATED,))
    views = list(views)
    if not views or any(v not in VIEWS for v in views):
        raise ValueError(f"views must be among {', '.join(VIEWS)}; got {views}")
    if not (np.isfinite(triad) and triad > 0):
        raise ValueError(f"triad must be > 0 m; got {triad}")
    fig = new_figure(figsize=(6.5 * len(views), 6.5))
    for k, view in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1, projection="3d" if view == "3d" else None)
        _draw_on(ax, psm, qbar, view, triad, elev, azim)
    handles, labels = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(_LEGEND_COLUMNS, len(labels)), fontsize=8)
    g = psm.geometry
    at = ", ".join(f"{x:.3g} {u}" for x, u in zip(qbar, UNITS))
    head = title or (f"PSM ({psm.body_set} bodies: {psm.n}) at q̄ = ({at});  "
                     f"b = {g.b:g} m, e = {g.e:g} m, σ = {g.sigma:g}, γ = {g.gamma:g} rad")
    if not psm.within_limits(qbar):
        bad = [n for n, x, lo, hi in zip(psm.limits.names, qbar, psm.limits.lower, psm.limits.upper)
               if not lo <= x <= hi]
        head += f"\noutside joint limits: {', '.join(bad)}"
    fig.suptitle(head, fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.draw --qbar Q1 Q2 Q3 -o arm.png [--view 3d xz]``; exit 2 on bad arguments."""
    p = OneLineParser(prog="python -m dvrk_model.draw",
                      description="Draw the PSM (without wrist) at q̄: every body, DH frames, parallelogram, RCM, "
                                  "tool axis.")
    default_q = [0.1 if u == "m" else 0.0 for u in UNITS]
    pose = p.add_mutually_exclusive_group()
    pose.add_argument("--qbar", type=finite_float, nargs=N_ACTUATED, default=None,
                      metavar=tuple(f"Q{j + 1}" for j in range(N_ACTUATED)),
                      help="home coordinates: " + ", ".join(f"{n} [{u}]" for n, u in zip(ACTUATED, UNITS))
                           + f" (insertion past the RCM; default {' '.join(f'{x:g}' for x in default_q)})")
    pose.add_argument("--q", type=finite_float, nargs=N_ACTUATED, default=None,
                      metavar=("YAW", "PITCH", "INSERTION"),
                      help="the pose in the dVRK controller's joint values instead (rad, rad, m; mapped with the "
                           "arm's signs and its instrument's insertion offset, dvrk_model.dvrk.joints_from_dvrk)")
    p.add_argument("-o", "--output", required=True, help="image file (.png, .pdf, .svg)")
    p.add_argument("--view", nargs="+", choices=VIEWS, default=["3d"], help="one panel per view (default 3d)")
    p.add_argument("--bodies", choices=BODY_SETS, default=None,
                   help="dvrk: the real mechanism's bodies (default); notes: the notes' 5-link chain")
    add_arm_arguments(p)   # --arm, --params, --tool, --tool-length
    p.add_argument("--geometry", type=finite_float, nargs=4, default=None, metavar=("B", "E", "SIGMA", "GAMMA"),
                   help="arm geometry [m, m, rad, rad] (default: docs/model.md §13)")
    p.add_argument("--g0", type=finite_float, nargs=3, default=None, metavar=("GX", "GY", "GZ"),
                   help="gravity in frame 0 [m/s²], sets which way is down (default "
                        f"{' '.join(f'{x:g}' for x in DEFAULT_G0)})")
    p.add_argument("--triad", type=positive_float, default=0.05, help="length of the frame axes [m] (default 0.05)")
    p.add_argument("--elev", type=finite_float, default=20.0, help="3d camera elevation [deg] (default 20)")
    p.add_argument("--azim", type=finite_float, default=35.0, help="3d camera azimuth [deg] (default 35)")
    args = p.parse_args(argv)
    try:
        from ._io import check_output_path

        check_output_path(args.output)
        # no dynamics are drawn: the hand-written evaluator needs nothing generated
        psm = arm_from_args(args, backend="newton-euler", bodies=args.bodies or (None if args.arm else "dvrk"))
        if args.geometry or args.g0 is not None:
            psm = psm._replace(geometry=Geometry(*args.geometry) if args.geometry else psm.geometry,
                               g0=psm.g0 if args.g0 is None else args.g0)
        if args.q is not None:
            from .dvrk import joints_from_dvrk

            qbar = joints_from_dvrk(args.q, arm=psm, tool_length=psm.tool_length)[0]
        else:
            qbar = default_q if args.qbar is None else args.qbar
        fig = draw_arm(psm, qbar, views=args.view, triad=args.triad, elev=args.elev, azim=args.azim)
        save_figure(fig, args.output)
    except (ValueError, OSError) as exc:
        p.error(str(exc).splitlines()[0])
    print(f"drawing written to {args.output}")
    return 0


if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main))
