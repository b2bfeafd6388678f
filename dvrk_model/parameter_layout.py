"""The parameter vector of the generated dynamics (names, units), read from the arm's definition.

The generated code (:mod:`dvrk_model.codegen`) and the symbolic derivation
(:mod:`dvrk_model.symbolic`) take the parameters as one flat vector: the geometry
``b, e, σ, γ`` (:data:`GEOMETRY_NAMES`), per body the 10 standard parameters
(:data:`dvrk_model.newton_euler.BODY_PARAMETER_NAMES`, about the body frame's origin), per
actuated joint the actuation terms (:data:`dvrk_model.actuation.ACTUATION_TERMS`), then the gravity acceleration
g0 in frame 0 (:data:`G0_NAMES`). This module sits with the algorithms (it reads the arm's
description and the body parameters' order only), below both the generator and the symbolic
derivation, which read the layout from here.

>>> names = parameter_names("notes")
>>> len(names), names[:5], names[-4:]
(69, ('b', 'e', 'sigma', 'gamma', 'yaw_link.m'), ('insertion.armature', 'g0x', 'g0y', 'g0z'))
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .actuation import ACTUATION_TERMS
from .model import ACTUATED, EFFORT_UNITS, UNITS, psm_bodies
from .newton_euler import BODY_PARAMETER_NAMES

__all__ = ["ACTUATION_TERMS", "G0_NAMES", "GEOMETRY_NAMES", "linear_parameter_names", "parameter_names",
           "parameter_units", "symbol_name"]

GEOMETRY_NAMES = ("b", "e", "sigma", "gamma")
G0_NAMES = ("g0x", "g0y", "g0z")


class _AnyGeometry:
    """A generic geometry: the bodies' names and structure do not depend on it."""

    b, e, sigma, gamma = 0.15, 0.5, 0.1, 0.3


def symbol_name(name: str) -> str:
    """The identifier of a parameter in SymPy and in the generated code (``yaw_link.m`` → ``yaw_link_m``)."""
    return name.replace(".", "_")


def linear_parameter_names(bodies: Any = "dvrk") -> tuple[str, ...]:
    """The p = 10 n + 12 linear parameters' names of a body set (``"dvrk"``, ``"notes"``), a
    sequence of bodies (with ``.name``), or an arm with ``parameter_names`` (a :class:`dvrk_model.PSM`)."""
    names = getattr(bodies, "parameter_names", None)
    if names is not None:
        return tuple(names)
    if isinstance(bodies, str):
        bodies = psm_bodies(_AnyGeometry(), bodies)
    return (tuple(f"{b.name}.{k}" for b in bodies for k in BODY_PARAMETER_NAMES)
            + tuple(f"{j}.{t}" for j in ACTUATED for t in ACTUATION_TERMS))


def parameter_names(bodies: Any = "dvrk") -> tuple[str, ...]:
    """The generated code's parameter vector: geometry, the arm's linear parameters, g0.

    ``bodies``: a body set name (``"dvrk"``, ``"notes"``), a sequence of bodies, or a
    :class:`dvrk_model.PSM` (its :attr:`~dvrk_model.PSM.parameter_names`).
    """
    return GEOMETRY_NAMES + linear_parameter_names(bodies) + G0_NAMES


def parameter_units(names: Sequence[str]) -> tuple[str, ...]:
    """Unit and meaning of each parameter of :func:`parameter_names` (ASCII)."""
    geometry = {"b": "m, parallelogram short side", "e": "m, parallelogram long side",
                "sigma": "rad, pitch-pivot offset angle", "gamma": "rad, tool-holder triangle angle"}
    body = {"m": "kg, mass", "mx": "kg m, first moment m c_x", "my": "kg m, first moment m c_y",
            "mz": "kg m, first moment m c_z"}
    out = []
    for n in names:
        if n in geometry:
            out.append(geometry[n])
        elif n in G0_NAMES:
            out.append(f"m/s^2, gravity acceleration {n[-1]} in frame 0")
        else:
            owner, term = n.split(".")
            if term in ACTUATION_TERMS:
                j = ACTUATED.index(owner)
                eff = EFFORT_UNITS[j].replace("·", " ")
                unit = UNITS[j]
                out.append({"coulomb": f"{eff}, Coulomb friction of {owner}",
                            "viscous": f"{eff} s/{unit}, viscous friction of {owner}",
                            "offset": f"{eff}, constant force offset of {owner}",
                            "armature": f"{'kg m^2' if unit == 'rad' else 'kg'}, rotor inertia of {owner}"}[term])
            elif term in body:
                out.append(f"{body[term]} of body {owner} (its DH frame)")
            else:
                out.append(f"kg m^2, inertia {term} of body {owner} about its frame origin (its DH frame)")
    return tuple(out)
