"""The C printers: the scalar C99 library ``psm_dynamics.c``/``.h`` and the CPython extension
``psm_dynamics_ext.c`` (from the templates ``templates/ext_head.c.in`` and ``ext_tail.c.in``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..model import N_ACTUATED
from ..parameter_layout import parameter_units
from .generator import _Code, _definition, _Kernel, _state_symbols
from .python_printer import template
from .runtime import MIN_BATCH_PER_THREAD, MIN_BATCH_PER_THREAD_OF

__all__ = ["c_sources", "ext_source"]


_C_RENAME = {"gamma": "gamma_"}    # glibc's math.h declares gamma(); avoid shadowing it
_C_OUT = {"rnea": "tau", "gravity": "g", "velocity_term": "h", "mass_matrix": "B", "coriolis": "C",
          "regressor": "Y", "actuator_forces": "tau", "forward_dynamics": "qbar_dd"}


def _small_power(printer: Any, expr: Any) -> str | None:
    """``x**2 … x**4`` as products and ``x**-1`` as ``1.0/x`` (the C and vector printers' one rule), else None."""
    n = expr.exp
    if n.is_Integer and 2 <= int(n) <= 4:
        base = printer.parenthesize(expr.base, 100)
        return "(" + "*".join([base] * int(n)) + ")"
    if n.is_Integer and int(n) == -1:
        return f"(1.0/{printer.parenthesize(expr.base, 100)})"
    return None


def _c_printer() -> Any:
    from sympy.printing.c import C99CodePrinter

    class _Printer(C99CodePrinter):
        """C99 with small integer powers as products, exact-ratio constants and sign as comparisons."""

        def _print_Pow(self, expr: Any) -> str:
            out = _small_power(self, expr)
            return super()._print_Pow(expr) if out is None else out

        def _print_Symbol(self, expr: Any) -> str:
            return _C_RENAME.get(expr.name, expr.name)

        def _print_sign(self, expr: Any) -> str:
            x = self._print(expr.args[0])
            return f"((double)(({x} > 0.0) - ({x} < 0.0)))"

    return _Printer()


def _c_size(k: _Kernel) -> str:
    if k.name == "regressor":
        return "PSM_NQ * PSM_N_LINEAR"
    return "PSM_NQ * PSM_NQ" if len(k.shape) == 2 else "PSM_NQ"


def _c_macro(k: _Kernel, what: str) -> str:
    return f"PSM_{k.name.upper()}_{what}"


def _c_signature(k: _Kernel) -> str:
    args = [f"const double {a}[PSM_NQ]" for a in k.args] + ["const double p[PSM_N_PARAMS]",
                                                             f"double {_C_OUT[k.name]}[{_c_size(k)}]"]
    ret = "int" if k.solve else "void"
    return f"{ret} psm_{k.name}({', '.join(args)})"


def _c_batch_signature(k: _Kernel) -> str:
    args = ["long n"] + [f"const double *{a}, long {a}_step" for a in k.args] + [
        "const double p[PSM_N_PARAMS]", f"double *{_C_OUT[k.name]}"]
    ret = "long" if k.solve else "void"
    return f"{ret} psm_{k.name}_batch({', '.join(args)})"


def _c_kernel(code: _Code, s: Any) -> str:
    k, pr = code.kernel, _c_printer()
    states = _state_symbols(s)
    nk = _c_macro(k, "NK")
    out = _C_OUT[k.name]
    pre_syms = {sym for sym, _ in code.pre}
    lines = [f"#define {nk} {max(1, len(code.consts))}", "",
             f"/* {k.name}: what depends on the parameters only, once per arm */",
             f"static void psm_{k.name}_pre(const double p[PSM_N_PARAMS], double k[{nk}])", "{"]
    pre_used = set().union(*[ex.free_symbols for _, ex in code.pre]) if code.pre else set()
    for i, x in enumerate(s.params):
        if x in pre_used or (x in code.consts and x not in pre_syms):
            lines.append(f"    const double {pr.doprint(x)} = p[{i}];")
    for sym, ex in code.pre:
        lines.append(f"    const double {pr.doprint(sym)} = {pr.doprint(ex)};")
    for i, x in enumerate(code.consts):
        lines.append(f"    k[{i}] = {pr.doprint(x)};")
    if not code.consts:
        lines += ["    (void)p;", "    k[0] = 0.0;"]
    lines += ["}", "",
              f"/* {k.name}: one state */",
              (f"static int psm_{k.name}_eval({', '.join(f'const double {a}[PSM_NQ]' for a in k.args)}, "
              f"const double k[{nk}], double {out}[{_c_size(k)}])"), "{"]
    for a in k.args:
        used = [(i, x) for i, x in enumerate(states[a]) if x in code.used]
        for i, x in used:
            lines.append(f"    const double {pr.doprint(x)} = {a}[{i}];")
        if not used:
            lines.append(f"    (void){a};")
    for i, x in enumerate(code.consts):
        lines.append(f"    const double {pr.doprint(x)} = k[{i}];")
    if not code.consts:
        lines.append("    (void)k;")
    for sym, ex in code.body:
        lines.append(f"    const double {pr.doprint(sym)} = {pr.doprint(ex)};")
        if k.solve and str(sym).startswith("d") and str(sym)[1:].isdigit():
            lines.append(f"    if (!({sym} > 0.0)) return -1;")
    for i, ex in enumerate(code.results):
        lines.append(f"    {out}[{i}] = {pr.doprint(ex)};")
    lines += ["    return 0;", "}", ""]
    call = ", ".join(k.args)
    lines += [_c_signature(k), "{", f"    double k[{nk}];", f"    psm_{k.name}_pre(p, k);",
              f"    {'return ' if k.solve else '(void)'}psm_{k.name}_eval({call}, k, {out});", "}", ""]
    steps = ", ".join(f"{a} + i * {a}_step" for a in k.args)
    lines += [_c_batch_signature(k), "{", f"    double k[{nk}];", "    long i;"]
    if k.solve:
        lines.append("    long bad = 0;")
    lines.append(f"    psm_{k.name}_pre(p, k);")
    lines.append("    for (i = 0; i < n; ++i)")
    if k.solve:
        lines += [f"        bad += psm_{k.name}_eval({steps}, k, {out} + i * ({_c_size(k)})) != 0;", "    return bad;"]
    else:
        lines.append(f"        (void)psm_{k.name}_eval({steps}, k, {out} + i * ({_c_size(k)}));")
    lines += ["}", ""]
    return "\n".join(lines)


def _c_sources(codes: Sequence[_Code], s: Any) -> tuple[str, str]:
    rows, digest = _definition(s)
    params = "\n".join(f" *   p[{i:2d}] {n:<26s} {u}" for i, (n, u) in enumerate(zip(s.names, parameter_units(s.names))))
    header = (
        f"/* PSM dynamics of the '{s.body_set}' tree, GENERATED by `python -m dvrk_model.codegen` -- do not edit by hand.\n"
        " * Derived by dvrk_model.symbolic from the package's Newton-Euler (docs/model.md sections 7-10)\n"
        " * on the bodies of dvrk_model.model.psm_bodies, common subexpressions eliminated with sympy.cse.\n"
        " * C99, no allocation, no global state.\n"
        " *\n"
        " * Bodies (symbolic rows; q_k = coupling . qbar + offset is added to theta (R) or d (P)):\n"
        + "".join(f" *   {_ascii(r)}\n" for r in rows)
        + " *\n"
        " * States: qbar = (yaw [rad], pitch [rad], insertion [m]) in home coordinates, qbar_d, qbar_dd;\n"
        " * tau = (N m, N m, N). Matrices are row-major. Gravity g0 is the gravity acceleration in\n"
        " * frame 0 (base acceleration -g0). sign(0) = 0. The _batch functions evaluate n states:\n"
        " * state i of an argument x is x + i * x_step (x_step = PSM_NQ for n states, 0 to repeat one),\n"
        " * output i at out + i * (output size).\n"
        " * Parameter vector p[PSM_N_PARAMS] (SI units):\n"
        f"{params}\n"
        " */\n")
    decls = []
    for c in codes:
        k = c.kernel
        decls.append(f"/* {_ascii(k.doc)} */\n{_c_signature(k)};\n{_c_batch_signature(k)};")
    h = (header + "#ifndef DVRK_PSM_DYNAMICS_H\n#define DVRK_PSM_DYNAMICS_H\n\n"
         "#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
         f"#define PSM_NQ {N_ACTUATED}\n#define PSM_N_BODIES {s.n}\n#define PSM_N_LINEAR {len(s.linear)}\n"
         f"#define PSM_N_PARAMS {len(s.params)}\n#define PSM_DEFINITION \"{digest}\"\n\n"
         + "\n\n".join(decls)
         + "\n\n/* psm_forward_dynamics returns 0, or -1 (output untouched) if B + armature is not positive\n"
         " * definite; psm_forward_dynamics_batch returns the number of such states. */\n"
         "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* DVRK_PSM_DYNAMICS_H */\n")
    c = (header + "#include <math.h>\n\n#include \"psm_dynamics.h\"\n\n"
         + "\n".join(_c_kernel(code, s) for code in codes))
    return c, h


_ASCII = {"τ̄": "tau", "B̄": "B", "C̄": "C", "ḡ": "g", "q̄̈": "qbar_dd", "q̄̇": "qbar_d", "q̄": "qbar",
          "∂": "d", "⁻¹": "^-1", "ᵀ": "^T", "×": "x", "·": " ", "…": "...", "−": "-", "π": "pi"}


def _ascii(text: str) -> str:
    for k, v in _ASCII.items():
        text = text.replace(k, v)
    return text.encode("ascii", "replace").decode()


def _ext_source(codes: Sequence[_Code], source_sha: str) -> str:
    consts, cases, pre, methods, funcs = [], [], [], [], []
    for i, code in enumerate(codes):
        k = code.kernel
        name, na = k.name, len(k.args)
        reg = name == "regressor"
        size = "PSM_NQ * self->ncols" if reg else _c_size(k)
        consts.append(f"    double k_{name}[{_c_macro(k, 'NK')}];")
        call = ", ".join(f"j->s[{a}] + i * j->step[{a}]" for a in range(na))
        ev, kk = ("regressor_select", "j->self") if reg else (f"psm_{name}_eval", f"j->self->k_{name}")
        cases += [f"    case {i}:",
                  "#if PSM_HAVE_SIMD",
                  "        if (j->simd > 0) {",
                  f"            j->bad += simd_blocks(j->simd)[{i}](j->i0, j->i1, j->s, j->step, j->self->k_{name}, j->out,",
                  "                                                j->self->cols, j->self->ncols);",
                  "            break;",
                  "        }",
                  "#endif",
                  "        for (i = j->i0; i < j->i1; ++i)",
                  (f"            j->bad += {ev}({call}, {kk}, j->out + i * ({size.replace('self', 'j->self')})) != 0"
                   + (f"\n                      || !all_finite(j->out + i * ({size.replace('self', 'j->self')}), "
                      f"{size.replace('self', 'j->self')});" if reg else ";")),
                  "        break;"]
        pre.append(f"    psm_{name}_pre(self->p, self->k_{name});")
        ndim = len(k.shape)
        dims = "PSM_NQ" if ndim == 1 else ("PSM_NQ, self->ncols" if reg else "PSM_NQ, PSM_NQ")
        ev1, k1 = ("regressor_select", "self") if reg else (f"psm_{name}_eval", f"self->k_{name}")
        sargs = ", ".join(f"s{a}" for a in range(na))
        funcs += [
            f"static PyObject *K_{name}(Kernels *self, PyObject *const *args, Py_ssize_t nargs)", "{",
            f"    double {', '.join(f's{a}[PSM_NQ]' for a in range(na))};",
            f"    npy_intp dims[{ndim}] = {{{dims}}};",
            "    PyObject *out;",
            "    double *y;",
            f"    if (nargs != {na}) {{",
            f'        PyErr_Format(PyExc_TypeError, "{name} takes {na} arguments; got %zd", nargs);',
            "        return NULL;", "    }",
            "    if (" + " || ".join(f"!read_state(args[{a}], s{a})" for a in range(na)) + ")",
            "        Py_RETURN_NONE;",
            f"    out = PyArray_SimpleNew({ndim}, dims, NPY_DOUBLE);",
            "    if (!out)", "        return NULL;",
            "    y = (double *)PyArray_DATA((PyArrayObject *)out);",
            f"    if ({ev1}({sargs}, {k1}, y) != 0 || !all_finite(y, {size})) {{",
            "        Py_DECREF(out);", "        Py_RETURN_NONE;", "    }",
            "    return out;", "}", "",
            f"static PyObject *K_{name}_batch(Kernels *self, PyObject *const *args, Py_ssize_t nargs)", "{",
            f'    return call_batch(self, {i}, {na}, {size}, args, nargs, "{name}");', "}", ""]
        methods += [(f'    {{"{name}", (PyCFunction)(void (*)(void))K_{name}, METH_FASTCALL, '
                    f'"{_ascii(k.doc)} One state (None if not one finite state)."}},'),
                    (f'    {{"{name}_batch", (PyCFunction)(void (*)(void))K_{name}_batch, METH_FASTCALL, '
                    f'"{name} on a batch: (out, states...)."}},')]
    head = (template("ext_head.c.in").replace("KERNEL_CONSTANTS", "\n".join(consts)).replace("KERNEL_CASES", "\n".join(cases))
            .replace("MIN_BATCH_DEFAULT_OF", ", ".join(str(MIN_BATCH_PER_THREAD_OF.get(c.kernel.name, MIN_BATCH_PER_THREAD))
                                                       for c in codes))
            .replace("MIN_BATCH_DEFAULT", str(MIN_BATCH_PER_THREAD)))
    head = head.replace('#include "psm_dynamics.c"\n',
                        f'#include "psm_dynamics.c"\n\n#define PSM_SOURCE_SHA256 "{source_sha}"\n')
    tail = template("ext_tail.c.in").replace("KERNEL_PRE", "\n".join(pre)).replace("KERNEL_METHODS", "\n".join(methods))
    return head + "\n" + "\n".join(funcs) + tail


c_sources, ext_source = _c_sources, _ext_source
