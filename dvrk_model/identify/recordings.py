"""Recordings: reading and writing the files of samples (formats ``wpi`` and ``csv``, dVRK conventions)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_open, read_text_limited
from ..model import N_ACTUATED
from ._common import CSV_Q, CSV_QD, CSV_TAU, CSV_TIME, FORMATS, RATE_RTOL, WPI_RATE


@dataclass(frozen=True, eq=False)
class Recording:
    """Samples at a constant rate, in the dVRK's joint conventions.

    ``q`` (N, 3): yaw [rad], pitch [rad], insertion [m] (``measured_js``); ``qd`` (N, 3) their
    rates or None (differentiate q); ``tau`` (N, 3) efforts [N·m, N·m, N] or None (prediction
    only); ``rate`` [Hz]; ``source`` a file name for messages.
    """

    q: np.ndarray
    qd: np.ndarray | None
    tau: np.ndarray | None
    rate: float
    source: str = "recording"

    def __post_init__(self) -> None:
        q = np.asarray(self.q, dtype=float)
        if q.ndim != 2 or q.shape[1] != N_ACTUATED:
            raise ValueError(f"Recording.q must have shape (N, {N_ACTUATED}); got shape {q.shape}")
        for name in ("qd", "tau"):
            v = getattr(self, name)
            if v is not None and np.shape(v) != q.shape:
                raise ValueError(f"Recording.{name} must have the shape of q {q.shape}; got shape {np.shape(v)}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"Recording.rate must be a finite number > 0 Hz; got {self.rate}")
        for name in ("q", "qd", "tau"):
            v = getattr(self, name)
            if v is not None:
                v = np.array(v, dtype=float)
                rows = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
                if rows.size:
                    raise ValueError(f"{self.source}: {name} has non-finite values (NaN or inf) in "
                                     f"{_rows(rows)}; remove or repair those samples")
                v.flags.writeable = False
                object.__setattr__(self, name, v)

    @property
    def n(self) -> int:
        return len(self.q)


def _rows(rows: np.ndarray, base: int = 0) -> str:
    """'sample 3' / 'samples 3, 4, 9 and 12 more' (0-based sample indices + base)."""
    shown = ", ".join(str(int(r) + base) for r in rows[:5])
    more = f" and {rows.size - 5} more" if rows.size > 5 else ""
    return f"sample{'s' if rows.size > 1 else ''} {shown}{more} (0-based)"


def _read_table(path: Path, header: bool) -> tuple[list[str] | None, np.ndarray]:
    """Comma-separated numbers; every row the same number of fields (error names the line)."""
    text = read_text_limited(path, "recording_bytes", what="recording")   # DVRK_MODEL_MAX_RECORDING_BYTES
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: the recording is empty")
    from .._limits import check_limit

    check_limit("recording_samples", len(lines) - bool(header), f"the samples of {path}")
    names = None
    if header:
        names = [s.strip() for s in lines[0][1].split(",")]
        lines = lines[1:]
        if not lines:
            raise ValueError(f"{path}: the recording has a header but no samples")
    width = len(names) if names is not None else len(lines[0][1].split(","))
    out = np.empty((len(lines), width))
    for r, (lineno, ln) in enumerate(lines):
        fields = ln.split(",")
        if len(fields) != width:
            raise ValueError(f"{path}: line {lineno} has {len(fields)} comma-separated fields; expected {width} "
                             f"(as {'the header' if header else 'line ' + str(lines[0][0])})")
        try:
            out[r] = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise ValueError(f"{path}: line {lineno}: {bad.strip()!r} is not a number") from None
    return names, out


def _is_float(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_recording(path: str | Path, fmt: str = "wpi", rate: float | None = None) -> Recording:
    """Read a recording file (see the module docstring for the formats) → :class:`Recording`.

    ``rate`` [Hz]: the sampling rate. ``wpi``: default :data:`WPI_RATE`. ``csv``: taken from the
    ``t`` column if there is one (and checked against ``rate`` if both are given), else required.
    Errors (``ValueError``) name the file and the line or column: a wrong number of columns, a
    field that is not a number, NaN or inf values, a missing column, a non-uniform or
    contradictory time column.
    """
    path = Path(path)
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a finite number > 0 Hz; got {rate}")
    if fmt == "wpi":
        _, data = _read_table(path, header=False)
        ncol = data.shape[1]
        if ncol % 3 or ncol < 3 * N_ACTUATED:
            raise ValueError(f"{path}: a wpi recording has 3·k columns (k ≥ {N_ACTUATED} joints: positions, "
                             f"velocities, efforts), e.g. 21 for the dVRK PSM; got {ncol} columns")
        k = ncol // 3
        j = np.arange(N_ACTUATED)
        return Recording(data[:, j], data[:, k + j], data[:, 2 * k + j], WPI_RATE if rate is None else rate,
                         str(path))
    names, data = _read_table(path, header=True)
    assert names is not None
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{path}: the header names column {dup[0]!r} more than once")
    missing = [c for c in CSV_Q if c not in names]
    if missing:
        raise ValueError(f"{path}: the header must name the columns {', '.join(CSV_Q)} (positions); "
                         f"missing {', '.join(missing)} (header: {', '.join(names)})")

    def cols(group: tuple[str, ...]) -> np.ndarray | None:
        present = [c in names for c in group]
        if not any(present):
            return None
        if not all(present):
            miss = [c for c, p in zip(group, present) if not p]
            raise ValueError(f"{path}: give all of {', '.join(group)} or none; missing {', '.join(miss)}")
        return data[:, [names.index(c) for c in group]]

    if CSV_TIME in names:
        t = data[:, names.index(CSV_TIME)]
        if not np.all(np.isfinite(t)):
            raise ValueError(f"{path}: column t has non-finite values in {_rows(np.flatnonzero(~np.isfinite(t)))}")
        dt = np.diff(t)
        if t.size < 2 or np.any(dt <= 0):
            raise ValueError(f"{path}: column t must increase strictly (s)")
        step = float(np.median(dt))
        if np.max(np.abs(dt - step)) > 0.1 * step:
            worst = int(np.argmax(np.abs(dt - step)))
            raise ValueError(f"{path}: column t is not uniformly sampled: step {dt[worst]:.6g} s between samples "
                             f"{worst} and {worst + 1}, median {step:.6g} s (resample to a constant rate)")
        t_rate = 1.0 / step
        if not (math.isfinite(t_rate) and t_rate > 0):
            raise ValueError(f"{path}: column t has a time step of {step:.3g} s: not a usable sampling rate")
        if rate is not None and abs(t_rate - rate) > RATE_RTOL * rate:
            raise ValueError(f"{path}: --rate {rate:g} Hz contradicts column t ({t_rate:.6g} Hz)")
        rate = t_rate if rate is None else rate
    if rate is None:
        raise ValueError(f"{path}: a csv recording needs a column t (s) or a rate (--rate HZ)")
    return Recording(data[:, [names.index(c) for c in CSV_Q]], cols(CSV_QD), cols(CSV_TAU), rate, str(path))


def write_recording(path: str | Path, q: np.ndarray, qd: np.ndarray | None, tau: np.ndarray | None,
                    rate: float, fmt: str = "csv") -> Path:
    """Write samples (dVRK conventions, (N, 3) each) as a recording :func:`read_recording` reads.

    ``wpi``: positions, velocities, efforts (9 columns, all three needed); ``csv``: header
    ``t, q_*, [qd_*], [tau_*]`` with t = i / rate.
    """
    q = np.asarray(q, dtype=float)
    if fmt == "wpi":
        if qd is None or tau is None:
            raise ValueError("a wpi recording needs velocities and efforts")
        data, header = np.hstack([q, qd, tau]), None
    elif fmt == "csv":
        parts, names = [np.arange(len(q))[:, None] / rate, q], [CSV_TIME, *CSV_Q]
        for arr, group in ((qd, CSV_QD), (tau, CSV_TAU)):
            if arr is not None:
                parts.append(np.asarray(arr, dtype=float))
                names += group
        data, header = np.hstack(parts), ",".join(names)
    else:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    with atomic_open(path) as fh:
        if header:
            fh.write(header + "\n")
        for row in data:
            fh.write(",".join(repr(float(x)) for x in row) + "\n")
    return Path(path)
