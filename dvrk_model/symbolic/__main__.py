"""``python -m dvrk_model.symbolic``."""

from .._cli import run_main
from .cli import main

raise SystemExit(run_main(main))
