"""The Python printer: the generated numpy/math module ``psm_dynamics.py`` (its header is the
template ``templates/psm_dynamics_header.py.in``)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from importlib import resources
from typing import Any

from ..model import N_ACTUATED
from .generator import _Code, _definition, _Kernel, _ops_of, _state_symbols
from .runtime import FORMAT

__all__ = ["python_module", "template"]


@cache
def template(name: str) -> str:
    """The text of a template file shipped in ``dvrk_model/codegen/templates/``."""
    return resources.files("dvrk_model.codegen").joinpath("templates", name).read_text(encoding="utf-8")


def _py_printer() -> Any:
    from sympy.printing.pycode import PythonCodePrinter

    class _Printer(PythonCodePrinter):
        def _print_sign(self, expr: Any) -> str:
            return f"sign({self._print(expr.args[0])})"

        def _print_Pi(self, expr: Any) -> str:
            return "pi"
    return _Printer({"fully_qualified_modules": False})


def _unpack(names: Sequence[Any], used: frozenset[Any] | set[Any]) -> str:
    return ", ".join(str(n) if n in used else "_" for n in names)


def _python_kernel(code: _Code, s: Any) -> str:
    k, pr = code.kernel, _py_printer()
    states = _state_symbols(s)
    lines = [f"def _{k.name}(cos, sin, sign, {', '.join(k.args)}, p):",
             f'    """{k.doc} Kernel: {k.args} unpack on axis 0."""']
    for a in k.args:
        if any(x in code.used for x in states[a]):
            lines.append(f"    {_unpack(states[a], code.used)} = {a}")
    lines.append(f"    ({_unpack(s.params, code.used)}) = p")
    for sym, ex in code.pre + code.body:
        lines.append(f"    {sym} = {pr.doprint(ex)}")
    lines.append("    return (" + ", ".join(pr.doprint(ex) for ex in code.results) + ",)")
    return "\n".join(lines) + "\n"


def _python_public(k: _Kernel) -> str:
    sig = ", ".join(k.args)
    shape = "(NQ, N_LINEAR)" if k.name == "regressor" else ("(NQ, NQ)" if len(k.shape) == 2 else "(NQ,)")
    return (f"def {k.name}({sig}, params):\n"
            f'    """{k.doc} Shape (..., *{shape})."""\n'
            f"    return _evaluate(_{k.name}, {shape}, params, {sig})\n")


def _python_rows(s: Any) -> str:
    pr = _py_printer()
    lines = ["def rows(geometry):",
             '    """The numeric rows (d, theta, a, alpha, offset) of every body at geometry (b, e, sigma, gamma)."""',
             "    b, e, sigma, gamma = (float(x) for x in geometry)",
             "    cos, sin, pi = math.cos, math.sin, math.pi",
             "    return ("]
    for b in s.bodies:
        vals = ", ".join(pr.doprint(_sp_float(getattr(b, f))) for f in ("d", "theta", "a", "alpha", "offset"))
        lines.append(f"        ({vals}),")
    lines.append("    )")
    return "\n".join(lines) + "\n"


def _sp_float(x: Any) -> Any:
    from ..symbolic import exact
    return exact(x)


def _python_module(codes: Sequence[_Code], s: Any, source_sha: str) -> str:
    names = [c.kernel.name for c in codes]
    rows, digest = _definition(s)
    bodies = tuple((b.name, b.parent, b.joint, tuple(int(c) for c in b.coupling)) for b in s.bodies)
    ops = {c.kernel.name: _ops_of(c) for c in codes}
    text = template("psm_dynamics_header.py.in").format(
        all_names=repr(["PARAM_NAMES", "N_PARAMS", "N_LINEAR", "NQ", "N_BODIES", "BODIES", "ROWS", "rows", *names]),
        format=FORMAT, body_set=s.body_set, nq=N_ACTUATED, n_bodies=s.n, bodies=repr(bodies),
        rows="\n".join(f"    {r!r}," for r in rows), definition=digest, source_sha=source_sha,
        param_names=repr(tuple(s.names)), n_params=len(s.params), n_linear=len(s.linear), ops=repr(ops))
    parts = [text, _python_rows(s)]
    for c in codes:
        parts.append(_python_kernel(c, s))
        parts.append(_python_public(c.kernel))
    return "\n\n".join(parts)


python_module = _python_module
