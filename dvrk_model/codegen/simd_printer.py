"""The vectorised C printer: ``psm_dynamics_simd.c``, every kernel on a block of states at once.

Each kernel ``F`` becomes ``psm_F_block`` (suffixed per vector path): it evaluates the states
``[i0, i1)`` ``PSM_W`` at a time — the states are loaded lane by lane into vectors (structure
of arrays inside the kernel; the caller's arrays stay (n, 3)), the cos/sin of each state angle
are computed once per state by a vector sin/cos (``templates/simd_trig.c.in``), then the same
cse'd arithmetic as the scalar kernel runs on GCC/Clang vector types, and the results are
scattered back to (n, size). The last partial block repeats its last state in the spare lanes
(their results are dropped). Every lane runs the same instructions, so a state's result does
not depend on its position in the batch or on how the batch is split over threads.

The file is not compiled alone: the extension (``psm_dynamics_ext.c``) includes it once per
vector path with ``PSM_V`` (PSM_W doubles), ``PSM_VU`` (PSM_W unsigned 64-bit integers),
``PSM_W`` and ``PSM_FN(name)`` defined, inside that path's target attribute (baseline, AVX2+FMA,
AVX-512F), and picks the path at run time from the CPU's features.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .c_printer import _C_RENAME, _c_macro, _small_power
from .generator import _Code, _definition, _state_symbols
from .python_printer import template

__all__ = ["simd_source"]


def _n_out(code: _Code) -> int:
    return len(code.results)


def _printer(angles: set[Any]) -> Any:
    from sympy.printing.c import C99CodePrinter

    class _Printer(C99CodePrinter):
        """C on vector types: products for small powers, sign and cos/sin of the state angles by name."""

        def _print_Pow(self, expr: Any) -> str:
            out = _small_power(self, expr)
            if out is None:
                raise RuntimeError(f"codegen: the vector printer has no power {expr}")
            return out

        def _print_Symbol(self, expr: Any) -> str:
            return _C_RENAME.get(expr.name, expr.name)

        def _print_sign(self, expr: Any) -> str:
            return f"PSM_FN(psm_vsign)({self._print(expr.args[0])})"

        def _trig(self, expr: Any, which: str) -> str:
            arg = expr.args[0]
            if arg not in angles:
                raise RuntimeError(f"codegen: per-state trigonometry of {arg} (not a state angle)")
            return f"{which}_{arg}"

        def _print_cos(self, expr: Any) -> str:
            return self._trig(expr, "cos")

        def _print_sin(self, expr: Any) -> str:
            return self._trig(expr, "sin")

    return _Printer()


def _trig_angles(code: _Code) -> list[Any]:
    import sympy as sp
    found: set[Any] = set()
    for ex in [e for _, e in code.body] + list(code.results):
        for node in sp.preorder_traversal(ex):
            if isinstance(node, (sp.cos, sp.sin)):
                found.add(node.args[0])
    return sorted(found, key=str)


#: the kernels compiled with GCC's pressure-aware pre-allocation scheduling on the AVX-512 path (a pragma around
#: each): measured 6–14 % faster there (rnea, velocity term, actuator forces); the others, and the AVX2 path
#: (16 registers), were slower with it
SCHED_PRESSURE = ("rnea", "velocity_term", "actuator_forces")


def _block_kernel(code: _Code, s: Any) -> str:
    k = code.kernel
    states = _state_symbols(s)
    angles = _trig_angles(code)
    pr = _printer(set(angles))
    nout = _n_out(code)
    consts = set(code.consts)
    reg = k.name == "regressor"
    sched = k.name in SCHED_PRESSURE
    lines = ([f"/* {k.name}: GCC's register-pressure-aware scheduling before register allocation on the 8-lane path",
              " * (32 vector registers; measured to pay there, and to cost on the 16-register AVX2 path) */",
              "#if defined(__GNUC__) && !defined(__clang__) && PSM_W == 8", "#pragma GCC push_options",
              '#pragma GCC optimize("schedule-insns", "sched-pressure")', "#endif"] if sched else [])
    lines += [f"/* {k.name}: states [i0, i1), PSM_W at a time; returns the number of failed states */",
              f"static long PSM_FN(psm_{k.name}_block)(long i0, long i1, const double *const s[3], const long step[3],",
             f"                                     const double k[{_c_macro(k, 'NK')}], double *out, const int *cols, int ncols)",
             "{", "    long i, bad = 0;", "    int l, c;" if reg else "    int l;"]
    for i, x in enumerate(code.consts):
        if x in code.used:
            lines.append(f"    const double {pr.doprint(x)} = k[{i}];")
    lines.append("    (void)k;")
    if not reg:
        lines += ["    (void)cols;", "    (void)ncols;"]
    else:                                   # output c of a state is unique result idx[c]
        lines += [f"    int idx[{k.shape[0]} * {k.shape[1]}];",
                  f"    for (c = 0; c < {k.shape[0]} * ncols; ++c)",
                  f"        idx[c] = (c / ncols) * {k.shape[1]} + cols[c % ncols];"]
    used_states = [(a, j, x) for a in k.args for j, x in enumerate(states[a]) if x in code.used]
    arg_index = {a: i for i, a in enumerate(k.args)}
    lines += ["    for (i = i0; i < i1; i += PSM_W) {",
              "        const int m = i1 - i < PSM_W ? (int)(i1 - i) : PSM_W;",
              f"        PSM_V o[{nout}];"]
    if used_states:
        lines.append(f"        PSM_V {', '.join(pr.doprint(x) for _, _, x in used_states)};")
    if angles:
        lines.append(f"        PSM_V {', '.join(f'sin_{a}, cos_{a}' for a in angles)};")
    if k.solve:
        lines.append("        PSM_VU failed = (PSM_VU)PSM_FN(psm_splat)(0.0);")
    lines += ["        for (l = 0; l < PSM_W; ++l) {",
              "            const long r = i + (l < m ? l : m - 1);      /* spare lanes repeat the last state */"]
    for a, j, x in used_states:
        ai = arg_index[a]
        lines.append(f"            {pr.doprint(x)}[l] = s[{ai}][r * step[{ai}] + {j}];")
    lines.append("        }")
    for a in angles:
        lines.append(f"        PSM_FN(psm_vsincos)({a}, &sin_{a}, &cos_{a});")
    lines.append("        {")
    for sym, ex in code.body:
        lines.append(f"            const PSM_V {pr.doprint(sym)} = {pr.doprint(ex)};")
        if k.solve and str(sym).startswith("d") and str(sym)[1:].isdigit():
            lines.append(f"            failed |= ~(PSM_VU)({sym} > 0.0);")
    for i, ex in enumerate(code.results):
        text = pr.doprint(ex)
        if ex.free_symbols <= consts:                    # a constant output: the same in every lane
            text = f"PSM_FN(psm_splat)({text})"
        lines.append(f"            o[{i}] = {text};")
    lines.append("        }")
    if k.solve:
        lines += ["        for (l = 0; l < m; ++l)", "            bad += failed[l] != 0;"]
    if reg:          # the regressor counts its states with a non-finite output (its caller skips a numpy pass)
        lines += [f"        if (ncols == {k.shape[1]}) {{                       /* every column: the rows as they are */",
                  f"            PSM_FN(psm_store_rows)(o, {nout}, out + i * {nout}, m);",
                  f"            bad += PSM_FN(psm_count_nonfinite)(o, {nout}, out + i * {nout}, m);",
                  "        } else {",
                  "            for (l = 0; l < m; ++l) {",
                  f"                double *y = out + (i + l) * ({k.shape[0]} * ncols);",
                  f"                for (c = 0; c < {k.shape[0]} * ncols; ++c)",
                  "                    y[c] = o[idx[c]][l];",
                  "            }",
                  f"            bad += PSM_FN(psm_rows_nonfinite)(out + i * ({k.shape[0]} * ncols), {k.shape[0]} * ncols, m);",
                  "        }"]
    else:
        lines.append(f"        PSM_FN(psm_store_rows)(o, {nout}, out + i * {nout}, m);")
    lines += ["    }", "    return bad;", "}", ""]
    if sched:
        lines += ["#if defined(__GNUC__) && !defined(__clang__) && PSM_W == 8", "#pragma GCC pop_options", "#endif", ""]
    return "\n".join(lines)


def _simd_source(codes: Sequence[_Code], s: Any) -> str:
    rows, digest = _definition(s)
    names = ", ".join(f"psm_{c.kernel.name}_block" for c in codes)
    head = (f"/* PSM dynamics of the '{s.body_set}' tree on blocks of states (vector types), GENERATED by\n"
            " * `python -m dvrk_model.codegen` -- do not edit by hand. Not compiled alone: psm_dynamics_ext.c\n"
            " * includes it once per vector path with PSM_V, PSM_VU, PSM_W and PSM_FN(name) defined, after\n"
            f" * psm_dynamics.c (whose psm_*_pre compute the constants k). Definition {digest}.\n"
            f" * Kernels: {names}.\n"
            " */\n\n")
    parts = [head, template("simd_trig.c.in")]
    for c in codes:
        parts.append("\n" + _block_kernel(c, s))
    parts.append("\n/* this path's kernels, in the extension's kernel order */\n"
                 "static const psm_block_fn PSM_FN(psm_blocks)[" + str(len(codes)) + "] = {\n"
                 + ",\n".join(f"    PSM_FN(psm_{c.kernel.name}_block)" for c in codes) + "\n};\n")
    return "".join(parts)


simd_source = _simd_source
