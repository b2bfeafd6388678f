"""Benchmark the PSM's dynamics side by side with Pinocchio, per state, in one run.

Usage::

    python scripts/bench_dynamics.py                 # N = 1, 100, 10 000, 100 000 (a minute or two)
    python scripts/bench_dynamics.py --quick         # N = 1, 100, 1 000, fewer repeats (seconds)
    python scripts/bench_dynamics.py --json out.json # also write every number as JSON

What is timed, on the same random states (q̄ within the joint limits, q̄̇ and q̄̈ uniform
in [−1, 1]), in µs per state. Pinocchio reads the URDF of the same arm,
``dvrk_model.urdf.urdf_string(PSM())`` built at run time (or ``--urdf PATH``), through
:class:`dvrk_model._pin.Readings` (the dVRK's joint signs and base frame; the states are
mapped to Pinocchio's configurations beforehand, outside the timed loops):

- ``pin.rnea`` and ``pin.crba`` (``Convention.WORLD``: the pin 4.1.0 mimic workaround
  of docs/model.md §14) called in a Python loop on the mimic reading (nq = 3);
- ``pin.rneaInParallel`` on a ``pin.ModelPool`` (1 thread and all cores; it is right on
  mimic joints), and ``pin.abaInParallel``, which crashes the process on mimic joints in
  pin 4.1.0 (run in a subprocess: reported, not timed). Pinocchio 4.1 has no parallel
  ``crba`` and no parallel regressor in Python;
- ``pin.computeJointTorqueRegressor`` in a Python loop on the n-joint reading without mimic
  (it refuses mimic joints), the regressor of the same bodies;
- the hand-written Newton–Euler (``PSM(backend="newton-euler")``) one state per call in a
  Python loop, and once on the whole batch;
- the default path ``PSM()``: the generated code, in the compiled extension when it is built
  (``[compiled]``; else ``[numpy]``), one state per call and once on the whole batch; the
  compiled single-state kernel without PSM's input validation (what a fast path in ``PSM``
  costs); the numpy path of the generated code on a batch; the compiled batch on one thread.

The head-to-head (skipped by ``--quick``, alone with ``--peer-only``): at N = 10 000 on
one thread, CPU time, medians of interleaved rounds, the package's batched kernels on every vector
path of the extension (``scalar``, ``baseline``, ``avx2``, ``avx512`` as the CPU runs them) against
the CasADi peer — a textbook recursive Newton–Euler of the same tree in CasADi SX built from the
arm's definition (:func:`casadi_rnea`), CasADi's C with ``cse``, compiled with the package's flags
and called in a C loop (and a variant sharing the cos/sin of q̄) — ``pin.rneaInParallel`` (1 thread)
and ``pin.rnea``; with the flops per state counted in each code and the fraction of the peak
measured by a small C probe (:func:`peak_probe`). CasADi is the ``bench`` extra
(``pip install 'dvrk-model[bench]'``); without it the peer rows are skipped with a note.

Python loops over many states are timed on a subset (at most ``--loop-cap`` states,
a twentieth of it for the slow hand-written loop) and reported per state: a loop's cost
is linear in its length. Those rows are marked ``*``. A "batched" row at N = 1 is one
call on a (1, 3) array. Every time is the best of several repeats. Absolute times depend on the
machine and its load; the ratios are what to compare. The report also states the arithmetic
per state (floating-point operations counted in the generated code, ``psm_dynamics.OPS``) and
the rate achieved against this CPU's peak, and times ``import dvrk_model`` and
``python -m dvrk_model.check`` in fresh subprocesses.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

# One BLAS thread: the timed code makes no BLAS call, but OpenBLAS's idle threads spin for a while after
# any numpy call that used them, and the process-wide CPU clock the head-to-head reads would charge that
# spinning to whichever contender runs next (seen: 7 % of a profile of the batched rnea).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402  (after the thread settings)

from dvrk_model._cli import OneLineParser, nonneg_int  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FULL_SIZES = (1, 100, 10_000, 100_000)
QUICK_SIZES = (1, 100, 1_000)
TARGET_N = 10_000
#: a nominal upper bound of scalar floating-point instructions per cycle (two FMA units and two adders), used
#: only for the nominal-peak line; the head-to-head uses the peak measured by :func:`peak_probe`
SCALAR_OPS_PER_CYCLE = 4


@dataclass
class Row:
    """One timed configuration: ``us`` µs per state over ``timed`` states of a batch of ``n``."""

    name: str
    kind: str            # "rnea" or "mass_matrix" or other function name
    n: int
    us: float | None
    timed: int           # states actually timed (a subset for Python loops: extrapolated)
    note: str = ""

    @property
    def extrapolated(self) -> bool:
        return self.us is not None and self.timed < self.n


@dataclass
class Report:
    machine: dict[str, Any] = field(default_factory=dict)
    rows: list[Row] = field(default_factory=list)
    agreement: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    subprocess: dict[str, Any] = field(default_factory=dict)
    targets: list[dict[str, Any]] = field(default_factory=list)
    ops: list[dict[str, Any]] = field(default_factory=list)
    peak: dict[str, Any] = field(default_factory=dict)
    head_to_head: dict[str, Any] = field(default_factory=dict)
    threads: dict[str, Any] = field(default_factory=dict)


# ---- timing ---------------------------------------------------------------------------------------
def best_time(fn: Callable[[], Any], *, min_time: float, repeat: int) -> float:
    """Seconds per ``fn()`` call: best of ``repeat`` timings, each of enough calls to last ``min_time``."""
    fn()                                                   # warm-up (imports, caches, allocation)
    number = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        t = time.perf_counter() - t0
        if t >= min_time or number >= 1_000_000:
            break
        number = max(number * 2, int(number * min_time / max(t, 1e-9) * 1.2))
    best = t / number
    for _ in range(repeat - 1):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def time_loop(fn: Callable[..., Any], args: list[tuple[Any, ...]], n: int, cap: int, **kw: Any) -> tuple[float, int]:
    """µs per state of ``fn(*args[i])`` in a plain Python loop over min(n, cap) states.

    The argument tuples are built beforehand (rows of the state arrays), so the loop
    costs only the iteration and the call: the fairest Python loop for Pinocchio.
    """
    k = min(n, cap)
    todo = args[:k]

    def loop() -> None:
        for a in todo:
            fn(*a)

    return best_time(loop, **kw) / k * 1e6, k


def time_batch(call: Callable[[], Any], n: int, **kw: Any) -> tuple[float, int]:
    """µs per state of one call on all n states."""
    return best_time(call, **kw) / n * 1e6, n


# ---- environment ----------------------------------------------------------------------------------
def machine_info() -> dict[str, Any]:
    info: dict[str, Any] = {"python": platform.python_version(), "platform": platform.platform(),
                            "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10, check=False).stdout
        for line in out.splitlines():
            key, _, val = line.partition(":")
            if key.strip() in ("Model name", "CPU family", "Model", "CPU(s)", "Thread(s) per core", "Core(s) per socket"):
                info[key.strip()] = val.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    info["numpy"] = np.__version__
    try:
        import pinocchio as pin

        info["pinocchio"] = pin.__version__
    except ImportError:
        info["pinocchio"] = None
    info["env"] = {k: os.environ[k] for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "OPENBLAS_NUM_THREADS",
                                              "OMP_NUM_THREADS", "MKL_NUM_THREADS") if k in os.environ}
    try:
        from threadpoolctl import threadpool_info

        info["threadpools"] = [{k: p.get(k) for k in ("internal_api", "version", "num_threads", "architecture")}
                               for p in threadpool_info()]
    except ImportError:
        blas = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
        info["threadpools"] = f"threadpoolctl not installed; numpy BLAS: {blas.get('name')} {blas.get('version')}"
    return info


def time_subprocess(args: list[str], repeat: int) -> dict[str, Any]:
    """Best wall time (s) of a fresh ``python args...`` and its exit code."""
    best, rc, tail = float("inf"), None, ""
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, check=False)
        best = min(best, time.perf_counter() - t0)
        rc, tail = proc.returncode, (proc.stdout + proc.stderr).strip().splitlines()[-1:]
    return {"seconds": best, "exit_code": rc, "last_line": tail[0] if tail else ""}


def cpu_peak(info: dict[str, Any]) -> dict[str, Any]:
    """This CPU's peak double-precision rate per core at its nominal clock (``cpu MHz``; a turbo clock
    is higher and unknown in a VM): for scalar code (what the generated C compiles to: at most
    :data:`SCALAR_OPS_PER_CYCLE` floating-point instructions per cycle on recent x86 cores, no FMA in
    baseline x86-64 code) and for the widest vector FMA the CPU reports (AVX-512: 32 flops/cycle, AVX2: 16)."""
    mhz, flags = None, set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            text = fh.read()
        m = re.search(r"cpu MHz\s*:\s*([\d.]+)", text)
        mhz = float(m.group(1)) if m else None
        f = re.search(r"^flags\s*:\s*(.*)$", text, re.MULTILINE)
        flags = set(f.group(1).split()) if f else set()
    except OSError:
        pass
    cores = info.get("cores") or 1
    vector = 32 if "avx512f" in flags else (16 if "avx2" in flags and "fma" in flags else 4)
    if mhz is None:
        return {"note": "clock unknown (no /proc/cpuinfo): peak not computed", "cores": cores}
    ghz = mhz / 1000
    return {"GHz": ghz, "cores": cores, "scalar_ops_per_cycle": SCALAR_OPS_PER_CYCLE,
            "scalar_gflops_per_core": SCALAR_OPS_PER_CYCLE * ghz, "vector_flops_per_cycle": vector,
            "vector_gflops_per_core": vector * ghz}


# ---- models and states ----------------------------------------------------------------------------
def pinocchio_readings(urdf: Path | None, arm: Any, notes: list[str]) -> Any | None:
    """Both Pinocchio readings of the arm's URDF (:class:`dvrk_model._pin.Readings`), or None (with a note)."""
    try:
        import pinocchio  # noqa: F401

        from dvrk_model._pin import Readings
    except ImportError as exc:
        notes.append(f"Pinocchio rows skipped: {exc}")
        return None
    if urdf is not None:
        xml, source = urdf.read_text(encoding="utf-8"), str(urdf)
    else:
        from dvrk_model.urdf import urdf_string

        xml, source = urdf_string(arm), "dvrk_model.urdf.urdf_string(PSM()) at run time"
    readings = Readings(arm, xml)
    notes.append(f"Pinocchio model: {source}; mimic reading nq = {readings.mimic.nq} "
                 f"({readings.mimic.njoints - 1} joints), tree reading nq = {readings.tree.nq}; gravity = the arm's g0")
    return readings


