"""Link inertial parameters, validated once at construction (numpy only).

A link's inertial is its mass ``m`` [kg], the position ``com`` [m] of its centre
of mass from the origin of its DH frame i, and its inertia tensor ``inertia``
[kg·m²] about the centre of mass, both expressed in DH frame i (docs/model.md §8, ``Ī_i``
and ``r_{i,Ci}``). Physical consistency is checked: finite numbers, ``m > 0``,
a symmetric positive-definite inertia whose principal moments satisfy the
triangle inequality ``I_a + I_b ≥ I_c`` (any real mass distribution does).

The same body as 10 numbers that enter the dynamics linearly (docs/model.md §10):
``π = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)`` with ``I`` the
inertia about the frame's *origin*, ``I = I_C + m (cᵀc 𝟙 − c cᵀ)``
(:attr:`LinkInertial.parameters`, :meth:`LinkInertial.from_parameters`). π is physically
realisable iff its pseudo-inertia ``J = [[½ tr(I) 𝟙 − I, h], [hᵀ, m]]`` (h = m c) is positive
definite (Wensing, Kim, Slotine 2017; :func:`pseudo_inertia`, :func:`is_physical`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from typing import Any, Sequence

import numpy as np

from ._validate import as_finite_scalar, as_float_array
from .actuation import ACTUATION_TERMS

__all__ = ["LinkInertial", "cylinder_inertial", "stack_parameters", "default_links",
           "identified_defaults", "pseudo_inertia", "is_physical", "DEFAULT_LINKS_FILE", "IDENTIFIED_FILE",
           "PARAMETER_SETS"]

DEFAULT_LINKS_FILE = "default_links.json"
IDENTIFIED_FILE = "identified_params.toml"
#: Named parameter sets: identified from a real arm (dVRK bodies), or docs/model.md §13's representative cylinders.
PARAMETER_SETS = ("identified", "representative")
_SYM_RTOL = 1e-9     # relative asymmetry accepted in an inertia tensor (rounding in files)
_TRI_RTOL = 1e-12    # relative slack in the triangle inequality (flat bodies reach equality)


@dataclass(frozen=True, eq=False)
class LinkInertial:
    """Mass [kg], centre of mass [m] and inertia about it [kg·m²], in DH frame i.

    >>> link = LinkInertial(2.0, [0.0, 0.0, 0.1], np.diag([0.02, 0.02, 0.01]))
    >>> link.mass, link.com.shape, link.inertia.shape
    (2.0, (3,), (3, 3))
    >>> LinkInertial(1.0, [0, 0, 0], np.diag([1.0, 1.0, 3.0]))
    Traceback (most recent call last):
    ...
    ValueError: inertia: principal moments (1, 1, 3) violate the triangle inequality (3 > 1 + 1); no mass distribution has them
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    name: str = ""
    #: False admits the limits of real bodies a named parameter set may hold: a massless body (m = 0)
    #: and a point mass (zero inertia); the inertia must then be positive SEMI-definite
    strict: bool = True

    def __post_init__(self) -> None:
        where = f" of link {self.name!r}" if self.name else ""
        m = as_finite_scalar(f"mass{where}", self.mass)
        if m <= 0 and (self.strict or m < 0):
            raise ValueError(f"mass{where} must be > 0 kg; got {m}")
        com = as_float_array(f"com{where}", self.com, (3,)).copy()
        I = as_float_array(f"inertia{where}", self.inertia, (3, 3)).copy()
        scale = max(float(np.max(np.abs(I))), np.finfo(float).tiny)
        if np.max(np.abs(I - I.T)) > _SYM_RTOL * scale:
            raise ValueError(f"inertia{where} must be symmetric; got {I.tolist()}")
        I = 0.5 * (I + I.T)
        ev = np.linalg.eigvalsh(I)
        if not self.strict and ev[0] >= -_SYM_RTOL * scale:
            ev = np.maximum(ev, 0.0)
        elif ev[0] <= 0:
            raise ValueError(
                f"inertia{where} must be positive definite; principal moments {_fmt(ev)} kg·m²")
        if ev[2] > (ev[0] + ev[1]) * (1 + _TRI_RTOL) + (0.0 if self.strict else _SYM_RTOL * scale):
            raise ValueError(
                f"inertia{where}: principal moments {_fmt(ev)} violate the triangle inequality "
                f"({ev[2]:g} > {ev[0]:g} + {ev[1]:g}); no mass distribution has them")
        com.flags.writeable = False
        I.flags.writeable = False
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "inertia", I)

    @property
    def parameters(self) -> np.ndarray:
        """The 10 standard parameters π (docs/model.md §10): ``(m, m c, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)``,
        inertia about the frame origin (kg, kg·m, kg·m²)."""
        m, c = self.mass, self.com
        I = self.inertia + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
        return np.array([m, *(m * c), I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]])

    @classmethod
    def from_parameters(cls, pi: Any, name: str = "") -> "LinkInertial":
        """The body with standard parameters ``pi`` (10,); ValueError unless physically consistent.

        >>> link = LinkInertial(2.0, [0.0, 0.0, 0.1], np.diag([0.02, 0.02, 0.01]))
        >>> back = LinkInertial.from_parameters(link.parameters)
        >>> bool(np.allclose(back.com, link.com) and np.allclose(back.inertia, link.inertia))
        True
        """
        where = f" of body {name!r}" if name else ""
        pi = as_float_array(f"parameters{where}", pi, (10,))
        if not is_physical(pi):
            raise ValueError(f"parameters{where} are not physically consistent (the pseudo-inertia "
                             f"[[tr(I)/2 - I, m c], [m cᵀ, m]] must be positive definite); got {pi.tolist()}")
        m, c = float(pi[0]), pi[1:4] / pi[0]
        I_O = _sym6(pi[4:10])
        return cls(m, c, I_O - m * (float(c @ c) * np.eye(3) - np.outer(c, c)), name)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (JSON/TOML ready)."""
        return {"name": self.name, "mass": self.mass, "com": self.com.tolist(), "inertia": self.inertia.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "link") -> "LinkInertial":
        """Build from ``{"mass", "com", "inertia"[, "name"]}``; errors name the offending key."""
        if not isinstance(data, dict):
            raise ValueError(f"{where} must be a table with keys mass, com, inertia; got {data!r}")
        unknown = set(data) - {"name", "mass", "com", "inertia"}
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {sorted(unknown)}; expected mass, com, inertia, name")
        missing = {"mass", "com", "inertia"} - set(data)
        if missing:
            raise ValueError(f"{where}: missing key(s) {sorted(missing)}")
        try:
            return cls(data["mass"], data["com"], data["inertia"], str(data.get("name", "")))
        except ValueError as exc:
            raise ValueError(f"{where}.{exc}") from None


def _fmt(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


def cylinder_inertial(mass: float, start: Sequence[float], end: Sequence[float], radius: float,
                      name: str = "") -> LinkInertial:
    """Uniform solid cylinder of ``radius`` [m] whose axis spans ``start → end`` (in frame i).

    Centre of mass at the midpoint; inertia about it ``m r²/2`` along the axis
    and ``m (3 r² + L²)/12`` across it (L = |end − start|), rotated into frame i.
    """
    m = as_finite_scalar("mass", mass)
    if m <= 0:
        raise ValueError(f"mass must be > 0 kg; got {m}")
    p0 = as_float_array("start", start, (3,))
    p1 = as_float_array("end", end, (3,))
    r = as_finite_scalar("radius", radius)
    if r <= 0:
        raise ValueError(f"radius must be > 0 m; got {r}")
    L = float(np.linalg.norm(p1 - p0))
    if L == 0:
        raise ValueError(f"cylinder {name!r}: start and end coincide ({p0.tolist()})")
    u = (p1 - p0) / L
    axial, transverse = m * r**2 / 2, m * (3 * r**2 + L**2) / 12
    I = axial * np.outer(u, u) + transverse * (np.eye(3) - np.outer(u, u))
    return LinkInertial(m, (p0 + p1) / 2, I, name)


def _sym6(I6: Any) -> np.ndarray:
    xx, xy, xz, yy, yz, zz = I6
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def pseudo_inertia(pi: Any) -> np.ndarray:
    """The 4×4 pseudo-inertia ``J = [[½ tr(I) 𝟙 − I, h], [hᵀ, m]]`` of π (..., 10) → (..., 4, 4)."""
    pi = np.asarray(pi, dtype=float)
    I = np.stack([np.stack([pi[..., 4], pi[..., 5], pi[..., 6]], -1),
                  np.stack([pi[..., 5], pi[..., 7], pi[..., 8]], -1),
                  np.stack([pi[..., 6], pi[..., 8], pi[..., 9]], -1)], -2)
    J = np.zeros(pi.shape[:-1] + (4, 4))
    J[..., :3, :3] = 0.5 * np.trace(I, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - I
    J[..., :3, 3] = J[..., 3, :3] = pi[..., 1:4]
    J[..., 3, 3] = pi[..., 0]
    return J


def is_physical(pi: Any) -> bool | np.ndarray:
    """True where the pseudo-inertia of π (..., 10) is positive definite (a realisable body)."""
    J = pseudo_inertia(pi)
    ok = np.all(np.isfinite(J), axis=(-2, -1))
    ev = np.linalg.eigvalsh(np.where(ok[..., None, None], J, 0.0))
    out = ok & (ev[..., 0] > 0)
    return bool(out) if out.ndim == 0 else out


def stack_parameters(links: Sequence[LinkInertial]) -> np.ndarray:
    """The standard parameters of ``links`` as an (n, 10) array (for :func:`dvrk_model.newton_euler.rnea`)."""
    return np.array([l.parameters for l in links])


def default_links(bodies: str = "dvrk") -> tuple[LinkInertial, ...]:
    """The default body inertials of the body set ``bodies`` (``"dvrk"`` or ``"notes"``), from the package data.

    The file is written by ``scripts/make_default_links.py`` from the rule of docs/model.md §13
    (uniform cylinders of radius 0.02 m, CAD masses); it records that provenance next to
    the numbers. The cylinders span the segments of the *default* geometry: an arm of
    another geometry keeps these inertials unless it is given its own (e.g. from
    :func:`cylinder_inertial`).
    """
    text = resources.files("dvrk_model").joinpath("data", DEFAULT_LINKS_FILE).read_text()
    data = json.loads(text)
    sets = data["body_sets"]
    if bodies not in sets:
        raise ValueError(f"bodies must be one of {sorted(sets)}; got {bodies!r}")
    keys = ("name", "mass", "com", "inertia")   # the file also records each body and its segment
    return tuple(LinkInertial.from_dict({k: d[k] for k in keys}, f"links[{i}]")
                 for i, d in enumerate(sets[bodies]))


_IDENTIFIED: dict[str, Any] = {}


def identified_defaults() -> tuple[tuple[LinkInertial, ...], dict[str, np.ndarray], dict[str, Any]]:
    """The parameters identified from a real dVRK Classic PSM, for the ``"dvrk"`` bodies (package data).

    Returns ``(links, actuation, provenance)``: one :class:`LinkInertial` per body of the
    ``"dvrk"`` set (in its DH frame), the actuation terms ``{"coulomb": (3,), "viscous": …,
    "offset": …, "armature": …}`` in home coordinates, and the file's provenance table (which
    recording, method, options). Written by ``scripts/identify_dvrk.py --write-defaults``
    (physically consistent SDP, :mod:`dvrk_model.identify`); the recording itself is not in the
    package. Cached; read with the standard library's TOML parser.
    """
    if not _IDENTIFIED:
        try:
            import tomllib
        except ModuleNotFoundError:                      # Python 3.10
            import tomli as tomllib
        data = tomllib.loads(resources.files("dvrk_model").joinpath("data", IDENTIFIED_FILE).read_text())
        links = tuple(LinkInertial(d["mass"], d["com"], d["inertia"], name) for name, d in data["links"].items())
        act = data["actuation"]
        terms = {t: np.array([act[j][t] for j in act]) for t in ("coulomb", "viscous", "offset", "armature")}
        _IDENTIFIED.update(links=links, actuation=terms, provenance=data.get("provenance", {}),
                           names=tuple(data["links"]))
    return _IDENTIFIED["links"], {k: v.copy() for k, v in _IDENTIFIED["actuation"].items()}, _IDENTIFIED["provenance"]


def load_parameter_set(arm: Any, name: str) -> tuple[tuple[LinkInertial, ...], dict[str, np.ndarray] | None]:
    """The named parameter set ``name`` of ``arm`` (a :class:`dvrk_model.arm.Arm`), or a parameter-set file.

    ``name`` is one of ``arm.parameter_sets`` (a resource file relative to ``dvrk_model/data/arms/``)
    or the path of a file. A ``.toml`` file holds ``[links.BODY]`` tables (``mass`` kg, ``com`` m,
    ``inertia`` kg·m² about the com, in the body's DH frame) and optionally ``[actuation.JOINT]``
    tables (one number per actuation term); a ``.json`` file is :data:`DEFAULT_LINKS_FILE`'s format
    (``body_sets.KEY`` lists). Returns ``(links, actuation)``: one :class:`LinkInertial` per body of
    the set, in the file's order, and ``{term: (n,) array}`` or None when the file has no actuation.
    """
    from pathlib import Path

    if name in arm.parameter_sets:
        entry = arm.parameter_sets[name]
        import posixpath

        node = resources.files("dvrk_model")
        for part in posixpath.normpath(posixpath.join("data", "arms", entry.file)).split("/"):
            node = node.joinpath(part)
        text, key, where = node.read_text(encoding="utf-8"), entry.key, f"{arm.name} parameter set {name!r}"
        suffix = entry.file.rsplit(".", 1)[-1]
    else:
        path = Path(str(name))
        if not path.suffix or not path.exists():
            known = ", ".join(map(repr, arm.parameter_sets))
            raise ValueError(f"parameters must be one of the {arm.name!r} arm's parameter sets ({known}) or a "
                             f"parameter-set file; got {name!r}")
        text, key, where, suffix = path.read_text(encoding="utf-8"), None, str(path), path.suffix[1:]
    if suffix == "json":
        data = json.loads(text)
        entries = data["body_sets"][key or arm.name]
        keys = ("name", "mass", "com", "inertia")
        return tuple(LinkInertial.from_dict({k: d[k] for k in keys}, f"{where}: links[{i}]")
                     for i, d in enumerate(entries)), None
    try:
        import tomllib
    except ModuleNotFoundError:                      # Python 3.10
        import tomli as tomllib
    data = tomllib.loads(text)
    if "links" not in data:
        raise ValueError(f"{where}: a parameter set needs [links.BODY] tables")
    # a named set may hold massless bodies and point masses (strict=False); identification keeps the strict test
    links = tuple(LinkInertial(d["mass"], d["com"], d["inertia"], body, strict=False)
                  for body, d in data["links"].items())
    act = data.get("actuation")
    if not act:
        return links, None
    joints = [j for j in arm.joint_names if j in act] or list(act)
    return links, {t: np.array([float(act[j].get(t, 0.0)) for j in joints]) for t in ACTUATION_TERMS}
