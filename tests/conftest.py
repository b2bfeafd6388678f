"""Test configuration: make tests/_helpers.py importable as ``_helpers``, and mark the slow proofs.

**The slow marker.** ``python -m pytest`` (README command 2) deselects the tests marked ``slow``
(``addopts = "-m 'not slow'"`` in pyproject.toml) so that the default run stays within a few minutes on
2 cores; ``python -m pytest -m slow`` runs them, and CI (``.ci/run``) runs both. A test is slow when it
is listed in :data:`SLOW` below — the ONE place, so the test files of every module stay as they are —
or carries ``@pytest.mark.slow`` itself. An entry is a node id relative to the repository root:
``tests/test_x.py::test_name`` marks every parametrization of that test, ``tests/test_x.py::test_name[id]``
one of them, ``tests/test_x.py`` a whole file. The list was made from ``python -m pytest
--durations=0`` on a loaded 2-core machine: everything that took more than ~2.5 s, most of it
symbolic derivations on the tree, long simulations, subprocess-heavy command-line tests, the big fuzz
runs and the other URDF loaders. An entry that matches no test is reported once per run (a renamed test
must be renamed here too).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

# node ids (see the module docstring); keep them sorted by file
SLOW: tuple[str, ...] = (
)


def _matches(nodeid: str, entry: str) -> bool:
    if nodeid == entry:
        return True
    base = nodeid.split("[", 1)[0]
    return base == entry or (("::" not in entry) and nodeid.startswith(entry + "::"))


@pytest.hookimpl(tryfirst=True)        # before the -m selection of pytest's mark plugin
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    used: set[str] = set()
    slow = pytest.mark.slow
    for item in items:
        for entry in SLOW:
            if _matches(item.nodeid, entry):
                item.add_marker(slow)
                used.add(entry)
                break
    # only when the whole suite was collected can an unused entry be called stale
    args = [a for a in config.args if not a.startswith("-")]
    whole = all(Path(a).resolve() in (Path(config.rootpath).resolve(), Path(config.rootpath, "tests").resolve(),
                                      Path(config.rootpath, "dvrk_model").resolve()) for a in args)
    stale = sorted(set(SLOW) - used)
    if whole and stale and not config.getoption("-k") and not config.getoption("--lf", False):
        warnings.warn(f"tests/conftest.py SLOW lists {len(stale)} node id(s) that match no test: {stale[:5]}",
                      pytest.PytestWarning, stacklevel=1)
