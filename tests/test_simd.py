"""The vectorised batched kernels (psm_dynamics_simd.c) against the scalar kernels, the run-time
choice of the vector path, threads, and the non-finite checks (issue 22).

The reference of every vector path is the compiled scalar kernel of the same function (the
extension's ``"scalar"`` path: one state at a time, the code a single call runs), which
tests/test_codegen.py and tests/test_batched.py compare with the hand-written Newton–Euler and
with Pinocchio. The vector code computes the same cse'd expressions in the same order (no FMA contraction); only
its sin/cos (a polynomial) rounds differently, so the agreement is to
:data:`SIMD_RTOL` of each state's output magnitude (its largest entry), not bitwise.
Random states are seeded; batch sizes that are not multiples of the vector width (1, 7, 8, 9,
1023) exercise the spare lanes of the last block.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dvrk_model import PSM
from dvrk_model.codegen import compiled_status

SEED = 20261218
ROOT = Path(__file__).resolve().parent.parent
#: vector vs scalar kernel, relative to the state's largest output entry (issue 22: ≤ 1e-13)
SIMD_RTOL = 1e-13
SIZES = (1, 7, 8, 9, 1023)
#: the functions and their state arguments ("tau" for forward dynamics)
FUNCTIONS = {"rnea": ("q", "qd", "qdd"), "gravity": ("q",), "velocity_term": ("q", "qd"), "mass_matrix": ("q",),
             "coriolis": ("q", "qd"), "regressor": ("q", "qd", "qdd"), "actuator_forces": ("q", "qd", "qdd"),
             "forward_dynamics": ("q", "qd", "tau")}

EXT, WHY = compiled_status()
needs_ext = pytest.mark.skipif(EXT is None, reason=f"compiled extension not available: {WHY}")
PATHS = tuple(p for p in EXT.simd_paths() if p != "scalar") if EXT is not None and hasattr(EXT, "simd_paths") else ()


def _states(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    q = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-0.8, 0.8, n), rng.uniform(0.0, 0.24, n)])
    st = {"q": q, "qd": rng.uniform(-2, 2, (n, 3)), "qdd": rng.uniform(-5, 5, (n, 3)), "tau": rng.uniform(-1, 1, (n, 3))}
    st["qd"][: n // 5] = 0.0                              # sign(0) = 0 in the friction terms
    return st


def _call(arm: PSM, name: str, st: dict[str, np.ndarray]) -> np.ndarray:
    return getattr(arm, name)(*[st[a] for a in FUNCTIONS[name]])


def _on_path(path: str, fn):
    old = EXT.get_simd()
    EXT.set_simd(path)
    try:
        return fn()
    finally:
        EXT.set_simd(old)


def _worst(vec: np.ndarray, ref: np.ndarray) -> float:
    """max over states of |vec − ref|∞ / |ref|∞ (per state)."""
    n = ref.shape[0]
    err = np.abs(vec - ref).reshape(n, -1).max(axis=1)
    scale = np.abs(ref).reshape(n, -1).max(axis=1)
    return float(np.max(err / np.where(scale > 0, scale, 1.0)))


@pytest.fixture(scope="module")
def arm() -> PSM:
    a = PSM()
    if a.backend != "compiled":
        pytest.skip(f"PSM() runs on {a.backend!r}, not on the compiled extension")
    return a


@needs_ext
def test_paths_reported():
    """The scalar loop and the baseline vector path exist wherever the extension was built with GCC/Clang;
    the path in use is the best one listed unless DVRK_MODEL_SIMD says otherwise."""
    paths = EXT.simd_paths()
    assert paths[0] == "scalar"
    if EXT.HAVE_SIMD:
        assert "baseline" in paths
    if not os.environ.get("DVRK_MODEL_SIMD"):
        assert EXT.get_simd() == paths[-1]


@needs_ext
@pytest.mark.parametrize("name", list(FUNCTIONS))
def test_vector_paths_agree_with_scalar_kernels(arm, name):
    rng = np.random.default_rng(SEED + len(name))
    for n in SIZES:
        st = _states(rng, n)
        ref = _on_path("scalar", lambda: _call(arm, name, st))
        for path in PATHS:
            vec = _on_path(path, lambda: _call(arm, name, st))
            assert vec.shape == ref.shape
            worst = _worst(vec, ref)
            assert worst <= SIMD_RTOL, f"{name} on {path}, N = {n}: {worst:.2e} relative > {SIMD_RTOL:g}"


@needs_ext
def test_states_are_independent_of_their_lane(arm):
    """A state's result does not depend on where it sits in the batch (which lane, which block, the
    spare lanes of a partial block): the vector code is lane-wise. Bitwise."""
    rng = np.random.default_rng(SEED + 1)
    st = _states(rng, 23)
    for path in PATHS:
        for name in FUNCTIONS:
            full = _on_path(path, lambda: _call(arm, name, st))
            for lo, hi in ((5, 6), (3, 12), (0, 9), (16, 23)):
                part = _on_path(path, lambda: _call(arm, name, {k: v[lo:hi] for k, v in st.items()}))
                assert np.array_equal(part, full[lo:hi]), f"{name} on {path}: states {lo}:{hi} differ"


@needs_ext
def test_large_and_special_angles(arm):
    """The vector sin/cos: range reduction far from 0 and the C library for |q| beyond its range;
    multiples of π/2 (quadrant changes), ±0."""
    half = np.pi / 2
    angles = np.array([0.0, -0.0, half, -half, np.pi, 3 * half, 1e-300, 12.5, -40.0, 1e4 + 0.3, -9e4, 2e5, -1e6, 1e15])
    n = angles.size
    st = _states(np.random.default_rng(SEED + 2), n)
    st["q"][:, 0] = angles
    st["q"][:, 1] = angles[::-1]
    for name in ("rnea", "mass_matrix", "regressor"):
        ref = _on_path("scalar", lambda: _call(arm, name, st))
        for path in PATHS:
            worst = _worst(_on_path(path, lambda: _call(arm, name, st)), ref)
            assert worst <= SIMD_RTOL, f"{name} on {path}: {worst:.2e}"


@needs_ext
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_states_are_refused(arm, bad):
    """The build keeps IEEE semantics (no -ffast-math): a NaN or inf in any state is refused by name."""
    rng = np.random.default_rng(SEED + 3)
    for path in PATHS:
        for name, args in FUNCTIONS.items():
            st = _states(rng, 9)
            st[args[-1]][4, 1] = bad
            with pytest.raises(ValueError, match="finite"):
                _on_path(path, lambda: _call(arm, name, st))


@needs_ext
def test_threads_give_bitwise_identical_results(arm):
    rng = np.random.default_rng(SEED + 4)
    st = _states(rng, 4099)
    old = EXT.get_num_threads()
    try:
        EXT.set_min_batch_per_thread(64)
        for path in PATHS:
            out = {}
            for k in (1, 2):
                EXT.set_num_threads(k)
                out[k] = [_on_path(path, lambda: _call(arm, name, st)) for name in FUNCTIONS]
            for name, a, b in zip(FUNCTIONS, out[1], out[2]):
                assert np.array_equal(a, b), f"{name} on {path}: 1 and 2 threads differ"
    finally:
        EXT.set_num_threads(old)
        EXT.set_min_batch_per_thread(0)


_CHILD = r"""
import json, sys
import numpy as np
from dvrk_model import PSM
from dvrk_model.codegen import compiled_status
arm = PSM()
ext, why = compiled_status()
rng = np.random.default_rng(int(sys.argv[1]))
n = 1023
q = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-0.8, 0.8, n), rng.uniform(0, 0.24, n)])
qd, qdd = rng.uniform(-2, 2, (n, 3)), rng.uniform(-5, 5, (n, 3))
out = {"simd": ext.get_simd(), "threads": ext.get_num_threads(), "backend": arm.backend}
for name, args in (("rnea", (q, qd, qdd)), ("mass_matrix", (q,)), ("regressor", (q, qd, qdd))):
    out[name] = getattr(arm, name)(*args).tolist()
