"""Issue 13: bad input never gets a traceback, a hang or lost data — the shared mechanisms.

One section per class of the issue that these modules fix at the root (``_validate``,
``_limits``, ``_io``, ``_parse``, ``_cli``), then property-based tests (hypothesis) of the
parameter-file loader and of every command's argument parser. Each test states the hazard
it guards against; where the hazard is not obvious a control shows that it is real.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib
import io
import json
import math
import os
import re
import signal
import stat
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import warnings
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dvrk_model._cli import (
    EXIT_BAD_INPUT,
    EXIT_BROKEN_PIPE,
    EXIT_FAILED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    MissingDependency,
    OneLineParser,
    finite_float,
    require,
    run_main,
)
from dvrk_model._io import (
    atomic_open,
    atomic_write_files,
    atomic_write_text,
    check_output_path,
    read_bytes_limited,
    read_text_limited,
    sigint_deferred,
)
from dvrk_model import PSM, dvrk
from dvrk_model._limits import LIMITS, MiB, check_limit, limit, limit_value, limits_table
from dvrk_model._parse import key_path, load_document, loads_document
from dvrk_model._validate import (
    FLOAT_MAX,
    SCALE_MAX,
    SCALE_MIN,
    as_finite_scalar,
    as_float_array,
    as_scale,
    brief,
    finite_result,
    one_line,
    quote,
)

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
SUBPROCESS_TIMEOUT = 60          # s, generous: two cores shared by several engineers
MAX_DEPTH = int(LIMITS["params_depth"].default)
MAIN_THREAD = threading.current_thread() is threading.main_thread()


def _run(code: str, *args: str, **kw):
    """Run ``code`` in a fresh interpreter (cwd = repository root); return the CompletedProcess."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("DVRK_MODEL_TRACEBACK", None)
    return subprocess.run([PYTHON, "-c", textwrap.dedent(code), *args], check=False, capture_output=True, text=True,
                          timeout=SUBPROCESS_TIMEOUT, cwd=ROOT, env=env, **kw)


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@contextlib.contextmanager
def _no_warnings():
    """Every warning (RuntimeWarning of numpy, ComplexWarning, …) becomes an error inside."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


# ==== class 1 and 7: numbers — overflow, complex, subnormal, non-finite results ==================
def test_float64_max_is_the_ieee_closed_form():
    # the bound every "too large" message quotes: (2 − 2⁻⁵²)·2¹⁰²³
    assert FLOAT_MAX == (2 - 2.0**-52) * 2.0**1023


@pytest.mark.parametrize("value", [10**400, -(10**400), 2**1024])
def test_huge_integers_are_value_errors_naming_the_argument(value):
    with pytest.raises(OverflowError):       # the hazard: Python's own conversion
        float(value)
    with _no_warnings():
        with pytest.raises(ValueError, match=r"^Geometry\.b is too large for float64"):
            as_finite_scalar("Geometry.b", value)
        with pytest.raises(ValueError, match=r"^q holds a number too large for float64"):
            as_float_array("q", [0.0, value, 0.0], (3,))
        with pytest.raises(ValueError, match=r"^q holds a number too large for float64"):
            as_float_array("q", np.array([0, value, 0], dtype=object), (3,))


def test_the_largest_integer_below_float_max_is_accepted():
    big = int(FLOAT_MAX)                     # exactly representable, so the conversion is exact
    assert as_finite_scalar("x", big) == FLOAT_MAX
    assert as_float_array("x", [big], (1,))[0] == FLOAT_MAX


@pytest.mark.parametrize("value", [
    np.array([1 + 2j, 0, 0.1]), [1j, 0, 0.1], np.array([0, 0, 0.1], dtype=complex),   # imaginary part 0 too
    np.array([1 + 2j, 0, 0.1], dtype=object), [np.complex64(1), 0, 0],
])
def test_complex_arrays_are_refused_not_truncated(value):
    with _no_warnings(), pytest.raises(ValueError, match=r"^tau must be real; got a complex value"):
        as_float_array("tau", value, (3,))


@pytest.mark.parametrize("value", [1j, np.complex128(1.0), np.array(2 + 0j)])
def test_complex_scalars_are_refused(value):
    with _no_warnings(), pytest.raises(ValueError, match=r"^g must be a real number; got the complex number"):
        as_finite_scalar("g", value)


def test_numpy_alone_truncates_complex_with_only_a_warning():
    # the hazard of class 7: without the check the imaginary part silently disappears
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        x = np.asarray(np.array([1 + 2j]), dtype=float)
    assert x[0] == 1.0 and any("ComplexWarning" in type(m.message).__name__ for m in w)


@pytest.mark.parametrize("value", [np.array([1e308], dtype=np.longdouble) * 10, np.array([np.inf]), [math.nan]])
def test_non_finite_entries_are_named_without_a_runtime_warning(value):
    if isinstance(value, np.ndarray) and value.dtype == np.longdouble and np.isfinite(value).all() \
            and np.finfo(np.longdouble).max <= FLOAT_MAX:
        pytest.skip("long double is float64 here")
    with _no_warnings(), pytest.raises(ValueError, match=r"^x must be finite; got (inf|nan) at index \(0,\)"):
        as_float_array("x", value, (1,))


def test_max_abs_bound():
    assert as_float_array("g0", [0, 0, -9.81], (3,), max_abs=1e3)[2] == -9.81
    with pytest.raises(ValueError, match=r"^g0 must have entries of magnitude <= 1000; got 1e\+308 at index \(0,\)"):
        as_float_array("g0", [1e308, 0, 0], (3,), max_abs=1e3)
    with pytest.raises(ValueError, match=r"^s must have magnitude <= 10; got -11"):
        as_finite_scalar("s", -11, max_abs=10)


def test_scale_bounds_keep_products_of_three_normal_and_finite():
    # the rationale of SCALE_MIN/SCALE_MAX, checked against float64's own limits
    tiny = np.finfo(float).tiny              # smallest normal float64
    assert SCALE_MIN**3 >= tiny and SCALE_MAX**3 < FLOAT_MAX
    # the hazard: a subnormal length squares to 0 and a ratio becomes NaN
    with np.errstate(all="ignore"):
        b = 5e-324
        assert b * b == 0.0 and math.isnan(np.float64(b * b) / np.float64(b * b))


@pytest.mark.parametrize("name, value, unit, pattern", [
    ("Geometry.b", 5e-324, "m", r"^Geometry\.b must be between 1e-100 and 1e\+100 m \(short side\).*got 5e-324$"),
    ("Geometry.gamma", 1e-300, "rad", r"^Geometry\.gamma must be between .* rad .*got 1e-300$"),
    ("Geometry.b", 1e308, "m", r"^Geometry\.b must be between .*got 1e\+308$"),
    ("Geometry.b", -1.0, "m", r"^Geometry\.b must be > 0 m \(short side\); got -1\.0$"),
    ("Geometry.b", 0.0, "m", r"^Geometry\.b must be > 0 m"),
    ("Geometry.b", 10**400, "m", r"^Geometry\.b is too large for float64"),
    ("Geometry.b", "x", "m", r"^Geometry\.b must be a real number; got 'x'$"),
])
def test_as_scale_names_the_argument(name, value, unit, pattern):
    with _no_warnings(), pytest.raises(ValueError, match=pattern):
        as_scale(name, value, unit=unit, what="short side")


def test_as_scale_accepts_the_dvrk_geometry():
    assert as_scale("Geometry.b", 0.15, unit="m") == 0.15
    assert as_scale("Geometry.gamma", 0.2706, unit="rad") == 0.2706


def test_finite_result_names_the_largest_input_first():
    with np.errstate(all="ignore"):
        g0 = np.array([1e308, 0.0, 0.0])
        tau = g0 * 10.0                                  # what a gravity term does with it
    with _no_warnings(), pytest.raises(ValueError) as info:
        finite_result("PSM.rnea", tau, q=[0, 0, 0.1], qd=np.zeros(3), qdd=np.zeros(3), g0=g0)
    msg = str(info.value)
    assert msg.startswith("PSM.rnea overflowed float64 (non-finite result (entry (0,) is inf)) for max |g0| = 1e+308")
    assert msg.index("|g0|") < msg.index("|q|") and "\n" not in msg
    ok = np.ones(3)
    assert finite_result("x", ok, q=[1e308]) is ok
    sym = np.array([object()], dtype=object)
    assert finite_result("x", sym) is sym                # symbolic results are not checked


# ==== class 2: structure of a parameter file ======================================================
def _nested(depth: int, fmt: str) -> str:
    """A document whose deepest container is at ``depth`` (the top table counts as 1)."""
    inner = "[" * (depth - 1) + "]" * (depth - 1)
    return f'{{"a": {inner}}}' if fmt == "json" else f"a = {inner}\n"


@pytest.mark.parametrize("fmt", ["json", "toml"])
def test_deep_nesting_is_refused_at_the_limit_not_a_recursion_error(tmp_path, fmt):
    path = tmp_path / f"arm.{fmt}"
    path.write_text(_nested(MAX_DEPTH, fmt))
    assert load_document(path)["a"] is not None          # exactly at the limit: accepted
    path.write_text(_nested(MAX_DEPTH + 1, fmt))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: a(\[0\])*: nested more than {MAX_DEPTH} levels deep; "
                                         "set the environment variable DVRK_MODEL_MAX_PARAMS_DEPTH"):
        load_document(path)
    path.write_text(("[" * 100_000) if fmt == "json" else "a = " + "[" * 100_000)
    with pytest.raises(ValueError, match=rf"nested more than {MAX_DEPTH} levels deep"):
        load_document(path)


def test_the_hazard_of_deep_nesting_is_real():
    with pytest.raises(RecursionError):
        json.loads("[" * 100_000)


def test_toml_dotted_keys_nest_too():
    with pytest.raises(ValueError, match=r"nested more than 32 levels deep"):
        loads_document("a." * 40 + "b = 1\n", "toml")


def test_depth_limit_follows_its_environment_variable(tmp_path, monkeypatch):
    path = tmp_path / "arm.json"
    path.write_text(_nested(MAX_DEPTH + 5, "json"))
    monkeypatch.setenv("DVRK_MODEL_MAX_PARAMS_DEPTH", str(MAX_DEPTH + 5))
    assert isinstance(load_document(path), dict)


def test_duplicate_json_keys_are_refused_naming_the_key(tmp_path):
    path = tmp_path / "arm.json"
    path.write_text('{"geometry": {"b": -1.0, "b": 0.2}}')
    assert json.loads(path.read_text()) == {"geometry": {"b": 0.2}}     # the hazard: the last one wins silently
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: geometry\.b: duplicate key"):
        load_document(path)
    path.write_text('{"links": [{}, {"mass": 1, "mass": 1}]}')
    with pytest.raises(ValueError, match=r"links\[1\]\.mass: duplicate key"):
        load_document(path)


def test_duplicate_toml_keys_are_refused_by_tomllib(tmp_path):
    path = tmp_path / "arm.toml"
    for text in ("[geometry]\nb = -1.0\nb = 0.2\n", "[geometry]\nb = 1\n[geometry]\ne = 1\n", "a = 1\na.b = 2\n"):
        path.write_text(text)
        with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: malformed TOML: Cannot (overwrite|declare)"):
            load_document(path)


@pytest.mark.parametrize("fmt, text, pattern", [
    ("toml", "[geometry]\nb = 1" + "0" * 400 + "\n", r"geometry\.b: an integer of 401 digits is too large for a float64"),
    ("json", '{"geometry": {"b": 1' + "0" * 400 + "}}", r"geometry\.b: an integer of 401 digits is too large"),
    ("json", '{"g0": [1e400, 0, 0]}', r"g0\[0\]: must be finite .*; got inf"),
    ("json", '{"g0": [0, NaN, 0]}', r"g0\[1\]: must be finite .*; got nan"),
    ("json", '{"g0": [0, 0, -Infinity]}', r"g0\[2\]: must be finite .*; got -inf"),
    ("toml", "g0 = [0.0, inf, 0.0]\n", r"g0\[1\]: must be finite"),
    ("toml", "b = 1" + "0" * 5000 + "\n", r"malformed TOML: Exceeds the limit \(4300 digits\)"),
    ("json", "[1, 2]", r"must hold a table \(a JSON object\) at the top level; got list"),
    ("json", "{not json", r"malformed JSON: Expecting property name"),
    ("toml", "[geometry\n", r"malformed TOML"),
])
def test_numbers_and_shapes_that_cannot_be_read(tmp_path, fmt, text, pattern):
    path = tmp_path / f"arm.{fmt}"
    path.write_text(text)
    with _no_warnings(), pytest.raises(ValueError, match=pattern) as info:
        load_document(path)
    assert str(info.value).startswith(f"{path}: ") and "\n" not in str(info.value)


def test_loader_raises_the_class_it_is_given(tmp_path):
    class ParamsLikeError(ValueError):
        pass

    path = tmp_path / "arm.yaml"
    path.write_text("b: 1")
    with pytest.raises(ParamsLikeError, match=r"must end in \.toml or \.json; got '\.yaml'"):
        load_document(path, error=ParamsLikeError)
    with pytest.raises(ParamsLikeError, match=r"no such file \(cannot read parameter file\)"):
        load_document(tmp_path / "missing.toml", error=ParamsLikeError)


def test_loader_reads_valid_documents_exactly(tmp_path):
    doc = {"description": "arm ü", "g0": [-9.81, 0.0, 0.0], "geometry": {"b": 0.2, "gamma": 0.27},
           "links": [{"mass": 1.5, "inertia": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}]}
    (tmp_path / "a.json").write_text(json.dumps(doc), encoding="utf-8")
    assert load_document(tmp_path / "a.json") == doc
    (tmp_path / "b.toml").write_bytes("\ufeff".encode() + _toml(doc).encode())    # with a byte-order mark
    assert load_document(tmp_path / "b.toml") == doc


# ==== class 3: size limits =========================================================================
def test_parameter_file_size_limit_and_how_to_change_it(tmp_path, monkeypatch):
    path = tmp_path / "arm.toml"
    path.write_text("# " + "x" * (MiB - 3) + "\n")            # exactly 1 MiB: accepted
    assert path.stat().st_size == MiB and load_document(path) == {}
    path.write_text("# " + "x" * (MiB - 2) + "\n")            # 1 MiB + 1 byte: refused
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: parameter file is larger than the limit of 1 MiB; "
                                         "set the environment variable DVRK_MODEL_MAX_PARAMS_BYTES to raise it$"):
        load_document(path)
    monkeypatch.setenv("DVRK_MODEL_MAX_PARAMS_BYTES", str(2 * MiB))
    assert load_document(path) == {}


def test_dev_zero_is_refused_at_the_limit():
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    with pytest.raises(ValueError, match=r"^/dev/zero: URDF is larger than the limit of 1000 bytes$"):
        read_text_limited("/dev/zero", 1000, what="URDF")
    with pytest.raises(ValueError, match=r"URDF is larger than the limit of 8 MiB; set the environment variable "
                                         r"DVRK_MODEL_MAX_URDF_BYTES"):
        read_text_limited("/dev/zero", "urdf_bytes", what="URDF")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_a_fifo_without_writer_does_not_block(tmp_path):
    fifo = tmp_path / "in.urdf"
    os.mkfifo(fifo)
    assert read_text_limited(fifo, 100) == ""          # returns at once (a blocking open would hang here)


def test_reading_errors_are_one_line_naming_the_file(tmp_path):
    with pytest.raises(ValueError, match=rf"^{re.escape(str(tmp_path))}: cannot read URDF \(Is a directory\)$"):
        read_text_limited(tmp_path, 100, what="URDF")
    bad = tmp_path / "latin1.urdf"
    bad.write_bytes(b"<robot name='\xe9'/>")
    with pytest.raises(ValueError, match=r"latin1\.urdf: cannot read URDF: not UTF-8 text \(byte 0xe9 at offset 13\)$"):
        read_text_limited(bad, 100, what="URDF")
    assert read_bytes_limited(bad, 100) == b"<robot name='\xe9'/>"


def test_limit_messages_say_the_limit_and_how_to_change_it(monkeypatch):
    assert limit("--samples", 10, 100) == 10
    with pytest.raises(ValueError, match=r"^--duration = 1000000000 exceeds the limit of 3600 \(simulated time\); do X$"):
        limit("--duration", 1e9, 3600, "do X", what="simulated time")
    with pytest.raises(ValueError, match=r"^n = an integer of 401 digits exceeds the limit of 5$"):
        limit("n", 10**400, 5)
    with pytest.raises(ValueError, match=r"^--samples = 1000000000 exceeds the limit of 100000 .*DVRK_MODEL_MAX_SAMPLES"):
        check_limit("samples", 10**9, "--samples")
    monkeypatch.setenv("DVRK_MODEL_MAX_SAMPLES", "2e9")
    assert limit_value("samples") == 2_000_000_000 and check_limit("samples", 10**9, "--samples") == 10**9
    for bad in ("many", "-1", "0", "nan", "inf"):
        monkeypatch.setenv("DVRK_MODEL_MAX_SAMPLES", bad)
        with pytest.raises(ValueError, match=rf"^environment variable DVRK_MODEL_MAX_SAMPLES must be a number > 0 "
                                             rf"\(states\); got '{bad}'$"):
            limit_value("samples")


def test_limits_table_lists_every_limit():
    table = limits_table()
    lines = table.splitlines()
    assert len(lines) == 2 + len(LIMITS)
    for lim in LIMITS.values():
        assert f"`{lim.env}`" in table and lim.what in table


def test_readme_has_the_limits_table():
    assert limits_table() in (ROOT / "README.md").read_text(encoding="utf-8")


# ==== class 4: interrupts, broken pipes, internal errors, sets of files ============================
def _fake_main(behaviour):
    def main(argv=None):
        return behaviour()
    main.__module__ = "dvrk_model.fake"
    return main


def _raise(exc):
    def f():
        raise exc
    return f


@pytest.mark.parametrize("behaviour, code, line", [
    (lambda: 0, EXIT_OK, None),
    (lambda: None, EXIT_OK, None),
    (lambda: 1, EXIT_FAILED, None),
    (_raise(SystemExit(2)), EXIT_BAD_INPUT, None),
    (_raise(ValueError("q must be finite\nInjected: fake line")), EXIT_BAD_INPUT,
     r"python -m dvrk_model.fake: error: q must be finite\\nInjected: fake line"),
    (_raise(FileNotFoundError(2, "No such file or directory", "x.toml")), EXIT_BAD_INPUT,
     r"python -m dvrk_model.fake: error: \[Errno 2\] No such file or directory: 'x.toml'"),
    (_raise(MemoryError()), EXIT_BAD_INPUT, r".*: error: out of memory \(the request is too large; see the input limits in README\)"),
    (_raise(KeyboardInterrupt()), EXIT_INTERRUPTED, r"python -m dvrk_model.fake: interrupted"),
    (_raise(RuntimeError("boom")), EXIT_INTERNAL,
     r"python -m dvrk_model.fake: internal error: RuntimeError: boom \(a bug in dvrk_model, please report it; exit code 3\)"),
    (_raise(RecursionError("deep")), EXIT_INTERNAL, r".*: internal error: RecursionError: deep \(a bug in dvrk_model, please report it; exit code 3\)"),
    (_raise(ModuleNotFoundError("No module named 'pinocchio'", name="pinocchio")), EXIT_BAD_INPUT,
     r".*: error: this command needs the Python package 'pin' \(pip install pin\)"),
    (_raise(MissingDependency("check needs the Python package 'mujoco'", name="mujoco")), EXIT_BAD_INPUT,
     r".*: error: check needs the Python package 'mujoco'"),
])
def test_run_main_exit_codes_and_one_line(behaviour, code, line, capsys):
    assert run_main(_fake_main(behaviour), []) == code
    err = capsys.readouterr().err
    if line is None:
        assert err == ""
    else:
        assert re.fullmatch(line, _one_line(err)), err


def test_exit_codes_are_distinct():
    codes = (EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_BROKEN_PIPE)
    assert codes == (0, 1, 2, 3, 130, 141)


def test_run_main_holds_warnings_back_until_success(capsys):
    def warns_then(result):
        def main(argv=None):
            warnings.warn("something odd", RuntimeWarning)
            np.float64(1e308) * 10                     # a numpy overflow: silenced by run_main
            if isinstance(result, BaseException):
                raise result
            return result
        return main

    assert run_main(warns_then(ValueError("bad --x")), [], prog="p") == EXIT_BAD_INPUT
    assert capsys.readouterr().err == "p: error: bad --x\n"         # the error is the only line
    assert run_main(warns_then(0), [], prog="p") == EXIT_OK
    assert capsys.readouterr().err == "p: warning: RuntimeWarning: something odd\n"


_RUN_MAIN_SCRIPT = """
    import sys, time
    from dvrk_model._cli import run_main
    def main(argv):
        if argv[0] == "sleep":
            print("ready", file=sys.stderr, flush=True)
            time.sleep(SUBPROCESS_TIMEOUT)
        if argv[0] == "flood":
            for _ in range(200000):
                print("x" * 100)
        if argv[0] == "small":            # fits in the buffer: EPIPE comes only when it is flushed
            sys.stdin.readline()
            print("x" * 100)
        return 0
    sys.exit(run_main(main, sys.argv[1:], prog="p"))
