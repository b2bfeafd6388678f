"""Batched dynamics on every evaluation path: every result equals the single-state hand-written reference.

The reference is ``PSM(backend="newton-euler")`` called on one state at a time (the recursion of
docs/model.md §7–§8 on arrays of shape (3,)). Compared with it, through the public ``PSM`` methods:

- the same backend on a whole batch (broadcasting over leading axes, docs/model.md §8–§9 projections);
- the generated code (``backend="generated"``), an independent evaluation (closed forms generated
  from the symbolic recursion, cse, an LDLᵀ solve), on each of its paths: the compiled extension
  (when it is built) and the numpy/math module — one state, batches, batches that span several
  evaluation chunks and the compiled path's threads, empty batches;

on the default arm and on random arms with friction and rotor inertia, for both body sets. Also:
broadcasting rules between arguments, errors for mismatched batch shapes, which path ``PSM()``
takes, and two Pinocchio facts the benchmark relies on (``rneaInParallel`` is right on the mimic
model; ``abaInParallel`` crashes on it — a pin 4.1.0 bug stated here so a fix is noticed).
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import warnings
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from _helpers import EXACT, assert_close, random_geometry, random_inertial

from dvrk_model import PSM, backends, codegen
from dvrk_model.model import psm_bodies
from dvrk_model.psm import Actuation

SEED = 11
ROOT = Path(__file__).resolve().parent.parent
EXT, WHY_NOT = codegen.compiled_status()

# (method, argument names); every argument is a q̄-space array (..., 3)
FUNCTIONS = [
    ("rnea", ("qbar", "qbar_d", "qbar_dd")),
    ("gravity", ("qbar",)),
    ("velocity_term", ("qbar", "qbar_d")),
    ("mass_matrix", ("qbar",)),
    ("coriolis", ("qbar", "qbar_d")),
    ("regressor", ("qbar", "qbar_d", "qbar_dd")),
    ("actuator_forces", ("qbar", "qbar_d", "qbar_dd")),
    ("forward_dynamics", ("qbar", "qbar_d", "tau")),
    ("kinetic_energy", ("qbar", "qbar_d")),
    ("potential_energy", ("qbar",)),
]
CORE = {"mass_matrix": (3, 3), "coriolis": (3, 3), "kinetic_energy": (), "potential_energy": ()}   # else (3,)
PATHS = ["newton-euler", "numpy", pytest.param("compiled", marks=pytest.mark.skipif(
    EXT is None, reason=f"compiled extension not available: {WHY_NOT}"))]


@contextlib.contextmanager
def _no_extension():
    status = getattr(codegen, "runtime", codegen)          # where GeneratedDynamics looks compiled_status up
    with mock.patch.object(status, "compiled_status", lambda module=None: (None, "disabled by the test")), \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _make(path: str, **kw) -> PSM:
    """A PSM evaluated on ``path``: the hand-written recursion, the generated numpy module, or the extension."""
    if path == "newton-euler":
        return PSM(**kw, backend="newton-euler")
    if path == "numpy":
        with _no_extension():
            arm = PSM(**kw, backend="generated")
    else:
        arm = PSM(**kw, backend="generated")
    assert arm.backend == ("compiled" if path == "compiled" else "generated") and arm._evaluator.compiled == (path == "compiled")
    return arm


def _arm_kwargs(k: int, bodies: str = "dvrk") -> dict:
    """k = 0: the default arm; k > 0: a random valid arm with random gravity, friction and rotor inertia."""
    if k == 0:
        return {"bodies": bodies}
    rng = np.random.default_rng(SEED + k)
    geometry = random_geometry(rng)
    n = len(psm_bodies(geometry, bodies))
    act = Actuation(coulomb=rng.uniform(0, 0.5, 3), viscous=rng.uniform(0, 0.3, 3), offset=rng.uniform(-0.2, 0.2, 3),
                    armature=rng.uniform(0.01, 0.2, 3))
    return {"geometry": geometry, "links": [random_inertial(rng, f"b{i}") for i in range(n)],
            "g0": rng.normal(size=3) * 5, "bodies": bodies, "actuation": act}


def _states(rng: np.random.Generator, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    qbar = np.stack([rng.uniform(-1.5, 1.5, shape), rng.uniform(-0.9, 0.9, shape), rng.uniform(0, 0.24, shape)], -1)
    qd = rng.uniform(-1.5, 1.5, shape + (3,))
    qd.reshape(-1, 3)[::3, 1] = 0.0                                  # some exact zeros: sign(0) = 0
    return {"qbar": qbar, "qbar_d": qd, "qbar_dd": rng.uniform(-3, 3, shape + (3,)),
            "tau": rng.uniform(-3, 3, shape + (3,))}


def _loop(ref: PSM, name: str, args: list[np.ndarray]) -> np.ndarray:
    """The reference, one state per call, over the leading axes of already-broadcast args."""
    batch = args[0].shape[:-1]
    flat = [a.reshape(-1, 3) for a in args]
    out = [getattr(ref, name)(*(a[i] for a in flat)) for i in range(flat[0].shape[0])]
    return np.array(out).reshape(batch + np.shape(out[0]))


def _close(got, want, what):
    scale = max(1.0, float(np.max(np.abs(want)))) if np.size(want) else 1.0
    assert_close(got, want, atol=EXACT * scale, rtol=EXACT, what=what)


@pytest.mark.parametrize("k, bodies", [(0, "dvrk"), (1, "dvrk"), (2, "dvrk"), (0, "notes"), (3, "notes")])
@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("name, argnames", FUNCTIONS, ids=[f[0] for f in FUNCTIONS])
@pytest.mark.parametrize("shape", [(1,), (7,), (2, 3)], ids=["N=1", "N=7", "2x3"])
def test_batch_equals_single_state_reference(path, name, argnames, shape, k, bodies):
    rng = np.random.default_rng([SEED, k, len(shape), shape[0]])
    arm, ref = _make(path, **_arm_kwargs(k, bodies)), PSM(**_arm_kwargs(k, bodies), backend="newton-euler")
    s = _states(rng, shape)
    args = [s[a] for a in argnames]
    got = getattr(arm, name)(*args)
    _close(got, _loop(ref, name, args), f"{path} {name} {shape} vs loop")


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("name, argnames", FUNCTIONS, ids=[f[0] for f in FUNCTIONS])
def test_single_state_shapes_and_values(path, name, argnames):
    """A state (3,) gives an unbatched result: (3,), (3, 3), (3, p) or a scalar, equal to the reference."""
    rng = np.random.default_rng([SEED, 99])
    s = _states(rng, ())
    for args in ([s[a] for a in argnames], [s[a].tolist() for a in argnames]):    # arrays and plain lists
        got = getattr(_make(path, **_arm_kwargs(1)), name)(*args)
        want = getattr(PSM(**_arm_kwargs(1), backend="newton-euler"), name)(*args)
        assert np.shape(got) == np.shape(want) == (CORE.get(name, (3,)) if name != "regressor" else (3, 92))
        _close(got, want, f"{path} {name} single state")


@pytest.mark.parametrize("path", PATHS)
def test_broadcasting_between_arguments(path):
    """One configuration with many velocities, many configurations with one velocity, outer products."""
    arm, ref = _make(path, **_arm_kwargs(2)), PSM(**_arm_kwargs(2), backend="newton-euler")
    rng = np.random.default_rng([SEED, 5])
    many, one = _states(rng, (6,)), _states(rng, ())
    cases = [
        ("rnea", (many["qbar"], one["qbar_d"], one["qbar_dd"])),
        ("rnea", (one["qbar"], many["qbar_d"], one["qbar_dd"])),
        ("rnea", (many["qbar"][:, None], many["qbar_d"][None, :4], one["qbar_dd"])),    # (6, 4)
        ("regressor", (many["qbar"][:, None], one["qbar_d"], many["qbar_dd"][None, :2])),
        ("actuator_forces", (one["qbar"], many["qbar_d"], one["qbar_dd"])),
        ("velocity_term", (one["qbar"], many["qbar_d"])),
        ("coriolis", (one["qbar"], many["qbar_d"])),
        ("coriolis", (many["qbar"], one["qbar_d"])),
        ("forward_dynamics", (one["qbar"], one["qbar_d"], many["tau"])),
        ("forward_dynamics", (one["qbar"], many["qbar_d"], one["tau"])),
        ("forward_dynamics", (many["qbar"][:, None], one["qbar_d"], many["tau"][None, :3])),
        ("kinetic_energy", (one["qbar"], many["qbar_d"])),
    ]
    for name, args in cases:
        full = np.broadcast_arrays(*args)
        got = getattr(arm, name)(*args)
        assert got.shape[:len(full[0].shape) - 1] == full[0].shape[:-1]
        _close(got, _loop(ref, name, list(full)), f"{path} {name} broadcast {[a.shape for a in args]}")


@pytest.mark.parametrize("path", PATHS)
def test_mismatched_batch_shapes_name_the_arguments(path):
    arm = _make(path)
    q4, q5 = np.zeros((4, 3)), np.zeros((5, 3))
    with pytest.raises(ValueError, match=r"qbar batch shape \(4,\).*qbar_d batch shape \(5,\)"):
        arm.rnea(q4, q5, q4)
    with pytest.raises(ValueError, match=r"qbar_d batch shape \(5,\)"):
        arm.coriolis(q4, q5)
    with pytest.raises(ValueError, match=r"tau batch shape \(5,\)"):
        arm.forward_dynamics(q4, q4, q5)
    with pytest.raises(ValueError, match=r"qbar_dd must have shape \(\.\.\., 3\); got shape \(4, 2\)"):
        arm.rnea(q4, q4, np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"qbar_d must be finite"):
        arm.velocity_term(q4, np.full((4, 3), np.nan))
    with pytest.raises(ValueError, match=r"qbar_d must be finite"):
        arm.regressor([0, 0, 0], [0, np.inf, 0], [0, 0, 0])


def test_backend_choice():
    assert PSM(backend="newton-euler").backend == "newton-euler"
    assert PSM().backend == (("compiled" if PSM(backend="generated")._evaluator.compiled else "generated")
                             if backends.generated_available() else "newton-euler")
    assert PSM()._evaluator.compiled == (EXT is not None)
    with pytest.raises(ValueError, match=r"backend must be one of 'auto', 'compiled', 'generated', 'newton-euler', 'pinocchio'; got 'fast'"):
        PSM(backend="fast")


@pytest.mark.parametrize("path", ["numpy", pytest.param("compiled", marks=pytest.mark.skipif(EXT is None, reason="no ext"))])
def test_generated_across_chunks_threads_and_empty_batches(path):
    """Batches longer than one numpy chunk / split over threads, and empty batches, on a random arm."""
    arm, ref = _make(path, **_arm_kwargs(3)), PSM(**_arm_kwargs(3), backend="newton-euler")
    rng = np.random.default_rng([SEED, 7])
    from dvrk_model.generated import psm_dynamics

    n = 2 * psm_dynamics._CHUNK + 5
    s = _states(rng, (n,))
    for name, argnames in FUNCTIONS[:8]:
        args = [s[a] for a in argnames]
        _close(getattr(arm, name)(*args), getattr(ref, name)(*args), f"{path} {name} over {n} states")
        empty = [a[:0] for a in args]
        expected = (0, 3, len(ref.parameters)) if name == "regressor" else getattr(ref, name)(*empty).shape
        assert getattr(arm, name)(*empty).shape == expected


# ---- Pinocchio facts used by scripts/bench_dynamics.py ----------------------------------------------
def test_pin_rnea_in_parallel_is_right_on_the_mimic_model():
    pin = pytest.importorskip("pinocchio")
    from dvrk_model._pin import Readings

    arm = PSM(backend="newton-euler")
    r = Readings(arm)
    s = _states(np.random.default_rng([SEED, 8]), (50,))
    q, v, a = (np.asfortranarray(np.array([f(x) for x in s[k]]).T)
               for k, f in (("qbar", r.mimic_q), ("qbar_d", r.mimic_v), ("qbar_dd", r.mimic_v)))
    tau = pin.rneaInParallel(2, pin.ModelPool(r.mimic, 2), q, v, a)
    got = np.array([r.qbar_efforts(t) for t in np.asarray(tau).T])
    _close(got, arm.rnea(s["qbar"], s["qbar_d"], s["qbar_dd"]), "pin.rneaInParallel vs hand-written NE")


_ABA_IN_PARALLEL = """
import numpy as np, pinocchio as pin
from dvrk_model import PSM
from dvrk_model._pin import build_models
from dvrk_model.urdf import urdf_string
model, _ = build_models(urdf_string(PSM()), PSM().g0)
q = np.zeros((model.nq, 2), order="F")
pin.abaInParallel(1, pin.ModelPool(model, 1), q, q, q)
"""


def test_pin_bug_aba_in_parallel_crashes_on_mimic_models():
    """pin 4.1.0: ``aba`` raises on mimic joints, but ``abaInParallel`` kills the process (SIGSEGV).

    If this fails, a new Pinocchio no longer crashes: time it in scripts/bench_dynamics.py.
    """
    pytest.importorskip("pinocchio")
    proc = subprocess.run([sys.executable, "-c", _ABA_IN_PARALLEL], capture_output=True, text=True, timeout=120,
                          check=False, cwd=ROOT)
    assert proc.returncode < 0, f"abaInParallel no longer crashes (exit {proc.returncode}): {proc.stderr[-300:]}"


# ---- the benchmark script runs and times what it says -----------------------------------------------
def _bench():
    import runpy

    return runpy.run_path(str(ROOT / "scripts" / "bench_dynamics.py"), run_name="bench")


def test_bench_script_quick_run_writes_consistent_json(tmp_path):
    """A tiny run of scripts/bench_dynamics.py: exit 0, JSON rows for every method and size, the timed
    functions agree with Pinocchio (rnea, crba, the regressor) and with the hand-written reference, and the
    operation counts are the generated code's."""
    import json

    pytest.importorskip("pinocchio")
    out = tmp_path / "bench.json"
    assert _bench()["main"](["--quick", "--sizes", "1,10", "--loop-cap", "5", "--no-check", "--quiet",
                             "--json", str(out)]) == 0
    doc = json.loads(out.read_text(encoding="utf-8"))
    rows = {(r["name"], r["n"]): r for r in doc["rows"]}
    tag = "compiled" if EXT is not None else "numpy"
    for n in (1, 10):
        assert rows[("pin.rnea, Python loop", n)]["us"] > 0
        assert rows[("pin.computeJointTorqueRegressor, Python loop", n)]["us"] > 0
        assert rows[("hand-written NE PSM.rnea, batched", n)]["timed"] == n
        assert rows[(f"PSM() [{tag}].regressor, batched", n)]["timed"] == n
    assert rows[("pin.rnea, Python loop", 10)]["extrapolated"] and rows[("pin.rnea, Python loop", 10)]["timed"] == 5
    assert doc["agreement"] and max(doc["agreement"].values()) < EXACT * 10
    assert "default vs pin.computeJointTorqueRegressor (A^T Y M)" in doc["agreement"]
    from dvrk_model.generated import psm_dynamics

    assert {o["function"]: o["flops_per_state"] for o in doc["ops"]}["rnea"] == psm_dynamics.OPS["rnea"]["flops_per_state"]