print(json.dumps(out))
"""


def _child(env_extra: dict[str, str], seed: int = SEED) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **env_extra}
    return subprocess.run([sys.executable, "-c", _CHILD, str(seed)], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=300, check=False)


@needs_ext
def test_environment_forces_each_path():
    """DVRK_MODEL_SIMD=<path> in a fresh process runs that path; every path agrees with the scalar one."""
    runs = {}
    for path in ("scalar",) + PATHS:
        proc = _child({"DVRK_MODEL_SIMD": path, "DVRK_MODEL_THREADS": "1"})
        assert proc.returncode == 0, proc.stderr
        runs[path] = json.loads(proc.stdout)
        assert runs[path]["simd"] == path and runs[path]["backend"] == "compiled"
    for path in PATHS:
        for name in ("rnea", "mass_matrix", "regressor"):
            worst = _worst(np.array(runs[path][name]), np.array(runs["scalar"][name]))
            assert worst <= SIMD_RTOL, f"{name} forced to {path}: {worst:.2e}"


@needs_ext
def test_environment_threads_one_and_two_are_bitwise_identical():
    a = _child({"DVRK_MODEL_THREADS": "1"})
    b = _child({"DVRK_MODEL_THREADS": "2"})
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ja, jb = json.loads(a.stdout), json.loads(b.stdout)
    assert (ja["threads"], jb["threads"]) == (1, 2)
    for name in ("rnea", "mass_matrix", "regressor"):
        assert ja[name] == jb[name], name


@needs_ext
def test_environment_refuses_unknown_or_unavailable_paths():
    proc = _child({"DVRK_MODEL_SIMD": "sse9"})
    assert proc.returncode != 0 and "DVRK_MODEL_SIMD must be one of" in proc.stderr
    missing = [p for p in ("baseline", "avx2", "avx512") if p not in EXT.simd_paths()]
    if missing:
        proc = _child({"DVRK_MODEL_SIMD": missing[-1]})
        assert proc.returncode != 0 and f"DVRK_MODEL_SIMD={missing[-1]!r}" in proc.stderr
        assert "cannot run" in proc.stderr or "no vector path" in proc.stderr
    with pytest.raises(ValueError, match="no vector path"):
        EXT.set_simd("sse9")


def test_casadi_peer_is_the_same_function():
    """The benchmark's peer (scripts/bench_dynamics.py): a textbook RNEA of the arm's tree written in
    CasADi SX from the one definition, compiled from CasADi's C — an independent computation of
    PSM's rigid-body rnea and mass matrix (and of the shared-cos/sin variant)."""
    pytest.importorskip("casadi")
    import runpy
    import tempfile

    bench = runpy.run_path(str(ROOT / "scripts" / "bench_dynamics.py"), run_name="bench")
    if bench["_compiler"]() is None:
        pytest.skip("no C compiler")
    arm = PSM()
    rng = np.random.default_rng(SEED + 5)
    st = _states(rng, 41)
    q, qd, qdd = (np.ascontiguousarray(st[k]) for k in ("q", "qd", "qdd"))
    with tempfile.TemporaryDirectory() as tmp:
        dll, info = bench["build_casadi_peer"](arm, Path(tmp))
        for name, nout, states, ref in (("peer_rnea", 3, (q, qd, qdd), arm.rnea(q, qd, qdd)),
                                        ("peer_rnea_shared_trig", 3, (q, qd, qdd), arm.rnea(q, qd, qdd)),
                                        ("peer_mass_matrix", 9, (q,), arm.mass_matrix(q)),
                                        ("peer_mass_matrix_shared_trig", 9, (q,), arm.mass_matrix(q))):
            got = bench["_peer_call"](dll, name, nout, *states)().reshape(ref.shape)
            assert np.abs(got - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max()), name
    assert info["ops"]["peer_rnea_shared_trig"]["trig"] < info["ops"]["peer_rnea"]["trig"]