def random_states(arm: Any, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(arm.limits.lower, arm.limits.upper, (n, 3))
    return np.ascontiguousarray(q), rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3))


def _tag(arm: Any) -> str:
    return "compiled" if getattr(arm._evaluator, "compiled", False) else ("numpy" if arm.backend == "generated" else arm.backend)


# ---- the benchmark --------------------------------------------------------------------------------
def run(sizes: tuple[int, ...], *, seed: int, urdf: Path | None, loop_cap: int, ne_loop_cap: int,
        min_time: float, repeat: int, quiet: bool, pin_r: Any = "read") -> Report:
    from dvrk_model import PSM

    report = Report(machine=machine_info())
    ref = PSM(backend="newton-euler")
    default = PSM()
    tag = _tag(default)
    report.notes.append(f"PSM() uses backend {default.backend!r} ({tag})")
    if isinstance(pin_r, str):                          # not handed over by the caller: read them here
        pin_r = pinocchio_readings(urdf, ref, report.notes)
    kw = {"min_time": min_time, "repeat": repeat}
    numpy_path = ext = None
    if default.backend in ("generated", "compiled"):
        from dvrk_model.codegen import GeneratedDynamics, compiled_status

        numpy_path = GeneratedDynamics(default, compiled=False) if tag == "compiled" else None
        ext = compiled_status()[0] if tag == "compiled" else None
    cores = os.cpu_count() or 1

    try:
        from tqdm import tqdm
    except ImportError:                                      # progress is a nicety
        tqdm = None
    bar = (tqdm(total=len(sizes), desc="bench", file=sys.stderr, disable=quiet or not sys.stderr.isatty())
           if tqdm else None)

    max_states = max(sizes)
    Q, V, Acc = random_states(default, max_states, seed)
    pin_states = None
    if pin_r is not None:
        k = max_states
        PQ = np.array([pin_r.mimic_q(x) for x in Q[:k]])
        PV, PA = (np.array([pin_r.mimic_v(x) for x in X[:k]]) for X in (V, Acc))
        kt = min(max_states, loop_cap)
        TQ = np.array([pin_r.tree_q(x) for x in Q[:kt]])
        TV, TA = (np.array([pin_r.tree_v(x) for x in X[:kt]]) for X in (V, Acc))
        pin_states = (PQ, PV, PA, TQ, TV, TA)
    for n in sizes:
        q, v, a = Q[:n], V[:n], Acc[:n]
        add = report.rows.append
        if pin_states is not None:
            import pinocchio as pin

            PQ, PV, PA, TQ, TV, TA = pin_states
            model, data = pin_r.mimic, pin_r.mimic_data
            m = min(n, loop_cap)
            us, k = time_loop(pin.rnea, [(model, data, PQ[i], PV[i], PA[i]) for i in range(m)], n, loop_cap, **kw)
            add(Row("pin.rnea, Python loop", "rnea", n, us, k))
            world = pin.Convention.WORLD
            us, k = time_loop(pin.crba, [(model, data, PQ[i], world) for i in range(m)], n, loop_cap, **kw)
            add(Row("pin.crba (WORLD), Python loop", "mass_matrix", n, us, k))
            for threads in sorted({1, cores}):
                add(parallel_rnea(pin, model, PQ[:n], PV[:n], PA[:n], n, threads, **kw))
            tree, tdata = pin_r.tree, pin_r.tree_data
            us, k = time_loop(pin.computeJointTorqueRegressor, [(tree, tdata, TQ[i], TV[i], TA[i]) for i in range(m)],
                              n, loop_cap, **kw)
            add(Row("pin.computeJointTorqueRegressor, Python loop", "regressor", n, us, k))
        states = [(q[i], v[i], a[i]) for i in range(min(n, loop_cap))]
        us, k = time_loop(ref.rnea, states, n, ne_loop_cap, **kw)
        add(Row("hand-written NE PSM.rnea, Python loop", "rnea", n, us, k))
        us, k = time_loop(ref.mass_matrix, [s[:1] for s in states], n, ne_loop_cap, **kw)
        add(Row("hand-written NE PSM.mass_matrix, Python loop", "mass_matrix", n, us, k))
        for fname, args in (("rnea", (q, v, a)), ("mass_matrix", (q,)), ("regressor", (q, v, a))):
            fn = getattr(ref, fname)
            us, k = time_batch(lambda fn=fn, args=args: fn(*args), n, **kw)
            add(Row(f"hand-written NE PSM.{fname}, batched", fname, n, us, k))
        if default.backend != ref.backend:
            name = f"PSM() [{tag}]"
            for fname, sel in (("rnea", slice(None)), ("mass_matrix", slice(0, 1)), ("regressor", slice(None))):
                us, k = time_loop(getattr(default, fname), [s[sel] for s in states], n, loop_cap, **kw)
                add(Row(f"{name}.{fname}, Python loop", fname, n, us, k))
            if ext is not None:
                one = default._evaluator.single
                us, k = time_loop(one.rnea, states, n, loop_cap, **kw)
                add(Row("compiled single-state kernel .rnea (no PSM validation), Python loop", "rnea", n, us, k))
            batched = (("rnea", (q, v, a)), ("mass_matrix", (q,)), ("regressor", (q, v, a)), ("gravity", (q,)),
                       ("coriolis", (q, v)), ("actuator_forces", (q, v, a)), ("forward_dynamics", (q, v, a)))
            for fname, args in batched:
                fn = getattr(default, fname)
                us, k = time_batch(lambda fn=fn, args=args: fn(*args), n, **kw)
                add(Row(f"{name}.{fname}, batched", fname, n, us, k))
            if ext is not None and cores > 1:
                old = ext.get_num_threads()
                ext.set_num_threads(1)
                try:
                    for fname, args in batched[:3]:
                        fn = getattr(default, fname)
                        us, k = time_batch(lambda fn=fn, args=args: fn(*args), n, **kw)
                        add(Row(f"{name}.{fname}, batched, 1 thread", fname, n, us, k))
                finally:
                    ext.set_num_threads(old)
            if numpy_path is not None:
                for fname, args in batched[:3]:
                    fn = getattr(numpy_path, fname)
                    us, k = time_batch(lambda fn=fn, args=args: fn(*args), n, **kw)
                    add(Row(f"generated numpy path .{fname}, batched", fname, n, us, k))
        if bar:
            bar.update(1)
    if bar:
        bar.close()

    report.agreement = agreement(pin_r, ref, default, Q[:min(max_states, 200)], V, Acc)
    if pin_r is not None:
        report.notes.append(aba_parallel_note(urdf))
    report.targets = targets(report.rows)
    report.ops = ops_rows(report.rows, report.machine, cores, ext)
    return report


def parallel_rnea(pin: Any, model: Any, q: np.ndarray, v: np.ndarray, a: np.ndarray, n: int, threads: int,
                  **kw: Any) -> Row:
    """``pin.rneaInParallel`` with ``threads`` threads on a ModelPool (arrays nq × N, column-major)."""
    name = f"pin.rneaInParallel ({threads} thread{'s' if threads > 1 else ''})"
    try:
        pool = pin.ModelPool(model, threads)
        qT, vT, aT = (np.asfortranarray(x.T) for x in (q, v, a))
        us, k = time_batch(lambda: pin.rneaInParallel(threads, pool, qT, vT, aT), n, **kw)
        return Row(name, "rnea", n, us, k)
    except Exception as exc:  # noqa: BLE001 - report whatever pin says
        return Row(name, "rnea", n, None, 0, f"failed: {exc}")


