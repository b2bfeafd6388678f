"""``python -m dvrk_model.simulate``."""

from .._cli import run_main
from .cli import main

raise SystemExit(run_main(main, prog="python -m dvrk_model.simulate"))
