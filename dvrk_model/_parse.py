"""Safe reading of a TOML or JSON document (the parameter files): bounded, flat enough, unambiguous.

:func:`load_document` is the only place a parameter file's bytes become Python objects.
Whatever the bytes, it returns a ``dict`` or raises ONE exception, the class given as
``error`` (a ``ValueError``), whose one-line message starts with the (quoted) file name:

- the file is read with a size limit (``LIMITS["params_bytes"]``: 1 MiB,
  ``DVRK_MODEL_MAX_PARAMS_BYTES``) — ``/dev/zero`` or a 1 GB file is refused, not read;
- it must be UTF-8 (a byte-order mark is allowed) and well-formed TOML (``tomllib``, or
  ``tomli`` on Python 3.10) or JSON, chosen by the suffix ``.toml`` / ``.json``;
- nesting is limited (``LIMITS["params_depth"]``: 32 levels, ``DVRK_MODEL_MAX_PARAMS_DEPTH``):
  ``[[[[…`` 100 000 deep is an error, not a ``RecursionError``;
- a key given twice in one JSON object is an error naming it (``geometry.b: duplicate key``),
  as TOML already requires (``tomllib`` refuses to overwrite a value);
- numbers must fit float64: NaN, ±Infinity (and JSON numbers like ``1e400`` that read as
  inf) and integers beyond ±1.8e308 (``b = 1000…0`` with 400 digits) are errors naming the key;
- the top level must be a table (a JSON object).

Keys and file names in messages are quoted (:func:`dvrk_model._validate.quote`) when they
hold anything but plain printable characters, so a key with a line break cannot forge lines.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from ._io import read_text_limited
from ._limits import LIMITS, limit_value
from ._validate import FLOAT_MAX, one_line, quote

__all__ = ["SUFFIXES", "check_mjcf_size", "key_path", "load_document", "loads_document"]

SUFFIXES = (".toml", ".json")


def key_path(parts: tuple[Any, ...] | list[Any]) -> str:
    """``("links", 0, "mass")`` → ``links[0].mass``; keys that are not plain identifiers are quoted
    (``geometry['a\\nb']``). The empty path is ``(top level)``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif isinstance(p, str) and p.isidentifier() and p.isascii():
            out += f".{p}" if out else p
        else:
            out += f"[{p!r}]"
    return out or "(top level)"


