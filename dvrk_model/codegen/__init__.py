"""Generated code for the PSM's dynamics: a numpy module, C99 source and a CPython extension, from its tree.

Source: docs/model.md §8–§9 (the notes "generate efficient functions from the partition"),
§7 and §10 (the tree, the linear parameters, friction). ``python -m dvrk_model.codegen``
takes the trees of :func:`dvrk_model.symbolic.derive` — the package's own Newton–Euler
run on symbols, on the arm read from its one definition
(:func:`dvrk_model.model.psm_bodies` of the body set :data:`TREE`) — eliminates common
subexpressions (``sympy.cse``) and writes into ``dvrk_model/generated/``:

- ``psm_dynamics.py``: plain functions ``rnea``, ``mass_matrix``, ``coriolis``,
  ``gravity``, ``velocity_term`` (rigid body), ``regressor``, ``actuator_forces`` and
  ``forward_dynamics`` (with friction and armature) of ``(state..., params)``: pure
  arithmetic plus cos/sin/sign, run with ``math`` on one state and with numpy on a batch;
- ``psm_dynamics.c`` / ``.h``: the same functions in C99 (``psm_rnea`` …), each with a
  batched loop (``psm_rnea_batch`` …), for embedding in a controller;
- ``psm_dynamics_ext.c``: the CPython extension ``dvrk_model.generated._psm_dynamics``
  around that C (built by ``pip install .`` where a compiler exists, see ``setup.py``):
  one call per batch, a C loop over the states, optional threads.

The parameters are an argument — a flat vector of :func:`parameter_names` (SI units):
the geometry ``b, e, σ, γ``, the arm's p = 10 n + 12 linear parameters in
:attr:`dvrk_model.PSM.parameter_names` order (per body the 10 standard parameters about
the body frame's origin, then per actuated joint coulomb, viscous, offset, armature),
then ``g0`` (3) — so one generated file serves any arm on that tree, and any arm whose
bodies are a prefix of it (the notes' chain is: its missing bodies get zero parameters).
The generated module records what it was generated from (the printed rows of the bodies
and their digest, :data:`FORMAT`): ``--check`` fails after the definition changes, and
:class:`GeneratedDynamics` refuses a stale module. Output is deterministic; the files are
committed and a test regenerates them and compares bytes.

The package, by idea: :mod:`~dvrk_model.codegen.runtime` (the evaluator
:class:`GeneratedDynamics`, the extension's status, threads and SIMD path; numpy only),
:mod:`~dvrk_model.codegen.generator` (kernels, cse, operation counts),
:mod:`~dvrk_model.codegen.python_printer`, :mod:`~dvrk_model.codegen.c_printer` and
:mod:`~dvrk_model.codegen.simd_printer` (the printers, with the template files of
``dvrk_model/codegen/templates/``), :mod:`~dvrk_model.codegen.driver` (:func:`generate`) and
:mod:`~dvrk_model.codegen.cli` (:func:`main`). The parameter layout is
:mod:`dvrk_model.parameter_layout`. Importing this package imports numpy only (SymPy is loaded by
the generation functions), so :class:`GeneratedDynamics`, the evaluator behind
``PSM(backend="generated")`` (:mod:`dvrk_model.backends`), is cheap to use.

>>> import numpy as np
>>> from dvrk_model import PSM
>>> arm = PSM(backend="newton-euler")
>>> gen = GeneratedDynamics(arm)
>>> q, qd, qdd = np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.1, -0.2]), np.array([1.0, 2.0, 3.0])
>>> bool(np.allclose(gen.rnea(q, qd, qdd), arm.rnea(q, qd, qdd), rtol=1e-12, atol=1e-12))
True
>>> gen.mass_matrix(np.zeros((4, 2, 3))).shape
(4, 2, 3, 3)
"""


from ..parameter_layout import G0_NAMES, GEOMETRY_NAMES, parameter_names, parameter_units, symbol_name
from .runtime import (
    FORMAT,
    GENERATED_DIR,
    GENERATED_FILES,
    MIN_BATCH_PER_THREAD,
    MIN_BATCH_PER_THREAD_OF,
    SIMD_PATHS,
    TREE,
    GeneratedDynamics,
    _PROBE,      # noqa: F401 - used by the tests (the probe geometry of the staleness check)
    _Geometry,   # noqa: F401
    compiled_status,
    default_threads,
    params_of,
    simd_path,
)

__all__ = [
    "FORMAT",
    "G0_NAMES",
    "GENERATED_DIR",
    "GENERATED_FILES",
    "GEOMETRY_NAMES",
    "MIN_BATCH_PER_THREAD",
    "MIN_BATCH_PER_THREAD_OF",
    "SIMD_PATHS",
    "TREE",
    "GeneratedDynamics",
    "compiled_status",
    "default_threads",
    "generate",
    "main",
    "parameter_names",
    "parameter_units",
    "params_of",
    "simd_path",
    "symbol_name",
]


def generate(*, progress: bool = False, bodies: str = TREE) -> tuple[dict[str, str], dict[str, object]]:
    """:func:`dvrk_model.codegen.driver.generate` (loaded on first use: it needs SymPy)."""
    from .driver import generate as _generate
    return _generate(progress=progress, bodies=bodies)


def main(argv: list[str] | None = None) -> int:
    """:func:`dvrk_model.codegen.cli.main`: ``python -m dvrk_model.codegen [--out-dir DIR] [--check] [--quiet]``."""
    from .cli import main as _main
    return _main(argv)