""".replace("SUBPROCESS_TIMEOUT", str(SUBPROCESS_TIMEOUT))


def test_ctrl_c_exits_130_with_one_line():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([PYTHON, "-c", textwrap.dedent(_RUN_MAIN_SCRIPT), "sleep"], stderr=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    try:
        assert proc.stderr.readline() == "ready\n"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=SUBPROCESS_TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == EXIT_INTERRUPTED and _one_line(err) == "p: interrupted"


def test_broken_pipe_exits_quietly():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([PYTHON, "-c", textwrap.dedent(_RUN_MAIN_SCRIPT), "flood"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, env=env)
    try:
        assert proc.stdout.read(1) == b"x"             # like `| head -c1`
        proc.stdout.close()
        err = proc.stderr.read()
        proc.wait(timeout=SUBPROCESS_TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == EXIT_BROKEN_PIPE and err == b""


def test_broken_pipe_at_the_final_flush_exits_quietly():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("PYTHONUNBUFFERED", None)                  # stdout block-buffered, as for most users
    proc = subprocess.Popen([PYTHON, "-c", textwrap.dedent(_RUN_MAIN_SCRIPT), "small"], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT, env=env)
    try:
        proc.stdout.close()                            # the reader is gone before anything is written
        proc.stdin.write(b"go\n")
        proc.stdin.close()
        err = proc.stderr.read()
        proc.wait(timeout=SUBPROCESS_TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == EXIT_BROKEN_PIPE and err == b"", err


def _interrupting(real):
    """``real`` that sends SIGINT to this process just after doing its work (before returning)."""
    def f(*args, **kwargs):
        out = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)
        return out
    return f


@pytest.mark.skipif(not MAIN_THREAD, reason="SIGINT reaches the main thread only")
def test_the_hazard_of_sigint_inside_mkstemp_is_real(tmp_path):
    # control: without sigint_deferred a Ctrl-C right after mkstemp loses the temporary's name
    with pytest.raises(KeyboardInterrupt):
        _interrupting(tempfile.mkstemp)(dir=tmp_path)
    assert len(list(tmp_path.iterdir())) == 1


@pytest.mark.skipif(not MAIN_THREAD, reason="SIGINT reaches the main thread only")
def test_sigint_inside_temporary_creation_leaves_nothing(tmp_path, monkeypatch):
    dest = tmp_path / "out.txt"
    dest.write_text("old")
    monkeypatch.setattr(tempfile, "mkstemp", _interrupting(tempfile.mkstemp))
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(dest, "new")
    with pytest.raises(KeyboardInterrupt):
        atomic_write_files({dest: "new", tmp_path / "b.txt": "b"})
    assert dest.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


@pytest.mark.skipif(not MAIN_THREAD, reason="SIGINT reaches the main thread only")
def test_sigint_deferred_delivers_after_the_block():
    events = []
    before = signal.getsignal(signal.SIGINT)     # Python's, or dvrk_model._signals' (which behaves as Python's here)
    with pytest.raises(KeyboardInterrupt), sigint_deferred():
        os.kill(os.getpid(), signal.SIGINT)
        events.append("block finished")
    assert events == ["block finished"] and signal.getsignal(signal.SIGINT) is before


def _set(tmp_path, names=("psm_dynamics.py", "psm_dynamics.c", "psm_dynamics.h")):
    return [tmp_path / n for n in names]


def _contents(paths):
    return [p.read_text() if p.exists() else None for p in paths]


@pytest.mark.parametrize("fail_at", [0, 1, 2])
@pytest.mark.parametrize("exc", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_set_of_files_is_replaced_as_a_whole_or_not_at_all(tmp_path, monkeypatch, fail_at, exc):
    paths = _set(tmp_path)
    for p in paths[:2]:                                   # the third file does not exist yet
        p.write_text(f"old {p.name}")
    before = _contents(paths)
    real_replace, calls, failed = os.replace, [], []

    def replace(src, dst):
        if not failed and len(calls) == fail_at:     # fail once, at the fail_at-th replacement
            failed.append(dst)
            raise exc
        if not failed:
            calls.append(dst)
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(type(exc)):
        atomic_write_files({p: f"new {p.name}" for p in paths})
    monkeypatch.undo()
    assert _contents(paths) == before                      # every file as it was (the new one absent)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths[:2])   # no temp, no backup
    assert len(calls) == fail_at


@pytest.mark.skipif(not MAIN_THREAD, reason="SIGINT reaches the main thread only")
def test_ctrl_c_between_replacements_completes_the_set_then_interrupts(tmp_path, monkeypatch):
    paths = _set(tmp_path)
    for p in paths:
        p.write_text("old")
    monkeypatch.setattr(os, "replace", _interrupting(os.replace))
    with pytest.raises(KeyboardInterrupt):
        atomic_write_files({p: "new" for p in paths})
    monkeypatch.undo()
    assert _contents(paths) == ["new"] * 3 and len(list(tmp_path.iterdir())) == 3


def test_a_set_of_files_written(tmp_path):
    paths = _set(tmp_path)
    paths[0].write_text("old")
    os.chmod(paths[0], 0o640)
    out = atomic_write_files({paths[0]: "a\n", paths[1]: b"\x00\x01", paths[2]: "c\n"})
    assert out == paths and paths[0].read_text() == "a\n" and paths[1].read_bytes() == b"\x00\x01"
    assert stat.S_IMODE(paths[0].stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)
    with pytest.raises(ValueError, match="are the same file"):
        atomic_write_files({paths[0]: "x", f"{tmp_path}/./{paths[0].name}": "y"})
    with pytest.raises(ValueError, match="is the input file"):
        atomic_write_files({paths[0]: "x", paths[1]: "y"}, inputs=[paths[1]])
    assert paths[0].read_text() == "a\n"


def test_a_failure_while_writing_the_temporaries_changes_nothing(tmp_path):
    paths = _set(tmp_path)
    paths[0].write_text("old")
    with pytest.raises(TypeError):
        atomic_write_files({paths[0]: "new", paths[1]: 12345})   # not str/bytes: fails before any replace
    assert paths[0].read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == [paths[0].name]


# ==== class 5: data loss on output ===================================================================
def test_output_that_is_an_input_is_refused(tmp_path, monkeypatch):
    params = tmp_path / "same.toml"
    params.write_text("[geometry]\nb = 0.2\n")
    link = tmp_path / "link.toml"
    link.symlink_to(params)
    hard = tmp_path / "hard.toml"
    os.link(params, hard)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    for out in (params, "same.toml", "./same.toml", link, hard, tmp_path / "sub" / ".." / "same.toml"):
        with pytest.raises(ValueError, match=r"is the input file .*refusing to overwrite an input"):
            atomic_write_text(out, "<robot/>", inputs=[None, params])
    assert params.read_text() == "[geometry]\nb = 0.2\n"
    assert atomic_write_text(tmp_path / "other.urdf", "<robot/>", inputs=[params]).read_text() == "<robot/>"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_fifo_output_is_refused_and_left_alone(tmp_path):
    fifo = tmp_path / "out.urdf"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match=r"exists and is a FIFO, not a regular file; refusing to replace it"):
        atomic_write_text(fifo, "x")
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and sorted(p.name for p in tmp_path.iterdir()) == ["out.urdf"]


@pytest.mark.parametrize("device", ["/dev/null", "/dev/zero"])
def test_device_output_is_refused(device):
    if not os.path.exists(device):
        pytest.skip(f"no {device}")
    # only the check is called: if it were wrong, a write as root would replace the device
    with pytest.raises(ValueError, match=r"exists and is a character device, not a regular file"):
        check_output_path(device)


def test_a_250_character_file_name_can_be_written(tmp_path):
    name = "a" * 246 + ".txt"
    assert len(name) == 250
    path = atomic_write_text(tmp_path / name, "x")
    assert path.read_text() == "x" and sorted(p.name for p in tmp_path.iterdir()) == [name]
    # control: the old temporary name (".NAME." + 8 random + ".tmp") is longer than the 255-byte limit
    with pytest.raises(OSError):
        os.open(tmp_path / f".{name}.abcdefgh.tmp", os.O_CREAT | os.O_WRONLY, 0o600)


def test_symlinks_are_written_through(tmp_path):
    target = tmp_path / "real.urdf"
    target.write_text("old")
    link = tmp_path / "link.urdf"
    link.symlink_to(target.name)
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == target.name and target.read_text() == "new"
    dangling = tmp_path / "dangling.urdf"
    dangling.symlink_to("created.urdf")
    atomic_write_text(dangling, "made")
    assert dangling.is_symlink() and (tmp_path / "created.urdf").read_text() == "made"


def test_permissions_are_kept_or_follow_the_umask(tmp_path):
    kept = tmp_path / "kept.txt"
    kept.write_text("old")
    os.chmod(kept, 0o600)
    atomic_write_text(kept, "new")
    assert stat.S_IMODE(kept.stat().st_mode) == 0o600 and kept.read_text() == "new"
    old = os.umask(0o027)
    try:
        fresh = atomic_write_text(tmp_path / "fresh.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o640


def test_bad_destinations_are_one_line(tmp_path):
    with pytest.raises(ValueError, match=r"is a directory; give a file name"):
        atomic_write_text(tmp_path, "x")
    with pytest.raises(ValueError, match=rf"^output folder {re.escape(str(tmp_path / 'no'))} does not exist$"):
        atomic_write_text(tmp_path / "no" / "such.txt", "x")
    with pytest.raises(ValueError, match=r"^output folder 'a\\nb' does not exist$"):
        check_output_path("a\nb/x.txt")
    with pytest.raises(ValueError, match="output path is empty"):
        check_output_path("")
    with pytest.raises(ValueError, match="mode must be 'w' or 'wb'"), atomic_open(tmp_path / "b", "a"):
        pass


# ==== class 6: messages — quoting and one line ======================================================
@pytest.mark.parametrize("text, shown", [
    ("arm.toml", "arm.toml"), ("/tmp/my arm.toml", "/tmp/my arm.toml"), ("link1", "link1"),
    ("a\nb", "'a\\nb'"), ("evil&#10;", "evil&#10;"), ("x\u202eyz", "'x\\u202eyz'"), ("", "''"), (" x", "' x'"),
    ("it's", '"it\'s"'), ("\x1b[31mred", "'\\x1b[31mred'"),
])
def test_quote(text, shown):
    assert quote(text) == shown and "\n" not in quote(text)


def test_one_line_and_brief():
    assert one_line("a\nb\r\nc\u2028d") == "a\\nb\\r\\nc\\u2028d" and len(one_line("a\nb").splitlines()) == 1
    assert len(brief(list(range(10**6)))) < 120 and len(brief([[[[[[1]]]]]])) < 40
    deep: list = []
    for _ in range(10_000):
        deep = [deep]
    assert brief(deep).startswith("[[[")                # no RecursionError


def test_keys_with_line_breaks_cannot_forge_message_lines(tmp_path):
    path = tmp_path / "evil\nname.json"
    path.write_text('{"geometry": {"b\\nInjected: line": 1, "b\\nInjected: line": 2}}')
    with pytest.raises(ValueError) as info:
        load_document(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(repr(str(path)) + ": geometry['b\\nInjected: line']: duplicate key")
    assert key_path(("links", 0, "mass")) == "links[0].mass" and key_path(()) == "(top level)"


def test_one_line_parser_errors_are_one_line(capsys):
    def joint(text):
        raise argparse.ArgumentTypeError(f"no joint {text}")      # a raw user string in the message

    p = OneLineParser(prog="p")
    p.add_argument("--joint", type=joint)
    with pytest.raises(SystemExit) as info:
        p.parse_args(["--joint", "x\nInjected: line"])
    assert info.value.code == 2
    assert _one_line(capsys.readouterr().err) == "p: error: argument --joint: no joint x\\nInjected: line (see --help)"


# ==== class 10: negative numbers in e-notation =======================================================
@pytest.mark.parametrize("argv, expected", [
    (["--qbar0", "-1e-3", "0", "0.1"], [-1e-3, 0.0, 0.1]),
    (["--qbar0", "-1E+2", "-.5", "-7."], [-100.0, -0.5, -7.0]),
    (["--qbar0", "-0", "-1.5e-300", "-3"], [0.0, -1.5e-300, -3.0]),
    (["--qbar0=-1e-3", "0", "0"], None),               # "=" form: one value only, refused by nargs
])
def test_negative_numbers_are_values(argv, expected, capsys):
    p = OneLineParser(prog="p")
    p.add_argument("--qbar0", type=finite_float, nargs=3)
    if expected is None:
        with pytest.raises(SystemExit):
            p.parse_args(argv)
        _one_line(capsys.readouterr().err)
        return
    assert p.parse_args(argv).qbar0 == expected
    stock = argparse.ArgumentParser(prog="p", exit_on_error=False)
    stock.add_argument("--qbar0", type=float, nargs=3)
    with pytest.raises((SystemExit, argparse.ArgumentError)), contextlib.redirect_stderr(io.StringIO()):
        stock.parse_args(argv)                          # control: stock argparse refuses -1e-3 as a value


def test_minus_inf_is_refused_by_name(capsys):
    p = OneLineParser(prog="p")
    p.add_argument("--g0", type=finite_float, nargs=3)
    with pytest.raises(SystemExit):
        p.parse_args(["--g0", "0", "0", "-inf"])
    assert _one_line(capsys.readouterr().err) == "p: error: argument --g0: must be finite; got '-inf' (see --help)"


class _Parsed(BaseException):
    """Raised by the patched parse_args once the arguments were accepted: stops main there."""

    def __init__(self, namespace, parser):
        super().__init__()
        self.namespace, self.parser = namespace, parser


@contextlib.contextmanager
def _parse_only(monkeypatch):
    real = OneLineParser.parse_args

    def parse_args(self, args=None, namespace=None):
        raise _Parsed(real(self, args, namespace), self)

    monkeypatch.setattr(OneLineParser, "parse_args", parse_args)
    yield


def _command_modules(*names: str) -> list[str]:
    """The commands that exist in this tree (``estimate`` and the ``mujoco`` package arrive with other work)."""
    import importlib.util

    found = []
    for name in names:
        try:
            if importlib.util.find_spec(name) is not None and hasattr(importlib.import_module(name), "main"):
                found.append(name)
        except ImportError:      # an optional dependency of the command is missing: its own test says so
            pass
    return found


CLI_MODULES = _command_modules("dvrk_model.check", "dvrk_model.urdf", "dvrk_model.simulate", "dvrk_model.codegen",
                               "dvrk_model.symbolic", "dvrk_model.draw", "dvrk_model.robots", "dvrk_model.identify",
                               "dvrk_model.mjcf", "dvrk_model.estimate")
FUZZ_EXAMPLES = 25          # per command in the default run; the slow run draws SLOW_FUZZ_EXAMPLES
SLOW_FUZZ_EXAMPLES = 400


def _parse(module: str, argv: list[str]):
    """``("parsed", namespace)`` or ``("exit", code)`` with captured (stdout, stderr); no work is done."""
    main = importlib.import_module(module).main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
            result = ("exit", rc)
        except _Parsed as parsed:
            result = ("parsed", parsed.namespace)
        except SystemExit as exc:
            result = ("exit", exc.code)
    return result, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("module, argv, key, expected", [
    ("dvrk_model.simulate", ["--qbar0", "-1e-3", "0", "0.1"], "qbar0", [-1e-3, 0.0, 0.1]),
    ("dvrk_model.simulate", ["--g0", "-9.81e0", "-1E-3", "0"], "g0", [-9.81, -1e-3, 0.0]),
    ("dvrk_model.draw", ["-o", "x.png", "--qbar", "-1e-1", "-2.5e-2", "1e-1"], "qbar", [-0.1, -0.025, 0.1]),
])
def test_the_commands_read_negative_e_notation(module, argv, key, expected, monkeypatch):
    with _parse_only(monkeypatch):
        (kind, value), _, err = _parse(module, argv)
    assert kind == "parsed", err
    assert getattr(value, key) == expected


# ==== class 11: missing dependencies ===================================================================
@pytest.mark.parametrize("module, extra, message", [
    ("pinocchio", None, "dvrk_model.check needs the Python package 'pin' (pip install pin)"),
    ("mujoco", None, "dvrk_model.check needs the Python package 'mujoco' (pip install 'dvrk-model[sim]')"),
    ("cvxpy", None, "dvrk_model.check needs the Python package 'cvxpy' (pip install 'dvrk-model[identify]')"),
    ("example_robot_data", None,
     "dvrk_model.check needs the Python package 'example-robot-data' (pip install 'dvrk-model[robots]')"),
    ("tomli", None, "dvrk_model.check needs the Python package 'tomli' (pip install tomli)"),
    ("clarabel", "identify", "dvrk_model.check needs the Python package 'clarabel' (pip install 'dvrk-model[identify]')"),
])
def test_require_names_the_package_and_how_to_install_it(module, extra, message, monkeypatch):
    monkeypatch.setitem(sys.modules, module, None)       # makes `import module` fail as if not installed
    with pytest.raises(MissingDependency) as info:
        require(module, extra, purpose="dvrk_model.check")
    assert str(info.value) == message
    assert isinstance(info.value, ImportError) and isinstance(info.value, ValueError)


def test_require_reports_a_missing_dependency_of_a_dependency(tmp_path, monkeypatch):
    (tmp_path / "hardening_fake_exporter.py").write_text("import mujoco\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingDependency, match=r"^x needs 'hardening_fake_exporter', which cannot be imported: it "
                                                 r"needs the Python package 'mujoco' \(pip install 'dvrk-model\[sim\]'\)$"):
        require("hardening_fake_exporter", purpose="x")


def test_run_main_names_the_module_run_with_dash_m(tmp_path):
    (tmp_path / "hardening_fake_cli.py").write_text(textwrap.dedent("""
        from dvrk_model._cli import run_main
        def main(argv=None):
            raise ValueError("--x must be > 0; got -1")
        if __name__ == "__main__":
            raise SystemExit(run_main(main))
    """))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    proc = subprocess.run([PYTHON, "-m", "hardening_fake_cli"], capture_output=True, text=True, check=False,
                          timeout=SUBPROCESS_TIMEOUT, cwd=tmp_path, env=env)
    assert proc.returncode == EXIT_BAD_INPUT
    assert _one_line(proc.stderr) == "python -m hardening_fake_cli: error: --x must be > 0; got -1"


def test_a_command_without_its_dependency_exits_2_with_one_line():
    proc = _run("""
        import sys
        sys.modules["pinocchio"] = None            # as if pin were not installed
        from dvrk_model._cli import require, run_main
        def main(argv):
            require("pinocchio", purpose="python -m dvrk_model.check")
        sys.exit(run_main(main, [], prog="python -m dvrk_model.check"))
    """)
    assert proc.returncode == EXIT_BAD_INPUT
    assert _one_line(proc.stderr) == ("python -m dvrk_model.check: error: python -m dvrk_model.check needs the "
                                      "Python package 'pin' (pip install pin)")


# ==== property-based: the loader and every command's parser =======================================
def _depth(x) -> int:
    """Nesting depth of containers (an independent, recursive count; the top table is 1)."""
    if isinstance(x, dict):
        return 1 + max((_depth(v) for v in x.values()), default=0)
    if isinstance(x, list):
        return 1 + max((_depth(v) for v in x), default=0)
    return 0


def _numbers_ok(x) -> bool:
    if isinstance(x, dict):
        return all(_numbers_ok(v) for v in x.values())
    if isinstance(x, list):
        return all(_numbers_ok(v) for v in x)
    if isinstance(x, bool):
        return True
    if isinstance(x, int):
        return abs(x) <= FLOAT_MAX
    if isinstance(x, float):
        return math.isfinite(x)
    return True


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, str)):
        return _toml_str(v) if isinstance(v, str) else str(v)
    if isinstance(v, float):
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(repr(v), repr(v))
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_toml_str(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _toml_str(s: str) -> str:
    # a TOML basic string: JSON's escapes are TOML's, except that TOML also needs DEL escaped
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml(doc: dict) -> str:
    """A TOML document with the same content as ``doc`` (inline tables and arrays)."""
    return "".join(f"{_toml_str(k)} = {_toml_value(v)}\n" for k, v in doc.items())


_scalars = st.one_of(st.booleans(), st.integers(min_value=-(10**400), max_value=10**400), st.floats(),
                     st.text(max_size=8))
_values = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                         st.dictionaries(st.text(max_size=5), inner, max_size=3)),
                       max_leaves=40)
_deep = st.integers(min_value=MAX_DEPTH - 2, max_value=MAX_DEPTH + 3).map(lambda d: {"a": _nest(d - 1)})


def _nest(d: int):
    x: object = 1.0
    for i in range(d):
        x = [x] if i % 2 else {"k": x}
    return x


FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                        HealthCheck.too_slow])


@FAST
@given(data=st.binary(max_size=300), fmt=st.sampled_from(["toml", "json"]))
def test_random_bytes_give_a_table_or_one_value_error(tmp_path, data, fmt):
    path = tmp_path / f"arm.{fmt}"
    path.write_bytes(data)
    with _no_warnings():
        try:
            doc = load_document(path)
        except ValueError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(f"{path}: ")
        else:
            assert isinstance(doc, dict)


@FAST
@given(doc=st.one_of(st.dictionaries(st.text(max_size=5), _values, max_size=4), _values, _deep),
       fmt=st.sampled_from(["toml", "json"]))
def test_random_documents_are_read_exactly_or_refused_for_a_stated_reason(doc, fmt):
    if fmt == "toml" and not isinstance(doc, dict):
        doc = {"x": doc}                           # a TOML document is always a table
    text = _toml(doc) if fmt == "toml" else json.dumps(doc)
    valid = isinstance(doc, dict) and _depth(doc) <= MAX_DEPTH and _numbers_ok(doc)
    with _no_warnings():
        try:
            got = loads_document(text, fmt)
        except ValueError as exc:
            msg = str(exc)
            assert "\n" not in msg
            assert not valid, (msg, doc)
        else:
            assert valid, doc
            assert json.dumps(got, sort_keys=True) == json.dumps(doc, sort_keys=True)


_WORDS = st.one_of(st.sampled_from(["-1e-3", "1e999", "-inf", "nan", "0", "-0", "1", "-5", "1e308", "10" * 30,
                                    "x.png", "--", "-", "=", "--help", "3d", "xz", "sine", "pd", "ctc", "--quiet"]),
                   st.text(max_size=6), st.from_regex(r"-?\d{1,3}(\.\d{0,3})?([eE][-+]?\d{1,3})?", fullmatch=True))


# an argument vector each command accepts (the guard: main must stop in OneLineParser.parse_args)
VALID_ARGV = {"dvrk_model.check": [], "dvrk_model.urdf": ["-o", "x.urdf"], "dvrk_model.simulate": [],
              "dvrk_model.codegen": [], "dvrk_model.symbolic": [], "dvrk_model.draw": ["-o", "x.png"],
              "dvrk_model.robots": [], "dvrk_model.identify": ["excite", "-o", "x.csv"],
              "dvrk_model.mjcf": ["-o", "x.xml"], "dvrk_model.estimate": ["--data", "x.csv", "-o", "y.csv"]}


def _vocabulary(module: str, monkeypatch) -> list[str]:
    """Every option string and choice of the command's parsers (subcommands included)."""
    parsers: list[OneLineParser] = []
    real_init = OneLineParser.__init__

    def init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        parsers.append(self)

    monkeypatch.setattr(OneLineParser, "__init__", init)
    with _parse_only(monkeypatch):
        (kind, _), _, err = _parse(module, VALID_ARGV[module])
    monkeypatch.setattr(OneLineParser, "__init__", real_init)
    assert kind == "parsed", f"{module}: main did not stop in OneLineParser.parse_args ({err})"
    words = set()
    for parser in parsers:
        words |= set(parser._option_string_actions)
        for action in parser._actions:
            if action.choices is not None:
                words |= {c for c in action.choices if isinstance(c, str)}
    return sorted(words)


