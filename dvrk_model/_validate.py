"""Input checks shared by the whole package (numpy only).

Every public function passes its array arguments through :func:`as_float_array`
(and its scalars through :func:`as_finite_scalar`) so that a wrong shape, a NaN, an
infinity, a complex number or an integer too large for float64 is reported as a
``ValueError`` with the argument's name, what was expected and what was received —
never propagated as a silent NaN, truncated to its real part, or raised as
``OverflowError``. The checks run under ``np.errstate(all="ignore")``: a value they
reject never prints a ``RuntimeWarning`` before the error.

Lengths and angles that enter products (the geometry) go through :func:`as_scale`:
positive and within ``[SCALE_MIN, SCALE_MAX]`` = [1e-100, 1e100], so that a product of
three of them stays a normal, finite float64 (``b = 5e-324`` or ``gamma = 1e-300``
would otherwise underflow to 0 and come back as an unnamed NaN; ``b = 1e308``
overflows in the URDF).

Batched calls go through :func:`batched_states`: every argument validated, the broadcast batch
shape computed from the shapes alone, and its number of states and the bytes of the result checked
against the limits ``batch_states`` and ``batch_bytes`` of :mod:`dvrk_model._limits` *before* anything
is converted, checked for finiteness or computed — a batch of 1e9 broadcast states (a zero-stride
``np.broadcast_to`` view, or ``(1e5, 1, 3)`` with ``(1, 1e4, 3)``) is one ``ValueError`` in
microseconds, not a ``MemoryError`` after tens of seconds.

Messages quote user-controlled text with :func:`quote` (``repr`` when the text holds
anything but plain printable characters), so a name with a line break cannot add
lines to a message; :func:`brief` is a bounded ``repr`` of any value.
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from ._limits import check_limit, limit_value

__all__ = [
    "FLOAT_MAX",
    "SCALE_MAX",
    "SCALE_MIN",
    "as_finite_scalar",
    "as_float_array",
    "as_scale",
    "batch_shape",
    "batched_states",
    "check_batch",
    "brief",
    "finite_result",
    "one_line",
    "quote",
]

SCALE_MIN = 1e-100   # smallest magnitude accepted by as_scale: (1e-100)³ = 1e-300 is still a normal float64
SCALE_MAX = 1e100    # largest: (1e100)³ = 1e300 is still finite
FLOAT_MAX = float(np.finfo(float).max)   # 1.7976931348623157e308

_repr = reprlib.Repr()
_repr.maxstring = _repr.maxother = 60
_repr.maxlist = _repr.maxtuple = _repr.maxdict = _repr.maxset = 6
_repr.maxlevel = 3
_repr.maxlong = 40


def brief(value: Any) -> str:
    """A short one-line ``repr`` of ``value`` (≤ ~100 characters, nested containers cut at depth 3)."""
    try:
        text = _repr.repr(value)
    except Exception:  # noqa: BLE001 - a __repr__ that fails (or recurses) must not hide the real error
        text = f"<{type(value).__name__}>"
    return one_line(text)


def quote(text: Any) -> str:
    """``text`` as it should appear in a message: unchanged if it is plain (non-empty, printable,
    no quotes, backslashes or surrounding blanks), otherwise its ``repr`` (newlines, control
    and bidi characters escaped). Use it for joint names, keys and file paths."""
    s = str(text)
    if s and s.isprintable() and s == s.strip() and not any(c in s for c in "'\"\\"):
        return s
    return repr(s)


def one_line(text: str) -> str:
    """``text`` with every line break (as ``str.splitlines`` counts them) and other control
    character escaped, so it prints as exactly one line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or c == " " else repr(c)[1:-1] for c in text)