class _Dup:
    """Duplicate keys seen by the JSON object hook: id of the dict → the repeated keys."""

    def __init__(self) -> None:
        self.found: dict[int, list[str]] = {}

    def hook(self, pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        dups: list[str] = []
        for k, v in pairs:
            if k in out and k not in dups:
                dups.append(k)
            out[k] = v
        if dups:
            self.found[id(out)] = dups
        return out


def _toml_module() -> Any:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError:
            raise ValueError("reading TOML needs Python >= 3.11 (tomllib) or the tomli package "
                             "(pip install tomli); use a .json parameter file instead") from None
    return tomllib


def _walk(data: Any, max_depth: int, dups: dict[int, list[str]]) -> None:
    """Iterative (no recursion) check of depth, duplicate keys and numbers; ValueError ``"path: …"``."""
    stack: list[tuple[Any, tuple[Any, ...], int]] = [(data, (), 1)]
    while stack:
        x, path, depth = stack.pop()
        if isinstance(x, (dict, list)):
            if depth > max_depth:
                raise ValueError(f"{key_path(path)}: nested more than {max_depth} levels deep; "
                                 f"{LIMITS['params_depth'].how_to_change}")
            if isinstance(x, dict):
                if id(x) in dups:
                    k = dups[id(x)][0]
                    raise ValueError(f"{key_path(path + (k,))}: duplicate key (each key may appear once in a table)")
                stack.extend((v, path + (k,), depth + 1) for k, v in x.items())
            else:
                stack.extend((v, path + (i,), depth + 1) for i, v in enumerate(x))
        elif isinstance(x, bool):
            continue
        elif isinstance(x, int):
            if abs(x) > FLOAT_MAX:
                raise ValueError(f"{key_path(path)}: an integer of {len(str(abs(x)))} digits is too large "
                                 f"for a float64 number (|x| <= {FLOAT_MAX:.4g})")
        elif isinstance(x, float) and not math.isfinite(x):
            raise ValueError(f"{key_path(path)}: must be finite (a number within ±{FLOAT_MAX:.4g}); got {x}")


def loads_document(text: str, fmt: str, *, max_depth: int | None = None) -> dict[str, Any]:
    """Parse ``text`` as ``fmt`` (``"toml"`` or ``"json"``) with the checks of the module docstring
    (all but the size); raises ``ValueError`` with a message WITHOUT the file name."""
    if max_depth is None:
        max_depth = int(limit_value("params_depth"))
    dup = _Dup()
    try:
        if fmt == "toml":
            tomllib = _toml_module()
            data = tomllib.loads(text)
        elif fmt == "json":
            data = json.loads(text, object_pairs_hook=dup.hook)
        else:
            raise ValueError(f"unknown document format {fmt!r}; expected 'toml' or 'json'")
    except RecursionError:
        raise ValueError(f"nested more than {max_depth} levels deep; {LIMITS['params_depth'].how_to_change}") from None
    except ValueError as exc:  # tomllib.TOMLDecodeError and json.JSONDecodeError are ValueErrors
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if msg.startswith(("reading TOML needs", "unknown document format")):
            raise
        raise ValueError(f"malformed {fmt.upper()}: {one_line(msg)}") from None
    if not isinstance(data, dict):
        raise ValueError(f"the file must hold a table (a JSON object) at the top level; got {type(data).__name__}")  # noqa: TRY004
    _walk(data, max_depth, dup.found)
    return data


def load_document(path: str | os.PathLike[str], *, error: type[ValueError] = ValueError,
                  max_bytes: int | None = None, max_depth: int | None = None) -> dict[str, Any]:
    """Read the TOML (``.toml``) or JSON (``.json``) file ``path`` safely and return its top-level table.

    Every problem raises ``error`` (a ``ValueError`` subclass, e.g. ``params.ParamsError``) with a
    one-line message ``"{path}: {problem}"``. ``max_bytes`` / ``max_depth`` default to
    ``LIMITS["params_bytes"]`` (1 MiB) / ``LIMITS["params_depth"]`` (32), which the environment
    variables ``DVRK_MODEL_MAX_PARAMS_BYTES`` / ``DVRK_MODEL_MAX_PARAMS_DEPTH`` change.
    """
    where = quote(os.fspath(path))
    suffix = Path(path).suffix.lower()
    try:
        if suffix not in SUFFIXES:
            raise ValueError(f"parameter file must end in .toml or .json; got {suffix or 'no suffix'!r}")
        text = read_text_limited(path, "params_bytes" if max_bytes is None else max_bytes, what="parameter file")
        return loads_document(text, suffix[1:], max_depth=max_depth)
    except ValueError as exc:
        msg = str(exc)
        if not msg.startswith(where + ": "):
            msg = f"{where}: {msg}"
        raise error(msg) from None
    except RecursionError:   # pragma: no cover - every recursive step is bounded above
        raise error(f"{where}: nested too deeply") from None


# ---- an MJCF before MuJoCo reads it ----------------------------------------------------------------
def check_mjcf_size(text: str, where: str = "MJCF") -> int:
    """Refuse an MJCF whose ``<replicate>`` elements would expand it beyond the ``mjcf_elements``
    limit, **before** MuJoCo parses it; return the number of elements after the expansion.

    MuJoCo expands ``<replicate count="N">`` by copying its content N times; nested replicates
    multiply, so a 1 kB file with six nested ``count="100"`` asks for 10¹² bodies and MuJoCo works
    on it for minutes to hours. Here every element counts the product of the ``count`` of its
    enclosing replicates (no copy is made), so the check takes microseconds. An XML error is left
    to MuJoCo's own message (its reader is the authority on the format); a ``count`` that is not a
    positive integer is refused here. Raises a one-line ``ValueError`` starting with ``where``.

    >>> check_mjcf_size("<mujoco><worldbody><body/></worldbody></mujoco>")
    3
    >>> check_mjcf_size('<mujoco><replicate count="1000"><replicate count="1000"><geom/></replicate>'
    ...                 '</replicate></mujoco>')
    Traceback (most recent call last):
    ...
    ValueError: MJCF: <replicate> elements expand it to 1001002 elements, beyond the limit of 100000 elements ...
    """
    import xml.etree.ElementTree as ET

    from ._limits import LIMITS, limit_value

    maximum = limit_value("mjcf_elements")
    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return 0
    total = 0
    stack: list[tuple[ET.Element, int]] = [(root, 1)]
    while stack:
        element, factor = stack.pop()
        total += factor
        if total > maximum:
            break
        if element.tag == "replicate":
            raw = element.get("count", "1")
            try:
                count = int(raw.strip())
            except ValueError:
                raise ValueError(f"{where}: <replicate count={quote(raw)}>: count must be a positive integer") from None
            if count < 1:
                raise ValueError(f"{where}: <replicate count={quote(raw)}>: count must be a positive integer")
            factor *= count
        stack.extend((child, factor) for child in element)
    if total > maximum:
        expanded = _expanded_size(root)
        raise ValueError(f"{where}: <replicate> elements expand it to {expanded} elements, beyond the limit of "
                         f"{int(maximum)} elements (nested replicates multiply); "
                         f"{LIMITS['mjcf_elements'].how_to_change}")
    return total


def _expanded_size(root: Any) -> int:
    """Elements of the MJCF after expanding every ``<replicate>`` (exact integer, no copy made)."""
    total = 0
    stack = [(root, 1)]
    while stack:
        element, factor = stack.pop()
        total += factor
        if element.tag == "replicate":
            try:
                factor *= max(int(element.get("count", "1").strip()), 1)
            except ValueError:
                pass
        stack.extend((child, factor) for child in element)
    return total