def _fuzz_argument_vectors(module, monkeypatch, tmp_path, examples: int) -> None:
    monkeypatch.chdir(tmp_path)
    options = st.sampled_from(_vocabulary(module, monkeypatch))

    @settings(max_examples=examples, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
              database=None)
    @given(argv=st.lists(st.one_of(options, _WORDS), max_size=8))
    def check(argv):
        with _parse_only(monkeypatch):
            (kind, value), out, err = _parse(module, argv)
        assert "Traceback" not in err and "Traceback" not in out
        if kind == "exit":
            assert value in (0, 2), (argv, value, err)
            if value == 2:
                assert len(err.strip().splitlines()) == 1, (argv, err)

    check()
    assert list(tmp_path.iterdir()) == [], "parsing arguments wrote a file"


@pytest.mark.parametrize("module", CLI_MODULES)
def test_random_argument_vectors_exit_0_or_2_in_one_line(module, monkeypatch, tmp_path):
    """Every command's parser (subcommands, ``--arm`` and every option included: the vocabulary is read
    from the parsers) on random argument vectors: exit 0 or 2 in one line, never a traceback or a file."""
    _fuzz_argument_vectors(module, monkeypatch, tmp_path, FUZZ_EXAMPLES)


@pytest.mark.slow
@pytest.mark.parametrize("module", CLI_MODULES)
def test_many_random_argument_vectors_exit_0_or_2_in_one_line(module, monkeypatch, tmp_path):
    """The big run of the fuzz test above (slow marker)."""
    _fuzz_argument_vectors(module, monkeypatch, tmp_path, SLOW_FUZZ_EXAMPLES)


