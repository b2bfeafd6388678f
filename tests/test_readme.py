"""Keep README.md honest: its examples run, and CI runs exactly its test command."""

from __future__ import annotations

import doctest
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _setup_commands() -> list[str]:
    block = re.search(r"```bash\n(.*?)```", README, re.S).group(1)
    return [line for line in block.splitlines() if line.strip() and not line.startswith("#")]


def _steps(command: str) -> list[str]:
    return [part.strip() for part in command.split("&&")]


def test_readme_starts_with_the_two_setup_commands():
    cmds = _setup_commands()
    assert len(cmds) == 2, cmds
    assert cmds[0].endswith("pip install -e . && python -m dvrk_model.check"), "command 1 must run the compiled, in-place build"
    assert _steps(cmds[1])[-2:] == ["python -m pytest", "python -m pytest -m slow"], cmds[1]


def test_ci_runs_readme_test_commands():
    """CI runs README's test commands verbatim (the default run and the slow marker: every test)."""
    ci = (ROOT / ".ci" / "run").read_text()
    steps = _steps(_setup_commands()[1])
    for test_cmd in (s for s in steps if "pytest" in s and not s.startswith("pip")):
        assert re.search(rf"^{re.escape(test_cmd)}$", ci, re.M), f"{test_cmd!r} not run verbatim by .ci/run"
    install = next(s for s in steps if s.startswith("pip install"))
    assert install.split()[-1] in ci, "CI does not install the same extra as README"


def test_slow_marker_is_registered_and_deselected_by_default():
    import tomllib

    ini = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "-m 'not slow'" in ini["addopts"]
    assert any(m.startswith("slow:") for m in ini["markers"])


def test_readme_figures_rows_are_current():
    """The deterministic figures of README's table (the check's row counts) are what
    scripts/readme_figures.py computes now; its timings are measured, not asserted."""
    import importlib.util

    import pytest

    pytest.importorskip("mujoco", reason="the rows with MuJoCo need the sim extra")
    spec = importlib.util.spec_from_file_location("readme_figures", ROOT / "scripts" / "readme_figures.py")
    figures = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(figures)
    stated = figures.readme_values(README)
    computed = figures.deterministic_rows()
    assert {k: stated.get(k) for k in computed} == computed, (
        "README's figures are stale: run `python scripts/readme_figures.py --rows-only --write`")
    assert figures.table(stated) in README, "README's figures table is not the script's format: rerun it with --write"


def test_readme_examples_run():
    parser = doctest.DocTestParser()
    test = parser.get_doctest(README, {}, "README.md", str(ROOT / "README.md"), 0)
    assert test.examples, "README has no examples"
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    runner.run(test)
    assert runner.failures == 0, f"{runner.failures} README example(s) failed"
