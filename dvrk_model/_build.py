"""Which code runs the dynamics, and whether a source tree shadows an installed compiled build.

An application-layer helper of the check's report header (it imports :mod:`dvrk_model.psm` and the
code generator's status), kept apart from :mod:`dvrk_model._report`, which is foundation.
"""

from __future__ import annotations

import glob
import os

#: the folder of the imported dvrk_model package (this module's own folder)
_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))

_EXTENSION_GLOB = os.path.join("generated", "_psm_dynamics*")


def _extension_files(package_dir: str) -> list[str]:
    return sorted(p for p in glob.glob(os.path.join(package_dir, _EXTENSION_GLOB)) if p.endswith((".so", ".pyd")))


def shadowed_build(package_dir: str | None = None) -> str:
    """If the imported ``dvrk_model`` (``package_dir``, default the imported package's folder) has no
    compiled extension while an installed distribution ``dvrk-model`` at another location has one,
    the folder of that installed package; else ``""``.

    That is what happens when a command runs from a source checkout after ``pip install .``: the
    current directory comes first on ``sys.path``, so ``./dvrk_model`` (no extension) shadows the
    installed, compiled copy.
    """
    from importlib import metadata

    if package_dir is None:
        package_dir = _PACKAGE_DIR
    if _extension_files(package_dir):
        return ""
    # every distribution of that name on sys.path: a source tree holds its own dvrk_model.egg-info (left by
    # `pip install .`), found first, which lists no extension
    for dist in metadata.distributions():
        if (dist.metadata["Name"] or "").lower().replace("_", "-") != "dvrk-model":
            continue
        for f in dist.files or ():
            name = str(f).replace("\\", "/")
            if name.startswith("dvrk_model/generated/_psm_dynamics") and name.endswith((".so", ".pyd")):
                located = os.path.abspath(str(dist.locate_file(f)))
                installed = os.path.dirname(os.path.dirname(located))
                if os.path.isfile(located) and os.path.realpath(installed) != os.path.realpath(package_dir):
                    return installed
    return ""


def backend_line() -> str:
    """One line saying which code evaluates the dynamics of a default ``PSM()`` and, when it is not
    the compiled extension, why: ``backend: compiled (C extension …/_psm_dynamics….so)``,
    ``backend: generated (numpy path: …)`` — naming the installed build that a source tree shadows
    when that is the reason (see :func:`shadowed_build`)."""
    import warnings

    from .psm import PSM

    with warnings.catch_warnings():          # the reason is said here, in the line
        warnings.simplefilter("ignore")
        backend = PSM().backend
    if backend == "compiled":
        files = _extension_files(_PACKAGE_DIR)
        return f"backend: compiled (C extension {files[0] if files else 'dvrk_model.generated._psm_dynamics'})"
    shadow = shadowed_build()
    if shadow:
        here = _PACKAGE_DIR
        why = (f"the source tree {here} shadows the installed build at {shadow}, which has the compiled extension: "
               "run from another directory, or install with `pip install -e .` (builds it in place)")
    else:
        try:
            from .codegen import compiled_status

            why = compiled_status()[1] or "the compiled extension is not in use"
        except Exception as exc:  # noqa: BLE001 - a report header must not fail the check
            why = f"the generated code cannot be loaded ({type(exc).__name__})"
    path = "numpy path of the generated code" if backend == "generated" else "the hand-written Newton–Euler"
    return f"backend: {backend} ({path}; {why})"