# ---- --arm, --params, --tool, --tool-length: parsed AND turned into an arm (issue 23) ------------------------
#: words of the shared model arguments: shipped arms, a bad arm file, instruments of both generations, parameter sets
_ARM_VALUES = st.sampled_from(["classic", "notes", "si", "si_cad", "no-such-arm", "bad_arm.toml",
                               "LARGE_NEEDLE_DRIVER_400006", "LARGE_NEEDLE_DRIVER_420006", "NEEDLE_DRIVER_420117",
                               "NO_SUCH_TOOL", "0.4162", "0.467", "1e300", "5e-324", "cad", "dvrk-gc", "identified",
                               "representative", "bad_params.toml"])
_ARM_FLAGS = st.sampled_from(["--arm", "--tool", "--tool-length", "--params"])
_ARM_WORDS = st.one_of(_ARM_FLAGS, _ARM_VALUES)
#: mostly well-formed model arguments (flag, value), so that most vectors reach arm_from_args
_ARM_PAIRS = st.lists(st.tuples(_ARM_FLAGS, st.one_of(_ARM_VALUES, _ARM_VALUES, _ARM_VALUES, _WORDS)), max_size=4).map(
    lambda pairs: [w for pair in pairs for w in pair])
_ARM_FILES = {"bad_arm.toml": 'name = "x"\n[[bodies]]\nname = "a\\nb"\n',
              "bad_params.toml": '[links.yaw_link]\nmass = 1e300\n"bad\\nkey" = 1\n'}
