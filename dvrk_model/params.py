"""Parameter files: the arm's geometry, bodies, inertials, joint friction, gravity and limits, in TOML or JSON.

The file is a table with these keys, every one optional (a missing key keeps the default
of :class:`~dvrk_model.PSM`); any other key is an error that names it::

    description = "free text"
    arm = "classic"                   # a shipped arm (dvrk_model/data/arms/NAME.toml); default classic
    bodies = "dvrk"                   # "dvrk" (the Classic's real mechanism) or "notes" (the notes' 5-link chain)
    parameter_set = "identified"      # what links and actuation not given default to: "identified"
                                      # (dvrk only, its default) or "representative" (notes' default)
    g0 = [-9.81, 0.0, 0.0]            # gravity acceleration in frame 0, m/s²

    [geometry]                        # docs/model.md §2 (any subset of the four)
    b = 0.15                          # m
    e = 0.516                         # m
    sigma = 0.0                       # rad
    gamma = 0.2706                    # rad

    [limits]                          # per actuated joint, in q̄ order (yaw, pitch, insertion):
    lower = [-1.588, -0.925025, -0.0156]     # rad, rad, m
    upper = [1.588, 0.925025, 0.2244]
    effort = [3.316101, 3.316101, 9.877926]  # N·m, N·m, N

    [links.yaw_link]                  # one table per body, by the body's NAME, in its DH frame:
    mass = 1.4705                     # kg
    com = [x, y, z]                   # m, centre of mass from the frame's origin
    inertia = [[...], [...], [...]]   # kg·m², about the centre of mass
    [links.pitch_back]                # ... or the 10 standard parameters (docs/model.md §10), about the origin:
    parameters = [m, mx, my, mz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]   # kg, kg·m, kg·m² (not both forms)

    [actuation.yaw]                   # per actuated joint, by name (docs/model.md §10); each key defaults to 0
    coulomb = 0.0                     # N·m (N for insertion), ≥ 0
    viscous = 0.0                     # N·m·s/rad (N·s/m), ≥ 0
    offset = 0.0                      # N·m (N)
    armature = 0.0                    # kg·m² (kg), ≥ 0

    [provenance]                      # free keys (recording, method, options, …): text, numbers,
    recording = "…"                   # booleans, lists of those, sub-tables; kept and written back

Counts come from the body set: ``links`` may name any of its bodies and ``actuation`` any
of :data:`~dvrk_model.model.ACTUATED` (any of their keys); the others keep the values of
``parameter_set`` (:func:`~dvrk_model.links.identified_defaults`, or
:func:`~dvrk_model.links.default_links` with zero friction), which are for the *default*
geometry: give every body when you change the geometry. A body given by ``parameters`` must be physically
consistent (pseudo-inertia positive definite); it is stored as mass, centre of mass and
inertia, so its standard parameters come back equal to ~1e-16 relative, not to the bit.
The format is chosen by the suffix: ``.toml`` (read with the standard library's
``tomllib``, Python ≥ 3.11, or ``tomli`` if installed) or ``.json`` (the same tables as
objects). See ``examples/params_example.toml`` (written by :func:`dumps`).

:func:`load_params` returns the :class:`~dvrk_model.PSM`, with the file's ``description``
(text) and ``provenance`` (a read-only mapping) attached as attributes of that object;
:func:`dumps` / :func:`save_params` write them back unless given others. Everything the
file holds round-trips to the bit (:func:`dumps`, then :func:`load_params`).

Every problem raises :class:`ParamsError` (a ``ValueError``) whose message
starts with the file name and the offending key, e.g.
``arm.toml: geometry.b: Geometry.b must be > 0 m …``,
``arm.toml: links.pitch_top.mass: mass of link 'pitch_top' must be > 0 kg; got -1.0``.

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
import re
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ._io import atomic_write_text
from .arm import load_arm
from ._parse import key_path
from .links import PARAMETER_SETS, LinkInertial, default_links, identified_defaults
from .model import ACTUATED, BODY_SETS, EFFORT_UNITS, N_ACTUATED, UNITS, psm_bodies
from .newton_euler import BODY_PARAMETER_NAMES, N_BODY_PARAMETERS
from .psm import ACTUATION_TERMS, DEFAULT_G0, DEFAULT_LIMITS, PSM, Actuation, Geometry, JointLimits

__all__ = ["ParamsError", "load_params", "parse_params", "dumps", "save_params", "TOP_KEYS"]

TOP_KEYS = ("description", "arm", "bodies", "parameter_set", "g0", "geometry", "limits", "links", "actuation", "provenance")
_GEOMETRY_KEYS = ("b", "e", "sigma", "gamma")
_LIMIT_KEYS = ("lower", "upper", "effort")
_INERTIAL_KEYS = ("mass", "com", "inertia")
_LINK_KEYS = _INERTIAL_KEYS + ("parameters",)
_NONNEGATIVE = ("coulomb", "viscous", "armature")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


class ParamsError(ValueError):
    """A parameter file that cannot be read or does not describe a valid arm."""


def load_params(path: str | os.PathLike[str]) -> PSM:
    """Read a parameter file (``.toml`` or ``.json``) and return the :class:`~dvrk_model.PSM` it describes."""
    from ._parse import load_document  # size, depth, duplicate keys, numbers beyond float64: named
    from ._validate import quote

    data = load_document(path, error=ParamsError)
    where = quote(os.fspath(path))
    return parse_params(data, where)


def parse_params(data: Any, where: str = "params") -> PSM:
    """Build a :class:`~dvrk_model.PSM` from the parsed table ``data`` (see the module docstring).

    The returned arm carries ``description`` (str) and ``provenance`` (read-only mapping) attributes.
    """
    if not isinstance(data, dict):
        raise ParamsError(f"{where}: the file must hold a table of keys {', '.join(TOP_KEYS)}; got {_kind(data)}")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise ParamsError(f"{where}: {key_path((unknown[0],))}: unknown key; expected one of {', '.join(TOP_KEYS)}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ParamsError(f"{where}: description: must be text; got {_kind(description)}")
    if "arm" in data and data["arm"] not in ("classic", "notes"):
        return _parse_arm_params(data, where, description)
    bodies = data.get("bodies", "notes" if data.get("arm") == "notes" else "dvrk")
    if not isinstance(bodies, str) or bodies not in BODY_SETS:
        raise ParamsError(f"{where}: bodies: must be one of {', '.join(map(repr, BODY_SETS))}; got {_kind(bodies)}")
    if "arm" in data and {"classic": "dvrk", "notes": "notes"}[data["arm"]] != bodies:
        raise ParamsError(f"{where}: bodies: {bodies!r} is not the bodies of arm = {data['arm']!r}")
    base_links, base_actuation = _parameter_set(where, data.get("parameter_set"), bodies)
    g0 = _array(where, "g0", data["g0"], (3,)) if "g0" in data else np.asarray(DEFAULT_G0)
    geometry = _geometry(where, data.get("geometry", {}))
    limits = _limits(where, data["limits"]) if "limits" in data else None
    names = tuple(b.name for b in psm_bodies(geometry, bodies))
    links = _links(where, data.get("links", {}), names, base_links)
    actuation = _actuation(where, data.get("actuation", {}), base_actuation)
    provenance = _provenance(where, "provenance", data.get("provenance", {}))
    try:
        arm = PSM(geometry, links, g0, limits, bodies=bodies, actuation=actuation)
    except ValueError as exc:  # pragma: no cover - every part was validated above
        raise ParamsError(f"{where}: {exc}") from None
    arm.description = description
    arm.provenance = provenance
    return arm


def _parse_arm_params(data: Mapping[str, Any], where: str, description: str) -> PSM:
    """A parameter file of an arm other than the Classic and the notes' (``arm = "NAME"``): the same
    keys, with the arm's geometry names, joints and parameter sets."""
    name = data["arm"]
    if not isinstance(name, str):
        raise ParamsError(f"{where}: arm: must be the name of a shipped arm; got {_kind(name)}")
    try:
        desc = load_arm(name)
    except ValueError as exc:
        raise ParamsError(f"{where}: arm: {exc}") from None
    if "bodies" in data:
        raise ParamsError(f"{where}: bodies: only for the 'classic' and 'notes' arms; this file is for arm = {name!r}")
    set_name = data.get("parameter_set", desc.default_parameters)
    if set_name is None:                             # an arm without parameter sets: the file gives every body
        return _parse_arm_links_only(data, where, description, desc)
    if not isinstance(set_name, str) or set_name not in desc.parameter_sets:
        raise ParamsError(f"{where}: parameter_set: must be one of {', '.join(map(repr, desc.parameter_sets))}; "
                          f"got {_kind(set_name)}")
    geometry = _table(where, "geometry", data.get("geometry", {}), tuple(desc.geometry))
    geometry = {k: _number(where, f"geometry.{k}", v) for k, v in geometry.items()}
    try:
        base = PSM(geometry or None, arm=desc, parameters=set_name, backend="newton-euler")
    except ValueError as exc:
        raise ParamsError(f"{where}: {exc}") from None
    m = len(desc.joint_names)
    g0 = _array(where, "g0", data["g0"], (3,)) if "g0" in data else base.g0
    limits = base.limits
    if "limits" in data:
        x = _table(where, "limits", data["limits"], _LIMIT_KEYS)
        values = {k: _array(where, f"limits.{k}", x[k], (m,)) if k in x else getattr(base.limits, k) for k in _LIMIT_KEYS}
        try:
            limits = JointLimits(**values, names=desc.joint_names, units=desc.units)
        except ValueError as exc:
            raise ParamsError(f"{where}: limits: {exc}") from None
    names = tuple(b.name for b in base.bodies)
    links = _links(where, data.get("links", {}), names, base.links)
    actuation = _actuation(where, data.get("actuation", {}), base.actuation, desc.joint_names)
    provenance = _provenance(where, "provenance", data.get("provenance", {}))
    try:
        arm = PSM(base.geometry, links, g0, limits, arm=desc, actuation=actuation)
    except ValueError as exc:
        raise ParamsError(f"{where}: {exc}") from None
    arm.description = description
    arm.provenance = provenance
    return arm


