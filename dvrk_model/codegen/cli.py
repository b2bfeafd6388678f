"""``python -m dvrk_model.codegen``: write (or ``--check``) the generated files."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from .._cli import OneLineParser
from .._io import atomic_write_files
from .driver import generate
from .runtime import GENERATED_DIR, GENERATED_FILES, TREE

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """``python -m dvrk_model.codegen [--out-dir DIR] [--check] [--quiet]``."""
    ap = OneLineParser(prog="python -m dvrk_model.codegen", description=(
        f"Generate the PSM's dynamics ({TREE!r} tree, read from dvrk_model.model) as a numpy module, C99 source "
        f"and a CPython extension ({', '.join(GENERATED_FILES)})."))
    ap.add_argument("--out-dir", default=str(GENERATED_DIR),
                    help="folder to write into (default: the package's dvrk_model/generated)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the files in --out-dir differ from a fresh generation")
    ap.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    args = ap.parse_args(argv)
    out = Path(args.out_dir)
    prog = ap.prog
    if out.exists() and not out.is_dir():
        print(f"{prog}: error: --out-dir {str(out)!r} is not a folder", file=sys.stderr)
        return 2
    if not out.exists():
        if args.check:
            print(f"{prog}: error: --out-dir {str(out)!r} does not exist (nothing to check)", file=sys.stderr)
            return 2
        if not out.parent.is_dir():
            print(f"{prog}: error: --out-dir {str(out)!r}: its parent folder {str(out.parent)!r} does not exist",
                  file=sys.stderr)
            return 2
        try:
            out.mkdir()
        except OSError as exc:
            print(f"{prog}: error: cannot create --out-dir {str(out)!r}: {exc.strerror or exc}", file=sys.stderr)
            return 2
    t = time.perf_counter()
    files, stats = generate(progress=not args.quiet and sys.stderr.isatty())
    total = time.perf_counter() - t
    if args.check:
        stale = [n for n, text in files.items()
                 if not (out / n).is_file() or (out / n).read_bytes() != text.encode("utf-8")]
        if stale:
            print(f"{prog}: stale generated files in {out}: {', '.join(stale)} "
                  "(the arm's definition or the generator changed; regenerate with `python -m dvrk_model.codegen`)",
                  file=sys.stderr)
            return 1
    else:
        try:       # the set is replaced as a whole or not at all (rolled back on failure or Ctrl-C)
            atomic_write_files({out / name: text for name, text in files.items()})
        except (OSError, ValueError) as exc:
            print(f"{prog}: error: cannot write into {str(out)!r}: {exc}", file=sys.stderr)
            return 2
    if not args.quiet:
        for k, v in stats["timings"].items():
            print(f"{k:>24s}: {v:7.3f} s", file=sys.stderr)
        print(f"{'total':>24s}: {total:7.3f} s" + (" (cached)" if stats.get("cached") else ""), file=sys.stderr)
        for k, v in stats["ops"].items():
            print(f"{'flops/state ' + k:>32s}: {v}", file=sys.stderr)
        for name, text in files.items():
            print(f"{name:>24s}: {text.count(chr(10))} lines, {len(text.encode('utf-8'))} bytes"
                  + ("" if args.check else f" -> {out / name}"), file=sys.stderr)
    return 0