ARM_MODULES = [m for m in CLI_MODULES if m not in ("dvrk_model.codegen", "dvrk_model.robots", "dvrk_model.symbolic")]


def _fuzz_arm_arguments(module, monkeypatch, tmp_path, examples: int) -> None:
    from dvrk_model._cli import arm_from_args

    monkeypatch.chdir(tmp_path)
    for name, text in _ARM_FILES.items():
        (tmp_path / name).write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    options = st.sampled_from(_vocabulary(module, monkeypatch))
    start = VALID_ARGV[module]

    @settings(max_examples=examples, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
              database=None)
    @given(argv=st.one_of(_ARM_PAIRS, _ARM_PAIRS, _ARM_PAIRS, st.lists(st.one_of(_ARM_WORDS, options, _WORDS), max_size=6)))
    def check(argv):
        with _parse_only(monkeypatch):
            (kind, value), out, err = _parse(module, [*start, *argv])
        assert "Traceback" not in err and "Traceback" not in out
        if kind == "exit":
            assert value in (0, 2), (argv, value, err)
            if value == 2:
                assert len(err.strip().splitlines()) == 1, (argv, err)
            return
        if not hasattr(value, "arm"):          # a subcommand without the model arguments
            return
        err_io = io.StringIO()
        with contextlib.redirect_stderr(err_io), contextlib.redirect_stdout(io.StringIO()):
            code = run_main(lambda _argv: (arm_from_args(value), EXIT_OK)[1], [], prog=module)
        err = err_io.getvalue()
        assert code in (EXIT_OK, EXIT_BAD_INPUT) and "Traceback" not in err, (argv, code, err)
        if code == EXIT_BAD_INPUT:
            assert len(err.strip().splitlines()) == 1, (argv, err)

    check()
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "parsing and building the arm wrote a file"


