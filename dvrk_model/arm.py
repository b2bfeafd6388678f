"""An arm as data: its bodies, actuated joints, joint map to its controller, instruments and parameter sets.

Bottom layer of the package (imports numpy and :mod:`dvrk_model._validate` only). An arm is
one :class:`Arm` value, read from a TOML resource in ``dvrk_model/data/arms/`` by name
(:func:`load_arm` ``("classic")``, ``("notes")``, …) or from any TOML file or string; the
file format is documented in ``docs/arms.md`` and below. Nothing above this layer writes
down a DH row, a coupling, a limit, a tool length or a sign of the controller's joint map.

Geometry expressions
--------------------
The DH rows, offsets, couplings, the RCM distance and the controller's offsets are strings
evaluated by a small safe evaluator (:func:`evaluate`): numbers, ``+ − * / **``, parentheses,
the names of the arm's ``[geometry]`` (overridable per model, e.g. ``b, e, sigma, gamma``) and
``[constants]`` tables, ``pi``, and the functions ``cos``, ``sin``, ``sqrt``. Integers
divide exactly (``"1/2"`` is the fraction ½, so couplings stay exact); when any geometry
value is a SymPy expression the result is a SymPy expression with exact π (the symbolic
derivation passes symbols).

>>> arm = load_arm("classic")
>>> [b.name for b in arm.bodies()][:3]
['yaw_link', 'pitch_back', 'pitch_bottom']
>>> arm.joint_names, arm.tool_body, arm.default_instrument
(('yaw', 'pitch', 'insertion'), 'insertion', 'LARGE_NEEDLE_DRIVER_400006')
>>> evaluate("-(L - l)", {"L": 0.4318, "l": 0.4162}) == -(0.4318 - 0.4162)
True
"""

from __future__ import annotations

import ast
import math
import operator
import os
from dataclasses import dataclass, field
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import numpy as np

from ._validate import SCALE_MAX, as_finite_scalar, as_float_array, as_scale

__all__ = ["Arm", "Body", "Geometry", "JointLimits", "Instrument", "ParameterSet", "ControllerMap",
           "load_arm", "parse_arm", "evaluate", "ARM_NAMES", "coupling_matrix", "offsets"]

#: m: the longest instrument length accepted (20× a dVRK instrument): beyond it the insertion offset and the
#: joint limits it shifts are not a tool's any more (``tool_length=1e300`` gave limits of 1e300 m)
TOOL_LENGTH_MAX = 10.0

#: The arms shipped as package data (``dvrk_model/data/arms/NAME.toml``).
ARM_NAMES = ("classic", "notes")
_ARMS_DIR = ("data", "arms")

try:
    import tomllib as _toml
except ModuleNotFoundError:  # Python 3.10
    import tomli as _toml  # type: ignore[no-redef]


# ---- the safe expression evaluator -----------------------------------------------------------
_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
           ast.Pow: operator.pow}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_FUNCTIONS = ("cos", "sin", "sqrt")


def _is_symbolic(v: Any) -> bool:
    return type(v).__module__.startswith("sympy")


def _library(env: Mapping[str, Any]) -> dict[str, Any]:
    """``pi, cos, sin, sqrt``: SymPy's if any value of ``env`` is symbolic, else math's."""
    if any(_is_symbolic(v) for v in env.values()):
        import sympy  # lazy: symbolic use only

        return {"pi": sympy.pi, "cos": sympy.cos, "sin": sympy.sin, "sqrt": sympy.sqrt}
    return {"pi": math.pi, "cos": math.cos, "sin": math.sin, "sqrt": math.sqrt}


