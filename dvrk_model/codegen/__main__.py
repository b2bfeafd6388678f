"""``python -m dvrk_model.codegen``."""

from .._cli import run_main
from .cli import main

raise SystemExit(run_main(main))
