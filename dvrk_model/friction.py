"""Friction laws of the actuated joints as named terms, each linear in its coefficient (docs/model.md §11).

Every term is ``coefficient_j · φ(q̄_j, q̄̇_j, q̄̈_j)`` per actuated joint j, in home coordinates
(yaw rad, pitch rad, insertion m; efforts N·m, N·m, N). The four terms of
:data:`dvrk_model.psm.ACTUATION_TERMS` (``coulomb`` sign(q̄̇), ``viscous`` q̄̇, ``offset`` 1,
``armature`` q̄̈) are the package's parameters; the others (:data:`EXTRA_TERMS`) are optional,
carried by :attr:`dvrk_model.Actuation.extra` and parameter files as ``yaw.coulomb_smooth`` …:

=====================  ============================================  ===========  ============
term                   φ                                             constraint   unit of coef.
=====================  ============================================  ===========  ============
``coulomb_smooth``     ``tanh(q̄̇ / v_s)``, v_s = :data:`SMOOTH_SCALE`  ≥ 0          N·m (N)
``viscous_positive``   ``max(q̄̇, 0)``: asymmetric viscous              ≥ −viscous   N·m·s/rad
``drag``               ``q̄̇ |q̄̇|``: velocity-squared                     ≥ 0          N·m·s²/rad²
``stribeck``           ``sign(q̄̇) exp(−(q̄̇ / v_St)²)``, :data:`STRIBECK_SCALE`  ≥ 0   N·m (N)
``spring``             ``q̄``: position-proportional (spring-like)       free         N·m/rad (N/m)
``spring_quadratic``   ``q̄²``                                          free         N·m/rad²
``coulomb_position``   ``q̄ sign(q̄̇)``: Coulomb growing with position    free         N·m/rad (N/m)
``spring_cubic``       ``q̄³``                                          free         N·m/rad³ (N/m³)
``spring_quartic``     ``q̄⁴``                                          free         N·m/rad⁴ (N/m⁴)
``coulomb_quadratic``  ``q̄² sign(q̄̇)``: Coulomb growing toward both ends  free         N·m/rad² (N/m²)
=====================  ============================================  ===========  ============

The position polynomials (``spring`` … ``spring_quartic``, ``coulomb_position``, ``coulomb_quadratic``)
describe what the bodies' rigid-body model cannot: cable and spring forces that vary along a joint's
range (measured on both shared recordings: a held-out insertion residual that changes sign three
times along the insertion, docs/model.md §11). They are fitted within the recording's range and
grow fast outside it: a prediction far outside the recorded range should use a lower-order model.

With ``viscous_positive`` the viscous coefficient is ``viscous + viscous_positive`` for q̄̇ > 0
and ``viscous`` for q̄̇ < 0 (both ≥ 0). Friction models (:data:`MODELS`) are named sets of terms.
This module imports numpy only (the arm-description layer).

>>> import numpy as np
>>> f = extra_forces({"drag": np.array([1.0, 0.0, 0.0])}, np.zeros(3), np.array([-2.0, 1.0, 1.0]))
>>> f.tolist()
[-4.0, 0.0, 0.0]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["BASIC_TERMS", "DISSIPATIVE", "EXTRA_TERMS", "MODELS", "SMOOTH_SCALE", "STRIBECK_SCALE", "TERMS",
           "DEFAULT_MODEL", "basis", "columns", "extra_dissipation", "extra_forces", "model_terms", "not_carried",
           "not_carried_note", "position_coulomb_power", "position_work", "JOINTS", "joint_model", "joint_terms"]

#: The package's four actuation terms (the layout of ``PSM.parameters``), in that order.
BASIC_TERMS = ("coulomb", "viscous", "offset", "armature")
#: Optional terms beyond them (functions of q̄ and q̄̇ only: no acceleration term among them).
EXTRA_TERMS = ("coulomb_smooth", "viscous_positive", "drag", "stribeck", "spring", "spring_quadratic",
               "coulomb_position", "spring_cubic", "spring_quartic", "coulomb_quadratic")
TERMS = BASIC_TERMS + EXTRA_TERMS
#: Velocity scale v_s of ``coulomb_smooth`` per joint (rad/s, rad/s, m/s): tanh reaches 0.96 at 2 v_s.
SMOOTH_SCALE = np.array([0.02, 0.02, 0.005])
#: Velocity scale of the Stribeck term per joint (rad/s, rad/s, m/s).
STRIBECK_SCALE = np.array([0.05, 0.05, 0.01])
#: Terms whose coefficient must be ≥ 0 on their own (the package's Actuation: dissipative or inertial).
DISSIPATIVE = ("coulomb", "viscous", "armature")
#: The velocity-only terms of a joint's friction law; together they must dissipate:
#: ``f(v) sign(v) ≥ 0`` on :func:`dissipation_grid` (each may be negative on its own, e.g. a
#: velocity-weakening ``drag`` below a viscous term).
VELOCITY_LAW = ("coulomb", "viscous", "coulomb_smooth", "viscous_positive", "drag", "stribeck")
#: Velocities [rad/s, rad/s, m/s] up to which a friction law must dissipate (beyond the dVRK's
#: speeds in the shared recordings, ~3 rad/s and ~0.5 m/s).
DISSIPATION_VELOCITY = np.array([4.0, 4.0, 0.6])
#: Tolerance of the check, relative to the largest term (an SDP solver meets the constraint to ~1e-8).
DISSIPATION_RTOL = 1e-6
#: Points of the grid per sign (log-spaced from 1e-4 of the maximum to it).
DISSIPATION_POINTS = 40

#: Named friction models: the terms of each (every joint gets the same terms).
MODELS: dict[str, tuple[str, ...]] = {
    "classic": ("coulomb", "viscous", "offset", "armature"),
    "smooth": ("coulomb_smooth", "viscous", "offset", "armature"),
    "drag": ("coulomb_smooth", "viscous", "drag", "offset", "armature"),
    "stribeck": ("coulomb", "viscous", "stribeck", "offset", "armature"),
    "spring": ("coulomb_smooth", "viscous", "offset", "spring", "armature"),
    "rich": ("coulomb_smooth", "viscous", "drag", "offset", "spring", "armature"),
    "asymmetric": ("coulomb_smooth", "viscous", "viscous_positive", "drag", "offset", "spring", "armature"),
    "position": ("coulomb_smooth", "viscous", "viscous_positive", "drag", "offset", "spring", "spring_quadratic",
                 "coulomb_position", "armature"),
    "polynomial": ("coulomb_smooth", "viscous", "viscous_positive", "drag", "offset", "spring", "spring_quadratic",
                   "coulomb_position", "spring_cubic", "spring_quartic", "coulomb_quadratic", "armature"),
}
#: The model ``identify fit``/``calibrate`` use unless told (``auto`` chooses among :data:`MODELS`).
DEFAULT_MODEL = "auto"


#: The joints' names as friction terms qualify them (``"pitch.spring_cubic"``: that term on pitch only).
JOINTS = ("yaw", "pitch", "insertion")


def model_terms(model: str | Sequence[str]) -> tuple[str, ...]:
    """The terms (in :data:`TERMS` order) of a model name of :data:`MODELS`, of a sequence / a
    comma-separated string of term names ('none' or '' for no friction terms), or of one model per joint
    ``"YAW/PITCH/INSERTION"`` (e.g. ``"position/polynomial/polynomial"``; :func:`joint_model`). A term may
    be qualified by a joint (``"pitch.spring_cubic"``): it is then that joint's only."""
    if isinstance(model, str) and "/" in model:
        parts = [m.strip() for m in model.split("/")]
        if len(parts) != len(JOINTS) or any(m not in MODELS for m in parts):
            raise ValueError(f"friction model per joint must be {'/'.join(JOINTS)} with each one of {', '.join(MODELS)}; "
                             f"got {model!r}")
        return joint_model(parts)
    if isinstance(model, str):
        if model in MODELS:
            return MODELS[model]
        names = [] if model.strip() in ("", "none") else [t.strip() for t in model.split(",")]
    else:
        names = list(model)

    def known(t: str) -> bool:
        if t in TERMS:
            return True
        j, _, term = t.partition(".")
        return j in JOINTS and term in TERMS

    bad = [t for t in names if not known(t)]
    if bad or len(set(names)) != len(names):
        raise ValueError(f"friction model must be one of {', '.join(MODELS)}, one per joint (YAW/PITCH/INSERTION), or a "
                         f"comma-separated list of distinct terms of {', '.join(TERMS)} (an extra term may be qualified by "
                         f"a joint, e.g. pitch.drag); got {model!r}")
    plain = [t for t in TERMS if t in names]
    qualified = [f"{j}.{t}" for t in TERMS for j in JOINTS if f"{j}.{t}" in names and t not in names]
    return tuple(plain) + tuple(qualified)


