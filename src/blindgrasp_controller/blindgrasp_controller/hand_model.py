"""The controller's own approximate kinematic and gravity model of the right Allegro Hand V4.

Defaults are the vendor geometry of :mod:`allegro_description.geometry`; every link offset, joint
axis, fingertip offset, tip point and mass can be overridden, because the controller's model is
meant to differ from the real hand (the paper's robustness is to exactly this mismatch).

All four fingers have four revolute joints, so the chains are evaluated together as arrays of
shape (4 fingers, ...): one forward pass is about 20 small NumPy operations (~15 µs), every
constant vector of a link mapped into the palm frame by one batched product.
Frames: the palm frame of the vendor URDF (fingers along +z). Fingers in ``FINGERS`` order
(index, middle, ring, thumb); joints in driver order (joint = 4 * finger + j).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from allegro_description.geometry import RIGHT_HAND, FingerGeometry
from allegro_description.joints import FINGERS, JOINTS_PER_FINGER, NUM_JOINTS
from allegro_description.transforms import rpy_matrix
from blindgrasp_controller import compiled

NUM_FINGERS = len(FINGERS)
STANDARD_GRAVITY = np.array([0.0, 0.0, -9.81])  # palm +z up [m/s²]
LINKS_PER_FINGER = JOINTS_PER_FINGER + 1  # four moving links plus the fingertip


def skew(v: np.ndarray) -> np.ndarray:
    """Return the cross-product matrix of v (skew(a) @ b equals a × b)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A × b along the last axis (broadcasting); np.cross costs ~30 µs of overhead per call."""
    if a.ndim == 1 and b.ndim == 1:  # plain floats are ~8x faster than array ops for one pair
        x0, x1, x2 = a.tolist()
        y0, y1, y2 = b.tolist()
        return np.array([x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0])
    # (a × b)_i = Σ_jk ε_ijk a_j b_k: the outer product times the Levi-Civita symbol, two array
    # operations instead of nine and a stack, and the same numbers (each sum is a_j b_k - a_k b_j).
    outer = a[..., :, None] * b[..., None, :]
    return (outer.reshape(*outer.shape[:-2], 9) @ _LEVI_CIVITA).reshape(outer.shape[:-1])


_LEVI_CIVITA = np.zeros((9, 3))  # row 3j + k: ε_ijk for i = 0, 1, 2
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _LEVI_CIVITA[3 * _j + _k, _i], _LEVI_CIVITA[3 * _k + _j, _i] = 1.0, -1.0


def _skew_batch(v: np.ndarray) -> np.ndarray:
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


@dataclass(frozen=True)
class HandKinematics:
    """Everything one forward pass gives, in the palm frame; arrays indexed [finger, joint, ...]."""

    q: np.ndarray  # (16,) joint angles [rad]
    joint_origins: np.ndarray  # (4, 4, 3) position of each joint axis [m]
    joint_axes: np.ndarray  # (4, 4, 3) unit axis of each joint
    tip_frames: np.ndarray  # (4, 3) fingertip frame origin (link_*_tip) [m]
    tip_rotations: np.ndarray  # (4, 3, 3) fingertip frame orientation
    tip_points: np.ndarray  # (4, 3) the controller's tip point p_t [m]
    coms: np.ndarray  # (4, 5, 3) centres of mass of the four links and the tip [m]

    def tip_jacobians(self) -> np.ndarray:
        """(4, 3, 4) Jacobians of the tip points w.r.t. each finger's own four joints."""
        lever = self.tip_points[:, None, :] - self.joint_origins
        return np.transpose(cross(self.joint_axes, lever), (0, 2, 1))

    def spatial_jacobians(self) -> np.ndarray:
        """(4, 6, 4) Jacobians of (velocity of the fingertip frame origin, angular velocity)."""
        lever = self.tip_frames[:, None, :] - self.joint_origins
        linear = np.transpose(cross(self.joint_axes, lever), (0, 2, 1))
        angular = np.transpose(self.joint_axes, (0, 2, 1))
        return np.concatenate([linear, angular], axis=1)


