"""Vendor geometry of the right Allegro Hand V4 (allegro-v4.md): kinematic chains, limits, masses.

Frames follow the vendor URDF: the palm frame has the fingers pointing along +z. Each finger is a
chain of four revolute joints; a joint's origin (xyz, rpy) is given in its parent link's frame and
rpy is the URDF fixed-axis roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)).
"""

from __future__ import annotations

from dataclasses import dataclass

from allegro_description.joints import FINGERS

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class JointGeometry:
    """One revolute joint: origin in the parent link frame and the rotation axis in its own frame."""

    xyz: Vec3
    rpy: Vec3
    axis: Vec3
    lower: float
    upper: float


@dataclass(frozen=True)
class FingerGeometry:
    """A finger: four joints, the fixed fingertip offset in the last link, link and tip masses."""

    name: str
    joints: tuple[JointGeometry, JointGeometry, JointGeometry, JointGeometry]
    tip_xyz: Vec3
    link_masses: tuple[float, float, float, float]
    tip_mass: float


_FINGER_LIMITS = ((-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618))
_THUMB_LIMITS = ((0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719))
_FINGER_MASSES = (0.0119, 0.065, 0.0355, 0.0096)
_THUMB_MASSES = (0.0176, 0.0119, 0.038, 0.0388)
TIP_MASS = 0.0168
PALM_MASS = 0.4154
FINGERTIP_RADIUS = 0.012
LINK_WIDTH = 0.0196
TORQUE_LIMIT = 0.65  # N m, the paper's per-motor limit (spec sheet: 0.70)
MAX_MOTOR_TORQUE = 0.70  # N m, the spec sheet's maximum motor torque: no limit parameter may exceed it

_Z: Vec3 = (0.0, 0.0, 1.0)
_Y: Vec3 = (0.0, 1.0, 0.0)
_ZERO: Vec3 = (0.0, 0.0, 0.0)


def _finger(name: str, base_xyz: Vec3, base_rpy: Vec3) -> FingerGeometry:
    xyzs = (base_xyz, (0.0, 0.0, 0.0164), (0.0, 0.0, 0.054), (0.0, 0.0, 0.0384))
    rpys = (base_rpy, _ZERO, _ZERO, _ZERO)
    axes = (_Z, _Y, _Y, _Y)
    joints = tuple(
        JointGeometry(xyz, rpy, axis, lo, hi)
        for xyz, rpy, axis, (lo, hi) in zip(xyzs, rpys, axes, _FINGER_LIMITS, strict=True)
    )
    return FingerGeometry(name, joints, (0.0, 0.0, 0.0267), _FINGER_MASSES, TIP_MASS)  # type: ignore[arg-type]


def _thumb() -> FingerGeometry:
    xyzs = ((-0.0182, 0.019333, -0.045987), (-0.027, 0.005, 0.0399), (0.0, 0.0, 0.0177), (0.0, 0.0, 0.0514))
    rpys = ((0.0, -1.65806, -1.5708), _ZERO, _ZERO, _ZERO)
    axes = ((-1.0, 0.0, 0.0), _Z, _Y, _Y)
    joints = tuple(
        JointGeometry(xyz, rpy, axis, lo, hi)
        for xyz, rpy, axis, (lo, hi) in zip(xyzs, rpys, axes, _THUMB_LIMITS, strict=True)
    )
    return FingerGeometry("thumb", joints, (0.0, 0.0, 0.0423), _THUMB_MASSES, TIP_MASS)  # type: ignore[arg-type]


RIGHT_HAND: dict[str, FingerGeometry] = {
    "index": _finger("index", (0.0, 0.0435, -0.001542), (-0.0873, 0.0, 0.0)),
    "middle": _finger("middle", (0.0, 0.0, 0.0007), _ZERO),
    "ring": _finger("ring", (0.0, -0.0435, -0.001542), (0.0873, 0.0, 0.0)),
    "thumb": _thumb(),
}
assert tuple(RIGHT_HAND) == FINGERS


def joint_limits() -> tuple[tuple[float, float], ...]:
    """(lower, upper) [rad] of all 16 joints in driver order."""
    return tuple((j.lower, j.upper) for finger in FINGERS for j in RIGHT_HAND[finger].joints)
