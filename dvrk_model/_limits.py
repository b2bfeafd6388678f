"""Input limits: how big a file, how many samples, how long a simulation a command accepts.

Every limit has a default and an environment variable that changes it (read at the moment
the limit is checked, so it works for the command lines and for library calls alike)::

    DVRK_MODEL_MAX_SAMPLES=2000000 python -m dvrk_model.check --samples 1500000

A request beyond a limit is refused up front, before any work or allocation, with one line
that names the argument, the limit and the variable that raises it (a ``ValueError``, so the
commands exit 2). :func:`limits_table` is the README's "Input limits" table.

>>> check_limit("samples", 10**9, "--samples")
Traceback (most recent call last):
...
ValueError: --samples = 1000000000 exceeds the limit of 100000 (random states of check/robots); set the environment variable DVRK_MODEL_MAX_SAMPLES to raise it
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

__all__ = ["LIMITS", "Limit", "check_limit", "limit", "limit_value", "limits_table"]


@dataclass(frozen=True)
class Limit:
    """One input limit: ``default`` (in ``unit``), the environment variable ``env`` that overrides
    it, and ``what`` it bounds (one phrase, also the README's description)."""

    default: float
    env: str
    unit: str
    what: str
    applies_to: str

    @property
    def how_to_change(self) -> str:
        return f"set the environment variable {self.env} to raise it"


MiB = 1 << 20

LIMITS: dict[str, Limit] = {
    "params_bytes": Limit(1 * MiB, "DVRK_MODEL_MAX_PARAMS_BYTES", "bytes", "size of a parameter file",
                          "`--params` of check/urdf, `params.load_params`"),
    "params_depth": Limit(32, "DVRK_MODEL_MAX_PARAMS_DEPTH", "levels", "nesting of tables/arrays in a parameter file",
                          "`--params`, `params.load_params`"),
    "urdf_bytes": Limit(8 * MiB, "DVRK_MODEL_MAX_URDF_BYTES", "bytes", "size of a URDF file read",
                        "`check --urdf`"),
    "mjcf_elements": Limit(100_000, "DVRK_MODEL_MAX_MJCF_ELEMENTS", "elements",
                           "elements of an MJCF read, after expanding its `<replicate>` elements", "`check --mjcf`"),
    "urdf_links": Limit(1000, "DVRK_MODEL_MAX_URDF_LINKS", "links", "links (or joints) of a URDF read",
                        "`check --urdf`"),
    "recording_bytes": Limit(512 * MiB, "DVRK_MODEL_MAX_RECORDING_BYTES", "bytes", "size of a recording read",
                             "`identify --data`"),
    "recording_samples": Limit(1_000_000, "DVRK_MODEL_MAX_RECORDING_SAMPLES", "samples",
                               "samples (rows) of a recording read (identification: ~0.6 KB per sample plus ~0.35 GB)",
                               "`identify --data`, `estimate --data`"),
    "samples": Limit(100_000, "DVRK_MODEL_MAX_SAMPLES", "states", "random states of check/robots",
                     "`check --samples`, `robots --samples`"),
    "batch_states": Limit(10_000_000, "DVRK_MODEL_MAX_BATCH_STATES", "states",
                          "states in one batched call, after broadcasting the arguments' batch shapes",
                          "every batched `PSM` method, `dvrk` joint/effort maps and frames, `TreeModel`"),
    "batch_bytes": Limit(2048 * MiB, "DVRK_MODEL_MAX_BATCH_BYTES", "bytes",
                         "bytes of the result of one batched call (states × result entries per state × 8)",
                         "every batched `PSM` method (e.g. `regressor`: 2208 bytes per state), `dvrk`, `TreeModel`"),
    "duration": Limit(3600, "DVRK_MODEL_MAX_DURATION", "s", "simulated time",
                      "`simulate --duration`, `simulate.simulate`"),
    "output_samples": Limit(1_000_000, "DVRK_MODEL_MAX_OUTPUT_SAMPLES", "samples",
                            "output samples of a simulation (duration × sample rate + 1)",
                            "`simulate --duration/--sample-rate`, `simulate.simulate`"),
    "integration_steps": Limit(20_000, "DVRK_MODEL_MAX_INTEGRATION_STEPS", "steps",
                               "steps a simulation needs (duration × fastest closed-loop rate / 4)",
                               "`simulate`, `simulate.simulate` (stiff gains, e.g. `--kp 1e12`)"),
    "evaluations_per_second": Limit(50_000, "DVRK_MODEL_MAX_EVALUATIONS_PER_SECOND", "evaluations/s",
                                    "evaluations of the closed loop per simulated second (of at least 1 s) before a "
                                    "crawling solver is stopped (stiff, or sliding on a friction discontinuity)",
                                    "`simulate`, `simulate.simulate` (runs take ~2 000/s)"),
    # ---- identify excite / fit (ident) ----
    "excite_periods": Limit(1000, "DVRK_MODEL_MAX_EXCITE_PERIODS", "periods", "periods an excitation writes",
                            "`identify excite --periods`"),
    "excite_harmonics": Limit(30, "DVRK_MODEL_MAX_EXCITE_HARMONICS", "harmonics", "harmonics per joint of an excitation",
                              "`identify excite --harmonics`"),
    "excite_rows": Limit(2_000_000, "DVRK_MODEL_MAX_EXCITE_ROWS", "rows",
                         "rows an excitation file holds (periods × rate / base frequency)",
                         "`identify excite --periods/--rate/--base-frequency`"),
    "excite_random": Limit(1000, "DVRK_MODEL_MAX_EXCITE_RANDOM", "trajectories", "random starts of an excitation",
                           "`identify excite --random`"),
    "excite_maxiter": Limit(10_000, "DVRK_MODEL_MAX_EXCITE_MAXITER", "iterations", "optimiser iterations of an excitation",
                            "`identify excite --maxiter`"),
    "identify_folds": Limit(50, "DVRK_MODEL_MAX_IDENTIFY_FOLDS", "blocks", "time blocks of a cross-validation",
                            "`identify fit/calibrate --folds`"),
}


def _fmt(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e16:
        return str(int(x))
    return f"{x:g}"


def limit(name: str, value: Any, maximum: float, how_to_change: str = "", what: str = "") -> Any:
    """Return ``value`` if ``value <= maximum``; otherwise raise ``ValueError`` in one line:
    ``"{name} = {value} exceeds the limit of {maximum} ({what}); {how_to_change}"``.

    ``value`` is any real number (an ``int`` of any size is compared exactly).
    """
    if value <= maximum:
        return value
    shown = _fmt(value) if not isinstance(value, int) or abs(value) < 10**30 else f"an integer of {len(str(abs(value)))} digits"
    msg = f"{name} = {shown} exceeds the limit of {_fmt(maximum)}"
    if what:
        msg += f" ({what})"
    if how_to_change:
        msg += f"; {how_to_change}"
    raise ValueError(msg)


def limit_value(key: str) -> float:
    """The current value of limit ``key`` of :data:`LIMITS`: its environment variable if set, else the default.

    Raises ``ValueError`` naming the variable if it is set to something that is not a number > 0.
    """
    lim = LIMITS[key]
    text = os.environ.get(lim.env)
    if text is None or not text.strip():
        return lim.default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"environment variable {lim.env} must be a number > 0 ({lim.unit}); got {text!r}")
    return int(value) if value.is_integer() else value


def check_limit(key: str, value: Any, name: str) -> Any:
    """:func:`limit` with the maximum, the description and the how-to of ``LIMITS[key]``; returns ``value``."""
    lim = LIMITS[key]
    return limit(name, value, limit_value(key), lim.how_to_change, lim.what)


def limits_table() -> str:
    """The Markdown table of every limit (defaults, not the current environment) for the README."""
    def shown(lim: Limit) -> str:
        if lim.unit == "bytes":
            return f"{lim.default / MiB:g} MiB"
        return f"{_fmt(lim.default)} {lim.unit}"

    rows = ["| limit | default | environment variable | applies to |", "|---|---|---|---|"]
    rows += [f"| {lim.what} | {shown(lim)} | `{lim.env}` | {lim.applies_to} |" for lim in LIMITS.values()]
    return "\n".join(rows)