def _shape_str(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def _has_complex(arr: np.ndarray) -> bool:
    if arr.dtype.kind == "c":
        return True
    return arr.dtype == object and any(isinstance(v, (complex, np.complexfloating)) for v in arr.flat)


def _to_float(name: str, value: Any, expected: str) -> np.ndarray:
    """``value`` as a float64 array; ValueError (never OverflowError, TypeError or a ComplexWarning).

    Refused besides: ``None``, text (strings are not numbers here, even ``"0.4"``), and masked arrays
    with masked entries (numpy would compute through the mask's hidden values)."""
    if value is None:
        raise ValueError(f"{name} must be a real array of shape {expected}; got None")
    if isinstance(value, (bytes, bytearray, memoryview)):
        raise ValueError(f"{name} must be a real array of shape {expected} (numbers, not bytes); got {brief(value)}")
    if isinstance(value, np.ma.MaskedArray):
        n_masked = int(np.ma.count_masked(value))
        if n_masked:
            raise ValueError(f"{name} has {n_masked} masked entr{'y' if n_masked == 1 else 'ies'}: fill them "
                             "(numpy.ma.filled) or drop those rows; a masked array is not read through its mask")
        value = np.ma.getdata(value)
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        return value
    try:
        raw = value if isinstance(value, np.ndarray) else np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:   # ragged nesting, unconvertible objects
        raise ValueError(f"{name} must be a real array of shape {expected}; got {brief(value)} "
                         f"({one_line(str(exc))})") from None
    if raw.dtype.kind in "USO" and any(isinstance(x, (str, bytes)) for x in np.ravel(raw)[:1000]):
        raise ValueError(f"{name} must be a real array of shape {expected} (numbers, not text); got {brief(value)}")
    if raw.dtype.kind in "mM":                  # numpy would read datetimes and durations as their integer counts
        raise ValueError(f"{name} must be a real array of shape {expected} (numbers, not dates or durations); "
                         f"got dtype {raw.dtype}")
    if _has_complex(raw):
        raise ValueError(f"{name} must be real; got a complex value ({brief(value)}): pass the real part "
                         "explicitly if that is what you mean")
    try:
        with np.errstate(all="ignore"):
            return raw.astype(float)
    except OverflowError:
        raise ValueError(f"{name} holds a number too large for float64 (|x| <= {FLOAT_MAX:.4g}); "
                         f"got {brief(value)}") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real array of shape {expected}; got {brief(value)} "
                         f"({one_line(str(exc))})") from None


