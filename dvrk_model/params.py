"""Parameter files: geometry, link inertials, gravity and joint limits of a PSM, in TOML or JSON.

The file is a table with these keys, every one optional (a missing key keeps
the SPEC §11 default); any other key is an error that names it::

    description = "free text"
    g0 = [-9.81, 0.0, 0.0]            # gravity acceleration in frame 0, m/s²

    [geometry]                        # SPEC §2 (any subset of the four)
    b = 0.15                          # m
    e = 0.516                         # m
    sigma = 0.0568                    # rad
    gamma = 0.2706                    # rad

    [limits]                          # home coordinates q̄ (rad, rad, m); efforts N·m, N·m, N
    lower = [-1.588, -0.925, 0.0]
    upper = [1.588, 0.925, 0.24]
    effort = [3.316, 3.316, 9.878]

    [[links]]                         # exactly five, DH links 1…5, each in its DH frame
    name = "link1"                    # optional
    mass = 1.4705                     # kg
    com = [x, y, z]                   # m, centre of mass from O_i
    inertia = [[...], [...], [...]]   # kg·m², about the centre of mass

Link inertials given without ``links`` are :func:`~dvrk_model.links.default_links`,
which were computed for the *default* geometry; give ``links`` when you change
the geometry. The format is chosen by the suffix: ``.toml`` (read with the
standard library's ``tomllib``, Python ≥ 3.11, or ``tomli`` if installed) or
``.json``. See ``examples/params_example.toml`` (written by :func:`dumps`).

Every problem raises :class:`ParamsError` (a ``ValueError``) whose message
starts with the file name and the offending key, e.g.
``arm.toml: geometry.b: Geometry.b must be > 0 m …``.

>>> import tempfile, os
>>> from dvrk_model import PSM
>>> with tempfile.TemporaryDirectory() as d:
...     p = os.path.join(d, "arm.toml")
...     _ = open(p, "w").write("[geometry]\\nb = 0.2\\n")
...     load_params(p).geometry.b
0.2
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ._io import atomic_write_text
from .links import LinkInertial, default_links
from .psm import DEFAULT_G0, DEFAULT_LIMITS, PSM, Geometry, JointLimits

__all__ = ["ParamsError", "load_params", "parse_params", "dumps", "save_params", "TOP_KEYS"]

TOP_KEYS = ("description", "g0", "geometry", "limits", "links")
_GEOMETRY_KEYS = ("b", "e", "sigma", "gamma")
_LIMIT_KEYS = ("lower", "upper", "effort")


class ParamsError(ValueError):
    """A parameter file that cannot be read or does not describe a valid arm."""


def _toml_loads(text: str) -> dict[str, Any]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ModuleNotFoundError:
            raise ParamsError("reading TOML needs Python >= 3.11 (tomllib) or the tomli package; "
                              "use a .json parameter file instead") from None
    return tomllib.loads(text)


def load_params(path: str | os.PathLike[str]) -> PSM:
    """Read a parameter file (``.toml`` or ``.json``) and return the :class:`~dvrk_model.PSM` it describes."""
    path = Path(path)
    where = str(path)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise ParamsError(f"{where}: parameter file must end in .toml or .json; got {suffix or 'no suffix'!r}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamsError(f"{where}: cannot read parameter file ({exc.__class__.__name__}: "
                          f"{getattr(exc, 'strerror', None) or exc})") from None
    try:
        data = _toml_loads(text) if suffix == ".toml" else json.loads(text)
    except ParamsError as exc:
        raise ParamsError(f"{where}: {exc}") from None
    except ValueError as exc:   # tomllib.TOMLDecodeError and json.JSONDecodeError are ValueErrors
        raise ParamsError(f"{where}: malformed {suffix[1:].upper()}: {exc}") from None
    return parse_params(data, where)


def parse_params(data: Any, where: str = "params") -> PSM:
    """Build a :class:`~dvrk_model.PSM` from the parsed table ``data`` (see the module docstring)."""
    if not isinstance(data, dict):
        raise ParamsError(f"{where}: the file must hold a table of keys {', '.join(TOP_KEYS)}; got {_kind(data)}")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise ParamsError(f"{where}: {unknown[0]}: unknown key; expected one of {', '.join(TOP_KEYS)}")
    if "description" in data and not isinstance(data["description"], str):
        raise ParamsError(f"{where}: description: must be text; got {_kind(data['description'])}")
    g0 = _array(where, "g0", data["g0"], (3,)) if "g0" in data else np.asarray(DEFAULT_G0)
    geometry = _geometry(where, data.get("geometry", {}))
    limits = _limits(where, data["limits"]) if "limits" in data else None
    links = _links(where, data["links"]) if "links" in data else default_links()
    try:
        return PSM(geometry, links, g0, limits)
    except ValueError as exc:  # pragma: no cover - every part was validated above
        raise ParamsError(f"{where}: {exc}") from None


def _kind(x: Any) -> str:
    return f"{type(x).__name__} {x!r}"[:80]


def _number(where: str, key: str, x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ParamsError(f"{where}: {key}: must be a number; got {_kind(x)}")
    if not math.isfinite(x):
        raise ParamsError(f"{where}: {key}: must be finite; got {x}")
    return float(x)


def _array(where: str, key: str, x: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A nested list of numbers of exactly ``shape``; errors name ``key[i][j]``."""
    if len(shape) == 0:
        return np.asarray(_number(where, key, x))
    if not isinstance(x, list) or len(x) != shape[0]:
        dims = "×".join(str(s) for s in shape)
        raise ParamsError(f"{where}: {key}: must be a list of shape {dims}; got {_kind(x)}")
    return np.array([_array(where, f"{key}[{i}]", v, shape[1:]) for i, v in enumerate(x)])


