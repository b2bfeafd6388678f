"""Generated code (dvrk_model.codegen, dvrk_model/generated/): reproducible, read from the one definition of
the arm, and equal to the hand-written Newton–Euler on every path (numpy/math module, C99 through ctypes,
the compiled extension when it is built).

The oracle is ``PSM(backend="newton-euler")``: numeric Newton–Euler on the tree, B̄ from unit
accelerations, C̄ by polarisation, the regressor by the backward pass on columns, the actuation by
psm.Actuation, forward dynamics by numpy.linalg.solve — no symbolic step, no cse, no LDLᵀ.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _helpers import EXACT, assert_close, random_geometry, random_inertial

from dvrk_model import PSM, codegen
from dvrk_model.codegen import (
    GENERATED_DIR,
    GENERATED_FILES,
    GeneratedDynamics,
    compiled_status,
    parameter_names,
    parameter_units,
    params_of,
)
from dvrk_model.generated import psm_dynamics
from dvrk_model.model import BODY_SETS, N_ACTUATED, psm_bodies
from dvrk_model.psm import Actuation

SEED = 20260602
ROOT = Path(__file__).resolve().parent.parent
FUNCTIONS = {  # name: state arguments
    "rnea": ("qbar", "qbar_d", "qbar_dd"),
    "gravity": ("qbar",),
    "velocity_term": ("qbar", "qbar_d"),
    "mass_matrix": ("qbar",),
    "coriolis": ("qbar", "qbar_d"),
    "regressor": ("qbar", "qbar_d", "qbar_dd"),
    "actuator_forces": ("qbar", "qbar_d", "qbar_dd"),
    "forward_dynamics": ("qbar", "qbar_d", "tau"),
}
EXT, WHY_NOT = compiled_status()
needs_ext = pytest.mark.skipif(EXT is None, reason=f"compiled extension not available: {WHY_NOT}")
PATHS = ["numpy", pytest.param("compiled", marks=needs_ext)]


def _states(rng, n):
    q = np.column_stack([rng.uniform(-1.6, 1.6, n), rng.uniform(-1.2, 1.2, n), rng.uniform(-0.05, 0.3, n)])
    qd = rng.uniform(-2, 2, (n, 3))
    qd[::4, rng.integers(3)] = 0.0                          # sign(0) = 0 on both sides
    return {"qbar": q, "qbar_d": qd, "qbar_dd": rng.uniform(-5, 5, (n, 3)), "tau": rng.uniform(-3, 3, (n, 3))}


def _actuation(rng):
    return Actuation(coulomb=rng.uniform(0, 0.5, 3), viscous=rng.uniform(0, 0.3, 3), offset=rng.uniform(-0.2, 0.2, 3),
                     armature=rng.uniform(0.01, 0.2, 3))


def _arms(rng, bodies="dvrk", k=3):
    """The default arm of a body set with friction and armature, plus k random arms (hand-written NE)."""
    n = len(psm_bodies(random_geometry(rng), bodies))
    return [PSM(bodies=bodies, actuation=_actuation(rng), backend="newton-euler")] + [
        PSM(random_geometry(rng), [random_inertial(rng, f"b{i}") for i in range(n)], g0=rng.normal(size=3) * 5,
            bodies=bodies, actuation=_actuation(rng), backend="newton-euler") for _ in range(k)]


def _gen(arm, path, module=None):
    g = GeneratedDynamics(arm, module, compiled=path == "compiled")
    assert g.compiled == (path == "compiled")
    return g


def _rel_assert(actual, expected, what):
    scale = max(1.0, float(np.max(np.abs(expected))))
    assert_close(actual, expected, rtol=EXACT, atol=EXACT * scale, what=what)


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---- reproducibility ----------------------------------------------------------------------------

def test_committed_files_are_current():
    assert codegen.main(["--check", "--quiet"]) == 0


def test_regenerating_changes_nothing_under_another_hash_seed(tmp_path):
    """A fresh process with another PYTHONHASHSEED writes the committed bytes (no set or dict order leaks)."""
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    proc = subprocess.run([sys.executable, "-m", "dvrk_model.codegen", "--out-dir", str(tmp_path), "--quiet"],
                          capture_output=True, text=True, env=env, cwd=ROOT, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr
    for name in GENERATED_FILES:
        fresh, committed = (tmp_path / name).read_bytes(), (GENERATED_DIR / name).read_bytes()
        assert fresh == committed, f"{name} is stale: run `python -m dvrk_model.codegen`"


def test_check_mode_detects_stale_files(tmp_path, capsys):
    for name in GENERATED_FILES:
        shutil.copy(GENERATED_DIR / name, tmp_path / name)
    assert codegen.main(["--out-dir", str(tmp_path), "--check", "--quiet"]) == 0
    (tmp_path / "psm_dynamics.h").write_text("/* edited */\n")
    assert codegen.main(["--out-dir", str(tmp_path), "--check", "--quiet"]) == 1
    assert "psm_dynamics.h" in capsys.readouterr().err


def test_bad_out_dir_exits_2(tmp_path, capsys):
    """A missing parent, a file, or --check of a missing folder: one line with the program's prefix, exit 2."""
    prog = "python -m dvrk_model.codegen: error: "
    assert codegen.main(["--out-dir", str(tmp_path / "no" / "such"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(prog) and "parent folder" in err and err.count("\n") == 1 and "Traceback" not in err
    (tmp_path / "file").write_text("x")
    assert codegen.main(["--out-dir", str(tmp_path / "file"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(prog) and "is not a folder" in err
    assert codegen.main(["--out-dir", str(tmp_path / "missing"), "--check", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(prog) and "does not exist" in err
    assert not (tmp_path / "missing").exists() and not (tmp_path / "no").exists()


def test_out_dir_is_created(tmp_path):
    """A missing --out-dir whose parent exists is created and filled."""
    out = tmp_path / "fresh"
    assert codegen.main(["--out-dir", str(out), "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(GENERATED_FILES)


def test_summary_reports_times_ops_and_sizes(tmp_path, capsys):
    assert codegen.main(["--out-dir", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "total" in err and "flops/state regressor" in err and "psm_dynamics.c:" in err and "bytes" in err
    for name, ops in psm_dynamics.OPS.items():
        assert ops["flops_per_state"] == sum(ops["per_state"][k] for k in ("add", "mul", "div")) > 0, name
    assert psm_dynamics.OPS["rnea"]["per_state"]["trig"] <= 4     # cos/sin of q̄1, q̄2 only: the rest is per arm


# ---- one definition -----------------------------------------------------------------------------

def test_the_generated_code_reads_the_one_definition(monkeypatch, tmp_path):
    """Change one DH constant of one body (the second loop's offset along the pitch axis): `--check` fails,
    the committed module is refused (never silently wrong), the hand-written backend sees the change at once,
    and regenerated code (numpy and C) sees it too."""
    from dvrk_model.arm import load_arm

    rng = np.random.default_rng(SEED)
    st = _states(rng, 6)
    q, qd, qdd = st["qbar"], st["qbar_d"], st["qbar_dd"]
    before = PSM(backend="newton-euler").rnea(q, qd, qdd)
    constants = load_arm("classic").constants                 # the arm's data (dvrk_model/data/arms/classic.toml)
    monkeypatch.setitem(constants, "pitch_axis_offset", float(constants["pitch_axis_offset"]) + 0.01)
    assert codegen.main(["--check", "--quiet"]) == 1
    with pytest.raises(RuntimeError, match="stale"):
        PSM(backend="generated")
    with pytest.raises(RuntimeError, match="stale"):
        PSM()                                                 # the default too: no silent fallback
    ne = PSM(backend="newton-euler")
    after = ne.rnea(q, qd, qdd)
    assert np.max(np.abs(after - before)) > 1e-4              # the change matters
    assert codegen.main(["--out-dir", str(tmp_path), "--quiet"]) == 0
    fresh = _load(tmp_path / "psm_dynamics.py", "psm_dynamics_modified")
    assert fresh.DEFINITION != psm_dynamics.DEFINITION
    gen = GeneratedDynamics(ne, fresh, compiled=False)
    _rel_assert(gen.rnea(q, qd, qdd), after, "regenerated numpy rnea")
    _rel_assert(gen.mass_matrix(q), ne.mass_matrix(q), "regenerated numpy mass_matrix")
    cc = _compiler()
    if cc is not None:
        lib = _compile(cc, tmp_path / "psm_dynamics.c", tmp_path / "libmodified.so")
        p = params_of(ne, fresh)
        got = np.array([_c_call(lib, "rnea", [q[i], qd[i], qdd[i]], p, (3,))[0] for i in range(len(q))])
        _rel_assert(got, after, "regenerated C rnea")
    monkeypatch.undo()                                        # the committed module is right again
    _rel_assert(PSM(backend="generated").rnea(q, qd, qdd), before, "committed module after undo")


def test_module_records_the_bodies_it_was_generated_from():
    s = [b for b in psm_bodies(codegen._Geometry(*codegen._PROBE), codegen.TREE)]
    assert psm_dynamics.BODY_SET == codegen.TREE and psm_dynamics.N_BODIES == len(s) == len(psm_dynamics.ROWS)
    assert tuple(b.name for b in s) == tuple(b[0] for b in psm_dynamics.BODIES)
    rows = np.array(psm_dynamics.rows(codegen._PROBE))
    assert_close(rows, [[b.d, b.theta, b.a, b.alpha, b.offset] for b in s], atol=EXACT, what="recorded rows")
    assert psm_dynamics.DEFINITION in (GENERATED_DIR / "psm_dynamics.h").read_text()


def test_a_stale_module_is_refused():
    """A module whose rows or format differ from the definition raises, whatever the arm."""
    class Fake:
        pass
    fake = Fake()
    fake.__dict__.update({k: getattr(psm_dynamics, k) for k in dir(psm_dynamics) if not k.startswith("__")})
    fake.rows = lambda g: [tuple(r[:3]) + (r[3] + 1e-6, r[4]) for r in psm_dynamics.rows(g)]
    fake.DEFINITION = "other"
    with pytest.raises(RuntimeError, match="stale: the DH rows differ"):
        GeneratedDynamics(PSM(backend="newton-euler"), fake)
    fake.FORMAT = 1
    with pytest.raises(RuntimeError, match="stale: it has format 1"):
        GeneratedDynamics.unsupported(PSM(backend="newton-euler"), fake)


def test_prefix_trees_are_evaluated_and_other_trees_are_not():
    notes = PSM(bodies="notes", backend="newton-euler")
    assert GeneratedDynamics.unsupported(notes) == "" and PSM(bodies="notes").backend in ("generated", "compiled")
    geometry = notes.geometry
    chain = psm_bodies(geometry, "notes")
    dvrk = psm_bodies(geometry, "dvrk")
    links = [random_inertial(np.random.default_rng(SEED), f"b{i}") for i in range(len(chain) + 1)]
    other = chain + (dvrk[-1].__class__(**{**dvrk[-1].__dict__, "parent": 2}),)     # a body the tree does not have
    arm = PSM(geometry, links, bodies=other, backend="newton-euler")
    assert "not the generated tree" in GeneratedDynamics.unsupported(arm)
    assert PSM(geometry, links, bodies=other).backend == "newton-euler"
    with pytest.raises(ValueError, match="cannot evaluate this arm"):
        PSM(geometry, links, bodies=other, backend="generated")
    prefix = PSM(geometry, links[:len(chain)] + [links[-1]], bodies=dvrk[:len(chain) + 1], backend="newton-euler")
    assert GeneratedDynamics.unsupported(prefix) == ""


# ---- parameters ---------------------------------------------------------------------------------

def test_parameter_names_and_units():
    arm = PSM(backend="newton-euler")
    names = parameter_names()
    assert names == tuple(psm_dynamics.PARAM_NAMES) == ("b", "e", "sigma", "gamma") + arm.parameter_names + (
        "g0x", "g0y", "g0z")
    assert len(set(names)) == len(names) == psm_dynamics.N_PARAMS
    assert psm_dynamics.N_LINEAR == len(arm.parameters) == 10 * arm.n + 4 * N_ACTUATED
    units = parameter_units(names)
    assert len(units) == len(names) and all(u.isascii() for u in units)
    assert units[names.index("insertion.viscous")].startswith("N s/m") and units[names.index("yaw.armature")].startswith("kg m^2")
    assert units[names.index("insertion.m")].startswith("kg, mass of body insertion")


@pytest.mark.parametrize("bodies", BODY_SETS)
def test_params_of_packs_named_fields(bodies):
    rng = np.random.default_rng(SEED + 1)
    arm = _arms(rng, bodies, 1)[1]
    p = dict(zip(psm_dynamics.PARAM_NAMES, params_of(arm)))
    g = arm.geometry
    assert (p["b"], p["e"], p["sigma"], p["gamma"]) == (g.b, g.e, g.sigma, g.gamma)
    assert [p[k] for k in ("g0x", "g0y", "g0z")] == arm.g0.tolist()
    for name, value in zip(arm.parameter_names, arm.parameters):
        assert p[name] == value, name
    missing = set(psm_dynamics.PARAM_NAMES) - set(arm.parameter_names) - {"b", "e", "sigma", "gamma", "g0x", "g0y", "g0z"}
    assert all(p[k] == 0.0 for k in missing) and (bodies == "dvrk") == (not missing)
    with pytest.raises(ValueError, match="arm must be a dvrk_model.PSM"):
        params_of("arm")


# ---- generated code vs the hand-written Newton–Euler ----------------------------------------------

@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("bodies", BODY_SETS)
@pytest.mark.parametrize("name", list(FUNCTIONS))
def test_generated_equals_newton_euler_batched_and_single(name, bodies, path):
    rng = np.random.default_rng([SEED, 2, len(name), len(bodies)])
    args = FUNCTIONS[name]
    for arm in _arms(rng, bodies, 3):
        gen = _gen(arm, path)
        st = _states(rng, 30)
        x = [st[a] for a in args]
        expected = getattr(arm, name)(*x)
        got = getattr(gen, name)(*x)
        assert got.shape == expected.shape and got.shape[0] == 30
        _rel_assert(got, expected, f"{path} {bodies} {name} batched")
        for k in range(3):                                   # single state: C or the math/float path
            one = getattr(gen, name)(*[v[k] for v in x])
            assert one.shape == expected.shape[1:]
            _rel_assert(one, expected[k], f"{path} {bodies} {name} single")
        one = getattr(gen, name)(*[v[:1] for v in x])         # N = 1 as a batch
        _rel_assert(one, expected[:1], f"{path} {bodies} {name} N=1")


@pytest.mark.parametrize("path", PATHS)
def test_linearity_and_inverse(path):
    """regressor @ parameters == actuator_forces; forward dynamics inverts actuator forces (friction, armature)."""
    rng = np.random.default_rng(SEED + 3)
    for bodies in BODY_SETS:
        for arm in _arms(rng, bodies, 2):
            gen = _gen(arm, path)
            st = _states(rng, 25)
            q, qd, qdd = st["qbar"], st["qbar_d"], st["qbar_dd"]
            tau = gen.actuator_forces(q, qd, qdd)
            _rel_assert(gen.regressor(q, qd, qdd) @ arm.parameters, tau, "Ȳ π = actuator forces")
            assert_close(gen.forward_dynamics(q, qd, tau), qdd, atol=1e-10, what="FD(AF(q̈)) = q̈")
            _rel_assert(gen.rnea(q, qd, np.zeros(3)) + gen.mass_matrix(q) @ np.zeros(3), gen.rnea(q, qd, 0 * qdd),
                        "zero acceleration")


def test_generated_module_with_one_parameter_vector_per_state():
    """The generated functions themselves take params (..., P): a batch of different arms."""
    rng = np.random.default_rng(SEED + 4)
    arms = _arms(rng, "dvrk", 4)
    P = np.stack([params_of(a) for a in arms])
    st = _states(rng, len(arms))
    for name, args in FUNCTIONS.items():
        got = getattr(psm_dynamics, name)(*[st[a] for a in args], P)
        for k, arm in enumerate(arms):
            _rel_assert(got[k], getattr(arm, name)(*[st[a][k] for a in args]), f"{name} for arm {k}")


@pytest.mark.parametrize("path", PATHS)
def test_broadcasting_over_leading_axes(path):
    rng = np.random.default_rng(SEED + 5)
    arm = _arms(rng, "dvrk", 1)[1]
    gen = _gen(arm, path)
    q = rng.uniform(-1, 1, (4, 1, 3))
    qd = rng.uniform(-1, 1, (2, 3))
    qdd = rng.uniform(-1, 1, 3)
    for name, args in (("rnea", (q, qd, qdd)), ("regressor", (q, qd, qdd)), ("coriolis", (q, qd)),
                       ("forward_dynamics", (qdd, qd, q)), ("actuator_forces", (qdd, q, qd))):
        got = getattr(gen, name)(*args)
        assert got.shape[:2] == (4, 2)
        _rel_assert(got, getattr(arm, name)(*args), f"{path} broadcast {name}")
    assert gen.gravity(np.zeros((0, 3))).shape == (0, 3)
    assert gen.regressor(np.zeros((0, 3)), np.zeros(3), np.zeros(3)).shape == (0, 3, len(arm.parameters))


@pytest.mark.parametrize("path", PATHS)
def test_large_batch_spans_several_chunks_and_threads(path):
    rng = np.random.default_rng(SEED + 6)
    arm = _arms(rng, "dvrk", 0)[0]
    gen = _gen(arm, path)
    st = _states(rng, 2 * psm_dynamics._CHUNK + 17)
    _rel_assert(gen.forward_dynamics(st["qbar"], st["qbar_d"], st["tau"]),
                arm.forward_dynamics(st["qbar"], st["qbar_d"], st["tau"]), "chunked forward dynamics")


# ---- bad input ------------------------------------------------------------------------------------

@pytest.mark.parametrize("call, arg, match", [
    (lambda a: a.rnea([0, 0], [0, 0, 0], [0, 0, 0]), "qbar", r"shape \(\.\.\., 3\)"),
    (lambda a: a.rnea([0, 0, 0], [0, np.nan, 0], [0, 0, 0]), "qbar_d", "finite"),
    (lambda a: a.mass_matrix(np.full((2, 3), np.inf)), "qbar", "finite"),
    (lambda a: a.forward_dynamics([0, 0, 0], [0, 0, 0], "abc"), "tau", "real array"),
    (lambda a: a.coriolis(np.zeros((2, 3)), np.zeros((3, 3))), "qbar_d", "broadcast"),
    (lambda a: a.gravity([[0, 0, 0, 0]]), "qbar", "shape"),
    (lambda a: a.regressor([0, 0, 0], [1e300, 0, 0], [0, 0, 0]), "qbar_d", "overflowed"),
])
def test_bad_input_raises_value_error_naming_the_argument(call, arg, match):
    arm = PSM(backend="generated")
    with pytest.raises(ValueError, match=match) as info:
        call(arm)
    assert arg in str(info.value)


def test_wrapper_rejects_non_psm():
    with pytest.raises(ValueError, match="arm must be a dvrk_model.PSM"):
        GeneratedDynamics(arm=object())


# ---- the compiled extension -----------------------------------------------------------------------

@needs_ext
def test_extension_threads_give_bitwise_identical_results():
    rng = np.random.default_rng(SEED + 7)
    arm = _arms(rng, "dvrk", 1)[1]
    gen = _gen(arm, "compiled")
    st = _states(rng, 5000)
    old = EXT.get_num_threads()
    try:
        EXT.set_min_batch_per_thread(100)
        out = {}
        for k in (1, 2, 3, 7):
            EXT.set_num_threads(k)
            out[k] = [getattr(gen, name)(*[st[a] for a in args]) for name, args in FUNCTIONS.items()]
        for k in (2, 3, 7):
            for name, a, b in zip(FUNCTIONS, out[1], out[k]):
                assert np.array_equal(a, b), f"{name}: 1 thread and {k} threads differ"
    finally:
        EXT.set_num_threads(old)
        EXT.set_min_batch_per_thread(0)
    with pytest.raises(ValueError, match="threads must be in"):
        EXT.set_num_threads(0)


@needs_ext
def test_extension_single_state_declines_what_it_cannot_check():
    """The single-state entry returns None (the caller then validates and reports) unless it gets finite
    (3,) float64 arrays or lists of numbers, and a finite result."""
    k = _gen(PSM(backend="newton-euler"), "compiled").single
    z = np.zeros(3)
    assert k.rnea(z, z, z).shape == (3,) and k.rnea([0, 0.5, 0.1], (0, 0, 0), z).shape == (3,)
    for bad in (np.zeros(4), np.zeros((1, 3)), np.zeros(3, dtype=np.float32), np.zeros(3, dtype=">f8"), [0, 0],
                [0, 0, np.nan], "abc", [0, 0, "x"], [0, 0, 10**400], [0, 0, True]):
        assert k.rnea(bad, z, z) is None, bad
    q = np.array([0.3, -0.2, 0.1])
    assert np.array_equal(k.rnea(q[::1], z, z), k.rnea([np.float64(0.3), -0.2, 0.1], z, z))   # numpy scalars
    assert np.array_equal(k.rnea(np.array([[0.3, 9, -0.2, 9, 0.1]])[0, ::2], z, z), k.rnea(q, z, z))   # strided
    assert k.rnea(z, [0, 1e200, 0], z) is None                  # overflows: declined, the validated path raises
    assert k.regressor(z, z, z).shape == (3, psm_dynamics.N_LINEAR)
    with pytest.raises(TypeError, match="takes 3 arguments"):
        k.rnea(z, z)


@needs_ext
def test_extension_batch_entry_checks_its_arrays():
    k = _gen(PSM(backend="newton-euler"), "compiled").single
    out, x = np.empty((5, 3)), np.zeros((5, 3))
    assert k.rnea_batch(out, x, x[:1], x) == 0                  # (1, 3): one state for all
    with pytest.raises(ValueError, match="out must be"):
        k.rnea_batch(np.empty((5, 4)), x, x, x)
    with pytest.raises(ValueError, match="state 2 must be"):
        k.rnea_batch(out, x, np.zeros((4, 3)), x)
    with pytest.raises(ValueError, match="state 3 must be a C-contiguous"):
        k.rnea_batch(out, x, x, np.zeros((3, 5)).T)
    with pytest.raises(TypeError, match="takes 4 arguments"):
        k.rnea_batch(out, x, x)


@needs_ext
def test_stale_extension_is_not_used(monkeypatch):
    monkeypatch.setattr(psm_dynamics, "SOURCE_SHA256", "0" * 64)
    ext, why = compiled_status()
    assert ext is None and "built from other generated C" in why
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                           # said once per process, maybe already
        assert not GeneratedDynamics(PSM(backend="newton-euler")).compiled


_NO_EXTENSION = """
import importlib.abc, sys, warnings
class Hide(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "dvrk_model.generated._psm_dynamics":
            raise ImportError("hidden by the test")
sys.meta_path.insert(0, Hide())
warnings.simplefilter("always")
from dvrk_model import PSM
a, b = PSM(), PSM(bodies="notes")
print(a.backend, a._evaluator.compiled, b._evaluator.compiled, float(a.rnea([0.1, 0.2, 0.1], [0, 0, 0], [0, 0, 0])[2]))
"""


def test_the_extension_can_be_disabled_at_run_time(monkeypatch):
    monkeypatch.setenv("DVRK_MODEL_NO_EXTENSION", "1")
    ext, why = compiled_status()
    assert ext is None and "DVRK_MODEL_NO_EXTENSION" in why
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert not GeneratedDynamics(PSM(backend="newton-euler")).compiled


def test_without_the_extension_the_package_says_so_once_and_runs_on_numpy():
    proc = subprocess.run([sys.executable, "-c", _NO_EXTENSION], capture_output=True, text=True, cwd=ROOT,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[:3] == ["generated", "False", "False"]
    assert proc.stderr.count("run on the numpy path") == 1, proc.stderr
    tau3 = float(proc.stdout.split()[3])
    _rel_assert(tau3, PSM(backend="newton-euler").rnea([0.1, 0.2, 0.1], [0, 0, 0], [0, 0, 0])[2], "numpy path value")


@pytest.mark.skipif(shutil.which("pip") is None and importlib.util.find_spec("pip") is None, reason="no pip")
def test_install_without_a_compiler_succeeds(tmp_path):
    """`CC=false pip wheel .`: the extension's build fails, the wheel is still built (without it), and the
    build says the numpy path will be used."""
    work = tmp_path / "src"
    shutil.copytree(ROOT, work, ignore=shutil.ignore_patterns(".venv*", ".git", "build", "*.so", "__pycache__",
                                                              ".pytest_cache", ".ruff_cache", "*.egg-info"))
    env = {k: v for k, v in os.environ.items() if k != "DVRK_MODEL_NO_EXTENSION"}   # CI's numpy-path run sets it
    env["CC"] = "false"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "-w", str(tmp_path / "wheel"), "-v"],
                          capture_output=True, text=True, cwd=work, env=env, timeout=900, check=False)
    if proc.returncode != 0 and ("Could not find a version" in proc.stderr or "No matching distribution" in proc.stderr):
        pytest.skip("the build requirements cannot be installed here (no index)")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "was NOT built" in proc.stdout + proc.stderr
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "dvrk_model/generated/psm_dynamics.py" in names and not any(n.endswith((".so", ".pyd")) for n in names)


# ---- C code through ctypes ----------------------------------------------------------------------

def _compiler():
    for cc in ("cc", "gcc", "clang"):
        if shutil.which(cc):
            return cc
    return None


def _compile(cc, source, out):
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-shared", "-fPIC",
           "-o", str(out), str(source), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stderr}"
    lib = ctypes.CDLL(str(out))
    dbl, lng = ctypes.POINTER(ctypes.c_double), ctypes.c_long
    for name, args in FUNCTIONS.items():
        f = getattr(lib, f"psm_{name}")
        f.argtypes = [dbl] * (len(args) + 2)
        f.restype = ctypes.c_int if name == "forward_dynamics" else None
        fb = getattr(lib, f"psm_{name}_batch")
        fb.argtypes = [lng] + [dbl, lng] * len(args) + [dbl, dbl]
        fb.restype = ctypes.c_long if name == "forward_dynamics" else None
    return lib


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _c_call(lib, name, states, p, shape):
    out = np.zeros(int(np.prod(shape)))
    keep = [np.ascontiguousarray(s, dtype=float) for s in states] + [np.ascontiguousarray(p, dtype=float)]
    status = getattr(lib, f"psm_{name}")(*[_ptr(a) for a in keep], _ptr(out))
    return out.reshape(shape), status


def _c_batch(lib, name, states, p, shape):
    n = max(len(s) if s.ndim == 2 else 1 for s in states)
    out = np.zeros((n, int(np.prod(shape))))
    keep = [np.ascontiguousarray(s, dtype=float) for s in states]
    args = []
    for s in keep:
        args += [_ptr(s), 3 if s.ndim == 2 else 0]
    p = np.ascontiguousarray(p, dtype=float)
    status = getattr(lib, f"psm_{name}_batch")(n, *args, _ptr(p), _ptr(out))
    return out.reshape((n,) + shape), status


@pytest.fixture(scope="module")
def clib(tmp_path_factory):
    cc = _compiler()
    if cc is None:
        pytest.skip("no C compiler (cc/gcc/clang) on PATH")
    return _compile(cc, GENERATED_DIR / "psm_dynamics.c", tmp_path_factory.mktemp("clib") / "libpsm_dynamics.so")


def test_c_code_equals_newton_euler(clib):
    rng = np.random.default_rng(SEED + 8)
    for arm in _arms(rng, "dvrk", 3):
        p = params_of(arm)
        st = _states(rng, 8)
        for name, args in FUNCTIONS.items():
            expected = getattr(arm, name)(*[st[a] for a in args])
            shape = expected.shape[1:]
            for k in range(len(st["qbar"])):
                got, status = _c_call(clib, name, [st[a][k] for a in args], p, shape)
                _rel_assert(got, expected[k], f"C psm_{name}")
                if name == "forward_dynamics":
                    assert status == 0
            got, status = _c_batch(clib, name, [st[a] for a in args], p, shape)
            _rel_assert(got, expected, f"C psm_{name}_batch")
            if len(args) > 1:
                one = [st[a] if i else st[a][0] for i, a in enumerate(args)]   # step 0: one state for all
                got, _ = _c_batch(clib, name, one, p, shape)
                _rel_assert(got, getattr(arm, name)(*one), f"C psm_{name}_batch, repeated first argument")


def test_c_forward_dynamics_reports_indefinite_mass_matrix(clib):
    p = params_of(PSM())
    p[list(psm_dynamics.PARAM_NAMES).index("insertion.m")] = -10.0     # unphysical: B̄33 < 0
    out, status = _c_call(clib, "forward_dynamics", [np.zeros(3)] * 3, p, (3,))
    assert status == -1 and np.all(out == 0)
    _, bad = _c_batch(clib, "forward_dynamics", [np.zeros((4, 3))] * 3, p, (3,))
    assert bad == 4


def test_c_header_declares_every_function():
    h = (GENERATED_DIR / "psm_dynamics.h").read_text()
    assert f"#define PSM_N_PARAMS {psm_dynamics.N_PARAMS}" in h and f"#define PSM_NQ {N_ACTUATED}" in h
    assert f"#define PSM_N_LINEAR {psm_dynamics.N_LINEAR}" in h
    for name in FUNCTIONS:
        assert f"psm_{name}(" in h and f"psm_{name}_batch(" in h
    for name in GENERATED_FILES[1:]:
        assert (GENERATED_DIR / name).read_text().isascii(), name
    signatures = [line for line in (GENERATED_DIR / "psm_dynamics.c").read_text().splitlines()
                  if line.startswith(("void psm_", "int psm_", "long psm_", "static void psm_", "static int psm_"))]
    assert len(signatures) == 4 * len(FUNCTIONS)
    assert not [line for line in signatures if "[3]" in line or "[9]" in line]   # sizes are macros of the definition
