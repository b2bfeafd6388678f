"""The MJCF (MuJoCo) export: kept as this module's name for ``python -m dvrk_model.mjcf`` and
``from dvrk_model import mjcf``; the code is the package :mod:`dvrk_model.mujoco` (the folding and the
measurements: ``docs/mujoco.md``)."""

from __future__ import annotations

from .mujoco import *  # noqa: F401,F403
from .mujoco import __all__  # noqa: F401
from .mujoco.cli import main

if __name__ == "__main__":
    from ._cli import run_main

    raise SystemExit(run_main(main, prog="python -m dvrk_model.mjcf"))
