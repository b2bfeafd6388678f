"""``python -m dvrk_model.identify {fit, calibrate, predict, excite}``."""

from .._cli import run_main
from .cli import PROG, main

raise SystemExit(run_main(main, prog=PROG))
