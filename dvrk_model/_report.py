"""Rows of a cross-check report, shared by :mod:`dvrk_model.check` and the robot checks.

A row names one comparison, the largest error measured, and the tolerance it
must stay under. ``NaN`` errors fail (never a silent pass).
"""

from __future__ import annotations

import glob
import json
import math
import os
from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

__all__ = ["CheckRow", "format_table", "rows_to_json", "all_passed", "backend_line", "shadowed_build"]


@dataclass(frozen=True)
class CheckRow:
    """One comparison: ``name``, largest ``error`` observed, ``tolerance``, free-text ``detail``."""

    name: str
    error: float
    tolerance: float
    detail: str = ""

    @property
    def passed(self) -> bool:
        return bool(math.isfinite(self.error) and self.error <= self.tolerance)


def all_passed(rows: Iterable[CheckRow]) -> bool:
    return all(r.passed for r in rows)


def format_table(rows: Sequence[CheckRow], title: str = "") -> str:
    """A fixed-width text table: check, max error, tolerance, result."""
    w = max([len("check")] + [len(r.name) for r in rows])
    lines = [title] if title else []
    lines.append(f"{'check':<{w}}  {'max error':>10}  {'tolerance':>9}  result")
    lines.append("-" * (w + 31))
    for r in rows:
        res = "pass" if r.passed else "FAIL"
        lines.append(f"{r.name:<{w}}  {r.error:>10.2e}  {r.tolerance:>9.0e}  {res}" + (f"  {r.detail}" if r.detail else ""))
    n_fail = sum(not r.passed for r in rows)
    lines.append(f"checks: {len(rows) - n_fail} of {len(rows)} pass" + (f", {n_fail} FAIL" if n_fail else ""))
    return "\n".join(lines)


def rows_to_json(rows: Sequence[CheckRow], **meta: object) -> str:
    """JSON object ``{"passed": bool, "rows": [...], **meta}``."""
    data = {"passed": all_passed(rows), **meta,
            "rows": [{**asdict(r), "passed": r.passed} for r in rows]}
    return json.dumps(data, indent=2, allow_nan=True)


# ---- which code ran: the header of a report -------------------------------------------------------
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
        import dvrk_model

        package_dir = os.path.dirname(os.path.abspath(dvrk_model.__file__))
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
        import dvrk_model

        files = _extension_files(os.path.dirname(os.path.abspath(dvrk_model.__file__)))
        return f"backend: compiled (C extension {files[0] if files else 'dvrk_model.generated._psm_dynamics'})"
    shadow = shadowed_build()
    if shadow:
        import dvrk_model

        here = os.path.dirname(os.path.abspath(dvrk_model.__file__))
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