@pytest.mark.parametrize("module", ARM_MODULES)
def test_arm_arguments_give_an_arm_or_one_line(module, monkeypatch, tmp_path):
    """Every command with ``--arm``: random model arguments (shipped and bad arms, instruments of the other
    generation, bad lengths, parameter sets, a parameter file with a 1e300 mass and a key with a newline) are
    parsed and turned into the arm (``arm_from_args``, what the command does next): an arm, or exit 2 in one line."""
    _fuzz_arm_arguments(module, monkeypatch, tmp_path, FUZZ_EXAMPLES)


@pytest.mark.slow
@pytest.mark.parametrize("module", ARM_MODULES)
def test_many_arm_arguments_give_an_arm_or_one_line(module, monkeypatch, tmp_path):
    _fuzz_arm_arguments(module, monkeypatch, tmp_path, SLOW_FUZZ_EXAMPLES)


def _fuzz_dispatcher(monkeypatch, tmp_path, examples: int) -> None:
    from dvrk_model.__main__ import COMMANDS

    monkeypatch.chdir(tmp_path)
    words = st.sampled_from(sorted(set(_vocabulary("dvrk_model.check", monkeypatch))
                                   | set(_vocabulary("dvrk_model.identify", monkeypatch))))
    commands = st.sampled_from([*COMMANDS, "nope", "-h", "--help", "", "check\nx"])

    @settings(max_examples=examples, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture],
              database=None)
    @given(command=commands, argv=st.lists(st.one_of(words, _ARM_WORDS, _WORDS), max_size=6))
    def check(command, argv):
        with _parse_only(monkeypatch):
            (kind, value), out, err = _parse("dvrk_model.__main__", [command, *argv])
        assert "Traceback" not in err and "Traceback" not in out
        if kind == "exit":
            assert value in (0, 2), (command, argv, value, err)
            if value == 2:
                assert len(err.strip().splitlines()) == 1, (command, argv, err)

    check()
    assert list(tmp_path.iterdir()) == [], "dispatching wrote a file"


def test_the_dispatcher_on_random_argument_vectors(monkeypatch, tmp_path):
    """``python -m dvrk_model <command> …`` (every command, ``arms`` included, and unknown ones): exit 0 or 2 in one
    line, or the command's own parser reached."""
    _fuzz_dispatcher(monkeypatch, tmp_path, 2 * FUZZ_EXAMPLES)


