"""``python -m dvrk_model.mjcf`` / ``python -m dvrk_model mjcf``: write the MJCF, render it."""

from __future__ import annotations

import sys


from .._cli import OneLineParser, add_arm_arguments, arm_from_args
from ..psm import PSM
from .fold import fold, FORMULATIONS
from .writer import write_mjcf
from .render import RENDER_POSE, render_png


# ---- command line -------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.mjcf -o PATH [--params FILE] [--rigid] [--formulation F] [--render PNG]``.

    Exit 0 on success, 2 on bad input (one line on stderr).
    """
    import os

    parser = OneLineParser(prog="python -m dvrk_model.mjcf",
                           description="Write the MJCF (MuJoCo) model of the dVRK PSM without wrist, folded so that "
                                       "MuJoCo's dynamics equal the package's.")
    parser.add_argument("-o", "--output", help="MJCF file to write (atomically)")
    add_arm_arguments(parser)   # --arm, --params, --tool, --tool-length
    parser.add_argument("--rigid", action="store_true",
                        help="leave out joint friction and rotor inertia (damping, frictionloss, armature, offsets)")
    parser.add_argument("--formulation", choices=FORMULATIONS, default="folded",
                        help="folded (default): 3 joints, exact dynamics; coupled: every body in place on its own "
                             "joint, held by joint equalities (MuJoCo's soft constraints: ~1e-4 relative error)")
    parser.add_argument("--render", metavar="PNG", help="also render the arm offscreen to this PNG (needs OpenGL: "
                                                        "MUJOCO_GL=egl or osmesa; egl by default)")
    parser.add_argument("--q", nargs=3, type=float, metavar=("YAW", "PITCH", "INSERTION"),
                        help="the rendered pose in the dVRK's joint values (rad, rad, m; default "
                             + " ".join(f"{x:g}" for x in RENDER_POSE) + ")")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help (0) or a bad argument (2): return the code, as main() promises
        return int(exc.code or 0)
    if not args.output and not args.render:
        print(f"{parser.prog}: error: give -o/--output PATH (and/or --render PNG) (see --help)", file=sys.stderr)
        return 2
    try:
        from .._io import check_outputs

        check_outputs(("-o", args.output, None), ("--render", args.render, (".png", ".pdf", ".svg")), inputs=[args.params])
        if args.q is not None and not args.render:
            raise ValueError("--q is the rendered pose: give --render PNG too")
        arm = arm_from_args(args, backend="newton-euler")
        if args.output:
            fd = fold(arm, args.formulation)
            path = write_mjcf(args.output, arm, rigid=args.rigid, formulation=args.formulation)
            print(f"wrote {path}")
            if args.formulation == "folded" and any(p.kind == "coupled" for p in fd.parts):
                print(f"note: {', '.join(p.source for p in fd.parts if p.kind == 'coupled')} cannot be folded exactly for these parameters "
                      "(see dvrk_model.mjcf); they keep their own joints, held by joint equalities that MuJoCo "
                      "enforces softly (qacc error ~1e-4 to 1e-3 relative)", file=sys.stderr)
        if args.render:
            os.environ.setdefault("MUJOCO_GL", "egl")
            label = (f"{args.output}" if args.output and args.formulation == "folded" else "the folded MJCF of "
                     + (f"{args.params}" if args.params else "the default arm"))
            print(f"wrote {render_png(args.render, arm, q=args.q, label=label)}")
    except (ValueError, OSError, RuntimeError, ModuleNotFoundError) as exc:
        print(f"{parser.prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    from .._cli import run_main

    raise SystemExit(run_main(main))
