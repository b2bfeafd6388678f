"""``python -m dvrk_model.mujoco``: the same command as ``python -m dvrk_model.mjcf``."""

from .._cli import run_main
from .cli import main

raise SystemExit(run_main(main, prog="python -m dvrk_model.mujoco"))
