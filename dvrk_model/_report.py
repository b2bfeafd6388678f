"""Rows of a cross-check report, shared by :mod:`dvrk_model.check` and the robot checks.

A row names one comparison, the largest error measured, and the tolerance it
must stay under. ``NaN`` errors fail (never a silent pass).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from typing import Iterable, Sequence

__all__ = ["CheckRow", "format_table", "rows_to_json", "all_passed"]


@dataclass(frozen=True)
class CheckRow:
    """One comparison: ``name``, largest ``error`` observed, ``tolerance``, free-text ``detail``."""

    name: str
    error: float
    tolerance: float
    detail: str = ""

    @property
    def passed(self) -> bool:
        return bool(math.isfinite(self.error) and self.error <= self.tolerance)


def all_passed(rows: Iterable[CheckRow]) -> bool:
    return all(r.passed for r in rows)


def format_table(rows: Sequence[CheckRow], title: str = "") -> str:
    """A fixed-width text table: check, max error, tolerance, result."""
    w = max([len("check")] + [len(r.name) for r in rows])
    lines = [title] if title else []
    lines.append(f"{'check':<{w}}  {'max error':>10}  {'tolerance':>9}  result")
    lines.append("-" * (w + 31))
    for r in rows:
        res = "pass" if r.passed else "FAIL"
        lines.append(f"{r.name:<{w}}  {r.error:>10.2e}  {r.tolerance:>9.0e}  {res}" + (f"  {r.detail}" if r.detail else ""))
    n_fail = sum(not r.passed for r in rows)
    lines.append(f"checks: {len(rows) - n_fail} of {len(rows)} pass" + (f", {n_fail} FAIL" if n_fail else ""))
    return "\n".join(lines)


def rows_to_json(rows: Sequence[CheckRow], **meta: object) -> str:
    """JSON object ``{"passed": bool, "rows": [...], **meta}``."""
    data = {"passed": all_passed(rows), **meta,
            "rows": [{**asdict(r), "passed": r.passed} for r in rows]}
    return json.dumps(data, indent=2, allow_nan=True)


# ---- which code ran: the header of a report -------------------------------------------------------