def evaluate(expression: Any, env: Mapping[str, Any] | None = None, where: str = "expression") -> Any:
    """The value of ``expression`` (a number, or a string of a geometry expression) with the names of ``env``.

    Allowed: numbers, names of ``env``, ``pi``, ``+ − * / **``, unary ±, ``cos(·)``, ``sin(·)``,
    ``sqrt(·)``. Integer division is exact (a :class:`fractions.Fraction`). Anything else raises
    ``ValueError`` naming ``where``.

    >>> evaluate("pi/2 + g", {"g": 0.25}) == math.pi / 2 + 0.25
    True
    >>> evaluate("1/2")
    Fraction(1, 2)
    >>> evaluate("__import__('os')")
    Traceback (most recent call last):
    ...
    ValueError: expression: unknown function '__import__' in "__import__('os')"; allowed: cos, sin, sqrt
    """
    env = dict(env or {})
    if isinstance(expression, bool):
        raise ValueError(f"{where} must be a number or an expression string; got {expression!r}")
    if isinstance(expression, (int, float, Fraction)) or _is_symbolic(expression):
        return expression
    if not isinstance(expression, str):
        raise ValueError(f"{where} must be a number or an expression string; got {type(expression).__name__}")
    lib = _library(env)
    try:
        tree = ast.parse(expression.strip(), mode="eval")
    except SyntaxError:
        raise ValueError(f"{where}: cannot parse {expression!r}") from None

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and type(node.value) in (int, float):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in env:
                return env[node.id]
            if node.id == "pi":
                return lib["pi"]
            raise ValueError(f"{where}: unknown name {node.id!r} in {expression!r}; known: "
                             f"{', '.join(sorted(env) + ['pi'])}")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            left, right = ev(node.left), ev(node.right)
            if isinstance(node.op, ast.Div) and all(isinstance(x, (int, Fraction)) for x in (left, right)):
                if right == 0:
                    raise ValueError(f"{where}: division by zero in {expression!r}")
                return Fraction(left) / Fraction(right)
            if any(_is_symbolic(x) for x in (left, right)):
                import sympy

                left, right = (sympy.Rational(x.numerator, x.denominator) if isinstance(x, Fraction) else x
                               for x in (left, right))
            try:
                return _BINARY[type(node.op)](left, right)
            except (ZeroDivisionError, OverflowError) as exc:
                raise ValueError(f"{where}: {exc} in {expression!r}") from None
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Call):
            name = node.func.id if isinstance(node.func, ast.Name) else ast.unparse(node.func)
            if name not in _FUNCTIONS or node.keywords or len(node.args) != 1:
                raise ValueError(f"{where}: unknown function {name!r} in {expression!r}; allowed: "
                                 f"{', '.join(_FUNCTIONS)}")
            arg = ev(node.args[0])
            return lib[name](float(arg) if isinstance(arg, Fraction) else arg)
        raise ValueError(f"{where}: {type(node).__name__} is not allowed in {expression!r} (numbers, names, "
                         "+ - * / **, cos, sin, sqrt only)")

    return ev(tree)


def _number(v: Any, symbolic: bool) -> Any:
    """A Fraction becomes a float (numeric) or a SymPy Rational (symbolic); other values pass."""
    if isinstance(v, Fraction):
        if symbolic:
            import sympy

            return sympy.Rational(v.numerator, v.denominator)
        return v.numerator if v.denominator == 1 else float(v)
    return v


def _exact(v: Any) -> Any:
    """A coupling entry: an int when integral, else the exact Fraction."""
    if isinstance(v, Fraction) and v.denominator == 1:
        return int(v.numerator)
    if isinstance(v, float) and v.is_integer():
        return int(v)
    return v


# ---- the data types --------------------------------------------------------------------------
@dataclass(frozen=True)
class Body:
    """One body of the tree: name, parent, constant DH row, joint type and joint coupling.

    ``d`` [m], ``theta`` [rad], ``a`` [m], ``alpha`` [rad]: the constant parts of the
    standard DH row from the parent's frame to this body's; the joint variable
    ``q_k = coupling · q̄ + offset`` is added to ``theta`` (``joint="R"``) or ``d`` (``"P"``).
    ``coupling`` has one exact number (int or :class:`fractions.Fraction`) per actuated joint of
    the arm. ``parent`` is the index of the parent body (−1: frame 0).
    """

    name: str
    parent: int
    joint: Literal["R", "P"]
    d: Any
    theta: Any
    a: Any
    alpha: Any
    coupling: tuple[Any, ...]
    offset: Any
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ValueError(f"Body.name must be an identifier; got {self.name!r}")
        if self.joint not in ("R", "P"):
            raise ValueError(f"Body {self.name!r}: joint must be 'R' or 'P'; got {self.joint!r}")
        try:
            coupling = tuple(self.coupling)
        except TypeError:
            raise ValueError(f"Body {self.name!r}: coupling must be a sequence of numbers; got {self.coupling!r}") from None
        if not coupling:
            raise ValueError(f"Body {self.name!r}: coupling must have one entry per actuated joint; got ()")
        object.__setattr__(self, "coupling", coupling)


