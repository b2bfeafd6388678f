"""``python -m dvrk_model.symbolic``: print (or write as LaTeX) the closed forms of the PSM's equations."""

from __future__ import annotations

import sys
import time

from .._cli import OneLineParser, positive_float
from .._io import atomic_write_text
from ..model import BODY_SETS
from .closed_forms import _QUANTITIES, closed_forms
from .derivation import derive

# ---- command line ---------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.symbolic``: print the closed forms and how long they took."""
    ap = OneLineParser(prog="python -m dvrk_model.symbolic", description=(
        "Derive the reduced PSM's equations of motion from the package's Newton–Euler and print "
        "readable closed forms (default parameters substituted unless --symbolic)."))
    ap.add_argument("--bodies", choices=BODY_SETS, default="dvrk",
                    help="the real mechanism's tree (dvrk, default) or the notes' chain (notes)")
    ap.add_argument("--symbolic", action="store_true", help="keep the parameters symbolic")
    ap.add_argument("--quantities", default="mass_matrix,gravity,velocity_term",
                    help="comma-separated subset of mass_matrix,gravity,velocity_term,coriolis")
    ap.add_argument("--latex", action="store_true", help="LaTeX instead of Unicode pretty printing")
    ap.add_argument("--budget", type=positive_float, default=2.0,
                    help="seconds per coefficient for factor/trigsimp with --symbolic (default 2)")
    ap.add_argument("--power", action="store_true", help="powers of cos/sin instead of multiple angles")
    ap.add_argument("--digits", type=int, default=6, help="significant digits shown for numbers (default 6)")
    ap.add_argument("-o", "--output", help="write the forms to this file instead of stdout")
    ap.add_argument("--quiet", action="store_true", help="do not print the timings")
    args = ap.parse_args(argv)
    quantities = [q.strip() for q in args.quantities.split(",") if q.strip()]
    if not set(quantities) <= set(_QUANTITIES) or not quantities:
        print(f"{ap.prog}: error: --quantities must be among {','.join(_QUANTITIES)}; got {args.quantities!r}", file=sys.stderr)
        return 2
    if args.digits < 1 or args.budget < 0:
        print(f"{ap.prog}: error: --digits must be >= 1 and --budget >= 0; got {args.digits} and {args.budget:g}", file=sys.stderr)
        return 2
    if args.output:
        from .._io import check_output_path
        try:
            check_output_path(args.output)
        except ValueError as exc:
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            return 2
    from ..psm import PSM
    t = time.perf_counter()
    forms = closed_forms(None if args.symbolic else PSM(bodies=args.bodies, backend="newton-euler"),
                         bodies=args.bodies, quantities=quantities, budget=args.budget,
                         fourier=not args.power, digits=args.digits,
                         progress=not args.quiet and sys.stderr.isatty())
    total = time.perf_counter() - t
    text = forms.latex() if args.latex else forms.pretty()
    if args.output:
        try:
            atomic_write_text(args.output, text)
        except (OSError, ValueError) as exc:
            print(f"{ap.prog}: error: cannot write {args.output!r}: {exc}", file=sys.stderr)
            return 2
    else:
        print(text)
    if not args.quiet:
        eq = derive(args.bodies)
        for k, v in {**{f"derive: {k}": v for k, v in eq.timings.items()}, **forms.timings,
                     "total": total}.items():
            print(f"{k:>40s}: {v:8.3f} s", file=sys.stderr)
        unfinished = [k for k, ok in forms.simplified.items() if not ok]
        if unfinished:
            print(f"budget of {args.budget:g} s per coefficient exceeded (canonical form kept) in: "
                  + ", ".join(unfinished), file=sys.stderr)
    return 0