#: the compiled regressor against the hand-written Newton–Euler's, per state, relative to its largest entry
#: (two float64 algorithms: the cse'd closed form and the recursion on the columns)
REGRESSOR_RTOL = 1e-12


def _arms_on_the_extension() -> list[tuple[PSM, PSM]]:
    """(compiled, hand-written) pairs of PSM() (every column of the generated tree) and of the notes'
    chain (a prefix of the tree: the extension selects the arm's columns), where they compile."""
    pairs = [(PSM(bodies=b), PSM(bodies=b, backend="newton-euler")) for b in ("dvrk", "notes")]
    return [(a, ne) for a, ne in pairs if a.backend == "compiled"]


@needs_ext
def test_regressor_checks_its_own_result_on_every_path():
    """The batched regressor counts its non-finite states in C (PSM skips a numpy pass over its 3 p entries
    per state): a state whose entries overflow (q̄̇ = 1e200, squared) is refused by name on every path, in
    a full and in a partial block; a state whose entries are all finite but sum to more than float64
    holds (q̄ = (0, 0, 0.1), q̄̇ = 0, q̄̈ = 1e308: the kernels' quick sum of the entries, in their order,
    overflows) is returned, and equals the hand-written recursion's; the arm's own columns (a prefix
    tree) are checked the same way."""
    for arm, ne in _arms_on_the_extension():
        for n in (9, 16):
            st = _states(np.random.default_rng(SEED + 6), n)
            over = {k: v.copy() for k, v in st.items()}
            over["qd"][4] = (1e200, 0.0, 0.0)
            with pytest.raises(ValueError, match="regressor overflowed"):
                ne.regressor(over["q"], over["qd"], over["qdd"])
            big = {k: v.copy() for k, v in st.items()}
            big["q"][4], big["qd"][4], big["qdd"][4] = (0.0, 0.0, 0.1), 0.0, 1e308
            ref = ne.regressor(big["q"], big["qd"], big["qdd"])
            with np.errstate(over="ignore", invalid="ignore"):
                assert np.isfinite(ref).all() and not np.isfinite(np.cumsum(ref[4].ravel())[-1])
            for path in ("scalar",) + PATHS:
                with pytest.raises(ValueError, match="PSM.regressor overflowed"):
                    _on_path(path, lambda: arm.regressor(over["q"], over["qd"], over["qdd"]))
                got = _on_path(path, lambda: arm.regressor(big["q"], big["qd"], big["qdd"]))
                assert _worst(got, ref) <= REGRESSOR_RTOL, f"{arm.arm.name} on {path}, N = {n}"


