"""Compatibility names for :mod:`dvrk_model.evaluators` (the one registry of rigid-body evaluators).

>>> from dvrk_model.backends import BACKENDS
>>> "newton-euler" in BACKENDS
True
"""

from __future__ import annotations

from .evaluators import BACKENDS, REGISTRY, Evaluator, generated_available, select
from .evaluators.newton_euler import NewtonEuler

__all__ = ["BACKENDS", "REGISTRY", "Evaluator", "NewtonEuler", "generated_available", "select"]
