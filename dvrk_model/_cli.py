"""Shared command-line plumbing: argparse whose errors are one line and exit code 2, argument
types that say what was expected and what was received, and :func:`run_main`, the wrapper
every ``python -m dvrk_model.X`` runs its ``main`` in.

Exit codes of every command (README "Exit codes"):

=====  ==========================================================================
0      success (a check: every row passed)
1      a check failed (a row beyond its tolerance, stale generated files, a
       simulation that failed)
2      bad input: a bad argument or file, a limit exceeded, a missing optional
       dependency (one line on stderr saying what and how to fix it)
3      internal error: a bug in dvrk_model — please report it (one line naming the
       exception; ``DVRK_MODEL_TRACEBACK=1`` prints the traceback)
130    interrupted (Ctrl-C / SIGINT): one line ``interrupted`` on stderr
141    standard output was closed early (``… | head``): nothing more is printed
=====  ==========================================================================
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import re
import sys
import warnings
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any, NoReturn

from ._validate import one_line

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_BROKEN_PIPE",
    "EXIT_FAILED",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "MissingDependency",
    "OneLineParser",
    "error_line",
    "finite_float",
    "nonneg_int",
    "positive_float",
    "require",
    "run_main",
    "add_arm_arguments",
    "arm_from_args",
    "checked_output",
]

EXIT_OK = 0
EXIT_FAILED = 1          # a check failed
EXIT_BAD_INPUT = 2       # bad argument/file, limit exceeded, missing optional dependency
EXIT_INTERNAL = 3        # a bug: please report
EXIT_INTERRUPTED = 130   # 128 + SIGINT, the shell's convention
EXIT_BROKEN_PIPE = 141   # 128 + SIGPIPE, what `yes | head` gives

# A negative number in any float notation that argparse must take as a value, not as an option:
# -1, -1.5, -.5, -1., -1e-3, -1.5E+07, and -inf / -nan (so that finite_float can refuse those by name).
NEGATIVE_NUMBER = re.compile(r"^-(?:(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf|infinity|nan)$", re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (``prog: error: …``) and exits 2, and
    reads ``-1e-3`` (a negative number in e-notation) as a value, like ``-0.001``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def add_argument_group(self, *args: Any, **kwargs: Any) -> Any:
        group = super().add_argument_group(*args, **kwargs)
        group._negative_number_matcher = NEGATIVE_NUMBER
        return group

    def add_mutually_exclusive_group(self, *args: Any, **kwargs: Any) -> Any:
        group = super().add_mutually_exclusive_group(*args, **kwargs)
        group._negative_number_matcher = NEGATIVE_NUMBER
        return group

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} (see --help)\n")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a real number; got {text!r}") from None


def nonneg_int(text: str) -> int:
    """argparse type: an integer ≥ 0 (seeds, sample counts)."""
    try:
        value = int(text)
    except ValueError:
        shown = text if len(text) <= 40 else f"{text[:20]}…({len(text)} characters)"
        raise argparse.ArgumentTypeError(f"must be an integer >= 0; got {shown!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0; got {value}")
    return value


def finite_float(text: str) -> float:
    """argparse type: a finite real number (no nan, no inf; ``1e999`` is inf, refused)."""
    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite; got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite real number > 0 (durations, time budgets)."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0; got {text!r}")
    return value


# ---- missing optional dependencies -----------------------------------------------------------
# import name -> (pip distribution, extra of dvrk-model that installs it, or None if a core dependency)
_PACKAGES: dict[str, tuple[str, str | None]] = {
    "pinocchio": ("pin", None),
    "yourdfpy": ("yourdfpy", None),
    "scipy": ("scipy", None),
    "sympy": ("sympy", None),
    "matplotlib": ("matplotlib", None),
    "tqdm": ("tqdm", None),
    "tomli": ("tomli", None),
    "mujoco": ("mujoco", "sim"),
    "cvxpy": ("cvxpy", "identify"),
    "clarabel": ("clarabel", "identify"),
    "example_robot_data": ("example-robot-data", "robots"),
    "example_robot_data_loaders": ("example-robot-data-loaders", "robots"),
}


class MissingDependency(ModuleNotFoundError, ValueError):
    """An optional package is not installed. A ``ModuleNotFoundError`` (``except ImportError`` still
    works) and a ``ValueError`` (so the commands' ``except ValueError`` report it in one line, exit 2)."""


def _install_hint(module: str, package: str | None, extra: str | None) -> str:
    top = module.split(".")[0]
    known_pkg, known_extra = _PACKAGES.get(top, (top, None))
    package = package or known_pkg
    extra = known_extra if extra is None else extra
    how = f"pip install 'dvrk-model[{extra}]'" if extra else f"pip install {package}"
    return f"the Python package {package!r} ({how})"


def require(module: str, extra: str | None = None, *, package: str | None = None, purpose: str = "") -> ModuleType:
    """Import and return ``module``; if it (or a module it needs) is missing, raise
    :class:`MissingDependency` with ONE line: ``"{purpose} needs the Python package 'pin'
    (pip install pin)"``. ``package`` (pip name) and ``extra`` (of dvrk-model) default to the
    known ones (``pinocchio`` → ``pin``; ``mujoco`` → ``dvrk-model[sim]``; ``cvxpy``,
    ``clarabel`` → ``[identify]``; ``example_robot_data`` → ``[robots]``).

    >>> require("math").pi > 3
    True
    >>> require("no_such_module_xyz", purpose="the check")
    Traceback (most recent call last):
    ...
    dvrk_model._cli.MissingDependency: the check needs the Python package 'no_such_module_xyz' (pip install no_such_module_xyz)
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        who = purpose or "this command"
        missing = exc.name or module
        if missing.split(".")[0] == module.split(".")[0]:
            msg = f"{who} needs {_install_hint(module, package, extra)}"
        else:   # the package is there but one of ITS dependencies is not
            msg = f"{who} needs {module!r}, which cannot be imported: it needs {_install_hint(missing, None, None)}"
        raise MissingDependency(msg, name=missing) from None
    except ImportError as exc:   # installed but broken (e.g. a binary built for another numpy)
        raise MissingDependency(f"{purpose or 'this command'} needs {module!r}, which is installed but cannot be "
                                f"imported: {one_line(str(exc))}", name=module) from None


# ---- running a main ----------------------------------------------------------------------------
def error_line(prog: str, exc: BaseException | str) -> str:
    """``"{prog}: error: {first line of the message}"`` — the one line a command prints for bad input."""
    text = str(exc)
    return f"{prog}: error: {one_line(text.strip()) or type(exc).__name__}"


def _prog_of(main: Callable[..., Any]) -> str:
    mod = getattr(main, "__module__", None) or ""
    if mod == "__main__":
        spec = getattr(sys.modules.get("__main__"), "__spec__", None)
        mod = getattr(spec, "name", "") or ""
    if mod and mod != "__main__":
        return f"python -m {mod}"
    return os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "dvrk_model"


def _print_err(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):   # stderr closed too: nothing left to tell
        pass


def _quiet_stdout() -> None:
    """After EPIPE on stdout: point fd 1 at /dev/null so the interpreter's final flush is silent
    (the recipe of the Python docs, "Note on SIGPIPE")."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def run_main(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None,
             *, prog: str | None = None) -> int:
    """Run ``main(argv)`` and return the process exit code, with no traceback on any path.

    - the value ``main`` returns (``None`` → 0), or the code of a ``SystemExit`` it raises;
    - ``ValueError`` / ``OSError`` / ``MemoryError`` escaping ``main`` (bad input, a missing
      dependency, an unwritable file, a request too large): one line ``prog: error: …``, exit 2;
    - ``KeyboardInterrupt`` (Ctrl-C): one line ``prog: interrupted``, exit 130;
    - ``BrokenPipeError`` on stdout (``… | head -c1``): silent, exit 141;
    - any other exception: one line ``prog: internal error: Type: message (please report …)``,
      exit 3; ``DVRK_MODEL_TRACEBACK=1`` in the environment also prints the traceback.

    Warnings (``RuntimeWarning`` from numpy, …) raised while ``main`` runs are held back: they
    are printed one line each after a run that ends with 0 or 1, and dropped when the run ends
    in an error (whose one line is the message that matters). Floating-point warnings of numpy
    are off (``np.errstate(all="ignore")``): the package checks its results for NaN/inf itself.

    Use: ``if __name__ == "__main__": raise SystemExit(run_main(main))``.
    """
    prog = prog or _prog_of(main)
    caught: list[warnings.WarningMessage] = []
    code: int
    try:
        with warnings.catch_warnings(record=True) as caught_list, _numpy_quiet():
            try:
                result = main(argv)
            except SystemExit as exc:
                result = exc.code
            sys.stdout.flush()   # an EPIPE must surface here, not at interpreter exit
            caught = list(caught_list)
        if result is None:
            code = EXIT_OK
        elif isinstance(result, int):
            code = result
        else:   # SystemExit("message"): argparse-style
            _print_err(f"{prog}: error: {one_line(str(result))}")
            code = EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _print_err(f"{prog}: interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except (ValueError, OSError, MemoryError) as exc:
        if isinstance(exc, MemoryError):
            _print_err(f"{prog}: error: out of memory (the request is too large; see the input limits in README)")
        else:
            _print_err(error_line(prog, exc))
        return EXIT_BAD_INPUT
    except ModuleNotFoundError as exc:   # an import not routed through require()
        name = exc.name or "?"
        _print_err(f"{prog}: error: this command needs {_install_hint(name, None, None)}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, a distinct code
        if os.environ.get("DVRK_MODEL_TRACEBACK"):
            import traceback

            traceback.print_exc()
        _print_err(f"{prog}: internal error: {type(exc).__name__}: {one_line(str(exc))[:300]} "
                   f"(a bug in dvrk_model, please report it; exit code {EXIT_INTERNAL})")
        return EXIT_INTERNAL
    if code in (EXIT_OK, EXIT_FAILED):
        seen: set[str] = set()
        for w in caught:
            line = f"{prog}: warning: {w.category.__name__}: {one_line(str(w.message))}"
            if line not in seen:
                seen.add(line)
                _print_err(line)
    return code


def _numpy_quiet() -> Any:
    np = sys.modules.get("numpy")
    if np is None:
        import numpy as np
    return np.errstate(all="ignore")


# ---- the arguments every command shares: --arm, --params, --tool, --tool-length, output paths -------
def add_arm_arguments(parser: argparse.ArgumentParser, *, params: bool = True, tool: bool = True,
                      arm: bool = True) -> None:
    """Add the shared model arguments to ``parser``: ``--arm NAME|FILE`` (a shipped arm, default
    ``classic``, or an arm TOML), ``--params FILE`` (a parameter file), ``--tool NAME`` (a dVRK
    instrument of the arm's generation) and ``--tool-length METRES`` (overrides ``--tool``).
    :func:`arm_from_args` turns them into a :class:`~dvrk_model.PSM`."""
    if arm:
        parser.add_argument("--arm", metavar="NAME|FILE", default=None,
                            help="the arm: classic (default), notes, another shipped arm or an arm TOML file")
    if params:
        parser.add_argument("--params", metavar="FILE", default=None,
                            help="parameter file (TOML/JSON) of the model, or a parameter-set name of the arm")
    if tool:
        parser.add_argument("--tool", metavar="NAME", default=None,
                            help="dVRK instrument (default: the arm's); sets the insertion offset")
        parser.add_argument("--tool-length", metavar="METRES", type=positive_float, default=None,
                            help="instrument length in m (instead of --tool; admits any instrument)")


def arm_from_args(args: argparse.Namespace, *, backend: str = "auto", bodies: str | None = None) -> Any:
    """The :class:`~dvrk_model.PSM` that the shared arguments describe (see :func:`add_arm_arguments`).

    ``--params FILE`` loads a parameter file (:func:`dvrk_model.params.load_params`); a ``--params``
    that is not a file names one of the arm's parameter sets. ``--arm`` must agree with the file's
    arm. Raises ``ValueError`` (one line) on any inconsistency.
    """
    from .psm import PSM   # the model layer, below the commands

    arm_name = getattr(args, "arm", None)
    params = getattr(args, "params", None)
    tool, tool_length = getattr(args, "tool", None), getattr(args, "tool_length", None)
    if params is not None and (os.path.exists(params) or os.sep in params or params.endswith((".toml", ".json"))):
        from .params import load_params

        model = load_params(params)
        if arm_name is not None and model.arm.name != _arm_name(arm_name):
            raise ValueError(f"--arm {arm_name}: {params} describes the {model.arm.name!r} arm")
        if tool is not None or tool_length is not None:
            model = model._replace(tool=tool, tool_length=tool_length)
        return model if backend == "auto" else model.with_backend(backend)
    kwargs: dict[str, Any] = {"backend": backend, "tool": tool, "tool_length": tool_length}
    if bodies is not None and arm_name is None:
        kwargs["bodies"] = bodies
    else:
        kwargs["arm"] = arm_name or "classic"
    if params is not None:
        kwargs["parameters"] = params
    return PSM(**kwargs)


def _arm_name(arm: str) -> str:
    from .arm import load_arm

    return load_arm(arm).name


def checked_output(path: str, inputs: Sequence[Any] = ()) -> str:
    """``path`` if a file may be written there (:func:`dvrk_model._io.check_output_path`: not a directory,
    its folder exists, not one of ``inputs``); ValueError otherwise, naming it. Commands then write
    atomically (:func:`dvrk_model._io.atomic_write_text`)."""
    from ._io import check_output_path

    check_output_path(path, inputs)
    return path
