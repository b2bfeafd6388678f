"""``python -m dvrk_model.identify {fit, predict, excite, calibrate}``."""

from .._cli import run_main
from .cli import main

raise SystemExit(run_main(main))