def _parse_arm_links_only(data: Mapping[str, Any], where: str, description: str, desc: Any) -> PSM:
    names = tuple(r["name"] for r in desc.body_rows)
    given = data.get("links", {})
    missing = [n for n in names if not isinstance(given, dict) or n not in given]
    if missing:
        raise ParamsError(f"{where}: links.{missing[0]}: missing; the arm {desc.name!r} has no parameter set, so the "
                          f"file must give every body ({', '.join(names)})")
    links = _links(where, given, names, (None,) * len(names))
    m = len(desc.joint_names)
    actuation = _actuation(where, data.get("actuation", {}), Actuation(n=m), desc.joint_names)
    geometry = _table(where, "geometry", data.get("geometry", {}), tuple(desc.geometry))
    geometry = {k: _number(where, f"geometry.{k}", v) for k, v in geometry.items()}
    g0 = _array(where, "g0", data["g0"], (3,)) if "g0" in data else None
    limits = None
    if "limits" in data:
        x = _table(where, "limits", data["limits"], _LIMIT_KEYS)
        missing = [k for k in _LIMIT_KEYS if k not in x]
        if missing and desc.controller is None:
            raise ParamsError(f"{where}: limits.{missing[0]}: missing (the arm has no controller limits)")
        base = desc.limits() if desc.controller is not None else None
        values = {k: _array(where, f"limits.{k}", x[k], (m,)) if k in x else getattr(base, k) for k in _LIMIT_KEYS}
        limits = JointLimits(**values, names=desc.joint_names, units=desc.units)
    try:
        arm = PSM(geometry or None, links, g0, limits, arm=desc, actuation=actuation)
    except ValueError as exc:
        raise ParamsError(f"{where}: {exc}") from None
    arm.description = description
    arm.provenance = _provenance(where, "provenance", data.get("provenance", {}))
    return arm


