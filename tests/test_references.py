"""Issue 23: the package points to files that are in the repository — its mathematics is ``docs/model.md``.

The specification the docstrings used to cite was never in the repository; every citation of it became a pointer to a section of
``docs/model.md``. These tests fail if a citation of the missing file comes back, or if a pointer names a
section that ``docs/model.md`` does not have.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "model.md"

#: folders exempt from the search (none: every file of the repository points to docs/model.md)
NOT_YET: tuple[str, ...] = ()
#: the name of the missing file, assembled so that this file does not cite it
MISSING = "SP" + "EC"
CITATION = re.compile(rf"\b{MISSING}\b")
POINTER = re.compile(r"(?:docs/model\.md|\[model\]\(model\.md\))((?:'s)?(?:\s*(?:,|and)?\s*§\d+(?:–§\d+)?)+)")
TEXT_SUFFIXES = {".py", ".md", ".toml", ".json", ".txt", ".cfg", ".in", ".c", ".h", ".yml", ".yaml", ".xml", ".urdf",
                 ".csv", ".rst", ""}


def _tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True, timeout=60)
        names = out.stdout.splitlines()
    except (OSError, subprocess.SubprocessError):        # not a git checkout (an sdist): walk the tree
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()
                 and not any(part.startswith(".") or part in ("build", "dist") for part in p.relative_to(ROOT).parts)]
    return sorted(n for n in names if Path(n).suffix in TEXT_SUFFIXES and (ROOT / n).is_file())


def _text(name: str) -> str | None:
    try:
        return (ROOT / name).read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return None


def test_the_files_are_found():
    names = _tracked_files()
    assert "docs/model.md" in names and "dvrk_model/psm.py" in names and "tests/test_references.py" in names


def test_no_file_cites_the_missing_spec():
    hits = []
    for name in _tracked_files():
        if name.startswith(NOT_YET):
            continue
        text = _text(name)
        if text is None:
            continue
        hits += [f"{name}:{i}: {line.strip()[:100]}" for i, line in enumerate(text.splitlines(), 1)
                 if CITATION.search(line)]
    assert not hits, f"{len(hits)} citations of {MISSING}.md (not in the repository): point to docs/model.md\n" + \
        "\n".join(hits)


def test_the_citation_pattern_finds_a_citation():
    """The control: the pattern matches what the old citations looked like, and not the new ones."""
    assert CITATION.search(f"Source: {MISSING}.md §2–§5") and CITATION.search(f"({MISSING} §13)")
    assert not CITATION.search("Source: docs/model.md §2–§5 (the MODEL_ROWS of SPECTRA)")


def _sections() -> set[int]:
    return {int(n) for n in re.findall(r"(?m)^## §(\d+) ", MODEL.read_text(encoding="utf-8"))}


def test_model_md_has_its_numbered_sections():
    assert _sections() == set(range(1, 15))


@pytest.mark.parametrize("name", [n for n in _tracked_files() if not n.startswith(NOT_YET)
                                  and n.endswith((".py", ".md", ".toml", ".json"))])
def test_every_pointer_names_a_section_of_model_md(name):
    text = _text(name)
    if text is None or "model.md" not in text:
        return
    sections = _sections()
    for m in POINTER.finditer(text.replace("\\u00a7", "§")):
        for a, b in re.findall(r"§(\d+)(?:–§(\d+))?", m.group(1)):
            for k in range(int(a), int(b or a) + 1):
                assert k in sections, f"{name}: {m.group(0)!r} names §{k}, which docs/model.md does not have"


#: notes kept outside the repository (the project's reference summaries of the dVRK's files), assembled so
#: that this file does not cite them
OUTSIDE = re.compile("ref/dvrk-" + r"[a-z-]+\.md|shared/" + "ref/")


def test_no_file_cites_the_reference_notes_outside_the_repository():
    """The arm files, docstrings and tests name the public dVRK files themselves (sawIntuitiveResearchKit,
    jhu-dvrk, WPI-AIM), not notes that are not in the repository."""
    found = [f"{name}:{k}: {line.strip()}" for name in _tracked_files() if not name.startswith("tests/data/")
             for k, line in enumerate((ROOT / name).read_text(encoding="utf-8", errors="replace").splitlines(), 1)
             if OUTSIDE.search(line)]
    assert not found, f"{len(found)} citations of notes outside the repository, e.g. {found[0]}"
