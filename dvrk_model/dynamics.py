"""The partition ``B(q) q̈ + C(q, q̇) q̇ + g(q) = τ`` of a DH tree (or chain), built from Newton–Euler.

Source: docs/model.md §8–§9; Siciliano et al. §7.2 (Christoffel symbols) and §7.5.
Every function here is :func:`dvrk_model.newton_euler.rnea` with some inputs
zeroed, in the manner of ModernRobotics' ``MassMatrix`` / ``GravityForces``:

- ``g(q)        = NE(q, 0, 0)``                       gravity on;
- ``C(q,q̇) q̇   = NE(q, q̇, 0)``                       gravity off (the velocity term);
- ``B(q) e_j    = NE(q, 0, e_j)``                     gravity off: column j of B;
- ``C(q,q̇) e_j  = [NE(q, e_j + q̇, 0) − NE(q, e_j − q̇, 0)] / 4``  gravity off.

The last line is exact (no finite differences): the velocity term is the
quadratic form ``h_i(q̇) = Σ_jk c_ijk q̇_j q̇_k`` whose symmetric coefficients are
the Christoffel symbols ``c_ijk = ½(∂b_ij/∂q_k + ∂b_ik/∂q_j − ∂b_jk/∂q_i)``; by
polarisation ``Σ_k c_ijk q̇_k = [h_i(e_j + q̇) − h_i(e_j − q̇)]/4``, which is
``C_ij``. With this C, ``Ḃ − 2C`` is skew-symmetric.

Every function also takes the tree's ``parents`` and, where it says so, a constant
projection ``A`` (n, m) to reduced coordinates q = A q̄ + c (docs/model.md §8–§9: ``Aᵀ g``, ``Aᵀ B A``,
``Aᵀ C A``, ``Aᵀ Y``), computed with m Newton–Euler calls instead of n.

:class:`TreeModel` bundles a :class:`~dvrk_model.dh.Tree` or
:class:`~dvrk_model.dh.Chain`, its body inertials and gravity, validates states, and
exposes these as methods.
Shapes: q, q̇, q̈, τ ``(..., n)``; B, C ``(..., n, n)``; leading axes are a batch.
Units: rad, m, rad/s, m/s, N·m (revolute) or N (prismatic), kg·m² / kg.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ._validate import as_float_array, batched_states, finite_result
from .dh import Tree
from .links import LinkInertial, stack_parameters
from .newton_euler import regressor as _regressor
from .newton_euler import rnea

__all__ = ["TreeModel", "gravity", "velocity_term", "mass_matrix", "coriolis", "forward_dynamics",
           "regressor", "solve"]

_NO_GRAVITY = np.zeros(3)


def _cols(A: Any, n: int) -> np.ndarray:
    """The projection ``A`` (n, m) of the reduced coordinates (identity when None)."""
    return np.eye(n) if A is None else np.asarray(A)


def gravity(table: Any, joints: str, pi: Any, g0: Any, parents: Sequence[int] | None = None,
            A: Any = None) -> np.ndarray:
    """``g(q) = NE(q, 0, 0)`` (..., n), or ``Aᵀ g`` (..., m) when ``A`` is given."""
    zero = np.zeros(np.shape(table)[:-1])
    return rnea(table, joints, zero, zero, pi, g0, parents) @ _cols(A, len(joints))


def velocity_term(table: Any, joints: str, qd: Any, pi: Any, parents: Sequence[int] | None = None) -> np.ndarray:
    """``C(q, q̇) q̇ = NE(q, q̇, 0)`` with gravity off (..., n); for the reduced term pass ``A q̄̇``
    and project with ``A``."""
    return rnea(table, joints, qd, np.zeros(np.shape(qd)), pi, _NO_GRAVITY, parents)


def mass_matrix(table: Any, joints: str, pi: Any, parents: Sequence[int] | None = None, A: Any = None) -> np.ndarray:
    """``B(q)`` (..., n, n), column j = ``NE(q, 0, e_j)`` with gravity off; ``Aᵀ B A`` (..., m, m)
    when ``A`` is given (column j = ``Aᵀ NE(q, 0, A e_j)``: m calls, batched)."""
    Ac = _cols(A, len(joints))
    tau = rnea(np.asarray(table)[..., None, :, :], joints, np.zeros(len(joints)), Ac.T, pi, _NO_GRAVITY, parents)
    return np.swapaxes(tau @ Ac, -1, -2)


def coriolis(table: Any, joints: str, qd: Any, pi: Any, parents: Sequence[int] | None = None,
             A: Any = None) -> np.ndarray:
    """Christoffel ``C(q, q̇)`` (..., n, n) by polarisation of the velocity term (2n calls);
    with ``A`` (n, m) and ``qd`` the reduced q̄̇ (..., m), ``Aᵀ C(q, A q̄̇) A`` (2m calls)."""
    Ac = _cols(A, len(joints))
    m = Ac.shape[1]
    qd = np.asarray(qd)[..., None, :]
    tab = np.asarray(table)[..., None, :, :]
    zero = np.zeros(len(joints))
    hp = rnea(tab, joints, (np.eye(m) + qd) @ Ac.T, zero, pi, _NO_GRAVITY, parents) @ Ac
    hm = rnea(tab, joints, (np.eye(m) - qd) @ Ac.T, zero, pi, _NO_GRAVITY, parents) @ Ac
    return np.swapaxes(hp - hm, -1, -2) / 4


def regressor(table: Any, joints: str, qd: Any, qdd: Any, g0: Any, parents: Sequence[int] | None = None,
              A: Any = None) -> np.ndarray:
    """The regressor (..., n, 10 n) of :func:`dvrk_model.newton_euler.regressor`, or ``Aᵀ Y`` (..., m, 10 n)."""
    Y = _regressor(table, joints, qd, qdd, g0, parents)
    return Y if A is None else np.swapaxes(np.swapaxes(Y, -1, -2) @ np.asarray(A), -1, -2)


def forward_dynamics(table: Any, joints: str, qd: Any, tau: Any, pi: Any, g0: Any,
                     parents: Sequence[int] | None = None) -> np.ndarray:
    """``q̈ = B⁻¹ (τ − C q̇ − g)`` (..., n)."""
    B = mass_matrix(table, joints, pi, parents)
    return solve(B, np.asarray(tau) - rnea(table, joints, qd, np.zeros(np.shape(qd)), pi, g0, parents))


def solve(B: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``B⁻¹ rhs`` for ``B (..., n, n)`` and ``rhs (..., n)`` whose batch shapes broadcast."""
    batch = np.broadcast_shapes(B.shape[:-2], rhs.shape[:-1])
    B, rhs = np.broadcast_to(B, batch + B.shape[-2:]), np.broadcast_to(rhs, batch + rhs.shape[-1:])
    return np.linalg.solve(B, rhs[..., None])[..., 0]