def _parameter_set(where: str, name: Any, bodies: str) -> tuple[tuple[LinkInertial, ...], Actuation]:
    """The inertials and actuation that bodies and joints the file does not give keep (PSM's defaults)."""
    if name is None:
        name = "identified" if bodies == "dvrk" else "representative"
    if not isinstance(name, str) or name not in PARAMETER_SETS:
        raise ParamsError(f"{where}: parameter_set: must be one of {', '.join(map(repr, PARAMETER_SETS))}; "
                          f"got {_kind(name)}")
    if name == "representative":
        return default_links(bodies), Actuation()
    if bodies != "dvrk":
        raise ParamsError(f"{where}: parameter_set: 'identified' is for the 'dvrk' bodies; got bodies = {bodies!r}")
    links, act, _ = identified_defaults()
    return tuple(links), Actuation(**act)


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
        raise ParamsError(f"{where}: {key_path((*key.split('.'), unknown[0]))}: unknown key; expected one of {', '.join(allowed)}")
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
    values = {k: _array(where, f"limits.{k}", x[k], (N_ACTUATED,)) if k in x else getattr(DEFAULT_LIMITS, k)
              for k in _LIMIT_KEYS}
    try:
        return JointLimits(**values)
    except ValueError as exc:
        bad = next((k for k in _LIMIT_KEYS if f"JointLimits.{k}" in str(exc)), None)
        raise ParamsError(f"{where}: limits{'.' + bad if bad else ''}: {exc}") from None


