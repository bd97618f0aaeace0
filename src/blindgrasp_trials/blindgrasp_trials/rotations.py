"""Rotation helpers for judging trials: XYZ Euler angles (the paper's γ_a), quaternions, wrapping.

The controller's orientation coordinates are R = Rx(α)·Ry(β)·Rz(γ) (controller.md); the object's
ground truth comes as a quaternion (x, y, z, w). Both are converted here, vectorised over time.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles [rad] to (−π, π]."""
    a = np.asarray(angle, dtype=float)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def matrix_from_euler_xyz(angles: ArrayLike) -> FloatArray:
    """R = Rx(α) Ry(β) Rz(γ) for angles (..., 3) [rad]; returns (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    ca, sa = np.cos(a[..., 0]), np.sin(a[..., 0])
    cb, sb = np.cos(a[..., 1]), np.sin(a[..., 1])
    cg, sg = np.cos(a[..., 2]), np.sin(a[..., 2])
    r = np.empty((*a.shape[:-1], 3, 3))
    r[..., 0, 0] = cb * cg
    r[..., 0, 1] = -cb * sg
    r[..., 0, 2] = sb
    r[..., 1, 0] = ca * sg + sa * sb * cg
    r[..., 1, 1] = ca * cg - sa * sb * sg
    r[..., 1, 2] = -sa * cb
    r[..., 2, 0] = sa * sg - ca * sb * cg
    r[..., 2, 1] = sa * cg + ca * sb * sg
    r[..., 2, 2] = ca * cb
    return r


def euler_xyz_from_matrix(r: ArrayLike) -> FloatArray:
    """Inverse of matrix_from_euler_xyz: α = atan2(−R23, R33), β = asin(R13), γ = atan2(−R12, R11)."""
    m = np.asarray(r, dtype=float)
    alpha = np.arctan2(-m[..., 1, 2], m[..., 2, 2])
    beta = np.arcsin(np.clip(m[..., 0, 2], -1.0, 1.0))
    gamma = np.arctan2(-m[..., 0, 1], m[..., 0, 0])
    return np.stack([alpha, beta, gamma], axis=-1)


def matrix_from_quaternion(q: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) from quaternions (..., 4) in ROS order (x, y, z, w)."""
    quat = np.asarray(q, dtype=float)
    norm = np.linalg.norm(quat, axis=-1, keepdims=True)
    if np.any(norm < 1e-9) or not np.all(np.isfinite(quat)):
        raise ValueError("quaternions must be finite and non-zero")
    x, y, z, w = np.moveaxis(quat / norm, -1, 0)
    r = np.empty((*quat.shape[:-1], 3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quaternion_from_matrix(r: ArrayLike) -> FloatArray:
    """Quaternion (x, y, z, w), w ≥ 0, of one rotation matrix (3, 3) (Shepperd's method)."""
    m = np.asarray(r, dtype=float)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    return q if q[3] >= 0 else -q