def test_bench_targets_are_judged_on_the_rows():
    """The target logic on hand-made rows: ratios, thresholds, and which rows they use."""
    b = _bench()
    Row = b["Row"]
    rows = [Row("pin.rneaInParallel (2 threads)", "rnea", 10_000, 0.4, 10_000),
            Row("pin.rneaInParallel (1 thread)", "rnea", 10_000, 0.8, 10_000),
            Row("pin.computeJointTorqueRegressor, Python loop", "regressor", 10_000, 6.0, 2000),
            Row("PSM() [compiled].rnea, batched", "rnea", 10_000, 0.09, 10_000),
            Row("PSM() [compiled].mass_matrix, batched", "mass_matrix", 10_000, 0.11, 10_000),
            Row("PSM() [compiled].regressor, batched", "regressor", 10_000, 0.5, 10_000),
            Row("pin.rnea, Python loop", "rnea", 1, 1.0, 1),
            Row("PSM() [compiled].rnea, Python loop", "rnea", 1, 3.5, 1)]
    t = {(x["row"], x["target"].split(" at")[0]): x for x in b["targets"](rows)}
    assert t[("PSM() [compiled].rnea, batched", "batched rnea")]["met"]                # 0.4 / 0.09 = 4.4
    assert not t[("PSM() [compiled].mass_matrix, batched", "batched mass_matrix")]["met"]   # 3.6
    assert t[("PSM() [compiled].regressor, batched", "batched regressor")]["ratio"] == pytest.approx(12)
    assert not t[("PSM() [compiled].rnea, Python loop", "one PSM().rnea call")]["met"]     # 3.5 > 3


def test_bench_script_bad_arguments_exit_2(capsys):
    bench = _bench()
    for argv in (["--sizes", "0"], ["--sizes", "a,b"], ["--urdf", "/no/such.urdf"], ["--json", "/no/such/dir/x.json"]):
        with pytest.raises(SystemExit) as exc:
            bench["main"](argv)
        assert exc.value.code == 2
        assert "error:" in capsys.readouterr().err