def _links(where: str, x: Any, names: tuple[str, ...], defaults: tuple[LinkInertial, ...]) -> tuple[LinkInertial, ...]:
    """The body inertials: ``x`` maps body names to link tables; bodies not named keep ``defaults``."""
    if not isinstance(x, dict):
        extra = (" (the [[links]] list of the five-link format is no longer read: write one [links.<body>] table "
                 "per body)" if isinstance(x, list) else "")
        raise ParamsError(f"{where}: links: must be a table of body tables keyed by body name "
                          f"({', '.join(names)}); got {_kind(x)}{extra}")
    unknown = [k for k in x if k not in names]
    if unknown:
        raise ParamsError(f"{where}: {key_path(('links', unknown[0]))}: unknown body; the bodies are {', '.join(names)}")
    return tuple(_link(where, f"links.{name}", name, x[name]) if name in x else default
                 for name, default in zip(names, defaults))


def _link(where: str, key: str, name: str, d: Any) -> LinkInertial:
    d = _table(where, key, d, _LINK_KEYS)
    if "parameters" in d:
        both = [k for k in _INERTIAL_KEYS if k in d]
        if both:
            raise ParamsError(f"{where}: {key}.{both[0]}: give either mass, com, inertia or parameters, not both")
        pi = _array(where, f"{key}.parameters", d["parameters"], (N_BODY_PARAMETERS,))
        try:
            return LinkInertial.from_parameters(pi, name)
        except ValueError as exc:
            raise ParamsError(f"{where}: {key}.parameters: {exc} (order {', '.join(BODY_PARAMETER_NAMES)})") from None
    missing = [k for k in _INERTIAL_KEYS if k not in d]
    if missing:
        raise ParamsError(f"{where}: {key}.{missing[0]}: missing key (give mass, com, inertia, or parameters)")
    mass = _number(where, f"{key}.mass", d["mass"])
    com = _array(where, f"{key}.com", d["com"], (3,))
    inertia = _array(where, f"{key}.inertia", d["inertia"], (3, 3))
    try:
        return LinkInertial(mass, com, inertia, name)
    except ValueError as exc:
        msg = str(exc)
        bad = "mass" if msg.startswith("mass") else "com" if msg.startswith("com") else "inertia"
        raise ParamsError(f"{where}: {key}.{bad}: {msg}") from None