@dataclass(frozen=True)
class Geometry:
    """The four parameters of the PSM Classic's and the notes' arm (docs/model.md §2), defaults of docs/model.md §13.

    ``b`` [m] short side of the parallelogram (P1P2, P3P0); ``e`` [m] long side
    (P0P1, P2P3); ``sigma`` [rad] in-plane pitch-pivot offset angle (0 on the dVRK: docs/model.md §13);
    ``gamma`` [rad] angle of the tool-holder triangle P3 P4 P0 (|P3P4| = b sin γ, |P4P0| = b cos γ).
    Other arms name their own geometry (:attr:`Arm.geometry`); their models carry a
    :class:`ArmGeometry`.

    >>> Geometry().b
    0.15
    >>> Geometry(b=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: Geometry.b must be > 0 m (length of the parallelogram's short side); got -1.0
    """

    b: float = 0.150
    e: float = 0.516
    sigma: float = 0.0
    gamma: float = 0.2706

    def __post_init__(self) -> None:
        object.__setattr__(self, "b", as_scale("Geometry.b", self.b, unit="m",
                                               what="length of the parallelogram's short side"))
        object.__setattr__(self, "e", as_scale("Geometry.e", self.e, unit="m",
                                               what="length of the parallelogram's long side"))
        object.__setattr__(self, "sigma", as_finite_scalar("Geometry.sigma", self.sigma, max_abs=SCALE_MAX))
        gamma = as_finite_scalar("Geometry.gamma", self.gamma)
        if not 0 < gamma < np.pi / 2:
            raise ValueError(f"Geometry.gamma must be in (0, π/2) rad (angle of a right triangle); got {gamma}")
        object.__setattr__(self, "gamma", as_scale("Geometry.gamma", gamma, unit="rad",
                                                   what="angle of the tool-holder triangle"))

    def values(self) -> dict[str, float]:
        return {"b": self.b, "e": self.e, "sigma": self.sigma, "gamma": self.gamma}


