"""Forward kinematics and damped-least-squares IK of the right Allegro V4 from allegro_description.

The simulator's own kinematic model: the URDF it generates uses exactly these chains, so pybullet
and this module agree by construction (checked by the tests). Frames: the palm frame, fingers along
+z. Fingertip positions are the tip-sphere centres.
"""

from __future__ import annotations

import numpy as np

from allegro_description.geometry import RIGHT_HAND, FingerGeometry, joint_limits
from allegro_description.joints import FINGER_JOINTS, FINGERS, NUM_JOINTS
from allegro_description.transforms import axis_angle_matrix, rpy_matrix


def _transform(rotation: np.ndarray, translation: np.ndarray | tuple[float, ...]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def finger_frames(finger: FingerGeometry, q: np.ndarray) -> list[np.ndarray]:
    """Palm-frame 4x4 transforms of the four joint frames (after rotation) and the fingertip centre."""
    T = np.eye(4)
    frames = []
    for joint, angle in zip(finger.joints, q, strict=True):
        T = (
            T
            @ _transform(rpy_matrix(joint.rpy), joint.xyz)
            @ _transform(axis_angle_matrix(joint.axis, angle), (0, 0, 0))
        )
        frames.append(T)
    frames.append(T @ _transform(np.eye(3), finger.tip_xyz))
    return frames


def fingertip_position(finger: str, q_finger: np.ndarray) -> np.ndarray:
    """Tip-sphere centre [m] of one finger in the palm frame from its four joint angles."""
    return finger_frames(RIGHT_HAND[finger], np.asarray(q_finger, dtype=float))[-1][:3, 3].copy()


def fingertip_positions(q: np.ndarray) -> np.ndarray:
    """(16,) joint angles in driver order -> (4, 3) tip-sphere centres, fingers index, middle, ring, thumb."""
    q = np.asarray(q, dtype=float)
    if q.shape != (NUM_JOINTS,):
        raise ValueError(f"expected {NUM_JOINTS} joint angles, got shape {q.shape}")
    return np.stack([fingertip_position(f, q[list(FINGER_JOINTS[f])]) for f in FINGERS])


def finger_jacobian(finger: str, q_finger: np.ndarray) -> np.ndarray:
    """3x4 analytic Jacobian of the tip-sphere centre with respect to the finger's joint angles."""
    frames = finger_frames(RIGHT_HAND[finger], np.asarray(q_finger, dtype=float))
    tip = frames[-1][:3, 3]
    axes = np.array(
        [
            T[:3, :3] @ (np.asarray(j.axis) / np.linalg.norm(j.axis))
            for T, j in zip(frames[:4], RIGHT_HAND[finger].joints, strict=True)
        ]
    )
    origins = np.array([T[:3, 3] for T in frames[:4]])
    return _cross(axes, tip[None, :] - origins).T


LIMITS = np.array(joint_limits())


def finger_limits(finger: str) -> np.ndarray:
    """(4, 2) lower/upper joint limits [rad] of one finger."""
    return LIMITS[list(FINGER_JOINTS[finger])]


def solve_fingertip_ik(
    finger: str,
    target: np.ndarray,
    q_start: np.ndarray,
    q_rest: np.ndarray | None = None,
    *,
    iterations: int = 200,
    damping: float = 1e-3,
    null_gain: float = 0.05,
    tolerance: float = 1e-5,
) -> tuple[np.ndarray, float]:
    """Damped least squares for one finger's tip-sphere centre; stays inside the joint limits.

    The 4th degree of freedom is pulled toward q_rest in the Jacobian's null space, so the posture
    is the natural one rather than whatever the iteration drifts to. Returns (q, residual [m]).
    """
    limits = finger_limits(finger)
    q = np.clip(np.asarray(q_start, dtype=float).copy(), limits[:, 0], limits[:, 1])
    rest = q.copy() if q_rest is None else np.asarray(q_rest, dtype=float)
    target = np.asarray(target, dtype=float)
    err = target - fingertip_position(finger, q)
    for _ in range(iterations):
        if np.linalg.norm(err) < tolerance:
            break
        J = finger_jacobian(finger, q)
        JJt = J @ J.T + damping**2 * np.eye(3)
        J_pinv = J.T @ np.linalg.solve(JJt, np.eye(3))
        step = J_pinv @ err + null_gain * (np.eye(4) - J_pinv @ J) @ (rest - q)
        # Limit the step so the linearisation holds far from the target.
        scale = min(1.0, 0.2 / max(np.max(np.abs(step)), 1e-12))
        q = np.clip(q + scale * step, limits[:, 0], limits[:, 1])
        err = target - fingertip_position(finger, q)
    return q, float(np.linalg.norm(err))


def link_sample_points(
    finger: str, q_finger: np.ndarray, per_link: int = 3, tip_radius: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Points on the centre lines of a finger's link boxes and their point Jacobians.

    Returns points (N, 3) in the palm frame and Jacobians (N, 3, 4), N = 4 * per_link; the distal
    link's line stops tip_radius short of the tip centre, as its collision box does (urdf.py).
    """
    geometry = RIGHT_HAND[finger]
    frames = finger_frames(geometry, np.asarray(q_finger, dtype=float))
    origins = np.array([T[:3, 3] for T in frames])  # 4 joints + tip
    axes = np.array(
        [
            T[:3, :3] @ (np.asarray(j.axis) / np.linalg.norm(j.axis))
            for T, j in zip(frames[:4], geometry.joints, strict=True)
        ]
    )
    ends = origins[1:].copy()
    last = ends[3] - origins[3]
    length = float(np.linalg.norm(last))
    ends[3] = origins[3] + last * max(length - tip_radius, 1e-3) / length
    s = np.linspace(0.0, 1.0, per_link)
    points = (origins[:4, None, :] + s[None, :, None] * (ends - origins[:4])[:, None, :]).reshape(-1, 3)
    link_of_point = np.repeat(np.arange(4), per_link)
    J = _cross(axes[None, :, :], points[:, None, :] - origins[None, :4, :])  # (N, 4 joints, 3)
    J[np.arange(4)[None, :] > link_of_point[:, None]] = 0.0  # a joint beyond the link does not move it
    return points, np.transpose(J, (0, 2, 1))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Broadcast cross product over the last axis (np.cross is slow on small arrays)."""
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out
