"""The virtual (task) frame of the paper from three or more fingertip points: one definition, pure NumPy.

x = (p_a, γ_a): p_a the centroid of the n tip points; R_pa = [ρx ρy ρz] from tips 1, 2, 3 (index,
middle, thumb by default) with ρy = (p1 - p2)/|p1 - p2|, ρz = (p3 - p1) × (p2 - p1)/|…|, ρx = ρy × ρz;
γ_a the XYZ Euler angles of R_pa (transforms.euler_xyz_angles). The controller's law (its
VirtualFrame adds the derivatives), the simulator's grasp planner and the trial analysis all use
these functions, so the frame they speak of is the same to the bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from allegro_description.transforms import euler_xyz_angles


class TipFrame(NamedTuple):
    """The frame of tip points and the intermediate lengths its derivatives reuse."""

    centroid: np.ndarray  # p_a (3,) [m]
    rotation: np.ndarray  # R_pa (3, 3), columns ρx, ρy, ρz
    dy_norm: float  # |p_t1 - p_t2|
    cz: np.ndarray  # (p_t3 - p_t1) × (p_t2 - p_t1)
    cz_norm: float


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Plain floats: ~8x faster than np.cross on one pair (this runs every control cycle).
    x0, x1, x2 = a.tolist()
    y0, y1, y2 = b.tolist()
    return np.array([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0])


def tip_frame(tips: np.ndarray) -> TipFrame:
    """The frame of n >= 3 tip points (n, 3); orientation from rows 0, 1, 2; ValueError if undefined."""
    tips = np.asarray(tips, dtype=float)
    if tips.ndim != 2 or tips.shape[1] != 3 or tips.shape[0] < 3:
        raise ValueError(f"tips must have shape (n >= 3, 3), got {tips.shape}")
    p1, p2, p3 = tips[0], tips[1], tips[2]
    dy = p1 - p2
    ny = float(np.sqrt(dy @ dy))
    cz = _cross(p3 - p1, p2 - p1)
    nz = float(np.sqrt(cz @ cz))
    if ny < 1e-9 or nz < 1e-12:
        raise ValueError("tip points are coincident or collinear: the virtual frame is undefined")
    rho_y, rho_z = dy / ny, cz / nz
    rotation = np.column_stack([_cross(rho_y, rho_z), rho_y, rho_z])
    return TipFrame(tips.mean(axis=0), rotation, ny, cz, nz)


def virtual_frame_pose(tips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p_a (3,), R_pa (3, 3)) of tip points (n, 3)."""
    frame = tip_frame(tips)
    return frame.centroid, frame.rotation


def virtual_frame(tips: np.ndarray) -> np.ndarray:
    """The virtual frame x = (p_a, γ_a) (6,) of tip points (n, 3) in the palm frame.

    Rows 0, 1, 2 are fingers 1, 2, 3 of the paper (index, middle, thumb); further rows only move p_a.
    """
    frame = tip_frame(tips)
    return np.concatenate([frame.centroid, euler_xyz_angles(frame.rotation)])
