"""Rigid transforms as 4x4 float64 matrices named `T_parent_child` (REP 103: x fwd, y left, z up)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

Matrix4 = NDArray[np.float64]


def se2(x: float, y: float, yaw: float, z: float = 0.0) -> Matrix4:
    """Planar pose (m, m, rad) as a 4x4 transform, optionally lifted to height `z` (m)."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [x, y, z]
    return T


def from_rotation_translation(R: NDArray[np.float64] | Rotation, t: NDArray[np.float64]) -> Matrix4:
    """Compose a transform from a rotation (matrix or scipy Rotation) and a translation (m)."""
    T = np.eye(4)
    T[:3, :3] = R.as_matrix() if isinstance(R, Rotation) else np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def invert(T: Matrix4) -> Matrix4:
    """Inverse of a rigid transform (no general matrix inverse)."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def yaw_of(T: Matrix4) -> float:
    """Heading (rad) of a transform's x axis in the parent's xy plane."""
    return float(np.arctan2(T[1, 0], T[0, 0]))


def is_rigid(T: object, atol: float = 1e-6) -> bool:
    """True if `T` is a finite 4x4 matrix with an orthonormal, right-handed rotation block."""
    a = np.asarray(T)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        return False
    R = a[:3, :3]
    return (
        np.allclose(R @ R.T, np.eye(3), atol=atol)
        and abs(np.linalg.det(R) - 1.0) < atol * 10
        and np.allclose(a[3], [0, 0, 0, 1], atol=atol)
    )


def transform_points(T: Matrix4, points: NDArray[np.floating]) -> NDArray[np.float64]:
    """Apply `T` to an (N, 3) array of points."""
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]