@pytest.mark.parametrize("argv", [["\r", "--arm"], ["a\nb"], ["\u202e"]])
def test_arms_quotes_the_arguments_it_refuses(argv, capsys):
    """Found by the slow fuzz: ``arms`` echoed a refused argument raw, so a carriage return or a newline in
    it split its one-line error in two."""
    import dvrk_model.__main__ as entry

    assert entry._arms(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "takes no arguments" in err, err


@pytest.mark.slow
def test_many_random_argument_vectors_of_the_dispatcher(monkeypatch, tmp_path):
    _fuzz_dispatcher(monkeypatch, tmp_path, SLOW_FUZZ_EXAMPLES)


# ==== integration: the call sites the lead adds in the other modules (remove each mark once it passes) ====
_WIRING = "issue 13 call site not yet added in the command (see the report); remove this mark once it passes"


def test_load_params_refuses_duplicate_json_keys(tmp_path):
    from dvrk_model.params import ParamsError, load_params

    path = tmp_path / "arm.json"
    path.write_text('{"geometry": {"b": -1.0, "b": 0.2}}')
    with pytest.raises(ParamsError, match=r"geometry\.b: duplicate key"):
        load_params(path)


def test_urdf_refuses_to_overwrite_its_parameter_file(tmp_path, capsys):
    from dvrk_model import urdf

    params = tmp_path / "same.toml"
    params.write_text("[geometry]\nb = 0.2\n")
    assert urdf.main(["-o", str(params), "--params", str(params)]) == EXIT_BAD_INPUT
    assert "is the input file" in _one_line(capsys.readouterr().err)
    assert params.read_text() == "[geometry]\nb = 0.2\n"


def test_check_refuses_a_urdf_beyond_the_size_limit(tmp_path, capsys):
    from dvrk_model import check

    big = tmp_path / "big.urdf"
    big.write_bytes(b" " * (int(LIMITS["urdf_bytes"].default) + 1))
    assert check.main(["--urdf", str(big), "--quiet"]) == EXIT_BAD_INPUT
    assert "larger than the limit of 8 MiB" in _one_line(capsys.readouterr().err)


def test_check_json_into_a_closed_pipe_exits_quietly():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("PYTHONUNBUFFERED", None)
    proc = subprocess.Popen([PYTHON, "-m", "dvrk_model.check", "--json", "--samples", "1", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT, env=env)
    try:
        proc.stdout.close()                            # `| head -c0`: the reader is gone
        err = proc.stderr.read()
        proc.wait(timeout=SUBPROCESS_TIMEOUT)
    finally:
        proc.kill()
    assert proc.returncode == EXIT_BROKEN_PIPE and err == b"", err


# ==== class 8: stiff requests are refused up front, not left to hang ============================
@pytest.mark.parametrize("argv", [
    ["--controller", "pd", "--kp", "1e12", "1e12", "1e12", "--duration", "0.1"],
    ["--controller", "ctc", "--omega", "1e8", "--duration", "0.1"],
])
def test_stiff_simulation_is_refused_with_one_line(argv, capsys):
    from dvrk_model import simulate

    t = time.perf_counter()
    with pytest.raises(SystemExit) as exc:
        simulate.main(argv + ["--quiet"])
    err = capsys.readouterr().err
    assert exc.value.code == EXIT_BAD_INPUT and time.perf_counter() - t < 30
    assert "the closed loop is stiff" in _one_line(err) and "DVRK_MODEL_MAX_INTEGRATION_STEPS" in err


def test_negative_e_notation_is_a_value_for_simulate(capsys):
    """Class 10: ``--qbar0 -1e-3 0 0.1`` is three numbers, as ``-0.001`` is."""
    from dvrk_model import simulate

    assert simulate.main(["--qbar0", "-1e-3", "0", "0.1", "--duration", "0.01", "--quiet"]) == 0


def test_check_refuses_a_urdf_with_too_many_links(tmp_path, capsys):
    """Class 3: a URDF of thousands of links is refused before Pinocchio reads it (it ran for minutes)."""
    from dvrk_model import check

    many = tmp_path / "many.urdf"
    many.write_text('<robot name="x">' + "".join(f'<link name="l{i}"/>' for i in range(2000)) + "</robot>")
    assert check.main(["--urdf", str(many), "--quiet"]) == EXIT_BAD_INPUT
    assert "exceeds the limit of 1000" in _one_line(capsys.readouterr().err)


def test_a_joint_name_with_a_newline_stays_on_one_line(tmp_path, capsys):
    """Class 6: names read from a URDF are quoted, so a joint name holding '&#10;' cannot add lines."""
    from dvrk_model import check

    text = (ROOT / "urdf" / "psm.urdf").read_text().replace('<joint name="pitch_end_joint"',
                                                             '<joint name="evil&#10;second line"')
    bad = tmp_path / "evil.urdf"
    bad.write_text(text)
    assert check.main(["--urdf", str(bad), "--quiet", "--samples", "1"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "'evil\\nsecond line'" in err


# ==== issue 23: the hostile inputs of a newcomer's first hour ===============================================
# A sitecustomize that sends SIGINT to its own process when the module TRIGGER is first looked for: a Ctrl-C
# that lands deterministically inside a given import (the signal is handled in the finder's frame, inside
# importlib's machinery).
_SIGINT_AT_IMPORT = """
import os, signal, sys

TRIGGER = os.environ["SIGINT_AT_IMPORT"]

class _Finder:
    fired = False

    def find_spec(self, name, path=None, target=None):
        if name == TRIGGER and not _Finder.fired:
            _Finder.fired = True
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):      # let the handler run here, inside the import
                pass
        return None

sys.meta_path.insert(0, _Finder())
"""


def _run_interrupted_at_import(tmp_path, trigger: str, argv: list[str], cwd=None):
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(_SIGINT_AT_IMPORT)
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{ROOT}", "SIGINT_AT_IMPORT": trigger}
    env.pop("DVRK_MODEL_TRACEBACK", None)
    return subprocess.run([PYTHON, *argv], capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT * 2,
                          cwd=cwd or tmp_path, env=env, check=False)


def test_the_hazard_of_ctrl_c_inside_a_guarded_import_is_real(tmp_path):
    """Control: trimesh (imported by yourdfpy) guards its scipy import with ``except BaseException``, so
    without dvrk_model's handler a Ctrl-C there is swallowed and the program goes on (issue 23: ``check
    --samples 200`` interrupted 0.5–1.2 s in exited 0)."""
    pytest.importorskip("yourdfpy")
    r = _run_interrupted_at_import(tmp_path, "scipy.spatial", ["-c", "import yourdfpy; print('went on')"])
    assert r.returncode == 0 and "went on" in r.stdout


@pytest.mark.parametrize("trigger", ["numpy", "numpy.linalg", "scipy.spatial", "dvrk_model.urdf"])
def test_ctrl_c_during_the_imports_exits_130_in_one_line(tmp_path, trigger):
    """Issue 23, Ctrl-C: during the imports — numpy's (its 35-line "importing the numpy C-extensions
    failed"), the guarded one of trimesh (swallowed: exit 0), the package's own — exit 130, one line."""
    r = _run_interrupted_at_import(tmp_path, trigger, ["-m", "dvrk_model.check", "--samples", "200", "--quiet"])
    assert r.returncode == EXIT_INTERRUPTED, (r.returncode, r.stderr[-2000:])
    assert _one_line(r.stderr) == "python -m dvrk_model.check: interrupted" and r.stdout == ""


def test_ctrl_c_during_an_import_removes_the_temporary_of_an_open_output(tmp_path):
    """Issue 23, Ctrl-C: the import-time handler ends the process at once, so it removes the temporary
    files the atomic writers registered: the old output stays, no ``.NAME.XXXXXXXX.tmp`` is left."""
    out = tmp_path / "out.txt"
    out.write_text("old")
    code = ("import sys\nfrom dvrk_model._io import atomic_open\n"
            "with atomic_open(sys.argv[1]) as fh:\n    fh.write('new')\n    import json.decoder\n")
    r = _run_interrupted_at_import(tmp_path, "json.decoder", ["-c", code, str(out)])
    assert r.returncode == EXIT_INTERRUPTED and _one_line(r.stderr).endswith("interrupted")
    assert out.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.txt", "site"]


def test_the_import_handler_is_python_s_default_outside_imports():
    """Outside an import the handler raises ``KeyboardInterrupt`` like Python's, so ``run_main`` and the
    atomic writers clean up as before; an application's own handler is never replaced."""
    from dvrk_model import _signals

    with pytest.raises(KeyboardInterrupt):
        _signals._handler(signal.SIGINT, sys._getframe())
    r = _run("import signal\nsignal.signal(signal.SIGINT, lambda *a: None)\nimport dvrk_model, dvrk_model._signals as s\n"
             "print(s.installed())")
    assert r.stdout.strip() == "False"
    r = _run("import dvrk_model._signals as s\nprint(s.installed())")
    assert r.stdout.strip() == "True"


@pytest.mark.skipif(not MAIN_THREAD, reason="SIGINT reaches the main thread only")
def test_sigint_just_after_the_temporary_is_opened_leaves_nothing(tmp_path, monkeypatch):
    """Issue 23, Ctrl-C: a SIGINT just after the temporary file was opened (``os.fdopen`` returned) gave
    ``[Errno 9] Bad file descriptor`` (the descriptor was closed twice), exit 2 and a stray
    ``.NAME.XXXXXXXX.tmp`` → ``KeyboardInterrupt`` (exit 130), the old output kept, nothing left."""
    from dvrk_model import _signals

    dest = tmp_path / "out.urdf"
    dest.write_text("old")
    monkeypatch.setattr(os, "fdopen", _interrupting(os.fdopen))
    with pytest.raises(KeyboardInterrupt):
        atomic_write_text(dest, "new")
    with pytest.raises(KeyboardInterrupt):
        atomic_write_files({dest: "new", tmp_path / "b.txt": "b"})
    assert dest.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["out.urdf"]
    assert not _signals.TEMPORARIES


def test_temporaries_are_registered_while_they_exist(tmp_path):
    from dvrk_model import _signals

    with atomic_open(tmp_path / "a.txt") as fh:
        fh.write("x")
        (tmp,) = _signals.TEMPORARIES
        assert Path(tmp).parent == tmp_path and Path(tmp).name.startswith(".a.txt.")
    assert not _signals.TEMPORARIES and (tmp_path / "a.txt").read_text() == "x"


def _sigint_when_a_temporary_appears(argv: list[str], folder: Path, out: Path, poll_limit: float = 60.0):
    """Run ``python -m argv`` in ``folder``; send SIGINT as soon as a ``.tmp`` file appears there."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([PYTHON, "-m", *argv], cwd=folder, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    try:
        while proc.poll() is None and time.monotonic() - t0 < poll_limit:
            if any(p.name.endswith(".tmp") for p in folder.iterdir()):
                break
            time.sleep(0.0002)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=SUBPROCESS_TIMEOUT)
    finally:
        proc.kill()
    return proc.returncode, err


@pytest.mark.slow
@pytest.mark.parametrize("argv", [["dvrk_model.urdf", "-o", "out.xml"], ["dvrk_model.mjcf", "-o", "out.xml"]])
def test_sigint_when_the_temporary_appears_keeps_the_old_output(tmp_path, argv):
    """Issue 23, Ctrl-C (the real race, 5 runs): exit 130 (or 0 if the write had finished), one line, the
    output old or complete, never a stray temporary."""
    if argv[0] == "dvrk_model.mjcf":
        pytest.importorskip("mujoco")
    out = tmp_path / "out.xml"
    for _ in range(5):
        out.write_text("old")
        code, err = _sigint_when_a_temporary_appears(argv, tmp_path, out)
        assert code in (EXIT_INTERRUPTED, EXIT_OK), (code, err)
        assert len(err.strip().splitlines()) <= 1 and "Traceback" not in err and "Errno" not in err, err
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out.xml"]
        assert out.read_text() == "old" or out.read_text().rstrip().endswith(">")


# ---- two outputs, one file: every output checked before anything is written ---------------------------
def test_check_outputs_refuses_duplicates_suffixes_and_inputs(tmp_path):
    from dvrk_model._io import IMAGE_SUFFIXES, check_outputs

    a, link = tmp_path / "a.toml", tmp_path / "link.toml"
    a.write_text("x")
    link.symlink_to(a)
    assert check_outputs(("-o", a, None), ("--plot", None, ".png"), ("--report", tmp_path / "r.md", None)) == \
        [a, tmp_path / "r.md"]
    for outputs, pattern in [
        ((("-o", a, None), ("--report", a, None)), "-o and --report are the same file"),
        ((("-o", a, None), ("--report", link, None)), "-o and --report are the same file"),
        ((("--render", tmp_path / "bad.txt", IMAGE_SUFFIXES),), r"--render .*bad\.txt: expected a file name ending in "
                                                                r"\.png, \.pdf, .* or \.rgba; got \.txt"),
        ((("--plot", tmp_path / "noext", ".png"),), "expected a file name ending in .png; got no suffix"),
        ((("-o", tmp_path / "no" / "dir.toml", None),), "-o: output folder .* does not exist"),
    ]:
        with pytest.raises(ValueError, match=pattern) as info:
            check_outputs(*outputs)
        assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="-o: output path .* is the input file"):
        check_outputs(("-o", a, None), inputs=[None, link])


def _cli(module: str, argv: list[str], capsys) -> tuple[int, str]:
    main = importlib.import_module(module).main
    code = run_main(main, argv, prog=module)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("argv, expected", [
    (["fit", "--data", "{rec}", "-o", "X.toml", "--report", "X.toml"], "-o and --report are the same file"),
    (["fit", "--data", "{rec}", "-o", "X.toml", "--plot", "X.toml"], "--plot X.toml: expected a file name ending in .png"),
    (["fit", "--data", "{rec}", "-o", "X.png", "--plot", "X.png"], "-o X.png: expected a file name ending in .toml"),
    (["excite", "-o", "X.png", "--plot", "X.png"], "-o and --plot are the same file"),
])
def test_two_outputs_one_file_is_refused_before_anything_is_written(tmp_path, monkeypatch, capsys, argv, expected):
    """Issue 23: ``identify fit -o X --report X`` (and ``--plot X``, ``excite -o X --plot X``) replaced one
    output by the other and exited 0 → exit 2, one line, nothing written."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "rec.csv").write_text("t,yaw,pitch,insertion\n0,0,0,0\n")
    code, err = _cli("dvrk_model.identify", [a.replace("{rec}", "rec.csv") for a in argv], capsys)
    assert code == EXIT_BAD_INPUT and expected in _one_line(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.csv"]


def test_mjcf_with_a_bad_render_name_writes_nothing(tmp_path, monkeypatch, capsys):
    """Issue 23: ``mjcf -o K.xml --render bad.txt`` wrote K.xml, then failed on the suffix → nothing written."""
    pytest.importorskip("mujoco")
    monkeypatch.chdir(tmp_path)
    code, err = _cli("dvrk_model.mjcf", ["-o", "K.xml", "--render", "bad.txt"], capsys)
    assert code == EXIT_BAD_INPUT and "--render bad.txt: expected a file name ending in .png" in _one_line(err)
    assert list(tmp_path.iterdir()) == []


# ---- messages: a parameter-file key with a line break is quoted by every command ----------------------
@pytest.mark.parametrize("module, argv", [("dvrk_model.urdf", ["-o", "o.urdf"]), ("dvrk_model.check", ["--samples", "1"]),
                                          ("dvrk_model.mjcf", ["-o", "o.xml"]), ("dvrk_model.simulate", [])])
@pytest.mark.parametrize("doc, shown", [('"bad\\nkey" = 1\n', "['bad\\nkey']: unknown key"),
                                        ('[geometry]\n"e\\nx" = 1\n', "geometry['e\\nx']: unknown key"),
                                        ('[links]\n"a\\nb" = 1\n', "links['a\\nb']: unknown body"),
                                        ('[actuation]\n"a\\nb" = 1\n', "actuation['a\\nb']: unknown joint")])
def test_a_key_with_a_newline_is_quoted_by_every_command(tmp_path, monkeypatch, capsys, module, argv, doc, shown):
    """Issue 23: echoed raw (two stderr lines) by urdf and check, cut to ``k.toml: bad`` by mjcf and simulate."""
    if module == "dvrk_model.mjcf":
        pytest.importorskip("mujoco")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "k.toml").write_text(doc)
    code, err = _cli(module, [*argv, "--params", "k.toml"], capsys)
    assert code == EXIT_BAD_INPUT and f"k.toml: {shown}" in _one_line(err)


# ---- limits ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, expected", [("1000", "larger than the limit of 1000 bytes; set the environment "
                                                      "variable DVRK_MODEL_MAX_RECORDING_BYTES"),
                                             ("abc", "DVRK_MODEL_MAX_RECORDING_BYTES must be a number > 0")])
def test_identify_predict_obeys_the_recording_size_limit(tmp_path, monkeypatch, capsys, value, expected):
    """Issue 23: ``DVRK_MODEL_MAX_RECORDING_BYTES`` (=1000 or =abc) was ignored by ``identify predict``."""
    rec = tmp_path / "rec.csv"
    rec.write_text("t,yaw,pitch,insertion\n" + "".join(f"{i / 100},0,0,0\n" for i in range(200)))
    monkeypatch.setenv("DVRK_MODEL_MAX_RECORDING_BYTES", value)
    code, err = _cli("dvrk_model.identify", ["predict", "--data", str(rec), "--format", "csv",
                                             "-o", str(tmp_path / "p.csv")], capsys)
    assert code == EXIT_BAD_INPUT and expected in _one_line(err)
    assert not (tmp_path / "p.csv").exists()


def _nested_replicates(levels: int, count: int) -> str:
    return ("<mujoco><worldbody>" + f'<replicate count="{count}" offset="0 0 0.01">' * levels + '<geom size="0.1"/>'
            + "</replicate>" * levels + "</worldbody></mujoco>")


def test_check_mjcf_size_counts_the_expansion_exactly():
    from dvrk_model._parse import check_mjcf_size

    # closed form: mujoco, worldbody, then replicate level k (k = 1..L) appears count^(k-1) times, geom count^L
    for levels, count in [(0, 7), (1, 7), (3, 7), (2, 300)]:
        expected = 2 + sum(count ** (k - 1) for k in range(1, levels + 1)) + count ** levels
        assert check_mjcf_size(_nested_replicates(levels, count)) == expected
    for bad in ("-1", "0", "x", "1.5"):
        with pytest.raises(ValueError, match=r"count must be a positive integer"):
            check_mjcf_size(f'<mujoco><replicate count="{bad}"/></mujoco>', "f.xml")


def test_check_refuses_nested_replicates_before_mujoco_reads_them(tmp_path):
    """Issue 23: ``check --mjcf`` of a 1 kB MJCF with nested ``<replicate>`` hung (> 120 s) → refused, exit 2."""
    path = tmp_path / "rep.xml"
    path.write_text(_nested_replicates(6, 100))
    assert path.stat().st_size < 1024
    r = subprocess.run([PYTHON, "-m", "dvrk_model.check", "--mjcf", str(path), "--samples", "1", "--quiet"],
                       capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT * 2, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    line = _one_line(r.stderr)
    assert r.returncode == EXIT_BAD_INPUT and "expand it to 1010101010103 elements, beyond the limit of 100000" in line
    assert "DVRK_MODEL_MAX_MJCF_ELEMENTS" in line


@pytest.mark.parametrize("lower, upper", [([0.2, 0.1, 0.05], None), ([0.0, 0.0, 0.0], [1.0, 0.5, 0.1])])
def test_limits_that_exclude_or_touch_home_do_not_fail_the_mujoco_rows(tmp_path, capsys, lower, upper):
    """Issue 23: limits excluding (or touching) the home pose made the "MuJoCo MJCF --rigid: qacc" row fail
    (6.4e+01): MuJoCo added its joint-limit force at home; PSM.forward_dynamics has none."""
    pytest.importorskip("mujoco")
    from dvrk_model import check

    text = (ROOT / "examples" / "params_example.toml").read_text()
    text = re.sub(r"(?m)^lower = .*$", f"lower = {lower}", text)
    if upper is not None:
        text = re.sub(r"(?m)^upper = .*$", f"upper = {upper}", text)
    params = tmp_path / "lim.toml"
    params.write_text(text)
    code = check.main(["--params", str(params), "--samples", "3", "--quiet"])
    out, err = capsys.readouterr()
    assert code == EXIT_OK, "\n".join(ln for ln in out.splitlines() if "FAIL" in ln) + err
    assert re.search(r"MuJoCo MJCF --rigid: qacc .* pass", out)


# ---- a fresh clone: vendored reference files, recordings from DVRK_MODEL_RECORDINGS ------------------------
def test_vendored_urdfs_are_in_the_repository_with_their_licence():
    from _helpers import DATA, vendored

    licence = (DATA / "LICENSE-dvrk_model").read_text()
    assert "MIT License" in licence and "Copyright (c) 2024 da Vinci Research Kit" in licence
    for name in ("dvrk-classic-psm1.urdf", "dvrk-si-psm1.urdf"):
        head = vendored(name).read_text(encoding="utf-8")[:600]
        assert "MIT License, Copyright (c) 2024 da Vinci Research Kit" in head and name in licence
    with pytest.raises(FileNotFoundError, match="not in"):
        vendored("no-such.urdf")


def test_recordings_come_from_the_environment_variable(tmp_path, monkeypatch):
    from _helpers import recording, recordings_dir

    monkeypatch.setenv("DVRK_MODEL_RECORDINGS", str(tmp_path))
    assert recording("dvrk-psm-recording/one_results.csv") == tmp_path / "dvrk-psm-recording" / "one_results.csv"
    monkeypatch.delenv("DVRK_MODEL_RECORDINGS")
    assert recordings_dir() == ROOT.parent / "shared" / "data"


# ---- issue 23, "Library": one validation path with named ValueErrors ------------------------------------
@pytest.mark.parametrize("call, message", [
    (lambda: dvrk.joints_from_dvrk(None), "q must be a real array of shape (..., 3); got None"),
    (lambda: dvrk.joints_to_dvrk(None), "qbar must be a real array of shape (..., 3); got None"),
    (lambda: dvrk.joints_from_dvrk([0, 0, 0], tool_length="0.4"), "tool_length must be a real number; got '0.4'"),
    (lambda: dvrk.joints_from_dvrk(["0.1", "0", "0"]), "(numbers, not text)"),
    (lambda: PSM().rnea(np.ma.masked_invalid([np.nan, 0, 0]), [0, 0, 0], [0, 0, 0]), "qbar has 1 masked entry"),
    (lambda: PSM().with_parameters(PSM().parameters * 1e300), "parameters: pitch_end.m must have magnitude"),
    # the rest of the library cases, each as the user wrote it
    (lambda: PSM().with_parameters(_with(PSM().parameters, "yaw.coulomb", 1e300)),
     "parameters: yaw.coulomb must have magnitude <= 1e+100; got 1e+300"),
    (lambda: PSM().with_parameters(_with(PSM().parameters, "yaw.coulomb", -1.0)), "parameters: yaw.coulomb must be >= 0"),
    (lambda: PSM().with_parameters([Decimal(repr(float(x))) for x in PSM().parameters[:-1]] + [Decimal("1e400")]),
     "parameters: insertion.armature must be finite; got inf (a number beyond float64's range)"),
    (lambda: PSM().with_parameters([Decimal("sNaN")] * 92), "parameters must be a real array of shape (92,)"),
    (lambda: dvrk.joints_from_dvrk([datetime.datetime(2024, 1, 1)] * 3), "q must be a real array of shape (..., 3)"),
    (lambda: dvrk.joints_from_dvrk(np.array(["2024-01-01"] * 3, dtype="datetime64[s]")),
     "q must be a real array of shape (..., 3) (numbers, not dates or durations); got dtype datetime64[s]"),
    (lambda: dvrk.joints_from_dvrk(np.arange(3).astype("timedelta64[s]")), "(numbers, not dates or durations)"),
    (lambda: dvrk.joints_from_dvrk([0, 0, 0], tool_length=datetime.date(2024, 1, 1)), "tool_length must be a real number"),
    (lambda: dvrk.joints_from_dvrk([0, 0, 0], tool_length=True), "tool_length must be a real number; got True"),
    (lambda: PSM(tool_length="0.4"), "tool_length must be a real number; got '0.4'"),
    (lambda: dvrk.joints_from_dvrk([0, 0, 0], tool_length=1e300), "tool_length must be at most 10 m"),
    (lambda: PSM().rnea([0, 0, 0], [1j, 0, 0], [0, 0, 0]), "qbar_d must be real; got a complex value"),
    (lambda: PSM().rnea(np.zeros(3), np.array([0, 0, 1 + 0j]), np.zeros(3)), "qbar_d must be real; got a complex value"),
    (lambda: PSM().forward_dynamics([0, 0, 0], [0, 0, 0], [0, 2j, 0]), "tau must be real; got a complex value"),
    (lambda: dvrk.joints_from_dvrk([0, 0, 0], [1j, 0, 0]), "qd must be real; got a complex value"),
    (lambda: PSM().rnea([0, 0, 0], np.ma.masked_invalid([np.nan, 0, 0]), [0, 0, 0]), "qbar_d has 1 masked entry"),
    (lambda: PSM().rnea(np.ma.masked_invalid([[np.nan, 0, 0], [0.1, 0, 0]]), [0, 0, 0], [0, 0, 0]),
     "qbar has 1 masked entry"),
    # a masked entry hiding a finite number: the compiled one-state kernel would compute through the mask
    (lambda: PSM().rnea(np.ma.masked_array([0.3, 0, 0], mask=[1, 0, 0]), [0, 0, 0], [0, 0, 0]), "qbar has 1 masked entry"),
    (lambda: PSM().gravity(np.ma.masked_array([0.3, 0, 0], mask=[1, 0, 0])), "qbar has 1 masked entry"),
    (lambda: PSM().forward_dynamics([0, 0, 0], [0, 0, 0], np.ma.masked_array([1.0, 0, 0], mask=[1, 0, 0])),
     "tau has 1 masked entry"),
    (lambda: dvrk.joints_from_dvrk(np.ma.masked_array([0.3, 0, 0], mask=[1, 0, 0])), "q has 1 masked entry"),
    (lambda: PSM().rnea([0, 0, 0], [0, 0, 0], None), "qbar_dd must be a real array of shape (..., 3); got None"),
    (lambda: PSM().gravity(memoryview(b"abc")), "qbar must be a real array of shape (..., 3) (numbers, not bytes)"),
])
def test_library_inputs_get_a_named_value_error(call, message):
    with pytest.raises(ValueError) as info:
        call()
    assert message in str(info.value) and "\n" not in str(info.value), str(info.value)


def _with(p, name, value):
    p = p.copy()
    p[PSM().parameter_names.index(name)] = value
    return p


def test_decimal_parameters_are_their_values():
    """Issue 23: ``with_parameters([Decimal(...)…])`` raised ``decimal.InvalidOperation``; each Decimal written from a
    float's repr is that float exactly."""
    arm = PSM()
    same = arm.with_parameters([Decimal(repr(float(x))) for x in arm.parameters])
    assert np.array_equal(same.parameters, arm.parameters)


def test_a_masked_array_without_masked_entries_is_its_data():
    q = np.array([0.1, -0.2, 0.05])
    assert np.array_equal(PSM().rnea(np.ma.masked_invalid(q), np.zeros(3), np.zeros(3)), PSM().rnea(q, np.zeros(3), np.zeros(3)))