def _actuation(where: str, x: Any, base: Actuation, joints: tuple[str, ...] = ACTUATED) -> Actuation:
    """Friction and rotor inertia: ``x`` maps actuated joint names to tables of ACTUATION_TERMS (default: ``base``)."""
    ACTUATED = joints
    if not isinstance(x, dict):
        raise ParamsError(f"{where}: actuation: must be a table of joint tables keyed by joint name "
                          f"({', '.join(ACTUATED)}); got {_kind(x)}")
    unknown = [k for k in x if k not in ACTUATED]
    if unknown:
        raise ParamsError(f"{where}: {key_path(('actuation', unknown[0]))}: unknown joint; the actuated joints are "
                          f"{', '.join(ACTUATED)}")
    from .friction import EXTRA_TERMS

    values = {term: np.array(getattr(base, term), dtype=float) for term in ACTUATION_TERMS}
    extra = {term: np.array(c, dtype=float) for term, c in base.extra.items()}
    for j, joint in enumerate(ACTUATED):
        if joint not in x:
            continue
        table = _table(where, f"actuation.{joint}", x[joint], ACTUATION_TERMS + EXTRA_TERMS)
        for term, v in table.items():
            value = _number(where, f"actuation.{joint}.{term}", v)
            if term in _NONNEGATIVE and value < 0:
                raise ParamsError(f"{where}: actuation.{joint}.{term}: must be >= 0; got {value}")
            if term in EXTRA_TERMS:
                extra.setdefault(term, np.zeros(len(ACTUATED)))[j] = value
            else:
                values[term][j] = value
    try:
        return Actuation(**values, extra=extra)
    except ValueError as exc:
        raise ParamsError(f"{where}: actuation: {exc}") from None


def _provenance(where: str, key: str, x: Any) -> Mapping[str, Any]:
    """A table of free keys whose values are text, numbers, booleans, lists of those, or such tables."""
    if not isinstance(x, dict):
        raise ParamsError(f"{where}: {key}: must be a table (free keys: recording, method, options, …); "
                          f"got {_kind(x)}")
    out: dict[str, Any] = {}
    for k, v in x.items():
        sub = f"{key}.{k}"
        if not isinstance(k, str) or not k:
            raise ParamsError(f"{where}: {key}: keys must be non-empty text; got {k!r}")
        if isinstance(v, dict):
            out[k] = _provenance(where, sub, v)
        elif isinstance(v, list):
            out[k] = tuple(_scalar(where, f"{sub}[{i}]", e) for i, e in enumerate(v))
        else:
            out[k] = _scalar(where, sub, v)
    return MappingProxyType(out)


def _scalar(where: str, key: str, v: Any) -> Any:
    if isinstance(v, (str, bool, int)):
        return v
    if isinstance(v, float):
        return _number(where, key, v)
    raise ParamsError(f"{where}: {key}: must be text, a number, a boolean, a list of those or a table; "
                      f"got {_kind(v)}")