def as_float_array(
    name: str,
    value: Any,
    shape: Sequence[int],
    *,
    batch: bool = False,
    allow_object: bool = False,
    max_abs: float | None = None,
    index_names: Sequence[str] | None = None,
) -> np.ndarray:
    """Return ``value`` as a float64 array of trailing shape ``shape``, or raise ``ValueError``.

    Parameters
    ----------
    name : argument name used in the error message.
    value : array-like of real numbers (complex values are refused, not truncated; Python
        integers beyond float64's range are refused, not raised as ``OverflowError``).
    shape : the required trailing shape, e.g. ``(3,)``.
    batch : if True, any number of leading batch axes is accepted
        (shape ``(..., *shape)``); otherwise the shape must be exactly ``shape``.
    allow_object : if True, numpy object arrays (symbolic entries) pass unchanged
        apart from the shape check; finiteness cannot be checked for them.
    max_abs : if given, every entry must satisfy ``|x| <= max_abs``.
    index_names : for a 1-d array, the user's name of each entry (``PSM.parameter_names``): a non-finite
        or too large entry is named by it (``"parameters: yaw.coulomb must be finite; got inf"``), not by
        its index.
    """
    shape = tuple(shape)
    expected = ("(..., " + ", ".join(map(str, shape)) + ")") if batch else _shape_str(shape)
    if allow_object and isinstance(value, np.ndarray) and value.dtype == object:
        arr = value
    else:
        arr = _to_float(name, value, expected)
    ok = arr.shape[arr.ndim - len(shape):] == shape if batch else arr.shape == shape
    if batch and arr.ndim < len(shape):
        ok = False
    if not ok:
        raise ValueError(f"{name} must have shape {expected}; got shape {arr.shape}")
    if arr.dtype != object:
        named = index_names is not None and arr.ndim == 1 and len(index_names) == arr.size
        finite = np.isfinite(arr)
        if not finite.all():
            bad = np.argwhere(~finite)[0]
            if named:
                raise ValueError(f"{name}: {quote(index_names[int(bad[0])])} must be finite; got {arr[tuple(bad)]}"
                                 + (" (a number beyond float64's range)" if _has_big(value, int(bad[0])) else ""))
            raise ValueError(
                f"{name} must be finite; got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
        if max_abs is not None and arr.size and np.abs(arr).max() > max_abs:
            bad = np.unravel_index(int(np.argmax(np.abs(arr))), arr.shape)
            if named:
                raise ValueError(f"{name}: {quote(index_names[int(bad[0])])} must have magnitude <= {max_abs:g}; "
                                 f"got {arr[bad]:g}")
            raise ValueError(f"{name} must have entries of magnitude <= {max_abs:g}; got {arr[bad]:g} "
                             f"at index {tuple(int(i) for i in bad)}")
    return arr


def _has_big(value: Any, k: int) -> bool:
    """True if entry ``k`` of the sequence ``value`` is a finite number (a Decimal, a Fraction) that became ±inf."""
    try:
        x = value[k]
    except Exception:  # noqa: BLE001 - any container that cannot be indexed: no extra detail
        return False
    if isinstance(x, (float, np.floating)):
        return False
    try:
        return bool(getattr(x, "is_finite", lambda: True)())
    except Exception:  # noqa: BLE001
        return False


def as_finite_scalar(name: str, value: Any, *, max_abs: float | None = None) -> float:
    """Return ``value`` as a finite float, or raise ``ValueError`` naming ``name``.

    Refused: non-numbers, complex numbers, NaN, ±inf, integers beyond float64's range,
    arrays of more than one element, and (if given) ``|value| > max_abs``.
    """
    if isinstance(value, np.ndarray):
        if value.size != 1:
            raise ValueError(f"{name} must be a single real number; got an array of shape {value.shape}")
        value = value.reshape(()).item() if value.dtype != object else value.reshape(())[()]
    if isinstance(value, (complex, np.complexfloating)):
        raise ValueError(f"{name} must be a real number; got the complex number {value!r}")  # noqa: TRY004
    if isinstance(value, (str, bytes, bool, np.bool_, np.datetime64, np.timedelta64)) or value is None:
        raise ValueError(f"{name} must be a real number; got {brief(value)}")   # "0.4" is text, True is not 1 m
    try:
        with np.errstate(all="ignore"):
            x = float(value)
    except OverflowError:
        raise ValueError(f"{name} is too large for float64 (|x| <= {FLOAT_MAX:.4g}); got {brief(value)}") from None
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number; got {brief(value)}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite; got {x}")
    if max_abs is not None and abs(x) > max_abs:
        raise ValueError(f"{name} must have magnitude <= {max_abs:g}; got {x:g}")
    return x


def as_scale(name: str, value: Any, *, unit: str = "", what: str = "",
             lower: float = SCALE_MIN, upper: float = SCALE_MAX) -> float:
    """A positive length/angle/mass that enters products: finite, ``> 0`` and in ``[lower, upper]``.

    ``unit`` (e.g. ``"m"``) and ``what`` (e.g. ``"length of the parallelogram's short side"``)
    go into the message: ``"Geometry.b must be > 0 m (length …); got -1.0"``, or for a
    subnormal/huge value ``"Geometry.b must be between 1e-100 and 1e+100 m (length …) …; got 5e-324"``.
    """
    x = as_finite_scalar(name, value)
    u = f" {unit}" if unit else ""
    w = f" ({what})" if what else ""
    if x <= 0:
        raise ValueError(f"{name} must be > 0{u}{w}; got {x!r}")
    if not lower <= x <= upper:
        raise ValueError(f"{name} must be between {lower:g} and {upper:g}{u}{w}: beyond that float64 products "
                         f"underflow to 0 or overflow; got {x!r}")
    return x


def batch_shape(**arrays: tuple[np.ndarray, int]) -> tuple[int, ...]:
    """Broadcast the leading (batch) shapes of several arrays.

    Each keyword is ``name=(array, core_ndim)``; the batch shape of an array is
    its shape without the trailing ``core_ndim`` axes. Raises ``ValueError``
    naming the arguments if they do not broadcast.
    """
    shapes = {k: a.shape[: a.ndim - nd] for k, (a, nd) in arrays.items()}
    try:
        return tuple(np.broadcast_shapes(*shapes.values()))
    except ValueError:
        desc = ", ".join(f"{k} batch shape {s}" for k, s in shapes.items())
        raise ValueError(f"batch shapes do not broadcast: {desc}") from None


def check_batch(what: str, batch: Sequence[int], out_per_state: int = 0, arguments: Any = "",
                limits: tuple[float, float] | None = None) -> int:
    """The number of states of the batch shape ``batch``, or ``ValueError`` (one line) if it exceeds
    the limit ``batch_states``, or if the result it implies (``out_per_state`` float64 entries per state)
    exceeds ``batch_bytes`` (:mod:`dvrk_model._limits`; each raised by its environment variable).

    ``what`` names the call (``"PSM.rnea"``), ``arguments`` where the batch comes from (``"qbar (100000, 1),
    qbar_d (1, 10000)"``: the shapes were broadcast; a single name: that argument's own batch). Only the
    shape is read: nothing is allocated, so the refusal takes microseconds whatever the size.
    ``arguments`` may be a callable that returns that text (built only for a refusal); ``limits`` the two
    limits' current values, ``(batch_states, batch_bytes)``, when the caller has read them already.
    """
    states = math.prod(int(s) for s in batch)
    max_states, max_bytes = limits if limits is not None else (limit_value("batch_states"), limit_value("batch_bytes"))
    if states <= max_states and (not out_per_state or states * int(out_per_state) * 8 <= max_bytes):
        return states                                    # the common case: no message to build
    if callable(arguments):
        arguments = arguments()
    shape = tuple(int(s) for s in batch)
    if not arguments:
        where = f"{what}: the batch of shape {shape}"
    elif "," in arguments or "(" in arguments:
        where = f"{what}: the batch of shape {shape} broadcast from {arguments}"
    else:
        where = f"{what}: the batch of {arguments}, shape {shape}"
    check_limit("batch_states", states, f"{where}: states")
    if out_per_state:
        check_limit("batch_bytes", states * int(out_per_state) * 8,
                    f"{where}: result bytes ({states} states x {int(out_per_state)} float64)")
    return states


def _check_own_batch(what: str, name: str, shape: tuple[int, ...], out_per_state: int,
                     limits: tuple[float, float]) -> None:
    """:func:`check_batch` of one argument's own batch (its leading axes: a state is its last axis)."""
    if shape:
        check_batch(what, shape[:-1], out_per_state, name, limits)


def batched_states(what: str, m: int, out_per_state: int = 0, *, optional: bool = False,
                   **arrays: Any) -> dict[str, Any]:
    """The one validation path of a batched call: each keyword array as a finite float64 array of shape
    ``(..., m)`` (:func:`as_float_array`; with ``optional``, ``None`` passes through for every array but
    the first — the rates of ``dvrk.joints_from_dvrk`` —, else it is refused by name), their
    batch shapes broadcast (:func:`batch_shape`), and the broadcast batch checked with
    :func:`check_batch` (``out_per_state`` result entries per state) — each array's own batch before it is
    converted, the broadcast one before anything is computed.

    >>> import numpy as np
    >>> q = np.broadcast_to(np.zeros(3), (10**9, 3))            # 1e9 states, no memory
    >>> batched_states("f", 3, 3, q=q)
    Traceback (most recent call last):
    ...
    ValueError: f: the batch of q, shape (1000000000,): states = 1000000000 exceeds the limit of 10000000 (states in one batched call, after broadcasting the arguments' batch shapes); set the environment variable DVRK_MODEL_MAX_BATCH_STATES to raise it
    """
    limits = (limit_value("batch_states"), limit_value("batch_bytes"))       # read once per call
    first = next(iter(arrays), None)
    out: dict[str, Any] = {}
    for k, v in arrays.items():
        if optional and v is None and k != first:
            out[k] = None
            continue
        if isinstance(v, np.ndarray):                   # its own batch, before it is converted or scanned
            _check_own_batch(what, k, v.shape, out_per_state, limits)
        arr = as_float_array(k, v, (m,), batch=True)
        if not isinstance(v, np.ndarray):               # a sequence: its batch once it has a shape
            _check_own_batch(what, k, arr.shape, out_per_state, limits)
        out[k] = arr
    given = {k: (v, 1) for k, v in out.items() if v is not None}
    if len(given) > 1:
        batch = batch_shape(**given)
        check_batch(what, batch, out_per_state,
                    lambda: ", ".join(f"{k} {v.shape[:-1]}" for k, (v, _) in given.items()), limits)
    return out


def _max_abs(v: Any) -> float | None:
    try:
        with np.errstate(all="ignore"):
            a = np.abs(np.asarray(v, dtype=float))
        return float(np.nanmax(a)) if a.size and not np.all(np.isnan(a)) else 0.0
    except (TypeError, ValueError, OverflowError):
        return None


def finite_result(what: str, out: np.ndarray, **inputs: Any) -> np.ndarray:
    """Return ``out`` if it is finite; otherwise raise ``ValueError`` naming ``what`` and the inputs.

    Finite inputs can still overflow float64 (e.g. a velocity of 1e200 rad/s squared);
    this turns that into an error instead of a silent NaN/inf. Pass every input the
    result depends on — the state (``q=…, qd=…``) AND the model's numbers (``g0=…``,
    ``parameters=…``, ``geometry=…``): the message lists them largest first, so the one
    that overflowed is named first. Object (symbolic) results are returned unchecked.
    """
    out_arr = np.asarray(out)
    if out_arr.dtype == object or np.all(np.isfinite(out_arr)):
        return out
    sizes = [(k, _max_abs(v)) for k, v in inputs.items()]
    sizes.sort(key=lambda kv: -1.0 if kv[1] is None else kv[1], reverse=True)
    desc = ", ".join(f"max |{k}| = {'?' if m is None else f'{m:.3g}'}" for k, m in sizes)
    bad = np.argwhere(~np.isfinite(out_arr))[0]
    where = f" (entry {tuple(int(i) for i in bad)} is {out_arr[tuple(bad)]})" if out_arr.ndim else ""
    raise ValueError(f"{what} overflowed float64 (non-finite result{where})"
                     + (f" for {desc}" if desc else "")
                     + "; the inputs are far outside any physical range")
