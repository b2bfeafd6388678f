"""The driver: :func:`generate` — derive, build the kernels, cse, print every generated file."""

from __future__ import annotations

import hashlib
import sys
import time
from typing import Any

from .c_printer import _C_OUT, _c_sources, _ext_source
from .generator import _cse, _kernels, _ops_of
from .python_printer import _python_module
from .runtime import GENERATED_FILES, TREE
from .simd_printer import simd_source

__all__ = ["generate"]


_cache: dict[Any, tuple[dict[str, str], dict[str, Any]]] = {}


def generate(*, progress: bool = False, bodies: str = TREE) -> tuple[dict[str, str], dict[str, Any]]:
    """Generate the files' text for a body set: ``({file name: text}, stats)``.

    ``stats`` holds the timings [s] of the derivation, of each kernel's cse and of printing,
    and the operation counts of each kernel after cse. Cached per definition of the arm
    (the symbolic bodies): a changed :mod:`dvrk_model.model` is generated afresh.
    """
    from tqdm import tqdm

    from .. import symbolic
    s = symbolic.make_symbols(bodies)
    hit = _cache.get(s)
    if hit is not None:
        return dict(hit[0]), {**hit[1], "cached": True}
    stats: dict[str, Any] = {"timings": {}, "ops": {}}
    steps = ["derive"] + [f"cse {name}" for name in _C_OUT] + ["print"]
    with tqdm(total=len(steps), desc="codegen", unit="step", disable=not progress, file=sys.stderr) as bar:
        bar.set_postfix_str("derive")
        t = time.perf_counter()
        eq = symbolic.derive(bodies)
        stats["timings"]["derive"] = time.perf_counter() - t
        bar.update()
        codes = []
        for k in _kernels(eq):
            bar.set_postfix_str(f"cse {k.name}")
            t = time.perf_counter()
            codes.append(_cse(k, s))
            stats["timings"][f"cse {k.name}"] = time.perf_counter() - t
            stats["ops"][k.name] = _ops_of(codes[-1])["flops_per_state"]
            bar.update()
        bar.set_postfix_str("print")
        t = time.perf_counter()
        c, h = _c_sources(codes, s)
        simd = simd_source(codes, s)
        unsigned = _ext_source(codes, "")            # the extension's own text counts too
        sha = hashlib.sha256("\0".join((c, h, simd, unsigned)).encode("utf-8")).hexdigest()
        py = _python_module(codes, s, sha)
        ext = _ext_source(codes, sha)
        stats["timings"]["print"] = time.perf_counter() - t
        bar.update()
    files = dict(zip(GENERATED_FILES, (py, c, h, ext, simd)))
    _cache[s] = (dict(files), dict(stats))
    return files, stats