@needs_ext
def test_prefix_tree_regressor_on_every_path():
    """The regressor of an arm that is a prefix of the generated tree (its columns selected in C, the
    rows then checked bit by bit) on every path: equal to the scalar kernel's, and to the hand-written
    recursion's."""
    pairs = [(a, ne) for a, ne in _arms_on_the_extension() if len(a.parameters) < len(PSM().parameters)]
    if not pairs:
        pytest.skip("the notes' chain does not run on the compiled extension")
    arm, ne = pairs[0]
    for n in SIZES:
        st = _states(np.random.default_rng(SEED + 7 + n), n)
        ref = _on_path("scalar", lambda: arm.regressor(st["q"], st["qd"], st["qdd"]))
        assert _worst(ref, ne.regressor(st["q"], st["qd"], st["qdd"])) <= REGRESSOR_RTOL
        for path in PATHS:
            got = _on_path(path, lambda: arm.regressor(st["q"], st["qd"], st["qdd"]))
            assert _worst(got, ref) <= SIMD_RTOL, f"{path}, N = {n}"


@needs_ext
def test_all_finite_arrays_is_numpys_isfinite_on_plain_arrays():
    """The extension's one-pass finiteness check (PSM's validation of plain (N, 3) float64 states) against
    ``np.isfinite(x).all()``: NaN, ±inf and the largest finite numbers at random places (seeded); and None
    (the general path) for anything that is not an exact C-contiguous float64 ndarray."""
    rng = np.random.default_rng(SEED + 8)
    special = (np.nan, np.inf, -np.inf, np.finfo(float).max, -np.finfo(float).max, np.finfo(float).tiny, 5e-324, -0.0)
    for _ in range(200):
        xs = [rng.uniform(-1, 1, (int(rng.integers(1, 40)), 3)) for _ in range(int(rng.integers(1, 4)))]
        for x in xs:
            if rng.random() < 0.3:
                x.flat[int(rng.integers(x.size))] = special[int(rng.integers(len(special)))]
        assert EXT.all_finite_arrays(*xs) is all(bool(np.isfinite(x).all()) for x in xs)
    q = np.zeros((4, 3))
    for other in (q.astype(np.float32), q[:, ::-1], q.T.copy().T, [[0.0, 0.0, 0.0]], np.ma.masked_array(q), q.astype(">f8")):
        assert EXT.all_finite_arrays(q, other) is None, type(other)