class ArmGeometry:
    """The geometry of an arm whose parameters are not the Classic's four: named finite numbers,
    read-only attributes (``geometry.l1``), :meth:`values` as a dict."""

    def __init__(self, values: Mapping[str, Any]) -> None:
        vals = {str(k): as_finite_scalar(f"geometry.{k}", v) for k, v in values.items()}
        object.__setattr__(self, "_values", vals)

    def __getattr__(self, name: str) -> float:
        try:
            return self.__dict__["_values"][name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("ArmGeometry is immutable")

    def values(self) -> dict[str, float]:
        return dict(self._values)

    def __eq__(self, other: Any) -> bool:
        return isinstance(other, ArmGeometry) and other._values == self._values

    def __hash__(self) -> int:
        return hash(tuple(self._values.items()))

    def __repr__(self) -> str:
        return "ArmGeometry(" + ", ".join(f"{k}={v!r}" for k, v in self._values.items()) + ")"


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Position limits (home coordinates q̄) and effort limits of the actuated joints.

    ``lower``, ``upper``: rad or m per joint (``units``); ``effort``: N·m or N. The defaults of an
    arm are its controller's limits passed through its joint map for its default instrument
    (:meth:`Arm.limits`): for the Classic with the Large Needle Driver insertion [0, 0.24] m of
    the dVRK is [−0.0156, 0.2244] m past the RCM.
    """

    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    names: tuple[str, ...] = ("yaw", "pitch", "insertion")
    units: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        names = tuple(self.names)
        n = len(names)
        if not n or not all(isinstance(x, str) and x for x in names):
            raise ValueError(f"JointLimits.names must be non-empty strings; got {self.names!r}")
        for name in ("lower", "upper", "effort"):
            arr = as_float_array(f"JointLimits.{name}", getattr(self, name), (n,), max_abs=SCALE_MAX).copy()
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "names", names)
        units = tuple(self.units) if self.units is not None else (
            ("rad", "rad", "m") if n == 3 else ("",) * n)
        object.__setattr__(self, "units", units)
        bad = np.flatnonzero(self.lower > self.upper)
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"JointLimits: lower[{i}] = {self.lower[i]} exceeds upper[{i}] = {self.upper[i]} ({self.names[i]!r})")
        if np.any(self.effort <= 0):
            raise ValueError(f"JointLimits.effort must be > 0; got {self.effort.tolist()}")

    def __str__(self) -> str:
        eunits = tuple({"rad": "N·m", "m": "N"}.get(u, "") for u in self.units)
        return "\n".join(
            f"{n}: [{lo:g}, {hi:g}] {u}, effort {ef:g} {e}"
            for n, lo, hi, u, ef, e in zip(self.names, self.lower, self.upper, self.units, self.effort, eunits))


@dataclass(frozen=True)
class Instrument:
    """A dVRK instrument: its ``tool_length`` [m] (instrument base to tip: the d of its roll row)
    and the arm ``generation`` it fits (``"classic"``, ``"si"``)."""

    name: str
    tool_length: float
    generation: str


@dataclass(frozen=True)
class ParameterSet:
    """A named parameter set of an arm: a resource ``file`` (relative to ``dvrk_model/data/arms/``)
    and, for a JSON file of several body sets, the ``key`` of this arm's list. ``arm``: the name of
    another arm whose bodies and joint map the set comes with (an arm variant, e.g. the Si's ``cad`` set
    in the URDF's own geometry: ``PSM(arm="si", parameters="cad")`` is that arm), or None."""

    name: str
    file: str
    key: str | None = None
    description: str = ""
    arm: str | None = None


@dataclass(frozen=True, eq=False)
class ControllerMap:
    """The map between the controller's joint values ``q`` and the home coordinates ``q̄``.

    ``q̄ = S q + s`` with ``S = diag(signs)`` and ``s`` the :attr:`offset` expressions (which may
    use ``tool_length`` and the arm's constants); efforts map by ``S`` too. ``base_rotation``
    ``X`` (3, 3): controller base ← frame 0 (both at the RCM); ``tool_rotation`` ``Y`` (3, 3): the
    controller's tool frame is ``X · fk(q̄) · Y``. ``lower``, ``upper``, ``effort``: the controller's
    limits, in its values. ``gravity``: m/s² in the controller's base frame.
    """

    joint_names: tuple[str, ...]
    signs: np.ndarray
    offset: tuple[Any, ...]
    base_rotation: np.ndarray
    tool_rotation: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    effort: np.ndarray
    gravity: np.ndarray
    description: str = ""


def _frozen(a: Any, dtype: Any = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class Arm:
    """One arm as data (see the module docstring and ``docs/arms.md`` for the file format).

    ``geometry``: default values of the overridable geometry names; ``constants``: fixed numbers;
    ``body_rows``: the bodies' raw entries (expressions); ``joint_names``/``units``: the actuated
    joints in q̄ order; ``tool_body``: the body whose frame is the tool tip; ``rcm``: ``(body,
    distance expression)`` when the arm has a remote centre of motion at the origin of frame 0
    (the point ``p_body + distance · z_body``); ``polar``: the DH rows of the equivalent polar arm
    (q = q̄) if it has one; ``controller``: the joint map to the controller; ``instruments``,
    ``default_instrument``, ``generation``; ``parameter_sets``, ``default_parameters``.
    """

    name: str
    description: str
    geometry: Mapping[str, float]
    constants: Mapping[str, Any]
    body_rows: tuple[Mapping[str, Any], ...]
    joint_names: tuple[str, ...]
    units: tuple[str, ...]
    tool_body: str
    rcm: tuple[str, Any] | None
    polar: tuple[tuple[Any, Any, Any, Any, str], ...] | None
    controller: ControllerMap | None
    instruments: Mapping[str, Instrument]
    default_instrument: str | None
    generation: str | None
    parameter_sets: Mapping[str, ParameterSet]
    default_parameters: str | None
    source: str = "<string>"
    stage_range: float = 0.1
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # -- geometry and bodies --
    @property
    def n_actuated(self) -> int:
        return len(self.joint_names)

    @property
    def effort_units(self) -> tuple[str, ...]:
        return tuple({"rad": "N·m", "m": "N"}[u] for u in self.units)

    def default_geometry(self) -> Any:
        """A :class:`Geometry` when the arm's geometry names are the Classic's four, else an :class:`ArmGeometry`."""
        g = dict(self.geometry)
        if set(g) == {"b", "e", "sigma", "gamma"}:
            return Geometry(**g)
        return ArmGeometry(g)

    def env(self, geometry: Any = None) -> dict[str, Any]:
        """The names expressions may use: the geometry (defaults overridden by ``geometry``: an object
        with those attributes, or a mapping) and the constants."""
        env = dict(self.geometry)
        if geometry is not None:
            for k in self.geometry:
                if isinstance(geometry, Mapping):
                    if k in geometry:
                        env[k] = geometry[k]
                elif hasattr(geometry, k):
                    env[k] = getattr(geometry, k)
        consts: dict[str, Any] = {}
        for k, v in self.constants.items():
            consts[k] = _number(evaluate(v, {**env, **consts}, f"{self.name}: constants.{k}"),
                                any(_is_symbolic(x) for x in env.values()))
        env.update(consts)
        return env

    def bodies(self, geometry: Any = None) -> tuple[Body, ...]:
        """The bodies at ``geometry`` (default: the arm's), DH rows and offsets evaluated (SymPy
        expressions with exact π if the geometry is symbolic)."""
        env = self.env(geometry)
        symbolic = any(_is_symbolic(v) for v in env.values())
        names = [r["name"] for r in self.body_rows]
        out = []
        for k, r in enumerate(self.body_rows):
            where = f"{self.name}: bodies[{k}] ({r['name']})"
            parent = r.get("parent", "base")
            val = {key: _number(evaluate(r.get(key, 0), env, f"{where}.{key}"), symbolic)
                   for key in ("d", "theta", "a", "alpha", "offset")}
            coupling = tuple(_exact(evaluate(c, {}, f"{where}.coupling")) for c in r["coupling"])
            if symbolic:
                coupling = tuple(_number(c, True) if isinstance(c, Fraction) else c for c in coupling)
            out.append(Body(r["name"], -1 if parent == "base" else names.index(parent), r["joint"],
                            val["d"], val["theta"], val["a"], val["alpha"], coupling, val["offset"],
                            r.get("description", "")))
        return tuple(out)

    def tool_index(self, bodies: Sequence[Body] | None = None) -> int:
        names = [b.name for b in (self.bodies() if bodies is None else bodies)]
        if self.tool_body not in names:
            raise ValueError(f"the arm {self.name!r} has its tool tip on body {self.tool_body!r}, which is none of "
                             f"the bodies {names}")
        return names.index(self.tool_body)

    def rcm_distance(self, geometry: Any = None) -> float | None:
        """Distance along ``z`` of the RCM body's frame to the RCM, at ``geometry`` (None: no RCM)."""
        if self.rcm is None:
            return None
        return float(_number(evaluate(self.rcm[1], self.env(geometry), f"{self.name}: rcm.distance"), False))

    # -- instruments and the controller map --
    def instrument(self, tool: str | None = None) -> Instrument:
        """The instrument named ``tool`` (default: :attr:`default_instrument`); ValueError for an unknown
        name or one of another generation."""
        if tool is None:
            tool = self.default_instrument
        if not isinstance(tool, str) or tool not in self.instruments:
            known = ", ".join(sorted(n for n, i in self.instruments.items()
                                     if self.generation is None or i.generation == self.generation))
            raise ValueError(f"unknown dVRK tool {tool!r}; known tools: {known} (or give its length: tool_length= "
                             "in m, --tool-length on the command line)")
        ins = self.instruments[tool]
        if self.generation is not None and ins.generation != self.generation:
            raise ValueError(f"tool {tool!r} is a dVRK-{ins.generation} instrument, not for the {self.name!r} arm "
                             f"({self.generation}); give its length to use it anyway (tool_length= in m, "
                             "--tool-length on the command line)")
        return ins

    def tool_length(self, tool: str | None = None, *, tool_length: float | None = None) -> float:
        """``tool_length`` if given (finite, in ``(0, TOOL_LENGTH_MAX]`` m), else the length of the instrument ``tool``."""
        if tool_length is not None:
            length = as_finite_scalar("tool_length", tool_length)
            if length <= 0:
                raise ValueError(f"tool_length must be > 0 m; got {length}")
            if length > TOOL_LENGTH_MAX:
                raise ValueError(f"tool_length must be at most {TOOL_LENGTH_MAX:g} m (a dVRK instrument is 0.4-0.5 m "
                                 f"long); got {length:g}")
            return length
        return self.instrument(tool).tool_length

    def _controller(self) -> ControllerMap:
        if self.controller is None:
            raise ValueError(f"the arm {self.name!r} has no controller joint map ([controller] table)")
        return self.controller

    def controller_offset(self, tool: str | None = None, *, tool_length: float | None = None) -> np.ndarray:
        """``s`` (n_actuated,) of ``q̄ = S q + s`` for the instrument (rad or m)."""
        c = self._controller()
        needs_tool = any(isinstance(o, str) and "tool_length" in o for o in c.offset)
        env = self.env()
        if needs_tool:
            env["tool_length"] = self.tool_length(tool, tool_length=tool_length)
        return np.array([float(_number(evaluate(o, env, f"{self.name}: controller.offset[{i}]"), False))
                         for i, o in enumerate(c.offset)])

    def limits(self, tool: str | None = None, *, tool_length: float | None = None) -> JointLimits:
        """The controller's limits in home coordinates q̄ for the instrument (bounds through the map,
        re-sorted per joint where a sign swaps them; effort magnitudes unchanged)."""
        c = self._controller()
        s = self.controller_offset(tool, tool_length=tool_length)
        S = c.signs.astype(float)
        a, b = c.lower * S + s, c.upper * S + s
        return JointLimits(lower=np.minimum(a, b), upper=np.maximum(a, b), effort=c.effort.copy(),
                           names=self.joint_names, units=self.units)

    def g0(self) -> np.ndarray:
        """The default gravity in frame 0: ``Xᵀ g`` of the controller's gravity (m/s²)."""
        c = self._controller()
        return c.base_rotation.astype(float).T @ c.gravity


# ---- reading an arm --------------------------------------------------------------------------
_TOP = {"name", "description", "base", "generation", "geometry", "constants", "joints", "bodies", "tool_body",
        "rcm", "polar", "controller", "instruments", "default_instrument", "parameter_sets", "default_parameters",
        "stage_range"}


def _arms_dir() -> Any:
    return resources.files("dvrk_model").joinpath(*_ARMS_DIR)


def _read_resource(name: str) -> str:
    return _arms_dir().joinpath(f"{name}.toml").read_text(encoding="utf-8")


def load_arm(arm: Any = "classic") -> Arm:
    """The :class:`Arm` named ``arm`` (a shipped arm: :data:`ARM_NAMES`, ``dvrk_model/data/arms/NAME.toml``),
    or read from a TOML file path; an :class:`Arm` passes through. Cached per name."""
    if isinstance(arm, Arm):
        return arm
    if isinstance(arm, os.PathLike) or (isinstance(arm, str) and arm.endswith(".toml")):
        path = Path(arm)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"arm: cannot read {str(path)!r}: {exc.strerror or exc}") from None
        return parse_arm(text, str(path))
    if not isinstance(arm, str):
        raise ValueError(f"arm must be an arm name ({', '.join(map(repr, available_arms()))}), a TOML path or a "
                         f"dvrk_model.arm.Arm; got {type(arm).__name__}")
    key = ("name", arm)
    if key not in _CACHE:
        if arm not in available_arms():
            raise ValueError(f"arm must be one of {', '.join(map(repr, available_arms()))}, a TOML path or an Arm; "
                             f"got {arm!r}")
        _CACHE[key] = parse_arm(_read_resource(arm), f"dvrk_model/data/arms/{arm}.toml")
    return _CACHE[key]


_CACHE: dict[Any, Arm] = {}


def available_arms() -> tuple[str, ...]:
    """The names of the arms shipped as package data (every ``dvrk_model/data/arms/*.toml``)."""
    try:
        found = sorted(p.name[:-5] for p in _arms_dir().iterdir() if p.name.endswith(".toml")
                       and not p.name.startswith("_") and p.name != "instruments.toml")
    except (FileNotFoundError, NotADirectoryError):
        found = []
    return tuple(sorted(set(found) | set(ARM_NAMES), key=lambda n: (n not in ARM_NAMES, n)))


def _load_instruments() -> dict[str, Instrument]:
    if "instruments" not in _INSTRUMENTS:
        text = _arms_dir().joinpath("instruments.toml").read_text(encoding="utf-8")
        _INSTRUMENTS["instruments"] = _instruments(_toml.loads(text).get("instruments", {}), "instruments.toml")
    return dict(_INSTRUMENTS["instruments"])


_INSTRUMENTS: dict[str, dict[str, Instrument]] = {}


def _instruments(table: Any, where: str) -> dict[str, Instrument]:
    if not isinstance(table, Mapping):
        raise ValueError(f"{where}: [instruments] must be a table of NAME = {{tool_length, generation}}")
    out = {}
    for name, d in table.items():
        if not isinstance(d, Mapping) or "tool_length" not in d:
            raise ValueError(f"{where}: instruments.{name} must be a table with tool_length (m) and generation")
        length = as_finite_scalar(f"{where}: instruments.{name}.tool_length", d["tool_length"])
        out[name] = Instrument(name, length, str(d.get("generation", "")))
    return out


def _matrix(where: str, v: Any, shape: tuple[int, ...]) -> np.ndarray:
    return _frozen(as_float_array(where, v, shape))


def _body_names(rows: list[dict[str, Any]], joint_names: tuple[str, ...], source: str) -> list[str]:
    """The names of the ``[[bodies]]`` rows, in order, after checking each row's keys, parent (``base`` or an
    earlier body), uniqueness and coupling length (one entry per actuated joint)."""
    seen: list[str] = []
    for k, r in enumerate(rows):
        missing = {"name", "joint", "coupling"} - set(r)
        if missing:
            raise ValueError(f"{source}: bodies[{k}] misses {sorted(missing)}")
        extra = set(r) - {"name", "parent", "joint", "d", "theta", "a", "alpha", "coupling", "offset", "description"}
        if extra:
            raise ValueError(f"{source}: bodies[{k}] ({r['name']}): unknown key(s) {sorted(extra)}")
        parent = r.get("parent", "base")
        if parent != "base" and parent not in seen:
            raise ValueError(f"{source}: bodies[{k}] ({r['name']}): parent {parent!r} must be 'base' or an earlier body "
                             f"({seen})")
        if r["name"] in seen:
            raise ValueError(f"{source}: body name {r['name']!r} appears twice")
        if len(r["coupling"]) != len(joint_names):
            raise ValueError(f"{source}: bodies[{k}] ({r['name']}): coupling must have {len(joint_names)} entries "
                             f"(one per actuated joint {joint_names}); got {r['coupling']!r}")
        seen.append(r["name"])
    return seen


def _controller(c: dict[str, Any], joint_names: tuple[str, ...], source: str) -> ControllerMap:
    """The ``[controller]`` table: the dVRK controller's joint map, frames, limits and gravity."""
    n = len(joint_names)
    ctrl_missing = {"signs", "offset", "base_rotation", "tool_rotation", "lower", "upper", "effort"} - set(c)
    if ctrl_missing:
        raise ValueError(f"{source}: [controller] misses {sorted(ctrl_missing)}")
    controller = ControllerMap(
        joint_names=tuple(c.get("joint_names", joint_names)),
        signs=_frozen(as_float_array(f"{source}: controller.signs", c["signs"], (n,)), int),
        offset=tuple(c["offset"]),
        base_rotation=_frozen(as_float_array(f"{source}: controller.base_rotation", c["base_rotation"], (3, 3)), int),
        tool_rotation=_frozen(as_float_array(f"{source}: controller.tool_rotation", c["tool_rotation"], (3, 3)), int),
        lower=_matrix(f"{source}: controller.lower", c["lower"], (n,)),
        upper=_matrix(f"{source}: controller.upper", c["upper"], (n,)),
        effort=_matrix(f"{source}: controller.effort", c["effort"], (n,)),
        gravity=_matrix(f"{source}: controller.gravity", c.get("gravity", [0.0, 0.0, -9.81]), (3,)),
        description=str(c.get("description", "")))
    if len(controller.offset) != n:
        raise ValueError(f"{source}: controller.offset must have {n} entries")
    return controller


def _parameter_sets(table: dict[str, Any]) -> dict[str, ParameterSet]:
    """The ``[parameter_sets]`` table: name → file (a string, or a table with file, key, description, arm)."""
    sets = {}
    for set_name, d in table.items():
        if isinstance(d, str):
            d = {"file": d}
        sets[set_name] = ParameterSet(set_name, str(d["file"]), d.get("key"), str(d.get("description", "")),
                                      None if d.get("arm") is None else str(d["arm"]))
    return sets


def parse_arm(text: str, source: str = "<string>") -> Arm:
    """An :class:`Arm` from the TOML ``text`` (``source`` names it in messages). A ``base = "NAME"``
    key takes every missing top-level table from the shipped arm ``NAME``."""
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise ValueError(f"{source}: not valid TOML ({exc})") from None
    unknown = set(data) - _TOP
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {sorted(unknown)}; expected some of {sorted(_TOP)}")
    if "base" in data:
        base = _toml.loads(_read_resource(str(data["base"])))
        data = {**{k: v for k, v in base.items() if k not in ("name", "description")}, **data}
    for key in ("name", "bodies", "joints", "tool_body"):
        if key not in data:
            raise ValueError(f"{source}: missing key {key!r}")
    name = str(data["name"])
    joints = data["joints"]
    if not isinstance(joints, list) or not joints:
        raise ValueError(f"{source}: [[joints]] must list the actuated joints (name, unit)")
    joint_names = tuple(str(j["name"]) for j in joints)
    units = tuple(str(j.get("unit", "rad")) for j in joints)
    for u in units:
        if u not in ("rad", "m"):
            raise ValueError(f"{source}: joint units must be 'rad' or 'm'; got {u!r}")
    rows = data["bodies"]
    if not isinstance(rows, list) or not rows:
        raise ValueError(f"{source}: [[bodies]] must list the bodies, parents first")
    seen = _body_names(rows, joint_names, source)
    if data["tool_body"] not in seen:
        raise ValueError(f"{source}: tool_body {data['tool_body']!r} is none of the bodies {seen}")
    rcm = None
    if "rcm" in data:
        rcm = (str(data["rcm"]["body"]), data["rcm"]["distance"])
        if rcm[0] not in seen:
            raise ValueError(f"{source}: rcm.body {rcm[0]!r} is none of the bodies {seen}")
    polar = None
    if "polar" in data:
        polar = tuple((r.get("d", 0), r.get("theta", 0), r.get("a", 0), r.get("alpha", 0), r.get("joint", "R"))
                      for r in data["polar"]["rows"])
    controller = _controller(data["controller"], joint_names, source) if "controller" in data else None
    instruments = _load_instruments()
    instruments.update(_instruments(data.get("instruments", {}), source))
    default_instrument = data.get("default_instrument")
    if default_instrument is not None and default_instrument not in instruments:
        raise ValueError(f"{source}: default_instrument {default_instrument!r} is not a known instrument")
    sets = _parameter_sets(data.get("parameter_sets", {}))
    default_parameters = data.get("default_parameters")
    if default_parameters is not None and default_parameters not in sets:
        raise ValueError(f"{source}: default_parameters {default_parameters!r} is none of {sorted(sets)}")
    geometry = {str(k): v for k, v in data.get("geometry", {}).items()}
    for k, v in geometry.items():
        as_finite_scalar(f"{source}: geometry.{k}", v)
    arm = Arm(name=name, description=str(data.get("description", "")), geometry=geometry,
              constants=dict(data.get("constants", {})), body_rows=tuple(dict(r) for r in rows),
              joint_names=joint_names, units=units, tool_body=str(data["tool_body"]), rcm=rcm, polar=polar,
              controller=controller, instruments=instruments, default_instrument=default_instrument,
              generation=data.get("generation"), parameter_sets=sets, default_parameters=default_parameters,
              source=source, stage_range=float(data.get("stage_range", 0.1)))
    arm.bodies()  # evaluate every expression once: errors surface here, naming the key
    return arm


def coupling_matrix(bodies: Sequence[Body]) -> np.ndarray:
    """The n × n_actuated matrix A of ``q = A q̄ + c`` (floats)."""
    m = len(bodies[0].coupling) if bodies else 0
    return np.array([[float(c) for c in b.coupling] for b in bodies], dtype=float).reshape(len(bodies), m)


def offsets(bodies: Sequence[Body]) -> np.ndarray:
    """The n-vector c of ``q = A q̄ + c`` (floats)."""
    return np.array([float(b.offset) for b in bodies])