_ABA_PARALLEL = """
import numpy as np, pinocchio as pin
from dvrk_model import PSM
from dvrk_model._pin import build_models
from dvrk_model.urdf import urdf_string
arm = PSM()
model, _ = build_models(open({path!r}).read() if {path!r} else urdf_string(arm), arm.g0)
q = np.zeros((model.nq, 2), order="F")
try:
    pin.aba(model, model.createData(), q[:, 0], q[:, 0], q[:, 0])
    print("pin.aba runs;", end=" ")
except Exception as exc:
    print("pin.aba raises", type(exc).__name__ + ":", str(exc).strip().splitlines()[0] + ";", end=" ", flush=True)
pin.abaInParallel(1, pin.ModelPool(model, 1), q, q, q)
print("pin.abaInParallel runs")
"""


def aba_parallel_note(urdf: Path | None) -> str:
    """What ``pin.aba`` / ``pin.abaInParallel`` do on the mimic model, run in a subprocess (it may crash)."""
    path = str(urdf) if urdf is not None else ""
    proc = subprocess.run([sys.executable, "-c", _ABA_PARALLEL.format(path=path)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120, check=False)
    out = proc.stdout.strip()
    if proc.returncode < 0:
        out += f" pin.abaInParallel CRASHES the process (signal {-proc.returncode}) on the mimic model"
    elif proc.returncode:
        out += f" (exit {proc.returncode}: {(proc.stderr.strip().splitlines() or [''])[-1]})"
    return out


def agreement(pin_r: Any, ref: Any, default: Any, q: np.ndarray, V: np.ndarray, Acc: np.ndarray) -> dict[str, float]:
    """Max abs differences on the first states: the numbers timed are the same numbers."""
    n = len(q)
    v, a = V[:n], Acc[:n]
    Y = default.regressor(q, v, a)
    out = {"default vs hand-written NE, rnea": float(np.abs(default.rnea(q, v, a) - ref.rnea(q, v, a)).max()),
           "default vs hand-written NE, mass_matrix": float(np.abs(default.mass_matrix(q) - ref.mass_matrix(q)).max()),
           "default vs hand-written NE, regressor": float(np.abs(Y - ref.regressor(q, v, a)).max())}
    if pin_r is not None:
        import pinocchio as pin

        tau = np.array([pin_r.rnea(q[i], v[i], a[i]) for i in range(n)])
        M = np.array([pin_r.mass_matrix(q[i]) for i in range(n)])
        k = min(n, 50)
        Yp = np.array([pin_r.regressor_qbar(pin.computeJointTorqueRegressor(
            pin_r.tree, pin_r.tree_data, pin_r.tree_q(q[i]), pin_r.tree_v(v[i]), pin_r.tree_v(a[i])))
            for i in range(k)])
        out["default vs pin.rnea"] = float(np.abs(default.rnea(q, v, a) - tau).max())
        out["default vs pin.crba (WORLD)"] = float(np.abs(default.mass_matrix(q) - M).max())
        out["default vs pin.computeJointTorqueRegressor (A^T Y M)"] = float(np.abs(Y[:k, :, :Yp.shape[-1]] - Yp).max())
    return out


def _lookup(rows: list[Row], name: str, n: int) -> Row | None:
    return next((r for r in rows if r.name == name and r.n == n and r.us is not None), None)


def _default_name(rows: list[Row], fname: str, kind: str) -> str | None:
    return next((r.name for r in rows if r.name.startswith("PSM() [") and r.name.endswith(f".{fname}, {kind}")), None)


def targets(rows: list[Row]) -> list[dict[str, Any]]:
    """The targets against Pinocchio, each with the numbers it was judged on (ratios within this run)."""
    out: list[dict[str, Any]] = []
    par = [r for r in rows if r.name.startswith("pin.rneaInParallel") and r.us is not None]
    n_par = max((int(re.search(r"\((\d+) thread", r.name).group(1)) for r in par), default=0)
    par_name = next((r.name for r in par if f"({n_par} thread" in r.name), None)
    for fname, pin_name in (("rnea", par_name), ("mass_matrix", par_name),
                            ("regressor", "pin.computeJointTorqueRegressor, Python loop")):
        name = _default_name(rows, fname, "batched")
        if name is None or pin_name is None:
            continue
        for n in sorted({r.n for r in rows if r.n >= TARGET_N}):
            r, p = _lookup(rows, name, n), _lookup(rows, pin_name, n)
            if r and p:
                ratio = p.us / r.us
                out.append({"target": f"batched {fname} at N = {n:,} at least 4x faster per state than {pin_name}",
                            "row": name, "n": n, "ratio": ratio, "met": ratio >= 4})
    name = _default_name(rows, "rnea", "Python loop")
    r, p = (_lookup(rows, name, 1) if name else None), _lookup(rows, "pin.rnea, Python loop", 1)
    if r and p:
        ratio = r.us / p.us
        out.append({"target": "one PSM().rnea call at most 3x one pin.rnea call", "row": name, "n": 1,
                    "ratio": ratio, "met": ratio <= 3})
        k = _lookup(rows, "compiled single-state kernel .rnea (no PSM validation), Python loop", 1)
        if k:
            out.append({"target": "one compiled-kernel call (a PSM fast path) at most 3x one pin.rnea call",
                        "row": k.name, "n": 1, "ratio": k.us / p.us, "met": k.us / p.us <= 3})
    return out


def ops_rows(rows: list[Row], machine: dict[str, Any], cores: int, ext: Any) -> list[dict[str, Any]]:
    """Arithmetic per state (counted in the generated code) and the rate achieved at the largest batch."""
    try:
        from dvrk_model.generated import psm_dynamics
    except ImportError:
        return []
    peak = cpu_peak(machine)
    n = max((r.n for r in rows), default=0)
    from dvrk_model.codegen import MIN_BATCH_PER_THREAD, MIN_BATCH_PER_THREAD_OF

    def threads_of(fname: str) -> int:               # the extension's rule: threads once n >= 2 min_batch
        m = MIN_BATCH_PER_THREAD_OF.get(fname, MIN_BATCH_PER_THREAD)
        return min(ext.get_num_threads(), n // m) if ext is not None and n >= 2 * m else 1
    out = []
    for fname in ("rnea", "mass_matrix", "regressor", "forward_dynamics"):
        ops = psm_dynamics.OPS[fname]
        row = {"function": fname, "flops_per_state": ops["flops_per_state"], "trig_per_state": ops["per_state"]["trig"],
               "flops_per_arm": sum(ops["per_arm"][k] for k in ("add", "mul", "div"))}
        for kind, nthreads in (("batched", threads_of(fname)), ("batched, 1 thread", 1)):
            name = _default_name(rows, fname, kind)
            r = _lookup(rows, name, n) if name else None
            if r is None:
                continue
            gflops = ops["flops_per_state"] / (r.us * 1e3)
            row[kind] = {"n": n, "us": r.us, "threads": nthreads, "gflops": gflops}
            if "GHz" in peak:
                row[kind]["flops_per_cycle_per_thread"] = gflops / nthreads / peak["GHz"]
                row[kind]["of_scalar_peak"] = gflops / (peak["scalar_gflops_per_core"] * nthreads)
                row[kind]["of_vector_peak"] = gflops / (peak["vector_gflops_per_core"] * nthreads)
        out.append(row)
    return out


# ---- the head-to-head: CasADi's generated C, Pinocchio, the machine's peak ------------------------
#: states of the head-to-head batch, its interleaved rounds
PEER_N = 10_000
PEER_ROUNDS = 9
#: the flags the package's extension is compiled with (setup.py), used for the peer and the probe too
CFLAGS = ("-O3", "-fno-math-errno", "-ffp-contract=off")

_PROBE_C = r"""
#include <time.h>
#define CH 12
static double cpu(void) { struct timespec t; clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
/* independent chains x = x * m + a: one multiplication and one addition (2 flops) per element and step */
__attribute__((noinline, optimize("no-tree-vectorize"))) double probe_scalar(long steps, double *secs)
{
    double x[CH], s = 0.0; int c; long i; double t;
    for (c = 0; c < CH; ++c) x[c] = 1.0 + 1e-3 * c;
    t = cpu();
    for (i = 0; i < steps; ++i)
        for (c = 0; c < CH; ++c) x[c] = x[c] * 0.9999999 + 1e-7;
    *secs = cpu() - t;
    for (c = 0; c < CH; ++c) s += x[c];
    return s;
}
#define VPROBE(NAME, W, TGT, CONTRACT) \
typedef double NAME##_v __attribute__((vector_size(8 * W))); \
__attribute__((noinline, target(TGT), optimize(CONTRACT))) double NAME(long steps, double *secs) \
{ \
    NAME##_v x[CH], m, a; double s = 0.0, t; int c, l; long i; \
    for (l = 0; l < W; ++l) { m[l] = 0.9999999; a[l] = 1e-7; } \
    for (c = 0; c < CH; ++c) for (l = 0; l < W; ++l) x[c][l] = 1.0 + 1e-3 * c + 1e-4 * l; \
    t = cpu(); \
    for (i = 0; i < steps; ++i) \
        for (c = 0; c < CH; ++c) x[c] = x[c] * m + a; \
    *secs = cpu() - t; \
    for (c = 0; c < CH; ++c) for (l = 0; l < W; ++l) s += x[c][l]; \
    return s; \
}
#if defined(__x86_64__)
VPROBE(probe_sse2, 2, "sse2", "fp-contract=off")
VPROBE(probe_avx2, 4, "avx2", "fp-contract=off")
VPROBE(probe_avx2_fma, 4, "avx2,fma", "fp-contract=fast")
VPROBE(probe_avx512, 8, "avx512f", "fp-contract=off")
VPROBE(probe_avx512_fma, 8, "avx512f", "fp-contract=fast")
#endif
"""

_PEER_LOOP_C = r"""
#include <stdlib.h>
#define LOOP(F, NA, NO) \
int F##_loop(long n, const double *a0, const double *a1, const double *a2, double *out) \
{ \
    casadi_int sz_arg, sz_res, sz_iw, sz_w; const casadi_real *arg[16]; casadi_real *res[16]; \
    casadi_int *iw; casadi_real *w; long i; int bad = 0; \
    F##_work(&sz_arg, &sz_res, &sz_iw, &sz_w); \
    iw = malloc(sizeof(casadi_int) * (sz_iw + 1)); w = malloc(sizeof(casadi_real) * (sz_w + 1)); \
    for (i = 0; i < n; ++i) { \
        arg[0] = a0 + 3 * i; arg[1] = NA > 1 ? a1 + 3 * i : 0; arg[2] = NA > 2 ? a2 + 3 * i : 0; \
        res[0] = out + NO * i; \
        bad |= F(arg, res, iw, w, 0); \
    } \
    free(iw); free(w); return bad; \
}
LOOP(peer_rnea, 3, 3)
LOOP(peer_rnea_shared_trig, 3, 3)
LOOP(peer_mass_matrix, 1, 9)
LOOP(peer_mass_matrix_shared_trig, 1, 9)
"""


def _compiler() -> str | None:
    import shutil

    for cc in (os.environ.get("CC", ""), "cc", "gcc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def _compile(cc: str, sources: list[Path], lib: Path) -> None:
    proc = subprocess.run([cc, *CFLAGS, "-fPIC", "-shared", *map(str, sources), "-o", str(lib), "-lm"],
                          capture_output=True, text=True, timeout=600, check=False)
    if proc.returncode:
        raise RuntimeError(f"{cc} failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}")


def _probe_library(cc: str, workdir: Path) -> tuple[Any, list[tuple[str, str, int, bool]]]:
    """The peak probe compiled in ``workdir`` (ctypes), and its probes: (name, function, lanes, runs here)."""
    import ctypes

    src, lib = workdir / "probe.c", workdir / "probe.so"
    src.write_text(_PROBE_C, encoding="utf-8")
    _compile(cc, [src], lib)
    dll = ctypes.CDLL(str(lib))
    flags = set()
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8")
        m = re.search(r"^flags\s*:\s*(.*)$", text, re.MULTILINE)
        flags = set(m.group(1).split()) if m else set()
    except OSError:
        pass
    probes = [("scalar", "probe_scalar", 1, True)]
    if platform.machine() in ("x86_64", "AMD64"):
        probes += [("sse2 (2 lanes)", "probe_sse2", 2, True), ("avx2 (4 lanes)", "probe_avx2", 4, "avx2" in flags),
                   ("avx2 + fma", "probe_avx2_fma", 4, {"avx2", "fma"} <= flags),
                   ("avx512 (8 lanes)", "probe_avx512", 8, "avx512f" in flags),
                   ("avx512 + fma", "probe_avx512_fma", 8, "avx512f" in flags)]
    for _, fn, _, ok in probes:
        if ok:
            f = getattr(dll, fn)
            f.restype, f.argtypes = ctypes.c_double, [ctypes.c_long, ctypes.POINTER(ctypes.c_double)]
    return dll, probes


#: the head-to-head row that runs the widest mul+add probe (no FMA) among the contenders' rounds
PROBE_ROW = "peak probe: widest mul+add chains, no FMA"


def _probe_call(work: Path, seconds: float = 2e-4) -> tuple[Callable[[], Any], float, str] | None:
    """A call of the widest mul+add probe (no FMA) lasting about ``seconds``, its flops and the probe's name:
    timed in the head-to-head's rounds, so that the fraction of the peak is measured under the same
    conditions as the kernels (a shared machine's load moves both alike)."""
    import ctypes

    cc = _compiler()
    if cc is None:
        return None
    dll, probes = _probe_library(cc, work)
    name, fn, width, _ = [p for p in probes if p[3] and "fma" not in p[0]][-1]
    f, secs = getattr(dll, fn), ctypes.c_double()
    k = 100_000
    f(k, ctypes.byref(secs))
    k = max(1, int(k * seconds / max(secs.value, 1e-9)))
    return (lambda: f(k, ctypes.byref(secs))), 2.0 * 12 * width * k, name


def peak_probe(workdir: Path, *, steps: int = 20_000_000) -> dict[str, Any]:
    """The machine's measured double-precision rate of one core (GFLOP/s, CPU time), for independent
    multiply-add chains: scalar code, and vector code of each width the CPU runs (without FMA, as the
    package's kernels are compiled; and with FMA, the hardware's peak)."""
    import ctypes

    cc = _compiler()
    if cc is None:
        return {"note": "no C compiler: the peak was not measured"}
    dll, probes = _probe_library(cc, workdir)
    out: dict[str, Any] = {"compiler": cc, "flags": " ".join(CFLAGS), "gflops": {}}
    for name, fn, width, ok in probes:
        if not ok:
            continue
        f = getattr(dll, fn)
        secs = ctypes.c_double()
        k = max(1, steps // width)
        rates = []
        for _ in range(5):
            f(k, ctypes.byref(secs))
            rates.append(2 * 12 * width * k / max(secs.value, 1e-9) / 1e9)
        out["gflops"][name] = float(np.median(rates))
    g = out["gflops"]
    out["scalar"] = g["scalar"]
    out["vector"] = max(v for k, v in g.items() if "fma" not in k)
    out["vector_fma"] = max(g.values())
    return out


def _cross(ca: Any, a: Any, b: Any) -> Any:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _angle_trig(ca: Any, coeffs: np.ndarray, const: float, cs: list[Any]) -> tuple[Any, Any]:
    """cos and sin of ``const + Σ coeffs_j q̄_j`` from the shared ``cs[j] = (cos q̄_j, sin q̄_j)`` (integer coeffs)."""
    c, s = math.cos(const), math.sin(const)
    for j, k in enumerate(coeffs):
        k = int(round(k))
        for _ in range(abs(k)):
            cj, sj = cs[j][0], (cs[j][1] if k > 0 else -cs[j][1])
            c, s = c * cj - s * sj, s * cj + c * sj
    return c, s


def casadi_rnea(ca: Any, arm: Any, qb: Any, qbd: Any, qbdd: Any, g0: np.ndarray, shared_trig: bool) -> Any:
    """A textbook recursive Newton–Euler of the arm's tree (standard DH, body frames, parents first),
    written in CasADi SX from the arm's definition: ``arm.bodies`` (DH rows, joints, parents), the
    map ``q = A q̄ + c`` and the bodies' 10 standard parameters; returns τ̄ = Aᵀ τ (rigid body).
    ``shared_trig``: the cos/sin of the joint angles from cos/sin of q̄ (the addition formulas)."""
    A, c = np.asarray(arm.A, dtype=float), np.asarray(arm.c, dtype=float)
    pi = np.asarray(arm.tree_model.parameters, dtype=float)
    cs = [(ca.cos(qb[j]), ca.sin(qb[j])) for j in range(3)] if shared_trig else None
    z0 = ca.DM([0, 0, 1])
    W, WD, PDD, R_, T_, F, N = [], [], [], [], [], [], []
    tau = []
    for k, b in enumerate(arm.bodies):
        qk = sum(float(A[k, j]) * qb[j] for j in range(3) if A[k, j]) + float(c[k])
        qdk = sum(float(A[k, j]) * qbd[j] for j in range(3) if A[k, j])
        qddk = sum(float(A[k, j]) * qbdd[j] for j in range(3) if A[k, j])
        d, th, a, al = float(b.d), float(b.theta), float(b.a), float(b.alpha)
        if b.joint == "R":
            if shared_trig:
                ct, st = _angle_trig(ca, A[k], th + float(c[k]), cs)
            else:
                ct, st = ca.cos(th + qk), ca.sin(th + qk)
        else:
            ct, st = math.cos(th), math.sin(th)
            d = d + qk
        ca_, sa = math.cos(al), math.sin(al)
        R = ca.vertcat(ca.horzcat(ct, -st * ca_, st * sa), ca.horzcat(st, ct * ca_, -ct * sa), ca.horzcat(0, sa, ca_))
        t = ca.vertcat(a * ct, a * st, d)
        Rt = R.T
        r = ca.mtimes(Rt, t)
        if b.parent < 0:
            w, wd, pdd = ca.DM.zeros(3), ca.DM.zeros(3), ca.DM(-g0)
        else:
            w, wd, pdd = W[b.parent], WD[b.parent], PDD[b.parent]
        if b.joint == "R":
            wd = ca.mtimes(Rt, wd + qddk * z0 + qdk * _cross(ca, w, z0))
            w = ca.mtimes(Rt, w + qdk * z0)
            pdd = ca.mtimes(Rt, pdd) + _cross(ca, wd, r) + _cross(ca, w, _cross(ca, w, r))
        else:
            w, wd = ca.mtimes(Rt, w), ca.mtimes(Rt, wd)
            pdd = (ca.mtimes(Rt, pdd + qddk * z0) + 2 * qdk * _cross(ca, w, Rt[:, 2])
                   + _cross(ca, wd, r) + _cross(ca, w, _cross(ca, w, r)))
        W.append(w), WD.append(wd), PDD.append(pdd), R_.append(R), T_.append(t)
        m, h = pi[k, 0], ca.DM(pi[k, 1:4])
        Ixx, Ixy, Ixz, Iyy, Iyz, Izz = pi[k, 4:10]
        I = ca.DM([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
        F.append(m * pdd + _cross(ca, wd, h) + _cross(ca, w, _cross(ca, w, h)))
        N.append(ca.mtimes(I, wd) + _cross(ca, w, ca.mtimes(I, w)) + _cross(ca, h, pdd))
    n = len(arm.bodies)
    tau = [None] * n
    for k in reversed(range(n)):
        R, t = R_[k], T_[k]
        axis = R.T[:, 2]
        if arm.bodies[k].joint == "P":
            tau[k] = ca.dot(F[k], axis)
        else:
            tau[k] = ca.dot(N[k] + _cross(ca, ca.mtimes(R.T, t), F[k]), axis)
        p = arm.bodies[k].parent
        if p >= 0:
            RF = ca.mtimes(R, F[k])
            F[p] = F[p] + RF
            N[p] = N[p] + ca.mtimes(R, N[k]) + _cross(ca, t, RF)
    return ca.vertcat(*[sum(float(A[k, j]) * tau[k] for k in range(n) if A[k, j]) for j in range(3)])


def _casadi_ops(ca: Any, f: Any) -> dict[str, int]:
    """Operations of an SX function's algorithm (after cse): flops (add, sub, mul incl. squares and
    doubling, div), negations (no flop) and cos/sin."""
    names = {"add": ("OP_ADD", "OP_SUB"), "mul": ("OP_MUL", "OP_SQ", "OP_TWICE"), "div": ("OP_DIV",),
             "neg": ("OP_NEG",), "trig": ("OP_SIN", "OP_COS")}
    codes = {getattr(ca, op): k for k, ops in names.items() for op in ops if hasattr(ca, op)}
    out = {k: 0 for k in names}
    for i in range(f.n_instructions()):
        k = codes.get(f.instruction_id(i))
        if k:
            out[k] += 1
    out["flops"] = out["add"] + out["mul"] + out["div"]
    return out


def build_casadi_peer(arm: Any, workdir: Path) -> tuple[Any, dict[str, Any]]:
    """The CasADi peer, compiled: ``(ctypes library with peer_*_loop(n, q, qd, qdd, out), info)``."""
    import ctypes

    import casadi as ca

    cc = _compiler()
    if cc is None:
        raise RuntimeError("no C compiler")
    qb, qbd, qbdd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("qdd", 3)
    g0 = np.asarray(arm.g0, dtype=float)
    fns, info = [], {"casadi": ca.__version__, "ops": {}}
    for shared in (False, True):
        sfx = "_shared_trig" if shared else ""
        tau = casadi_rnea(ca, arm, qb, qbd, qbdd, g0, shared)
        f = ca.Function(f"peer_rnea{sfx}", [qb, qbd, qbdd], [tau], {"cse": True})
        # B(q̄) = ∂τ̄/∂q̄̈ of the textbook RNEA without velocity and gravity (CasADi's derivative, cse)
        tau0 = casadi_rnea(ca, arm, qb, ca.SX.zeros(3), qbdd, np.zeros(3), shared)
        B = ca.jacobian(tau0, qbdd)
        fm = ca.Function(f"peer_mass_matrix{sfx}", [qb], [ca.reshape(B.T, 9, 1)], {"cse": True})
        fns += [f, fm]
        info["ops"][f.name()], info["ops"][fm.name()] = _casadi_ops(ca, f), _casadi_ops(ca, fm)
    cg = ca.CodeGenerator("peer.c", {"with_header": False})
    for f in fns:
        cg.add(f)
    cg.generate(str(workdir) + os.sep)
    (workdir / "peer_loop.c").write_text('#include "peer.c"\n' + _PEER_LOOP_C, encoding="utf-8")
    lib = workdir / "peer.so"
    _compile(cc, [workdir / "peer_loop.c"], lib)
    dll = ctypes.CDLL(str(lib))
    dbl = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
    for f in fns:
        fn = getattr(dll, f.name() + "_loop")
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_long, dbl, ctypes.c_void_p, ctypes.c_void_p, dbl]
    info["compiler"], info["flags"] = cc, " ".join(CFLAGS)
    return dll, info


def _peer_call(dll: Any, name: str, nout: int, *states: np.ndarray) -> Callable[[], np.ndarray]:
    n = states[0].shape[0]
    out = np.empty((n, nout))
    fn = getattr(dll, name + "_loop")
    ptrs = [s.ctypes.data for s in states[1:]] + [None] * (3 - len(states))

    def call() -> np.ndarray:
        if fn(n, states[0], *ptrs, out):
            raise RuntimeError(f"{name} failed")
        return out
    return call


def paths_vs_scalar(arm: Any, ext: Any, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> dict[str, dict[str, Any]]:
    """Per vector path and batched function, the difference from the scalar kernels (one state at a time):
    ``per_state``, the max over states of |vector − scalar|∞ / |scalar|∞ of that state (large where a
    state's result nearly vanishes: a sum of larger terms that cancel), with that state's |scalar|∞
    (``scale``) beside the median one; ``batch``, max |vector − scalar| / max |scalar| over the batch."""
    tau = a                                                   # any finite efforts for forward dynamics
    calls = {"rnea": (q, v, a), "gravity": (q,), "velocity_term": (q, v), "mass_matrix": (q,), "coriolis": (q, v),
             "regressor": (q, v, a), "actuator_forces": (q, v, a), "forward_dynamics": (q, v, tau)}
    old = ext.get_simd()
    try:
        ext.set_simd("scalar")
        ref = {f: getattr(arm, f)(*args) for f, args in calls.items()}
        out = {}
        for path in ext.simd_paths():
            if path == "scalar":
                continue
            ext.set_simd(path)
            out[path] = {}
            for f, args in calls.items():
                got, r = (x.reshape(len(q), -1) for x in (getattr(arm, f)(*args), ref[f]))
                err, scale = np.abs(got - r).max(axis=1), np.abs(r).max(axis=1)
                rel = err / np.where(scale > 0, scale, 1.0)
                i = int(np.argmax(rel))
                out[path][f] = {"per_state": float(rel[i]), "scale": float(scale[i]), "median_scale": float(np.median(scale)),
                                "batch": float(err.max() / max(scale.max(), np.finfo(float).tiny))}
    finally:
        ext.set_simd(old)
    return out


def head_to_head(arm: Any, *, n: int = PEER_N, rounds: int = PEER_ROUNDS, seed: int = 0,
                 pin_r: Any = None, quiet: bool = True) -> dict[str, Any]:
    """Medians of interleaved rounds (CPU time, one thread) of the package's batched kernels on every
    vector path against the CasADi peer, ``pin.rneaInParallel`` (1 thread) and ``pin.rnea``."""
    import tempfile

    from dvrk_model.codegen import compiled_status
    from dvrk_model.generated import psm_dynamics

    ext, why = compiled_status()
    out: dict[str, Any] = {"n": n, "rounds": rounds, "notes": [], "rows": {}}
    if ext is None or not hasattr(ext, "simd_paths"):
        out["notes"].append(f"the compiled extension is not available ({why}): no head-to-head")
        return out
    q, v, a = random_states(arm, n, seed)
    old_threads, old_simd = ext.get_num_threads(), ext.get_simd()
    ext.set_num_threads(1)
    calls: dict[str, tuple[str, Callable[[], Any]]] = {}     # row name -> (function, call)
    paths = ext.simd_paths()
    out["paths"] = list(paths)
    for path in paths:
        for fname, args in (("rnea", (q, v, a)), ("mass_matrix", (q,)), ("regressor", (q, v, a))):
            fn = getattr(arm, fname)

            def call(fn=fn, args=args, path=path) -> Any:
                ext.set_simd(path)
                return fn(*args)
            calls[f"PSM().{fname} [{path}]"] = (fname, call)
    p_cols = len(arm.parameters)
    # what writing the regressor's output costs by itself: a new (N, m, p) array filled, as PSM.regressor
    # allocates and writes one (the regressor's floor at this N: no kernel can store its result faster)
    calls[STORE_FLOOR] = ("store", lambda: np.empty((n, len(arm.joint_names), p_cols)).fill(0.0))
    tmp = tempfile.TemporaryDirectory(prefix="dvrk_bench_")
    work = Path(tmp.name)
    try:
        dll, info = build_casadi_peer(arm, work)
        out["casadi"] = info
        for name, nout, states in (("peer_rnea", 3, (q, v, a)), ("peer_rnea_shared_trig", 3, (q, v, a)),
                                   ("peer_mass_matrix", 9, (q,)), ("peer_mass_matrix_shared_trig", 9, (q,))):
            fname = "mass_matrix" if "mass" in name else "rnea"
            calls[f"CasADi {name.replace('peer_', '')} (C loop)"] = (fname, _peer_call(dll, name, nout, *states))
    except ImportError:
        out["notes"].append("CasADi is not installed (pip install 'dvrk-model[bench]'): no CasADi peer")
    except (RuntimeError, OSError) as exc:
        out["notes"].append(f"the CasADi peer could not be built: {exc}")
    try:
        probe = _probe_call(work)
    except (RuntimeError, OSError) as exc:
        probe = None
        out["notes"].append(f"the peak probe could not be built: {exc}")
    if probe is not None:
        calls[PROBE_ROW] = ("probe", probe[0])
        out["probe_flops"], out["probe_name"] = probe[1], probe[2]
    if pin_r is not None:
        import pinocchio as pin

        PQ = np.array([pin_r.mimic_q(x) for x in q])
        PV, PA = (np.array([pin_r.mimic_v(x) for x in X]) for X in (v, a))
        pool = pin.ModelPool(pin_r.mimic, 1)
        qT, vT, aT = (np.asfortranarray(x.T) for x in (PQ, PV, PA))
        calls["pin.rneaInParallel (1 thread)"] = ("rnea", lambda: pin.rneaInParallel(1, pool, qT, vT, aT))
        k = min(n, 1000)
        model, data = pin_r.mimic, pin_r.mimic_data
        loop_args = [(model, data, PQ[i], PV[i], PA[i]) for i in range(k)]

        def pin_loop() -> None:
            for x in loop_args:
                pin.rnea(*x)
        calls[f"pin.rnea, Python loop ({k} states)"] = ("rnea", pin_loop)
        out["pin_loop_states"] = k
    # agreement of every contender with PSM(): the peer is an independent RNEA of the same definition
    ref = {"rnea": arm.rnea(q, v, a), "mass_matrix": arm.mass_matrix(q)}
    agree = {}
    for name, (fname, call) in calls.items():
        if name.startswith("CasADi"):
            r = np.asarray(call()).reshape(ref[fname].shape)
            agree[name] = float(np.abs(r - ref[fname]).max() / np.abs(ref[fname]).max())
    out["agreement_relative"] = agree
    out["paths_vs_scalar"] = paths_vs_scalar(arm, ext, q, v, a)
    times: dict[str, list[float]] = {name: [] for name in calls}
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    it = range(rounds)
    if tqdm is not None:
        it = tqdm(it, desc="head-to-head", file=sys.stderr, disable=quiet or not sys.stderr.isatty())
    try:
        for name, (_, call) in calls.items():                       # warm-up
            call()
        for _ in it:
            for name, (_, call) in calls.items():
                t0 = time.process_time()
                call()
                times[name].append(time.process_time() - t0)
    finally:
        ext.set_num_threads(old_threads)
        ext.set_simd(old_simd)
        tmp.cleanup()
    for name, ts in times.items():
        states = out.get("pin_loop_states", n) if name.startswith("pin.rnea, Python loop") else n
        us = np.array(ts) / states * 1e6
        out["rows"][name] = {"function": calls[name][0], "median_us": float(np.median(us)),
                             "min_us": float(us.min()), "max_us": float(us.max())}
    out["ops"] = {f: psm_dynamics.OPS[f]["flops_per_state"] for f in ("rnea", "mass_matrix", "regressor")}
    if PROBE_ROW in times:                       # the probe's rate in these rounds: seconds per call, not per state
        out["rows"].pop(PROBE_ROW)
        out["probe_gflops"] = out["probe_flops"] / (float(np.median(times[PROBE_ROW])) * 1e9)
    return out


#: the head-to-head row that times writing the regressor's output alone
STORE_FLOOR = "regressor's output written alone (ndarray.fill)"


def peer_targets(h2h: dict[str, Any], peak: dict[str, Any]) -> list[dict[str, Any]]:
    """The head-to-head's targets judged on one run's medians."""
    rows, out = h2h.get("rows", {}), []
    best = h2h.get("paths", ["scalar"])[-1]
    for fname in ("rnea", "mass_matrix"):
        mine = rows.get(f"PSM().{fname} [{best}]")
        peer = rows.get(f"CasADi {fname}_shared_trig (C loop)")
        if mine and peer:
            ratio = peer["median_us"] / mine["median_us"]
            out.append({"target": f"batched {fname}, 1 thread, >= 5x faster per state than the CasADi peer (shared cos/sin)",
                        "ratio": ratio, "met": ratio >= 5})
        vector = h2h.get("probe_gflops") or peak.get("vector")
        if mine and vector:
            frac = h2h["ops"][fname] / (mine["median_us"] * 1e3) / vector
            out.append({"target": f"batched {fname}, 1 thread, >= 30% of the measured vector peak (mul+add, no FMA; "
                                  "probed in the same rounds)" if h2h.get("probe_gflops") else
                                  f"batched {fname}, 1 thread, >= 30% of the measured vector peak (mul+add, no FMA)",
                        "ratio": frac, "met": frac >= 0.3})
    mine, today = rows.get(f"PSM().regressor [{best}]"), rows.get("PSM().regressor [scalar]")
    if mine and today:
        ratio = today["median_us"] / mine["median_us"]
        out.append({"target": "batched regressor >= 5x faster than today's (the scalar C loop, 1 thread)",
                    "ratio": ratio, "met": ratio >= 5})
        floor = rows.get(STORE_FLOOR)
        if floor:
            out.append({"target": "  its bound at this N: today's time / that of writing the output alone (ndarray.fill), "
                                  "the ratio of a kernel that computed for free", "ratio": today["median_us"] / floor["median_us"],
                        "met": True, "info": True})
    return out


#: batch sizes at which one and two threads are compared (the threads' crossover)
CROSSOVER_SIZES = (256, 512, 1024, 2048, 4096, 8192, 16384)


def thread_crossover(arm: Any, *, rounds: int = PEER_ROUNDS, seed: int = 0) -> dict[str, Any]:
    """Wall time per state of the batched rnea and regressor on the default vector path with one thread
    and with two (threads forced from any size), medians of interleaved rounds: where a second thread
    starts to pay, beside the extension's rule (threads from 2 × ``MIN_BATCH_PER_THREAD`` states on)."""
    from dvrk_model.codegen import MIN_BATCH_PER_THREAD, MIN_BATCH_PER_THREAD_OF, compiled_status

    ext, why = compiled_status()
    if ext is None or (os.cpu_count() or 1) < 2:
        return {"note": f"not measured: {why or 'one core'}"}
    out: dict[str, Any] = {"min_batch_per_thread": {f: MIN_BATCH_PER_THREAD_OF.get(f, MIN_BATCH_PER_THREAD)
                                                    for f in ("rnea", "regressor")},
                           "path": ext.get_simd(), "rows": []}
    old_threads = ext.get_num_threads()
    try:
        ext.set_min_batch_per_thread(1)
        for fname in ("rnea", "regressor"):
            for n in CROSSOVER_SIZES:
                q, v, a = random_states(arm, n, seed)
                fn = getattr(arm, fname)
                times: dict[int, list[float]] = {1: [], 2: []}
                fn(q, v, a)
                for _ in range(rounds):
                    for k in (1, 2):
                        ext.set_num_threads(k)
                        reps = max(1, 20_000 // n)
                        t0 = time.perf_counter()
                        for _ in range(reps):
                            fn(q, v, a)
                        times[k].append((time.perf_counter() - t0) / (reps * n) * 1e6)
                one, two = (float(np.median(times[k])) for k in (1, 2))
                out["rows"].append({"function": fname, "n": n, "us_1_thread": one, "us_2_threads": two,
                                    "speedup": one / two})
    finally:
        ext.set_num_threads(old_threads)
        ext.set_min_batch_per_thread(0)                    # each kernel's default again
    for fname in ("rnea", "regressor"):
        pays = [r["n"] for r in out["rows"] if r["function"] == fname and r["speedup"] >= 1.1]
        out[f"{fname}_pays_from"] = min(pays) if pays else None
    return out


def format_threads(th: dict[str, Any]) -> list[str]:
    if not th:
        return []
    if "note" in th:
        return ["", f"Threads: {th['note']}"]
    lines = ["", f"Threads ({th['path']} path, wall time, µs per state, median of interleaved rounds; "
                 "two threads forced at every size):"]
    for r in th["rows"]:
        lines.append(f"  {r['function']:<10} N = {r['n']:>6,}: 1 thread {r['us_1_thread']:.4f}, "
                     f"2 threads {r['us_2_threads']:.4f}  ({r['speedup']:.2f}×)")
    rules = th["min_batch_per_thread"]
    if not isinstance(rules, dict):                     # a run of an older benchmark
        rules = {"rnea": rules, "regressor": rules}
    for fname in ("rnea", "regressor"):
        n = th.get(f"{fname}_pays_from")
        lines.append((f"  {fname}: a second thread gains ≥ 10 % from N = {n:,}" if n else
                      f"  {fname}: a second thread gains < 10 % at every size tried")
                     + f"; the extension's rule: two threads from N = {2 * rules[fname]:,}")
    return lines


def format_head_to_head(h2h: dict[str, Any], peak: dict[str, Any]) -> list[str]:
    lines = ["", f"Head-to-head, batched N = {h2h['n']:,}, one thread, CPU time: median of {h2h['rounds']} interleaved "
             "rounds (min–max), µs per state"]
    ops = h2h.get("ops", {})
    cas = h2h.get("casadi", {}).get("ops", {})
    for name, r in h2h.get("rows", {}).items():
        f = r["function"]
        flops = None
        if name.startswith("PSM()"):
            flops = ops.get(f)
        elif name.startswith("CasADi"):
            key = "peer_" + name.split(" ")[1]
            flops = cas.get(key, {}).get("flops")
        rate = ""
        vector = h2h.get("probe_gflops") or peak.get("vector")
        if flops and vector:
            gf = flops / (r["median_us"] * 1e3)
            rate = f"  {flops} flops: {gf:.2f} GFLOP/s = {100 * gf / vector:.0f}% of vector peak"
        lines.append(f"  {name:<48} {r['median_us']:8.4f}  ({r['min_us']:.4f}–{r['max_us']:.4f}){rate}")
    if cas:
        lines.append("  CasADi operations (after cse): " + "; ".join(
            f"{k}: {v['flops']} flops ({v['add']} add, {v['mul']} mul, {v['div']} div), {v['neg']} neg, {v['trig']} cos/sin"
            for k, v in cas.items()))
    for k, v in h2h.get("agreement_relative", {}).items():
        lines.append(f"  agreement with PSM(): {k}: {v:.1e} (relative to the largest entry)")
    if peak.get("gflops"):
        lines.append("  measured peak of one core (GFLOP/s, independent mul+add chains): "
                     + ", ".join(f"{k} {v:.1f}" for k, v in peak["gflops"].items()))
    if h2h.get("probe_gflops"):
        lines.append(f"  the vector peak in these rounds ({h2h['probe_name']}, timed between the contenders): "
                     f"{h2h['probe_gflops']:.1f} GFLOP/s (the fractions of the peak above and below)")
    for path, worst in h2h.get("paths_vs_scalar", {}).items():
        f = max(worst, key=lambda k: worst[k]["per_state"])
        fb = max(worst, key=lambda k: worst[k]["batch"])
        w = worst[f]
        lines.append(f"  {path} vs the scalar kernels over the {h2h['n']:,} states, {len(worst)} functions: worst "
                     f"{w['per_state']:.1e} of a state's largest entry ({f}, at a state where that entry is "
                     f"{w['scale']:.3g}, the median {w['median_scale']:.3g}); {worst[fb]['batch']:.1e} of the batch's "
                     f"largest ({fb})")
    for t in peer_targets(h2h, peak):
        mark = "     " if t.get("info") else f"[{'met' if t['met'] else 'NOT met'}]"
        lines.append(f"  {mark} {t['target']}: {t['ratio']:.3g}")
    lines += [f"  note: {s}" for s in h2h.get("notes", [])]
    return lines


# ---- the README table and docs/benchmark.md, from one run's JSON ----------------------------------
#: the committed numbers of the run that docs/benchmark.md and the README's Speed table show
BENCH_JSON = ROOT / "docs" / "benchmark.json"
#: markers around the generated parts (README.md, docs/benchmark.md)
MARK = ("<!-- generated by scripts/bench_dynamics.py --write-docs: {} -->", "<!-- end of {} -->")


def _us(rows: dict[str, Any], name: str) -> str:
    r = rows.get(name)
    return "—" if r is None else f"{r['median_us']:.3g}"


def readme_table(doc: dict[str, Any]) -> str:
    """The README's Speed table (Markdown) from a run's JSON (``--json``): µs per state of the head-to-head."""
    h2h = doc.get("head_to_head") or {}
    rows, paths = h2h.get("rows", {}), h2h.get("paths", [])
    if not rows:
        raise ValueError("the run has no head-to-head (run without --quick/--no-peer, with the compiled extension)")
    best = paths[-1]
    funcs = ("rnea", "mass_matrix", "regressor")
    out = [f"| µs per state, batched N = {h2h['n']:,}, one thread (median of {h2h['rounds']} interleaved rounds) "
           "| rnea | mass matrix | regressor |", "|---|---|---|---|"]
    for path in paths:
        label = f"`PSM()` compiled, `{path}` path" + (" (default here)" if path == best else "")
        out.append(f"| {label} | " + " | ".join(_us(rows, f"PSM().{f} [{path}]") for f in funcs) + " |")
    out.append("| CasADi textbook RNEA, its C with cse, C loop | " + _us(rows, "CasADi rnea (C loop)") + " | "
               + _us(rows, "CasADi mass_matrix (C loop)") + " | — |")
    out.append("| the same, cos/sin of q̄ shared | " + _us(rows, "CasADi rnea_shared_trig (C loop)") + " | "
               + _us(rows, "CasADi mass_matrix_shared_trig (C loop)") + " | — |")
    out.append(f"| the regressor's output written alone (`ndarray.fill`) | — | — | {_us(rows, STORE_FLOOR)} |")
    pin_loop = next((k for k in rows if k.startswith("pin.rnea, Python loop")), None)
    out.append(f"| `pin.rneaInParallel` (1 thread) | {_us(rows, 'pin.rneaInParallel (1 thread)')} | — | — |")
    out.append(f"| `pin.rnea`, Python loop | {_us(rows, pin_loop) if pin_loop else '—'} | — | — |")
    ops, cas = h2h.get("ops", {}), h2h.get("casadi", {}).get("ops", {})
    peer = {f: cas.get(f"peer_{f}_shared_trig", {}).get("flops") for f in ("rnea", "mass_matrix")}
    out.append("| flops per state (package / CasADi, shared trig) | "
               + " | ".join(f"{ops.get(f)} / {peer[f]}" if peer.get(f) else str(ops.get(f)) for f in funcs[:2])
               + f" | {ops.get('regressor')} |")
    g = (doc.get("peak") or {}).get("gflops") or {}
    if g:
        out += ["", "Measured peak of one core (GFLOP/s, independent mul+add chains): "
                + ", ".join(f"{k} {v:.1f}" for k, v in g.items())]
    m = doc.get("machine") or {}
    cpu = m.get("Model name") or m.get("cpu", "?")
    if m.get("CPU family"):
        cpu += f" (CPU family {m['CPU family']}, model {m.get('Model', '?')})"
    out += ["", f"Machine: {cpu}, {m.get('cores', '?')} logical cores; the extension's vector paths here: "
            f"{', '.join(paths)}."]
    return "\n".join(out)


def targets_table(doc: dict[str, Any]) -> str:
    """The head-to-head's targets (Markdown) judged on a run's JSON."""
    rows = ["| target | this run | |", "|---|---|---|"]
    for tg in peer_targets(doc.get("head_to_head") or {}, doc.get("peak") or {}):
        verdict = "" if tg.get("info") else ("met" if tg["met"] else "**not met**")
        rows.append(f"| {tg['target'].strip()} | {tg['ratio']:.3g} | {verdict} |")
    return "\n".join(rows)


def splice(text: str, key: str, block: str) -> str:
    """``text`` with the part between the markers of ``key`` replaced by ``block`` (ValueError without them)."""
    begin, end = MARK[0].format(key), MARK[1].format(key)
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"the markers {begin!r} … {end!r} are missing")
    return text[:i + len(begin)] + "\n" + block.strip("\n") + "\n" + text[j:]


def write_docs(doc: dict[str, Any], output: str) -> list[Path]:
    """Write a run into the repository: its JSON (:data:`BENCH_JSON`), the README's Speed table, and in
    docs/benchmark.md the run's printed report and its targets table. Atomically, file by file."""
    from dvrk_model._io import atomic_write_text

    readme, bench_md = ROOT / "README.md", ROOT / "docs" / "benchmark.md"
    new_readme = splice(readme.read_text(encoding="utf-8"), "speed table", readme_table(doc))
    md = bench_md.read_text(encoding="utf-8")
    md = splice(md, "report", "```\n" + output.rstrip() + "\n```")
    md = splice(md, "targets", targets_table(doc))
    atomic_write_text(BENCH_JSON, json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    atomic_write_text(readme, new_readme)
    atomic_write_text(bench_md, md)
    return [BENCH_JSON, readme, bench_md]


# ---- output ---------------------------------------------------------------------------------------
def format_report(report: Report) -> str:
    sizes = sorted({r.n for r in report.rows})
    names = list(dict.fromkeys(r.name for r in report.rows))
    pin_rnea = {n: _lookup(report.rows, "pin.rnea, Python loop", n) for n in sizes}
    width = max([len(n) for n in names] + [48]) + 2
    lines = [("µs per state (× = speed-up over pin.rnea in a Python loop at the same N; * = Python loop timed on "
              "a subset of the states and extrapolated)"), ""]
    head = f"{'method':<{width}}" + "".join(f"{'N = ' + format(n, ','):>22}" for n in sizes)
    lines += [head, "-" * len(head)]
    for name in names:
        cells = []
        for n in sizes:
            r = next((r for r in report.rows if r.name == name and r.n == n), None)
            if r is None or r.us is None:
                cells.append(f"{'—' if r is None else 'failed':>22}")
                continue
            p = pin_rnea[n]
            ratio = f" ({p.us / r.us:.3g}×)" if p else ""
            cells.append(f"{_fmt_us(r.us) + ('*' if r.extrapolated else ' ') + ratio:>22}")
        lines.append(f"{name:<{width}}" + "".join(cells))
    failed = [r for r in report.rows if r.us is None]
    for r in {r.name: r for r in failed}.values():
        lines.append(f"  {r.name}: {r.note}")
    lines += ["", "Agreement of the timed functions (max abs difference):"]
    lines += [f"  {k}: {v:.2e}" for k, v in report.agreement.items()]
    lines += format_head_to_head(report.head_to_head, report.peak) if report.head_to_head else []
    lines += format_threads(report.threads)
    lines += ["", "Targets against Pinocchio (batched, N = 10,000):"]
    lines += [f"  [{'met' if t['met'] else 'NOT met'}] {t['target']}: {t['row']}: ratio {t['ratio']:.3g}"
              for t in report.targets] or [f"  (not evaluated: Pinocchio rows or N ≥ {TARGET_N:,} missing; run without --quick)"]
    lines += ["", "Arithmetic per state (operations counted in the generated code) and the rate achieved:"]
    peak = cpu_peak(report.machine)
    if "GHz" in peak:
        lines.append(f"  peak per core at the nominal {peak['GHz']:.2f} GHz: {peak['scalar_gflops_per_core']:.1f} GFLOP/s "
                     f"for scalar code ({peak['scalar_ops_per_cycle']} FP instructions/cycle), "
                     f"{peak['vector_gflops_per_core']:.1f} for vector FMA ({peak['vector_flops_per_cycle']} flops/cycle)")
    for o in report.ops:
        cells = [(f"  {o['function']:<17} {o['flops_per_state']:>5} flops + {o['trig_per_state']} cos/sin per state "
                 f"({o['flops_per_arm']} once per arm)")]
        for kind in ("batched", "batched, 1 thread"):
            if kind in o:
                x = o[kind]
                share = (f" = {x['flops_per_cycle_per_thread']:.2f} flops/cycle/thread: {100 * x['of_scalar_peak']:.0f}% "
                         f"of the scalar peak, {100 * x['of_vector_peak']:.1f}% of the vector peak"
                         if "of_scalar_peak" in x else "")
                cells.append(f"{kind} ({x['threads']} thr) {x['us']:.3g} µs: {x['gflops']:.2f} GFLOP/s{share}")
        lines.append("; ".join(cells))
    lines += ["", "Subprocesses (best wall time):"]
    for k, v in report.subprocess.items():
        lines.append(f"  {k}: " + (f"{v['seconds']:.2f} s (exit {v['exit_code']})" if "seconds" in v else v["note"]))
    lines += ["", "Notes:"] + [f"  {s}" for s in report.notes]
    m = report.machine
    lines += ["", (f"Machine: {m.get('Model name', m.get('cpu'))}, {m.get('cores')} logical cores; "
                   f"Python {m['python']}, numpy {m['numpy']}, pinocchio {m.get('pinocchio')}; env {m.get('env') or '{}'}"),
              f"Threads: {m.get('threadpools')}"]
    return "\n".join(lines)


def _fmt_us(us: float) -> str:
    return f"{us:.3g}" if us < 100 else f"{us:.0f}"


def subprocess_times(repeat: int, run_check: bool) -> dict[str, Any]:
    out: dict[str, Any] = {}
    base = time_subprocess(["-c", "pass"], repeat)
    imp = time_subprocess(["-c", "import dvrk_model"], repeat)
    first = time_subprocess(["-c", "import dvrk_model; dvrk_model.PSM()"], repeat)
    out["python -c pass (interpreter start)"] = base
    out["python -c 'import dvrk_model'"] = imp
    out["python -c 'import dvrk_model; dvrk_model.PSM()'"] = first
    if not run_check:
        out["python -m dvrk_model.check"] = {"note": "skipped (--no-check)"}
    elif importlib.util.find_spec("dvrk_model.check") is None:
        out["python -m dvrk_model.check"] = {"note": "not available (dvrk_model.check does not exist yet)"}
    else:
        out["python -m dvrk_model.check"] = time_subprocess(["-m", "dvrk_model.check"], 1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="bench_dynamics.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="N = 1, 100, 1000 and short timings (seconds)")
    parser.add_argument("--sizes", help="comma-separated batch sizes (default 1,100,10000,100000)")
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--urdf", metavar="PATH",
                        help="URDF read by Pinocchio (default: dvrk_model.urdf.urdf_string(PSM()) at run time)")
    parser.add_argument("--seed", type=nonneg_int, default=0)
    parser.add_argument("--loop-cap", type=int, default=2000, help="states timed in Pinocchio / fast Python loops")
    parser.add_argument("--no-check", action="store_true", help="do not time python -m dvrk_model.check")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--no-peer", action="store_true",
                        help="skip the head-to-head (CasADi peer, every vector path, the measured peak; default: run "
                             "it unless --quick)")
    parser.add_argument("--peer-only", action="store_true",
                        help="only the head-to-head and the peak probe (no size table, no subprocess timings)")
    parser.add_argument("--write-docs", action="store_true",
                        help="write this run into the repository: docs/benchmark.json, the README's Speed table and "
                             "docs/benchmark.md's report and targets (a full run: not with --quick or --peer-only)")
    args = parser.parse_args(argv)
    try:
        sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else (QUICK_SIZES if args.quick else FULL_SIZES)
        if not sizes or min(sizes) < 1:
            raise ValueError
    except ValueError:
        parser.error(f"--sizes must be positive integers separated by commas; got {args.sizes!r}")
    if args.loop_cap < 1:
        parser.error(f"--loop-cap must be ≥ 1; got {args.loop_cap}")
    urdf = Path(args.urdf) if args.urdf else None
    if urdf is not None and not urdf.is_file():
        parser.error(f"--urdf {args.urdf!r}: no such file")
    if args.write_docs and (args.quick or args.peer_only or args.no_peer):
        parser.error("--write-docs needs the full run: not with --quick, --peer-only or --no-peer")
    if args.json:
        folder = Path(args.json).resolve().parent
        if not folder.is_dir():
            parser.error(f"--json {args.json!r}: folder {str(folder)!r} does not exist")
    min_time, repeat = (0.02, 2) if args.quick else (0.1, 3)
    try:
        from dvrk_model import PSM

        arm = PSM()
        notes: list[str] = []
        pin_r = pinocchio_readings(urdf, arm, notes)      # both Pinocchio readings, read once for the whole run
        if args.peer_only:
            report = Report(machine=machine_info())
        else:
            report = run(sizes, seed=args.seed, urdf=urdf, loop_cap=args.loop_cap, ne_loop_cap=max(1, args.loop_cap // 20),
                         min_time=min_time, repeat=repeat, quiet=args.quiet, pin_r=pin_r)
        report.notes += notes
        if args.peer_only or not (args.quick or args.no_peer):
            import tempfile

            with tempfile.TemporaryDirectory(prefix="dvrk_probe_") as tmp:
                report.peak = peak_probe(Path(tmp))
            report.head_to_head = head_to_head(arm, seed=args.seed, quiet=args.quiet, pin_r=pin_r)
            report.threads = thread_crossover(arm, seed=args.seed)
    except (ValueError, OSError) as exc:     # e.g. a URDF Pinocchio cannot read: one line, exit 2
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    if not args.peer_only:
        report.subprocess = subprocess_times(1 if args.quick else 3, not args.no_check)
    text = format_report(report)
    print(text)
    doc = asdict(report)
    for row, r in zip(doc["rows"], report.rows):
        row["extrapolated"] = r.extrapolated
    if args.json:
        from dvrk_model._io import atomic_write_text

        atomic_write_text(args.json, json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    if args.write_docs:
        try:
            for path in write_docs(doc, text):
                print(f"wrote {path.relative_to(ROOT)}", file=sys.stderr)
        except (ValueError, OSError) as exc:
            print(f"{parser.prog}: error: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