@dataclass(frozen=True, eq=False)
class TreeModel:
    """A DH tree (or chain) with body inertials (in DH frames) and gravity ``g0`` (m/s², frame 0).

    Methods take states with any leading batch axes and validate them.

    >>> from dvrk_model.dh import Chain, DHRow
    >>> from dvrk_model.links import LinkInertial
    >>> point = LinkInertial(1.0, [0, 0, 0], np.eye(3) * 1e-6)      # near-point mass at O_1
    >>> pendulum = TreeModel(Chain((DHRow(0, 0, 1.0, 0),)), (point,), g0=[0, -9.81, 0])
    >>> float(np.round(pendulum.gravity([0.0])[0], 6))               # m g l at horizontal
    9.81
    """

    tree: Tree
    links: tuple[LinkInertial, ...]
    g0: Any = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        links = tuple(self.links)
        if len(links) != self.tree.n or not all(isinstance(l, LinkInertial) for l in links):
            raise ValueError(f"links must be {self.tree.n} LinkInertial objects (one per joint); got {len(links)}")
        g0 = as_float_array("g0", self.g0, (3,)).copy()
        g0.flags.writeable = False
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "g0", g0)
        object.__setattr__(self, "_pi", stack_parameters(links))

    @property
    def parameters(self) -> np.ndarray:
        """The bodies' standard parameters (n, 10) (docs/model.md §10), in DH frames."""
        return self._pi

    @property
    def n(self) -> int:
        return self.tree.n

    def _state(self, what: str, out: int, **arrays: Any) -> dict[str, np.ndarray]:
        """(..., n) arrays through the one batched path (shapes, finiteness, broadcasting, batch limits)."""
        return batched_states(f"TreeModel.{what}", self.n, out, **arrays)

    def rnea(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        """Inverse dynamics ``τ = B q̈ + C q̇ + g`` (..., n)."""
        s = self._state("rnea", self.n, q=q, qd=qd, qdd=qdd)
        tau = rnea(self.tree.table(s["q"]), self.tree.joints, s["qd"], s["qdd"], self._pi, self.g0,
                   self.tree.parents)
        return finite_result("TreeModel.rnea", tau, **s)

    def gravity(self, q: Any) -> np.ndarray:
        """Gravity term ``g(q)`` (..., n)."""
        return gravity(self.tree.table(self._state("gravity", self.n, q=q)["q"]), self.tree.joints, self._pi, self.g0, self.tree.parents)

    def velocity_term(self, q: Any, qd: Any) -> np.ndarray:
        """Coriolis and centrifugal term ``C(q, q̇) q̇`` (..., n)."""
        s = self._state("velocity_term", self.n, q=q, qd=qd)
        h = velocity_term(self.tree.table(s["q"]), self.tree.joints, s["qd"], self._pi, self.tree.parents)
        return finite_result("TreeModel.velocity_term", h, **s)

    def mass_matrix(self, q: Any) -> np.ndarray:
        """Joint-space inertia ``B(q)`` (..., n, n), symmetric positive definite."""
        return mass_matrix(self.tree.table(self._state("mass_matrix", self.n * self.n, q=q)["q"]), self.tree.joints, self._pi, self.tree.parents)

    def coriolis(self, q: Any, qd: Any) -> np.ndarray:
        """Christoffel ``C(q, q̇)`` (..., n, n): ``C q̇`` is the velocity term, ``Ḃ − 2C`` is skew."""
        s = self._state("coriolis", self.n * self.n, q=q, qd=qd)
        C = coriolis(self.tree.table(s["q"]), self.tree.joints, s["qd"], self._pi, self.tree.parents)
        return finite_result("TreeModel.coriolis", C, **s)

    def forward_dynamics(self, q: Any, qd: Any, tau: Any) -> np.ndarray:
        """Joint accelerations ``q̈ = B⁻¹(τ − C q̇ − g)`` (..., n)."""
        s = self._state("forward_dynamics", self.n, q=q, qd=qd, tau=tau)
        qdd = forward_dynamics(self.tree.table(s["q"]), self.tree.joints, s["qd"], s["tau"],
                               self._pi, self.g0, self.tree.parents)
        return finite_result("TreeModel.forward_dynamics", qdd, **s)

    def potential_energy(self, q: Any) -> np.ndarray:
        """``U(q) = −Σ m_i g0ᵀ p_Ci`` [J] (..., ), zero when every CoM is at the base origin."""
        frames = self.tree.frames(self._state("potential_energy", 16 * (self.n + 1), q=q)["q"])
        m, h = self._pi[:, 0], self._pi[:, 1:4]
        mpc = (frames[..., 1:, :3, :3] @ h[..., None])[..., 0] + m[:, None] * frames[..., 1:, :3, 3]
        with np.errstate(all="ignore"):
            U = -np.einsum("...ik,k->...", mpc, self.g0)
        return finite_result("TreeModel.potential_energy", U, q=q, g0=self.g0, parameters=self._pi)

    def kinetic_energy(self, q: Any, qd: Any) -> np.ndarray:
        """``T = ½ q̇ᵀ B(q) q̇`` [J] (..., )."""
        s = self._state("kinetic_energy", self.n * self.n, q=q, qd=qd)
        B = self.mass_matrix(s["q"])
        with np.errstate(all="ignore"):
            T = 0.5 * np.einsum("...i,...ij,...j->...", s["qd"], B, s["qd"])
        return finite_result("TreeModel.kinetic_energy", T, **s, parameters=self._pi)

    def regressor(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        """The regressor ``Y`` (..., n, 10 n): ``rnea(q, qd, qdd) = Y @ parameters.ravel()``."""
        s = self._state("regressor", self.n * 10 * self.n, q=q, qd=qd, qdd=qdd)
        Y = regressor(self.tree.table(s["q"]), self.tree.joints, s["qd"], s["qdd"], self.g0, self.tree.parents)
        return finite_result("TreeModel.regressor", Y, **s)

    def with_links(self, links: Sequence[LinkInertial]) -> "TreeModel":
        return TreeModel(self.tree, tuple(links), self.g0)



