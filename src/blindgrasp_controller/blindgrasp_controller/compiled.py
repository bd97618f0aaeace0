"""Compiled forms of the control step's kinematics (numba), used when numba is installed.

A step of the law is about 160 small NumPy operations, and on 3- to 16-element arrays each costs
its call overhead, not its arithmetic. The forward pass, the gravity torques and the tip
Jacobians' columns are a third of them; here they are plain loops compiled once (cached on disk
next to this file) that do the same arithmetic in the same order as the NumPy reference in
:mod:`blindgrasp_controller.hand_model`, which stays the definition (the tests compare the two).

``BLINDGRASP_NO_JIT=1`` in the environment, no numba, or no writable cache directory (numba caches next to this
file, else in ~/.cache or NUMBA_CACHE_DIR) keeps the NumPy forms.
"""

from __future__ import annotations

import os

import numpy as np

try:  # numba is optional: the NumPy reference computes the same numbers
    if os.environ.get("BLINDGRASP_NO_JIT", "") == "1":
        raise ImportError("BLINDGRASP_NO_JIT=1")
    from numba import njit
except ImportError:
    njit = None

ENABLED = njit is not None


def _forward(
    q: np.ndarray, rodrigues: np.ndarray, local: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """HandModel.forward's arrays: origins, axes (4, 4, 3), tip frames, tip rotations, tip points, coms."""
    origins = np.zeros((4, 4, 3))
    axes = np.empty((4, 4, 3))
    tip_frames = np.empty((4, 3))
    tip_rotations = np.empty((4, 3, 3))
    tip_points = np.empty((4, 3))
    coms = np.empty((4, 5, 3))
    rot = np.empty((3, 3))  # the frame after the joints so far
    link = np.empty((3, 3))
    nxt = np.empty((3, 3))
    mapped = np.empty((5, 3, 4))
    for f in range(4):
        for a in range(3):
            for b in range(3):
                rot[a, b] = 1.0 if a == b else 0.0
        for k in range(5):
            if k > 0:  # frame k = frame k-1 · fixed_{k-1} · Rodrigues(axis_{k-1}, q)
                angle = q[4 * f + k - 1]
                s, c = np.sin(angle), 1.0 - np.cos(angle)
                for i in range(9):
                    link[i // 3, i % 3] = (
                        rodrigues[f, k - 1, 0, i] + s * rodrigues[f, k - 1, 1, i] + c * rodrigues[f, k - 1, 2, i]
                    )
                if k == 1:
                    rot[:, :] = link
                else:
                    for a in range(3):
                        for b in range(3):
                            nxt[a, b] = rot[a, 0] * link[0, b] + rot[a, 1] * link[1, b] + rot[a, 2] * link[2, b]
                    rot[:, :] = nxt
            for a in range(3):
                for v in range(4):
                    mapped[k, a, v] = (
                        rot[a, 0] * local[f, k, 0, v] + rot[a, 1] * local[f, k, 1, v] + rot[a, 2] * local[f, k, 2, v]
                    )
        tip_rotations[f] = rot
        for j in range(4):
            for a in range(3):
                total = 0.0
                for k in range(j + 1):
                    total += mapped[k, a, 0]
                origins[f, j, a] = total
                axes[f, j, a] = mapped[j, a, 1]
        for a in range(3):
            last = origins[f, 3, a]
            for j in range(4):
                coms[f, j, a] = origins[f, j, a] + mapped[j + 1, a, 2]
            coms[f, 4, a] = last + mapped[4, a, 3]
            tip_frames[f, a] = last + mapped[4, a, 0]
            tip_points[f, a] = last + mapped[4, a, 1]
    return origins, axes, tip_frames, tip_rotations, tip_points, coms


def _gravity(  # noqa: PLR0917 - numba compiles positional parameters only
    coms: np.ndarray,
    origins: np.ndarray,
    axes: np.ndarray,
    mass_beyond: np.ndarray,
    mass_sum: np.ndarray,
    g: np.ndarray,
) -> np.ndarray:
    """HandModel.gravity_torques_from: τ_j = -a_j · ((Σ_{k>=j} m_k c_k - M_j o_j) × g)."""
    out = np.empty(16)
    gx, gy, gz = g[0], g[1], g[2]
    lever = np.empty(3)
    for f in range(4):
        for j in range(4):
            for a in range(3):
                total = 0.0
                for k in range(5):
                    total += mass_beyond[f, j, k] * coms[f, k, a]
                lever[a] = total - mass_sum[f, j, 0] * origins[f, j, a]
            # (lever × g) as the row lever times [g]× (the reference's product, term for term)
            c0 = lever[1] * gz + lever[2] * -gy
            c1 = lever[0] * -gz + lever[2] * gx
            c2 = lever[0] * gy + lever[1] * -gx
            out[4 * f + j] = -(c0 * axes[f, j, 0] + c1 * axes[f, j, 1] + c2 * axes[f, j, 2])
    return out


def _columns(axes: np.ndarray, origins: np.ndarray, fingers: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """Ĵ_iᵀ rows of the used fingers (n, 4, 3): a_j × (p - o_j)."""
    n = fingers.shape[0]
    out = np.empty((n, 4, 3))
    for i in range(n):
        f = fingers[i]
        for j in range(4):
            a0, a1, a2 = axes[f, j, 0], axes[f, j, 1], axes[f, j, 2]
            d0, d1, d2 = tips[i, 0] - origins[f, j, 0], tips[i, 1] - origins[f, j, 1], tips[i, 2] - origins[f, j, 2]
            out[i, j, 0] = a1 * d2 - a2 * d1
            out[i, j, 1] = a2 * d0 - a0 * d2
            out[i, j, 2] = a0 * d1 - a1 * d0
    return out


forward = gravity = columns = None  # uncompiled the loops would be far slower than NumPy: callers keep NumPy
if njit is not None:
    try:
        forward = njit(cache=True)(_forward)
        gravity = njit(cache=True)(_gravity)
        columns = njit(cache=True)(_columns)
    except RuntimeError:  # no writable cache directory (a read-only install): a compile per process costs seconds
        forward = gravity = columns = None
        ENABLED = False


def warm() -> bool:
    """Compile (or load from the disk cache) every kernel with the argument types the controller passes.

    The first compile takes seconds; ``./blindgrasp`` calls this once after a change of this file,
    so that no node start-up waits for it. Returns whether the kernels are compiled.
    """
    if not ENABLED:
        return False
    from blindgrasp_controller.hand_model import HandModel  # noqa: PLC0415 (hand_model imports this module)

    model = HandModel()
    kin = model.forward(np.zeros(16))
    model.gravity_torques_from(kin, np.array([0.0, 0.0, -9.81]))
    fingers = np.array([0, 1, 3])
    columns(kin.joint_axes, kin.joint_origins, fingers, kin.tip_points[fingers])
    return True
