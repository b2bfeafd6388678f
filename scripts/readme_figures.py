"""Measure the figures the README states and print (or write) its figures table.

    python scripts/readme_figures.py                 # measure everything but the slow run (runs the default tests)
    python scripts/readme_figures.py --slow-run      # and time `python -m pytest -m slow` too (long)
    python scripts/readme_figures.py --skip-tests    # rows and command timings only (~1 min)
    python scripts/readme_figures.py --rows-only     # the deterministic rows; timings kept from README
    python scripts/readme_figures.py ... --write     # replace the table in README.md (atomically)

The table sits in README.md between ``<!-- figures:begin -->`` and ``<!-- figures:end -->``. Its
rows are of two kinds:

- **deterministic** (the rows of ``python -m dvrk_model.check``, counted with and without MuJoCo, for
  both body sets): computed here in-process, and compared with README's by
  ``tests/test_readme.py::test_readme_figures_rows_are_current``, so a new check row that is not
  in the README fails the tests;
- **measured** (wall-clock seconds of commands, the duration of the default test run and the number
  of tests under the ``slow`` marker): they depend on the machine and its load, so they are measured
  here and never asserted by a test. Each cell says how it was measured.

The commands are timed as a user runs them: ``python -m …`` in a fresh interpreter from the
repository root, the median of ``--repeat`` runs (default 1).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BEGIN, END = "<!-- figures:begin -->", "<!-- figures:end -->"
HEADER = ("| figure | value | how it is measured |", "|---|---|---|")

# (key, what the README says, command timed); the commands run from the repository root
TIMED = [
    ("time check", "`python -m dvrk_model.check` (default arm, 100 random states)", ["-m", "dvrk_model.check", "--quiet"]),
    ("time symbolic notes", "`python -m dvrk_model.symbolic --bodies notes`",
     ["-m", "dvrk_model.symbolic", "--bodies", "notes"]),
    ("time symbolic", "`python -m dvrk_model.symbolic` (the dVRK tree)", ["-m", "dvrk_model.symbolic"]),
    ("time codegen", "`python -m dvrk_model.codegen --check`", ["-m", "dvrk_model.codegen", "--check", "--quiet"]),
]
ROWS = [
    ("rows dvrk mujoco", "check rows, default arm (8 bodies), MuJoCo installed", "dvrk", True),
    ("rows dvrk", "check rows, default arm, without MuJoCo", "dvrk", False),
    ("rows notes mujoco", "check rows, `--bodies notes`, MuJoCo installed", "notes", True),
    ("rows notes", "check rows, `--bodies notes`, without MuJoCo", "notes", False),
]
TESTS = [("tests default", "`python -m pytest` (the default run, slow tests deselected)"),
         ("tests slow count", "tests under the `slow` marker (`python -m pytest -m slow`)"),
         ("tests slow", "`python -m pytest -m slow` (the slow run)")]


def check_rows(bodies: str, with_mujoco: bool, samples: int = 2) -> int:
    """Counted rows of ``python -m dvrk_model.check --bodies BODIES`` (in-process; without MuJoCo: as if
    it were not installed)."""
    sys.path.insert(0, str(ROOT))
    from dvrk_model import PSM, check

    real = check.mujoco_available
    if not with_mujoco:
        check.mujoco_available = lambda: False
    try:
        if with_mujoco and not real():
            raise SystemExit("readme_figures: MuJoCo is not installed: cannot count the rows with MuJoCo "
                             "(pip install 'dvrk-model[sim]')")
        arm = PSM(bodies=bodies, backend="newton-euler")
        return len(check.run_checks(arm, None, samples, 0))
    finally:
        check.mujoco_available = real


def deterministic_rows() -> dict[str, str]:
    return {key: str(check_rows(bodies, mujoco)) for key, _, bodies, mujoco in ROWS}


def _seconds(argv: list[str], repeat: int) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, *argv], cwd=ROOT, env=env, capture_output=True, text=True, check=False)
        times.append(time.perf_counter() - t0)
        if r.returncode not in (0, 1):
            raise SystemExit(f"readme_figures: {' '.join(argv)} exited {r.returncode}: {r.stderr.strip()[-300:]}")
    return statistics.median(times)


def _pytest(args: list[str], log: Path | None = None) -> tuple[float, float, str]:
    """(wall seconds, CPU seconds of the run, pytest's summary line); the output goes to ``log``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0, c0 = time.perf_counter(), os.times()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args], cwd=ROOT, env=env,
                       capture_output=True, text=True, check=False)
    wall, c1 = time.perf_counter() - t0, os.times()
    cpu = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    if log is not None:
        log.write_text(r.stdout + r.stderr, encoding="utf-8")
    last = next((ln for ln in reversed(r.stdout.splitlines()) if re.search(r"\d+ (passed|failed|deselected)", ln)), "")
    return wall, cpu, last.strip("= ")


