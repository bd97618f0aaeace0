"""Rotation helpers for judging trials: XYZ Euler angles (the paper's γ_a), quaternions, wrapping.

The controller's orientation coordinates are R = Rx(α)·Ry(β)·Rz(γ) (controller.md); the object's
ground truth comes as a quaternion (x, y, z, w). Both are converted here, vectorised over time.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from allegro_description import transforms

FloatArray = NDArray[np.float64]


# One implementation of the XYZ Euler convention for the controller, the simulator and the metrics.
wrap_angle = transforms.wrap_angle
matrix_from_euler_xyz = transforms.euler_xyz_matrix
euler_xyz_from_matrix = transforms.euler_xyz_angles
quaternion_from_matrix = transforms.matrix_quaternion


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