# ---- writing -----------------------------------------------------------------------------------
def _t(x: float) -> str:
    """A float as TOML/JSON text, round-trip exact."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"cannot write the non-finite number {x} to a parameter file")
    return repr(x)          # shortest round-trip form, valid TOML (-0.0 keeps its sign)


def _tlist(v: Any) -> str:
    v = np.asarray(v)
    if v.ndim == 1:
        return "[" + ", ".join(_t(x) for x in v) + "]"
    return "[" + ", ".join(_tlist(r) for r in v) + "]"


def _tstr(s: str) -> str:
    """A TOML basic string (JSON's escapes, plus DEL, which TOML does not allow raw)."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _tkey(k: str) -> str:
    return k if _BARE_KEY.match(k) else _tstr(k)


def _tvalue(key: str, v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return _tstr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _t(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_tvalue(f"{key}[{i}]", e) for i, e in enumerate(v)) + "]"
    raise ValueError(f"provenance: {key}: must be text, a number, a boolean, a list of those or a table; "
                     f"got {type(v).__name__} {v!r}"[:160])


def _provenance_lines(header: str, table: Mapping[str, Any]) -> list[str]:
    """``[header]`` with the table's plain keys, then its sub-tables as ``[header.key]``."""
    lines = ["", f"[{header}]"]
    subs = []
    for k, v in table.items():
        if not isinstance(k, str) or not k:
            raise ValueError(f"{header}: keys must be non-empty text; got {k!r}")
        if isinstance(v, Mapping):
            subs.append((k, v))
        else:
            lines.append(f"{_tkey(k)} = {_tvalue(f'{header}.{k}', v)}")
    for k, v in subs:
        lines += _provenance_lines(f"{header}.{_tkey(k)}", v)
    return lines


def dumps(arm: PSM, description: str | None = None, provenance: Mapping[str, Any] | None = None) -> str:
    """The TOML parameter file of ``arm`` (every key written, floats round-trip exact).

    ``description`` and ``provenance`` default to the arm's own attributes of those names (set by
    :func:`load_params`), else none (the identified parameter set's provenance for an arm built
    with them). Every value is written, so ``parameter_set`` is not. Raises ``ValueError`` for an arm whose bodies are not one of
    :data:`~dvrk_model.model.BODY_SETS` (a custom tree has no file form) or a provenance value
    that TOML cannot hold.
    """
    if not isinstance(arm, PSM):
        raise ValueError(f"arm must be a dvrk_model.PSM; got {type(arm).__name__}")
    shipped = arm.arm.source.startswith("dvrk_model/data/arms/")
    if arm.body_set not in BODY_SETS and not (shipped and arm.body_set == arm.arm.name):
        raise ValueError(f"arm: a parameter file holds the body sets {', '.join(BODY_SETS)} or a shipped arm's "
                         f"bodies; this arm has a {arm.body_set} body tree")
    if arm.body_set not in BODY_SETS:
        return _dumps_arm(arm, description, provenance)
    if description is None:
        description = getattr(arm, "description", "") or ""
    if provenance is None:
        provenance = getattr(arm, "provenance", None) or (
            identified_defaults()[2] if getattr(arm, "parameter_set", None) == "identified" else {})
    if not isinstance(description, str):
        raise ValueError(f"description must be text; got {type(description).__name__}")
    if not isinstance(provenance, Mapping):
        raise ValueError(f"provenance must be a mapping of free keys; got {type(provenance).__name__}")
    g, lim, act = arm.geometry, arm.limits, arm.actuation
    joints = ", ".join(ACTUATED)
    lines = [
        "# dvrk_model parameter file: python -m dvrk_model.check --params FILE, python -m dvrk_model.urdf --params FILE",
        "# Every key is optional (missing keys keep the defaults). Units: SI (m, rad, kg, N, N·m).",
    ]
    if description:
        lines.append(f"description = {_tstr(description)}")
    lines += [
        f"bodies = {_tstr(arm.body_set)}    # {' or '.join(map(repr, BODY_SETS))}",
        f"g0 = {_tlist(arm.g0)}    # gravity acceleration in frame 0 (origin at the RCM, z0 = yaw axis), m/s²",
        "",
        "[geometry]    # docs/model.md §2",
        f"b = {_t(g.b)}    # m, parallelogram short side",
        f"e = {_t(g.e)}    # m, parallelogram long side",
        f"sigma = {_t(g.sigma)}    # rad, pitch-pivot offset angle",
        f"gamma = {_t(g.gamma)}    # rad, tool-holder triangle angle, in (0, π/2)",
        "",
        f"[limits]    # home coordinates q̄ = ({joints}) in {', '.join(UNITS)}; efforts {', '.join(EFFORT_UNITS)}",
        f"lower = {_tlist(lim.lower)}",
        f"upper = {_tlist(lim.upper)}",
        f"effort = {_tlist(lim.effort)}",
    ]
    for body, link in zip(arm.bodies, arm.links):
        parent = "the base (frame 0)" if body.parent < 0 else arm.bodies[body.parent].name
        lines += [
            "",
            f"[links.{body.name}]    # child of {parent}; in its DH frame: mass kg, com m, inertia kg·m² about the com",
            f"mass = {_t(link.mass)}",
            f"com = {_tlist(link.com)}",
            f"inertia = {_tlist(link.inertia)}",
        ]
    for j, joint in enumerate(ACTUATED):
        f, m = EFFORT_UNITS[j], UNITS[j]
        inertia = "kg·m²" if m == "rad" else "kg"
        lines += [
            "",
            f"[actuation.{joint}]    # coulomb, offset {f}; viscous {f}·s/{m}; armature {inertia}",
        ] + [f"{term} = {_t(getattr(act, term)[j])}" for term in ACTUATION_TERMS] + [
            f"{term} = {_t(c[j])}    # friction term (dvrk_model.friction)" for term, c in act.extra.items()]
    if provenance:
        lines += _provenance_lines("provenance", provenance)
    return "\n".join(lines) + "\n"


def _dumps_arm(arm: PSM, description: str | None, provenance: Mapping[str, Any] | None) -> str:
    """:func:`dumps` for a shipped arm other than the Classic and the notes' (``arm = "NAME"``)."""
    description = description if description is not None else getattr(arm, "description", "") or ""
    provenance = provenance if provenance is not None else getattr(arm, "provenance", None) or {}
    lim, act, desc = arm.limits, arm.actuation, arm.arm
    units = desc.units
    lines = [
        "# dvrk_model parameter file: python -m dvrk_model check --params FILE, python -m dvrk_model urdf --params FILE",
        "# Every key is optional (missing keys keep the arm's defaults). Units: SI (m, rad, kg, N, N·m).",
    ]
    if description:
        lines.append(f"description = {_tstr(description)}")
    lines += [f"arm = {_tstr(desc.name)}", f"g0 = {_tlist(arm.g0)}    # gravity acceleration in frame 0, m/s²", "",
              "[geometry]"]
    lines += [f"{_tkey(k)} = {_t(v)}" for k, v in arm.geometry.values().items()]
    lines += ["", f"[limits]    # home coordinates q̄ = ({', '.join(desc.joint_names)}) in {', '.join(units)}",
              f"lower = {_tlist(lim.lower)}", f"upper = {_tlist(lim.upper)}", f"effort = {_tlist(lim.effort)}"]
    for body, link in zip(arm.bodies, arm.links):
        lines += ["", f"[links.{body.name}]", f"mass = {_t(link.mass)}", f"com = {_tlist(link.com)}",
                  f"inertia = {_tlist(link.inertia)}"]
    for j, joint in enumerate(desc.joint_names):
        lines += ["", f"[actuation.{_tkey(joint)}]"] + [f"{term} = {_t(getattr(act, term)[j])}" for term in ACTUATION_TERMS]
    if provenance:
        lines += _provenance_lines("provenance", provenance)
    return "\n".join(lines) + "\n"


def save_params(path: str | os.PathLike[str], arm: PSM, description: str | None = None,
                provenance: Mapping[str, Any] | None = None) -> Path:
    """Write :func:`dumps` of ``arm`` to ``path`` (TOML) atomically."""
    return atomic_write_text(path, dumps(arm, description, provenance))