def _table(where: str, key: str, x: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(x, dict):
        raise ParamsError(f"{where}: {key}: must be a table with keys {', '.join(allowed)}; got {_kind(x)}")
    unknown = [k for k in x if k not in allowed]
    if unknown:
        raise ParamsError(f"{where}: {key}.{unknown[0]}: unknown key; expected one of {', '.join(allowed)}")
    return x


def _geometry(where: str, x: Any) -> Geometry:
    x = _table(where, "geometry", x, _GEOMETRY_KEYS)
    values = {k: _number(where, f"geometry.{k}", v) for k, v in x.items()}
    try:
        return Geometry(**values)
    except ValueError as exc:
        bad = next((k for k in _GEOMETRY_KEYS if f"Geometry.{k} " in str(exc)), None)
        raise ParamsError(f"{where}: geometry{'.' + bad if bad else ''}: {exc}") from None


def _limits(where: str, x: Any) -> JointLimits:
    x = _table(where, "limits", x, _LIMIT_KEYS)
    default = DEFAULT_LIMITS
    values = {k: _array(where, f"limits.{k}", x[k], (3,)) if k in x else getattr(default, k) for k in _LIMIT_KEYS}
    try:
        return JointLimits(**values)
    except ValueError as exc:
        bad = next((k for k in _LIMIT_KEYS if f"JointLimits.{k}" in str(exc)), None)
        raise ParamsError(f"{where}: limits{'.' + bad if bad else ''}: {exc}") from None


def _links(where: str, x: Any) -> tuple[LinkInertial, ...]:
    if not isinstance(x, list) or len(x) != 5:
        raise ParamsError(f"{where}: links: must be a list of 5 link tables (DH links 1…5); got {_kind(x)}")
    out = []
    for i, d in enumerate(x):
        key = f"links[{i}]"
        d = _table(where, key, d, ("name", "mass", "com", "inertia"))
        missing = [k for k in ("mass", "com", "inertia") if k not in d]
        if missing:
            raise ParamsError(f"{where}: {key}.{missing[0]}: missing key")
        if "name" in d and not isinstance(d["name"], str):
            raise ParamsError(f"{where}: {key}.name: must be text; got {_kind(d['name'])}")
        mass = _number(where, f"{key}.mass", d["mass"])
        com = _array(where, f"{key}.com", d["com"], (3,))
        inertia = _array(where, f"{key}.inertia", d["inertia"], (3, 3))
        try:
            out.append(LinkInertial(mass, com, inertia, d.get("name", f"link{i + 1}")))
        except ValueError as exc:
            msg = str(exc)
            bad = "mass" if msg.startswith("mass") else "com" if msg.startswith("com") else "inertia"
            raise ParamsError(f"{where}: {key}.{bad}: {msg}") from None
    return tuple(out)


# ---- writing -----------------------------------------------------------------------------------
def _t(x: float) -> str:
    """A float as TOML/JSON text, round-trip exact."""
    x = float(x)
    return "0.0" if x == 0 else repr(x)


def _tlist(v: Any) -> str:
    v = np.asarray(v)
    if v.ndim == 1:
        return "[" + ", ".join(_t(x) for x in v) + "]"
    return "[" + ", ".join(_tlist(r) for r in v) + "]"


def dumps(arm: PSM, description: str = "") -> str:
    """The TOML parameter file of ``arm`` (every key written, floats round-trip exact)."""
    g, lim = arm.geometry, arm.limits
    lines = [
        "# dvrk_model parameter file: python -m dvrk_model.check --params FILE, python -m dvrk_model.urdf --params FILE",
        "# Every key is optional (missing keys keep the SPEC §11 defaults). Units: SI (m, rad, kg, N, N·m).",
    ]
    if description:
        lines.append(f"description = {json.dumps(description, ensure_ascii=False)}")
    lines += [
        f"g0 = {_tlist(arm.g0)}    # gravity acceleration in frame 0 (origin at the RCM, z0 = yaw axis), m/s²",
        "",
        "[geometry]    # SPEC §2",
        f"b = {_t(g.b)}    # m, parallelogram short side",
        f"e = {_t(g.e)}    # m, parallelogram long side",
        f"sigma = {_t(g.sigma)}    # rad, pitch-pivot offset angle",
        f"gamma = {_t(g.gamma)}    # rad, tool-holder triangle angle, in (0, π/2)",
        "",
        "[limits]    # home coordinates q̄ = (yaw rad, pitch rad, insertion m); efforts N·m, N·m, N",
        f"lower = {_tlist(lim.lower)}",
        f"upper = {_tlist(lim.upper)}",
        f"effort = {_tlist(lim.effort)}",
    ]
    for i, link in enumerate(arm.links):
        lines += [
            "",
            f"[[links]]    # DH link {i + 1}, in DH frame {i + 1}: mass kg, com m, inertia kg·m² about the com",
            f"name = {json.dumps(link.name or f'link{i + 1}')}",
            f"mass = {_t(link.mass)}",
            f"com = {_tlist(link.com)}",
            f"inertia = {_tlist(link.inertia)}",
        ]
    return "\n".join(lines) + "\n"


def save_params(path: str | os.PathLike[str], arm: PSM, description: str = "") -> Path:
    """Write :func:`dumps` of ``arm`` to ``path`` (TOML) atomically."""
    return atomic_write_text(path, dumps(arm, description))