class HandModel:
    """Approximate kinematics and gravity of the right Allegro V4 (defaults: vendor geometry).

    Overrides (all optional, arrays in finger order index, middle, ring, thumb):
    ``joint_xyz`` (4, 4, 3) joint origins in the parent link [m]; ``joint_rpy`` (4, 4, 3);
    ``joint_axes`` (4, 4, 3); ``tip_offsets`` (4, 3) fingertip frame origin in the distal link
    (vendor: 0.0267 m, thumb 0.0423 m); ``tip_points`` (4, 3) the controlled tip point in the
    fingertip frame (default 0: the fingertip sphere centre, i.e. the URDF ``link_*_tip`` origin);
    ``link_masses`` (4, 5) the four links and the tip [kg]; ``link_coms`` (4, 5, 3) centres of mass
    in each link's frame (default: half-way to the child joint; the tip mass at the sphere centre).
    """

    def __init__(
        self,
        geometry: Mapping[str, FingerGeometry] = RIGHT_HAND,
        *,
        joint_xyz: np.ndarray | None = None,
        joint_rpy: np.ndarray | None = None,
        joint_axes: np.ndarray | None = None,
        tip_offsets: np.ndarray | None = None,
        tip_points: np.ndarray | None = None,
        link_masses: np.ndarray | None = None,
        link_coms: np.ndarray | None = None,
    ) -> None:
        fingers = [geometry[name] for name in FINGERS]
        self.joint_xyz = _override(joint_xyz, np.array([[j.xyz for j in f.joints] for f in fingers]), (4, 4, 3))
        self.joint_rpy = _override(joint_rpy, np.array([[j.rpy for j in f.joints] for f in fingers]), (4, 4, 3))
        axes = _override(joint_axes, np.array([[j.axis for j in f.joints] for f in fingers]), (4, 4, 3))
        norms = np.linalg.norm(axes, axis=-1, keepdims=True)
        if np.any(norms < 1e-9):
            raise ValueError("joint axes must be non-zero vectors")
        self.joint_axes = axes / norms
        self.tip_offsets = _override(tip_offsets, np.array([f.tip_xyz for f in fingers]), (4, 3))
        self.tip_points = _override(tip_points, np.zeros((NUM_FINGERS, 3)), (4, 3))
        masses = np.array([[*f.link_masses, f.tip_mass] for f in fingers])
        self.link_masses = _override(link_masses, masses, (4, 5))
        if np.any(self.link_masses < 0.0):
            raise ValueError("link masses must be >= 0")
        # Default centres of mass: half-way along each link to its child joint (or tip frame).
        child = np.concatenate([self.joint_xyz[:, 1:, :], self.tip_offsets[:, None, :]], axis=1)
        default_coms = np.concatenate([0.5 * child, np.zeros((NUM_FINGERS, 1, 3))], axis=1)
        self.link_coms = _override(link_coms, default_coms, (4, 5, 3))
        self.limits = np.array([[(j.lower, j.upper) for j in f.joints] for f in fingers]).reshape(NUM_JOINTS, 2)
        self._fixed_rot = np.array([[rpy_matrix(rpy) for rpy in finger] for finger in self.joint_rpy])
        k = _skew_batch(self.joint_axes)  # (4, 4, 3, 3)
        # Joint j's rotation is fixed_j · Rodrigues(axis_j, q_j): pre-multiply the constant parts once.
        self._fk = self._fixed_rot @ k
        self._fk2 = self._fixed_rot @ (k @ k)
        # Rows [fixed, fixed K, fixed K²] of each joint (4, 4, 3, 9): (1, sin q, 1 - cos q) times it is
        # fixed · Rodrigues(axis, q), one batched product for all 16 joints.
        self._rodrigues = np.stack(
            [m.reshape(NUM_FINGERS, JOINTS_PER_FINGER, 9) for m in (self._fixed_rot, self._fk, self._fk2)], axis=2
        )
        self._frames0 = np.zeros((NUM_FINGERS, LINKS_PER_FINGER, 3, 3))
        self._frames0[:, 0] = np.eye(3)  # the palm frame of each chain
        self._prefix = np.tril(np.ones((JOINTS_PER_FINGER, JOINTS_PER_FINGER)))  # prefix sums as a product
        # Vectors expressed in the frame before joint j's fixed rotation: its origin and its axis.
        self._pre = np.stack([self.joint_xyz, np.einsum("fjab,fjb->fja", self._fixed_rot, self.joint_axes)], axis=-1)
        # Vectors in the distal link frame: the tip frame origin, the tip point, the tip mass centre.
        tip_com = self.tip_offsets + self.link_coms[:, JOINTS_PER_FINGER]
        self._distal = np.stack([self.tip_offsets, self.tip_offsets + self.tip_points, tip_com], axis=-1)
        # The same constant vectors by the frame they are expressed in, so that one batched product
        # with the five frames' rotations (palm, after joints 0..3) maps them all into the palm frame:
        # frame k < 4: [joint k's origin, joint k's axis, link k-1's centre of mass, 0];
        # frame 4 (distal): [tip frame, tip point, link 3's centre of mass, tip mass centre].
        local = np.zeros((NUM_FINGERS, LINKS_PER_FINGER, 3, 4))
        local[:, :JOINTS_PER_FINGER, :, 0:2] = self._pre
        local[:, 1:, :, 2] = self.link_coms[:, :JOINTS_PER_FINGER]
        local[:, JOINTS_PER_FINGER, :, 0:2] = self._distal[..., 0:2]
        local[:, JOINTS_PER_FINGER, :, 3] = self._distal[..., 2]
        self._local = local
        # Gravity (gravity_torques_from): body k's weight is m_k g, so the moment about joint j of the
        # bodies beyond it is (Σ_{k>=j} m_k c_k - M_j o_j) × g with M_j = Σ_{k>=j} m_k.
        beyond = np.arange(LINKS_PER_FINGER)[None, :] >= np.arange(JOINTS_PER_FINGER)[:, None]  # (4, 5): k >= j
        self._mass_beyond = self.link_masses[:, None, :] * beyond  # (4 fingers, 4 joints, 5 bodies)
        self._mass_sum = self._mass_beyond.sum(axis=-1, keepdims=True)  # (4, 4, 1)
        # The compiled forward pass and gravity (compiled.py) when numba is there; False: the NumPy forms below.
        self.compiled = compiled.ENABLED

    def forward(self, q: np.ndarray) -> HandKinematics:
        """One forward pass of all four chains for joint angles q (16,) [rad]."""
        q = _joint_vector(q, "q")
        if self.compiled:
            origins, axes, tip_frames, tip_rotations, tip_points, coms = compiled.forward(
                q, self._rodrigues, self._local
            )
            return HandKinematics(q, origins, axes, tip_frames, tip_rotations, tip_points, coms)
        angles = q.reshape(NUM_FINGERS, JOINTS_PER_FINGER)
        # fixed · Rodrigues = fixed + sin q (fixed K) + (1 - cos q)(fixed K²), (4, 4, 3, 3)
        weights = np.empty((NUM_FINGERS, JOINTS_PER_FINGER, 1, 3))
        weights[..., 0, 0] = 1.0
        np.sin(angles, out=weights[..., 0, 1])
        np.subtract(1.0, np.cos(angles), out=weights[..., 0, 2])
        link_rot = (weights @ self._rodrigues).reshape(NUM_FINGERS, JOINTS_PER_FINGER, 3, 3)
        # Orientation of the palm and of each link after its joint: (4 fingers, 5 frames, 3, 3).
        frames = self._frames0.copy()
        frames[:, 1] = link_rot[:, 0]
        for j in range(1, JOINTS_PER_FINGER):
            np.matmul(frames[:, j], link_rot[:, j], out=frames[:, j + 1])
        mapped = frames @ self._local  # (4, 5, 3, 4): every constant vector in the palm frame
        origins = self._prefix @ mapped[:, :JOINTS_PER_FINGER, :, 0]  # Σ_{k<=j} of the joint offsets
        axes = mapped[:, :JOINTS_PER_FINGER, :, 1]
        last = origins[:, JOINTS_PER_FINGER - 1]
        coms = np.empty((NUM_FINGERS, LINKS_PER_FINGER, 3))
        np.add(origins, mapped[:, 1:, :, 2], out=coms[:, :JOINTS_PER_FINGER])
        np.add(last, mapped[:, JOINTS_PER_FINGER, :, 3], out=coms[:, JOINTS_PER_FINGER])
        tip_frames = last + mapped[:, JOINTS_PER_FINGER, :, 0]
        tip_points = last + mapped[:, JOINTS_PER_FINGER, :, 1]
        return HandKinematics(q, origins, axes, tip_frames, frames[:, JOINTS_PER_FINGER], tip_points, coms)

    def fingertip_positions(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) tip points in the palm frame [m], fingers index, middle, ring, thumb."""
        return self.forward(q).tip_points

    def jacobians(self, q: np.ndarray) -> np.ndarray:
        """(4, 3, 4) tip-point Jacobians, finger f's block maps q[4f:4f+4] rates to tip velocity."""
        return self.forward(q).tip_jacobians()

    def spatial_jacobians(self, q: np.ndarray) -> np.ndarray:
        """(4, 6, 4) Ĵ_s: fingertip frame origin velocity and angular velocity per finger."""
        return self.forward(q).spatial_jacobians()

    def hand_jacobian(self, q: np.ndarray, fingers: tuple[int, ...] = (0, 1, 3)) -> np.ndarray:
        """Ĵ_h (3n, 16): blockdiag([I, -(p_ft)×] Ĵ_si) for the given finger indices, zero elsewhere."""
        kin = self.forward(q)
        spatial = kin.spatial_jacobians()
        out = np.zeros((3 * len(fingers), NUM_JOINTS))
        for row, f in enumerate(fingers):
            p_ft = kin.tip_points[f] - kin.tip_frames[f]
            block = np.hstack([np.eye(3), -skew(p_ft)]) @ spatial[f]
            out[3 * row : 3 * row + 3, JOINTS_PER_FINGER * f : JOINTS_PER_FINGER * (f + 1)] = block
        return out

    def gravity_torques(self, q: np.ndarray, g: np.ndarray = STANDARD_GRAVITY) -> np.ndarray:
        """(16,) joint torques that hold the hand still against gravity g (palm frame) [N m].

        Same convention as inverse dynamics at zero velocity and acceleration (pybullet's
        ``calculateInverseDynamics(q, 0, 0)``): adding it to the command compensates gravity.
        """
        return self.gravity_torques_from(self.forward(q), g)

    def gravity_torques_from(self, kin: HandKinematics, g: np.ndarray) -> np.ndarray:
        """Gravity torques from an existing forward pass (saves a pass in the control loop).

        τ_j = -a_j · ((Σ_{k>=j} m_k c_k - M_j o_j) × g): the weights' moments about joint j
        (the plain sum Σ_k c_k × m_k g - o_j × Σ_k m_k g, see the test) in three array products.
        """
        if self.compiled:
            return compiled.gravity(kin.coms, kin.joint_origins, kin.joint_axes, self._mass_beyond, self._mass_sum,
                                    np.asarray(g, dtype=float))  # fmt: skip
        gx, gy, gz = np.asarray(g, dtype=float).tolist()
        # (d × g) for a row d is d @ [g]×: the cross-product matrix of g applied from the right.
        g_cross = np.array([[0.0, -gz, gy], [gz, 0.0, -gx], [-gy, gx, 0.0]])
        lever = self._mass_beyond @ kin.coms - self._mass_sum * kin.joint_origins  # (4, 4, 3)
        return -((lever @ g_cross) * kin.joint_axes).sum(axis=-1).reshape(NUM_JOINTS)


def _override(value: np.ndarray | None, default: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    if value is None:
        return np.array(default, dtype=float)
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("model parameters must be finite")
    return arr.copy()


def _joint_vector(value: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (NUM_JOINTS,):
        raise ValueError(f"{name} must have shape ({NUM_JOINTS},), got {arr.shape}")
    # A finite sum has finite terms (a NaN or inf propagates); only a non-finite sum needs the look.
    if not math.isfinite(float(arr.sum())) and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr
