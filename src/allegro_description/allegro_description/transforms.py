"""Rotation conventions of the URDF geometry, shared by every kinematic model of the hand."""

from __future__ import annotations

import math

import numpy as np


def rpy_matrix(rpy: tuple[float, float, float] | np.ndarray) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw to a rotation matrix, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: tuple[float, float, float] | np.ndarray, angle: float) -> np.ndarray:
    """Rotation by angle [rad] about an axis (Rodrigues); the axis need not be unit length."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (-π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def euler_xyz_matrix(angles: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """R = Rx(α) Ry(β) Rz(γ), the virtual frame's orientation parameterisation; (..., 3) -> (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    if a.shape == (3,):  # one rotation (every control cycle): plain floats, the same expressions
        alpha, beta, gamma = a.tolist()
        ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
        cg, sg = math.cos(gamma), math.sin(gamma)
        return np.array(
            [
                [cb * cg, -cb * sg, sb],
                [ca * sg + sa * sb * cg, ca * cg - sa * sb * sg, -sa * cb],
                [sa * sg - ca * sb * cg, sa * cg + ca * sb * sg, ca * cb],
            ]
        )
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


def euler_xyz_angles(r: np.ndarray) -> np.ndarray:
    """Inverse of euler_xyz_matrix: α = atan2(−R23, R33), β = asin(R13), γ = atan2(−R12, R11)."""
    m = np.asarray(r, dtype=float)
    alpha = np.arctan2(-m[..., 1, 2], m[..., 2, 2])
    beta = np.arcsin(np.clip(m[..., 0, 2], -1.0, 1.0))
    gamma = np.arctan2(-m[..., 0, 1], m[..., 0, 0])
    return np.stack([alpha, beta, gamma], axis=-1)


def quaternion_matrix(xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w), ROS order."""
    x, y, z, w = (float(v) for v in xyzw)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quaternion(r: np.ndarray) -> np.ndarray:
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
