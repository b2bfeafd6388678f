"""docs/benchmark.md and the README's Speed table show one run of scripts/bench_dynamics.py.

``python scripts/bench_dynamics.py --write-docs`` writes the run's numbers (``docs/benchmark.json``),
the README's table and docs/benchmark.md's report and targets from them. These tests fail if a figure is
edited by hand, or if the committed JSON and the documents come from different runs: the tables are
re-rendered here from the JSON, and every line the report prints for the head-to-head must be in the
committed report.
"""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = runpy.run_path(str(ROOT / "scripts" / "bench_dynamics.py"), run_name="bench")
DOC = json.loads((ROOT / "docs" / "benchmark.json").read_text(encoding="utf-8"))


def _block(path: Path, key: str) -> str:
    text = path.read_text(encoding="utf-8")
    begin, end = (m.format(key) for m in BENCH["MARK"])
    assert begin in text and end in text, f"{path.name}: the markers of {key!r} are missing"
    return text[text.index(begin) + len(begin):text.index(end)].strip("\n")


def test_readme_speed_table_is_the_committed_run():
    assert _block(ROOT / "README.md", "speed table") == BENCH["readme_table"](DOC)


def test_benchmark_targets_are_the_committed_run():
    assert _block(ROOT / "docs" / "benchmark.md", "targets") == BENCH["targets_table"](DOC)


def test_benchmark_report_is_the_committed_run():
    report = _block(ROOT / "docs" / "benchmark.md", "report")
    lines = BENCH["format_head_to_head"](DOC["head_to_head"], DOC["peak"]) + BENCH["format_threads"](DOC["threads"])
    missing = [ln for ln in lines if ln.strip() and ln not in report]
    assert not missing, f"{len(missing)} lines of the committed run are not in docs/benchmark.md, e.g. {missing[0]!r}"


def test_splice_refuses_a_text_without_its_markers():
    with pytest.raises(ValueError, match="markers"):
        BENCH["splice"]("no markers here", "report", "x")
    begin, end = (m.format("k") for m in BENCH["MARK"])
    assert BENCH["splice"](f"a\n{begin}\nold\n{end}\nb", "k", "new") == f"a\n{begin}\nnew\n{end}\nb"