def joint_model(models: Sequence[str]) -> tuple[str, ...]:
    """The terms of one model of :data:`MODELS` per joint (yaw, pitch, insertion): a term every joint has is
    plain, a term some joints have is qualified by each of them (``"pitch.spring_cubic"``, ``"yaw.coulomb"``)."""
    sets = [set(MODELS[m]) for m in models]
    plain = [t for t in TERMS if all(t in s_ for s_ in sets)]
    qualified = [f"{j}.{t}" for t in TERMS for j, s_ in zip(JOINTS, sets) if t in s_ and t not in plain]
    return tuple(plain) + tuple(qualified)


def joint_terms(terms: Sequence[str], joint: int) -> tuple[str, ...]:
    """The terms joint ``joint`` has among ``terms`` (plain ones and those qualified by it), unqualified."""
    out = []
    for t in terms:
        j, dot, term = t.partition(".")
        if not dot:
            out.append(t)
        elif j == JOINTS[joint]:
            out.append(term)
    return tuple(t for t in TERMS if t in out)


def basis(term: str, qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
    """φ of ``term`` per joint (..., 3) at the state (each (..., 3), broadcast)."""
    q, v, a = np.asarray(qbar, dtype=float), np.asarray(qbar_d, dtype=float), np.asarray(qbar_dd, dtype=float)
    shape = np.broadcast_shapes(q.shape, v.shape, a.shape)
    if term == "coulomb":
        out = np.sign(v)
    elif term == "viscous":
        out = v
    elif term == "offset":
        out = np.ones(shape)
    elif term == "armature":
        out = a
    elif term == "coulomb_smooth":
        out = np.tanh(v / SMOOTH_SCALE)
    elif term == "viscous_positive":
        out = np.maximum(v, 0.0)
    elif term == "drag":
        out = v * np.abs(v)
    elif term == "stribeck":
        out = np.sign(v) * np.exp(-((v / STRIBECK_SCALE) ** 2))
    elif term == "spring":
        out = q
    elif term == "spring_quadratic":
        out = q * q
    elif term == "coulomb_position":
        out = q * np.sign(v)
    elif term == "spring_cubic":
        out = q ** 3
    elif term == "spring_quartic":
        out = q ** 4
    elif term == "coulomb_quadratic":
        out = q * q * np.sign(v)
    else:
        raise ValueError(f"friction term must be one of {', '.join(TERMS)}; got {term!r}")
    return np.broadcast_to(out, shape)


def columns(terms: Sequence[str], qbar: Any, qbar_d: Any, qbar_dd: Any) -> np.ndarray:
    """Regressor columns (..., 3, 3 k) of k ``terms``: joint-major (column ``k j + i`` is term i of joint
    j, as ``PSM.parameters`` orders the actuation), zero off the joint's own row."""
    phi = np.stack([basis(t, qbar, qbar_d, qbar_dd) for t in terms], axis=-1) if terms else \
        np.zeros(np.broadcast_shapes(np.shape(qbar), np.shape(qbar_d)) + (0,))
    n, k = phi.shape[-2], phi.shape[-1]
    out = np.zeros(phi.shape[:-2] + (n, n, k))
    j = np.arange(n)
    out[..., j, j, :] = phi
    return out.reshape(phi.shape[:-2] + (n, n * k))


def dissipation_grid(joint: int) -> np.ndarray:
    """Velocities (2 P,) of joint ``joint`` at which a friction law must dissipate (both signs)."""
    mag = DISSIPATION_VELOCITY[joint] * np.logspace(-4, 0, DISSIPATION_POINTS)
    return np.concatenate([mag, -mag])


def dissipates(laws: Mapping[str, Any], rtol: float = DISSIPATION_RTOL) -> np.ndarray:
    """(3,) True where joint j's velocity law (``laws``: term → coefficients (3,), the terms of
    :data:`VELOCITY_LAW` among them) has ``f_j(v) sign(v) ≥ −rtol · scale`` on :func:`dissipation_grid`."""
    out = np.ones(3, dtype=bool)
    for j in range(3):
        v = dissipation_grid(j)
        vel = np.zeros((len(v), 3))
        vel[:, j] = v
        f = np.zeros(len(v))
        scale = 0.0
        for t, c in laws.items():
            if t in VELOCITY_LAW:
                phi = basis(t, np.zeros(3), vel, np.zeros(3))[:, j]
                f += float(np.asarray(c, dtype=float)[j]) * phi
                scale = max(scale, float(np.max(np.abs(np.asarray(c, dtype=float)[j] * phi))))
        out[j] = bool(np.all(f * np.sign(v) >= -rtol * max(scale, 1e-300)))
    return out


def not_carried(extra: Mapping[str, Any], carried: Sequence[str] = ()) -> list[str]:
    """The terms of ``extra`` (name → coefficients) with a non-zero coefficient that an export cannot
    carry (those not in ``carried``), in :data:`EXTRA_TERMS` order."""
    return [t for t in EXTRA_TERMS if t in extra and t not in carried and np.any(np.asarray(extra[t], dtype=float))]


def not_carried_note(fmt: str, extra: Mapping[str, Any], carried: Sequence[str] = ()) -> str:
    """One line naming the extra friction terms ``fmt`` (e.g. 'URDF') leaves out, with their coefficients
    ('' when it leaves none out): for the file's comment and a warning."""
    left = not_carried(extra, carried)
    if not left:
        return ""
    vals = "; ".join(f"{t} ({', '.join(f'{float(x):.6g}' for x in np.asarray(extra[t], dtype=float))})" for t in left)
    return f"{fmt} cannot carry the extra friction terms {', '.join(left)}: left out: {vals}"


#: The conservative position terms: φ = q̄^k, whose work from q̄₀ to q̄ is c (q̄^{k+1} − q̄₀^{k+1}) / (k + 1).
POSITION_POWERS = {"spring": 1, "spring_quadratic": 2, "spring_cubic": 3, "spring_quartic": 4}
#: The position-dependent Coulomb terms: φ = q̄^k sign(q̄̇), power c q̄^k |q̄̇| (not of one sign).
POSITION_COULOMB = {"coulomb_position": 1, "coulomb_quadratic": 2}


def position_work(extra: Mapping[str, Any], qbar: Any, qbar0: Any) -> np.ndarray:
    """Work [J] (...,) done against the conservative position terms of ``extra`` from ``qbar0`` to ``qbar``
    (each (..., 3)): ``Σ_j Σ_t c_t,j (q̄_j^{k+1} − q̄0_j^{k+1}) / (k + 1)`` (the energy balance of a simulation)."""
    q, q0 = np.asarray(qbar, dtype=float), np.asarray(qbar0, dtype=float)
    out = np.zeros(np.broadcast_shapes(q.shape, q0.shape))
    for t, k in POSITION_POWERS.items():
        if t in extra:
            out = out + np.asarray(extra[t], dtype=float) * (q ** (k + 1) - q0 ** (k + 1)) / (k + 1)
    return np.sum(out, axis=-1)


def position_coulomb_power(extra: Mapping[str, Any], qbar: Any, qbar_d: Any) -> np.ndarray:
    """Power [W] (...,) the position-dependent Coulomb terms of ``extra`` take out: ``Σ c q̄^k |q̄̇|``."""
    q, v = np.asarray(qbar, dtype=float), np.asarray(qbar_d, dtype=float)
    out = np.zeros(np.broadcast_shapes(q.shape, v.shape))
    for t, k in POSITION_COULOMB.items():
        if t in extra:
            out = out + np.asarray(extra[t], dtype=float) * q ** k * np.abs(v)
    return np.sum(out, axis=-1)


def _check(extra: Mapping[str, Any]) -> None:
    bad = [t for t in extra if t not in EXTRA_TERMS]
    if bad:
        raise ValueError(f"extra friction terms must be among {', '.join(EXTRA_TERMS)}; got {bad[0]!r}")


def extra_forces(extra: Mapping[str, Any], qbar: Any, qbar_d: Any) -> np.ndarray:
    """``Σ_t c_t φ_t(q̄, q̄̇)`` (..., 3) of the extra terms ``extra`` (name → coefficients (3,))."""
    _check(extra)
    q, v = np.asarray(qbar, dtype=float), np.asarray(qbar_d, dtype=float)
    out = np.zeros(np.broadcast_shapes(q.shape, v.shape))
    for t, c in extra.items():
        out = out + np.asarray(c, dtype=float) * basis(t, q, v, 0.0 * v)
    return out


def extra_dissipation(extra: Mapping[str, Any], qbar: Any, qbar_d: Any) -> np.ndarray:
    """Power [W] (...,) the extra terms take out of the arm, ``Σ_j q̄̇_j f_j`` of their forces
    (the ``spring`` terms are conservative but are counted: it is the power at the joints)."""
    v = np.asarray(qbar_d, dtype=float)
    return np.sum(v * extra_forces(extra, qbar, v), axis=-1)
