"""Standard (distal) Denavit–Hartenberg chains: transforms, forward kinematics, Jacobians.

Source: Siciliano, Sciavicco, Villani, Oriolo, *Robotics: Modelling, Planning
and Control* (Springer 2009), §2.8 and §3.1; docs/model.md §1.

Glossary (the symbols of docs/model.md)
-------------------------
``d, θ, a, α``  DH parameters of row i: ``A_i = Rot_z(θ) Trans_z(d) Trans_x(a) Rot_x(α)``
                maps coordinates in frame i to frame i−1.
``q_i``         joint variable; it is added to ``θ_i`` (revolute) or ``d_i`` (prismatic),
                so a row's constant ``θ`` (or ``d``) is the joint's offset.
``z_{i-1}``     axis of joint i.
``T_0^i``       pose of frame i in frame 0 (4×4 homogeneous).

Arrays follow numpy broadcasting: a DH *table* has shape ``(..., n, 4)`` with
columns ``(d, θ, a, α)``; any leading axes are a batch. Object arrays of SymPy
expressions are accepted too (trigonometry then comes from SymPy), which is how
:mod:`dvrk_model.symbolic` derives closed forms from this very code.
Units: metres and radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Sequence

import numpy as np

from ._validate import as_finite_scalar, as_float_array

__all__ = ["DHRow", "Tree", "Chain", "trig", "dh_transforms", "chain_frames", "tree_frames", "frame_jacobian"]

JointType = Literal["R", "P"]


def trig(*arrays: Any) -> tuple[Any, Any]:
    """Return ``(cos, sin)`` suited to the arrays: numpy's, or SymPy's for object arrays.

    SymPy is imported only when an object array is passed, so the numeric core
    depends on numpy alone.
    """
    if any(isinstance(a, np.ndarray) and a.dtype == object for a in arrays):
        import sympy  # lazy: symbolic use only

        return np.frompyfunc(sympy.cos, 1, 1), np.frompyfunc(sympy.sin, 1, 1)
    return np.cos, np.sin


@dataclass(frozen=True)
class DHRow:
    """One row of a standard DH table.

    ``d`` [m], ``theta`` [rad], ``a`` [m], ``alpha`` [rad] are the constant
    parts; the joint variable ``q`` is added to ``theta`` for a revolute joint
    (``joint="R"``) and to ``d`` for a prismatic one (``joint="P"``).
    """

    d: float
    theta: float
    a: float
    alpha: float
    joint: JointType = "R"

    def __post_init__(self) -> None:
        for name in ("d", "theta", "a", "alpha"):
            object.__setattr__(self, name, as_finite_scalar(f"DHRow.{name}", getattr(self, name)))
        if self.joint not in ("R", "P"):
            raise ValueError(f"DHRow.joint must be 'R' (revolute) or 'P' (prismatic); got {self.joint!r}")


@dataclass(frozen=True)
class Tree:
    """A kinematic tree of standard DH rows: body k hangs from body ``parents[k]`` (−1: frame 0).

    Body k's frame is carried by its row from its parent's frame:
    ``T_0^{k} = T_0^{parent} A_k(q_k)``. Parents come first (``parents[k] < k``), so
    one pass in index order visits every parent before its children. A serial
    chain (:class:`Chain`) is the tree with ``parents = (−1, 0, 1, …)``.

    >>> import numpy as np
    >>> t = Tree((DHRow(0, 0, 1.0, 0), DHRow(0, 0, 1.0, 0), DHRow(0, 0, 0.5, 0)), (-1, 0, 0))
    >>> np.round(t.frames([0.0, np.pi / 2, 0.0])[..., 1:, :2, 3], 12) + 0.0   # two children of body 0
    array([[1. , 0. ],
           [1. , 1. ],
           [1.5, 0. ]])
    """

    rows: tuple[DHRow, ...]
    parents: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        rows = tuple(self.rows)
        if not rows or not all(isinstance(r, DHRow) for r in rows):
            raise ValueError(f"{type(self).__name__}.rows must be a non-empty sequence of DHRow; got {self.rows!r}")
        parents = tuple(self.parents) if self.parents else tuple(range(-1, len(rows) - 1))
        if len(parents) != len(rows):
            raise ValueError(f"parents must have one entry per row ({len(rows)}); got {len(parents)}")
        for k, p in enumerate(parents):
            if not isinstance(p, (int, np.integer)) or not -1 <= int(p) < k:
                raise ValueError(f"parents[{k}] must be an integer in -1…{k - 1} (parents come first); got {p!r}")
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "parents", tuple(int(p) for p in parents))

    @property
    def n(self) -> int:
        """Number of joints (= bodies)."""
        return len(self.rows)

    @property
    def joints(self) -> str:
        """Joint types as a string, e.g. ``"RRRRP"``."""
        return "".join(r.joint for r in self.rows)

    def table(self, q: Any) -> np.ndarray:
        """DH table at joint vector ``q`` (shape ``(..., n)``): array ``(..., n, 4)`` of ``(d, θ, a, α)``."""
        q = as_float_array("q", q, (self.n,), batch=True, allow_object=True)
        const = np.array([[r.d, r.theta, r.a, r.alpha] for r in self.rows], dtype=float)
        tab = np.broadcast_to(const, q.shape[:-1] + const.shape).astype(q.dtype, copy=True)
        rev = np.array([r.joint == "R" for r in self.rows])
        tab[..., rev, 1] = tab[..., rev, 1] + q[..., rev]
        tab[..., ~rev, 0] = tab[..., ~rev, 0] + q[..., ~rev]
        return tab

    def frames(self, q: Any) -> np.ndarray:
        """All frames ``T_0^k``, k = 0…n (frame 0 first), shape ``(..., n+1, 4, 4)``, in frame 0."""
        return tree_frames(self.table(q), self.parents)


@dataclass(frozen=True)
class Chain(Tree):
    """A serial chain of standard DH rows, base frame 0 first (a :class:`Tree` with parents k − 1).

    >>> import numpy as np
    >>> arm = Chain((DHRow(0, 0, 1.0, 0), DHRow(0, 0, 1.0, 0)))   # planar 2R, unit links
    >>> np.round(arm.fk([0.0, np.pi / 2])[:3, 3], 12)
    array([1., 1., 0.])
    """

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.parents != tuple(range(-1, self.n - 1)):
            raise ValueError(f"a Chain's parents are (-1, 0, …, n-2); got {self.parents} — use Tree")

    def fk(self, q: Any) -> np.ndarray:
        """Pose ``T_0^n`` of the last frame, shape ``(..., 4, 4)``."""
        return self.frames(q)[..., -1, :, :]

    def jacobian(self, q: Any, frame: int | None = None) -> np.ndarray:
        """Geometric Jacobian (..., 6, n) of frame ``frame`` (default n): rows (v; ω) in frame 0."""
        return frame_jacobian(self.frames(q), self.joints, self.n if frame is None else frame)


def dh_transforms(table: Any) -> np.ndarray:
    """Link transforms ``A_i`` of a DH table ``(..., n, 4)``: shape ``(..., n, 4, 4)``.

    ``A_i = Rot_z(θ_i) Trans_z(d_i) Trans_x(a_i) Rot_x(α_i)`` (docs/model.md §1).
    """
    table = np.asarray(table)
    d, th, a, al = (table[..., k] for k in range(4))
    cos, sin = trig(table)
    ct, st, ca, sa = cos(th), sin(th), cos(al), sin(al)
    zero, one = np.zeros_like(ct), np.ones_like(ct)
    rows = [
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [zero, sa, ca, d],
        [zero, zero, zero, one],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def chain_frames(table: Any) -> np.ndarray:
    """Cumulative poses ``T_0^i = A_1 ⋯ A_i`` for i = 0…n, shape ``(..., n+1, 4, 4)``."""
    return tree_frames(table, tuple(range(-1, np.shape(table)[-2] - 1)))


def tree_frames(table: Any, parents: Sequence[int]) -> np.ndarray:
    """Poses ``T_0^k = T_0^{parent(k)} A_k`` (frame 0 first), shape ``(..., n+1, 4, 4)``; parents first."""
    A = dh_transforms(table)
    n = A.shape[-3]
    T = np.empty(A.shape[:-3] + (n + 1, 4, 4), dtype=A.dtype)
    T[..., 0, :, :] = np.eye(4)
    for k, p in enumerate(parents):
        T[..., k + 1, :, :] = T[..., p + 1, :, :] @ A[..., k, :, :]
    return T


def frame_jacobian(frames: np.ndarray, joints: Sequence[str], frame: int) -> np.ndarray:
    """Geometric Jacobian of frame ``frame`` from the chain's frames ``(..., n+1, 4, 4)``.

    Column i (joint i+1, axis ``z_i`` through ``p_i``) is ``(z_i × (p_k − p_i); z_i)``
    for a revolute joint and ``(z_i; 0)`` for a prismatic one; columns of joints
    beyond frame k are zero. Result ``(..., 6, n)``: linear velocity of the
    origin of frame k over angular velocity, both in frame 0 (Siciliano §3.1.3).
    """
    n = frames.shape[-3] - 1
    if not 0 <= frame <= n:
        raise ValueError(f"frame must be in 0…{n}; got {frame}")
    J = np.zeros(frames.shape[:-3] + (6, n), dtype=frames.dtype)
    pk = frames[..., frame, :3, 3]
    for i in range(frame):
        z, p = frames[..., i, :3, 2], frames[..., i, :3, 3]
        if joints[i] == "R":
            J[..., :3, i] = np.cross(z, pk - p)
            J[..., 3:, i] = z
        else:
            J[..., :3, i] = z
    return J
