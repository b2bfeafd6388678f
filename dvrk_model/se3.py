"""Small rigid-transform helpers shared by the whole package (numpy only).

Homogeneous transforms are 4×4 arrays ``T = [[R, p], [0, 1]]`` (rotation R, translation p);
functions accept a batch ``(..., 4, 4)`` where it says so. Angles in rad, lengths in m.

>>> import numpy as np
>>> T = homogeneous(rot("z", np.pi / 2)[:3, :3], [1.0, 0.0, 0.0])
>>> bool(np.allclose(inverse(T) @ T, np.eye(4)))
True
>>> frame_change(T, T)
(0.0, 0.0)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["homogeneous", "inverse", "trans", "rot", "rotation_angle", "frame_change"]


def homogeneous(R: Any, p: Any = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The 4×4 transform with rotation ``R`` (3, 3) and translation ``p`` (3,)."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """Inverse of homogeneous transforms (..., 4, 4): ``[[Rᵀ, −Rᵀ p], [0, 1]]``."""
    R, p = T[..., :3, :3], T[..., :3, 3]
    out = np.zeros_like(T)
    out[..., :3, :3] = np.swapaxes(R, -1, -2)
    out[..., :3, 3] = -(np.swapaxes(R, -1, -2) @ p[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Pure translation by ``(x, y, z)``."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rot(axis: str, angle: float) -> np.ndarray:
    """Pure rotation by ``angle`` about ``axis`` (``"x"``, ``"y"`` or ``"z"``)."""
    c, s = math.cos(angle), math.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    T = np.eye(4)
    T[i, i], T[i, j], T[j, i], T[j, j] = c, -s, s, c
    return T


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle [rad] of rotation matrices (..., 3, 3), accurate for small and large angles."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1) / 2
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    return np.arctan2(np.linalg.norm(w, axis=-1) / 2, c)


def frame_change(T: np.ndarray, T0: np.ndarray) -> tuple[float, float]:
    """Largest translation [m] and rotation [rad] between transforms T (..., 4, 4) and T0 (4, 4)."""
    D = inverse(T0) @ T
    dp = np.abs(T[..., :3, 3] - T0[:3, 3]).max(initial=0.0)
    return float(dp), float(rotation_angle(D[..., :3, :3]).max(initial=0.0))