def _load() -> str:
    try:
        return f"load average {os.getloadavg()[0]:.1f}"
    except OSError:
        return "load unknown"


def measured(repeat: int, tests: bool, slow_run: bool, log: Path | None, commands: bool = True) -> dict[str, str]:
    cores = os.cpu_count() or 1
    out = {} if commands is False else {key: f"{_seconds(argv, repeat):.0f} s ({_load()})" for key, _, argv in TIMED}
    if tests:
        load = _load()
        wall, cpu, summary = _pytest(["--durations=40"], log)
        out["tests default"] = (f"{wall / 60:.1f} min wall, {cpu / 60:.1f} min CPU, {cores} cores, {load} "
                                f"({summary})")
        _, _, summary = _pytest(["--collect-only", "-m", "slow"])
        found = re.match(r"(\d+)", summary)
        out["tests slow count"] = found.group(1) if found else summary
        if slow_run:
            wall, cpu, summary = _pytest(["-m", "slow"])
            out["tests slow"] = f"{wall / 60:.1f} min wall, {cpu / 60:.1f} min CPU ({summary})"
    return out


def _how(key: str) -> str:
    if key.startswith("rows"):
        return "counted rows (`run_checks`), deterministic: `tests/test_readme.py` compares them"
    if key.startswith("time"):
        return "wall clock, fresh interpreter, median of runs (machine-dependent)"
    if key == "tests slow count":
        return "`python -m pytest --collect-only -m slow` (the list is in `tests/conftest.py`)"
    return "wall clock and CPU time of one run (machine-dependent)"


def table(values: dict[str, str]) -> str:
    lines = list(HEADER)
    for key, what, *_ in ROWS + TIMED + TESTS:
        lines.append(f"| {what} | {values.get(key, 'not measured')} | {_how(key)} |")
    return "\n".join(lines)


def readme_values(text: str | None = None) -> dict[str, str]:
    """The values of README's figures table, by key (``{}`` if it has none)."""
    text = README.read_text(encoding="utf-8") if text is None else text
    if BEGIN not in text or END not in text:
        return {}
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    by_what = {what: key for key, what, *_ in ROWS + TIMED + TESTS}
    values = {}
    for line in block.strip().splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 2 and cells[0] in by_what:
            values[by_what[cells[0]]] = cells[1]
    return values


def replace_block(text: str, new_table: str) -> str:
    if BEGIN not in text or END not in text:
        raise SystemExit(f"readme_figures: {README} has no {BEGIN} … {END} block")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{new_table}\n{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python scripts/readme_figures.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--rows-only", action="store_true", help="only the deterministic rows; keep README's timings")
    p.add_argument("--skip-tests", action="store_true", help="do not run the test suite (keep README's test figures)")
    p.add_argument("--tests-only", action="store_true", help="only the test-run figures; keep README's command timings")
    p.add_argument("--slow-run", action="store_true", help="also time `python -m pytest -m slow` (long)")
    p.add_argument("--log", type=Path, help="write the default test run's output (with --durations=40) here")
    p.add_argument("--repeat", type=int, default=1, help="runs per timed command (median; default 1)")
    p.add_argument("--write", action="store_true", help="write the table into README.md")
    args = p.parse_args(argv)
    if args.repeat < 1:
        p.error(f"--repeat must be >= 1; got {args.repeat}")
    values = readme_values()
    values.update(deterministic_rows())
    if not args.rows_only:
        values.update(measured(args.repeat, tests=not args.skip_tests, slow_run=args.slow_run, log=args.log,
                               commands=not args.tests_only))
    new = table(values)
    print(new)
    if args.write:
        sys.path.insert(0, str(ROOT))
        from dvrk_model._io import atomic_write_text

        atomic_write_text(README, replace_block(README.read_text(encoding="utf-8"), new))
        print(f"written to {README}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
