"""URDF of the right Allegro Hand V4 from primitives, generated from allegro_description.geometry.

Each link is a box of the vendor link width running from its joint to the next joint (the distal
box stops one tip radius short of the tip-sphere centre, so the box sits under the sphere instead
of poking through its sides), the fingertips are spheres, the palm is the vendor's collision box.
Masses are the vendor's; inertias are those of the primitives, so they are positive definite.
Link and joint names are the vendor's ROS 1 names (``link_3.0_tip``, ``joint_0.0``, ...).

pybullet has no joint armature, so the reflected rotor/gear inertia I_a of each joint's motor is
added to its child link as the inertia of a thin disc on the joint axis a, I_a·(a aᵀ + (1 − a aᵀ)/2):
this raises the link's inertia about every line parallel to the axis, the joint axis included, by
exactly I_a, and leaves its mass and centre of mass (so gravity and kinematics) unchanged. The
I_a/2 about the two perpendicular axes is what a disc has; without it (plain I_a·a aᵀ) the tensor
breaks the triangle inequality of a rigid body and Bullet zeroes the link's inertia.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from allegro_description.geometry import (
    FINGERTIP_RADIUS,
    LINK_WIDTH,
    PALM_MASS,
    RIGHT_HAND,
    TORQUE_LIMIT,
)
from allegro_description.joints import FINGERS

# The vendor URDF's palm collision box (size, centre in the palm frame); not in allegro_description.
PALM_BOX_SIZE = (0.0408, 0.1130, 0.0950)
PALM_BOX_CENTRE = (-0.0093, 0.0, -0.0475)
JOINT_VELOCITY_LIMIT = 7.0  # rad/s, generous: the sim does not enforce it


def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal inertia [kg m²] of a uniform box about its centre."""
    a, b, c = size
    return (mass * (b * b + c * c) / 12.0, mass * (a * a + c * c) / 12.0, mass * (a * a + b * b) / 12.0)


def _rotation_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF rpy -> rotation matrix Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def with_armature(
    principal: tuple[float, float, float], rpy: tuple[float, float, float], axis: Sequence[float], armature: float
) -> np.ndarray:
    """Inertia tensor [kg m²] in the inertial frame (rotated by rpy from the link frame) plus a disc rotor.

    axis is the joint axis in the link frame; the result's inertia about it grows by armature, about
    the perpendicular axes by armature/2 (a thin disc: physically realizable, Bullet accepts it).
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    b = _rotation_rpy(rpy).T @ a  # the axis in the inertial frame
    return np.diag(principal) + 0.5 * armature * (np.eye(3) + np.outer(b, b))


def _armature_values(armature: float | Sequence[float]) -> np.ndarray:
    values = np.atleast_1d(np.asarray(armature, dtype=float))
    if values.size == 1:
        values = np.full(16, float(values[0]))
    if values.shape != (16,) or not np.all(np.isfinite(values)) or np.any(values < 0.0):
        raise ValueError(f"joint armature needs 1 or 16 finite values >= 0 [kg m²], got {armature!r}")
    return values


def _rpy_aligning_z(v: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy of a frame whose z axis points along v (roll about x, then pitch about y)."""
    x, y, z = v / np.linalg.norm(v)
    # Rz(0) Ry(p) Rx(r) e_z = (cos r sin p, -sin r, cos r cos p)
    return float(np.arctan2(-y, np.hypot(x, z))), float(np.arctan2(x, z)), 0.0


def _fmt(values: tuple[float, ...] | np.ndarray) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _link(
    name: str,
    mass: float,
    geometry: str,
    pose: tuple[np.ndarray, tuple[float, ...]],
    inertia: tuple[float, ...] | np.ndarray,
) -> str:
    tensor = np.asarray(inertia, dtype=float)
    if tensor.ndim == 1:
        tensor = np.diag(tensor)
    (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = tensor
    xyz, rpy = pose
    origin = f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'
    return (
        f'  <link name="{name}">\n'
        f'    <inertial>{origin}<mass value="{mass:.9g}"/>'
        f'<inertia ixx="{ixx:.9g}" ixy="{ixy:.9g}" ixz="{ixz:.9g}" iyy="{iyy:.9g}" iyz="{iyz:.9g}" '
        f'izz="{izz:.9g}"/></inertial>\n'
        f"    <visual>{origin}<geometry>{geometry}</geometry></visual>\n"
        f"    <collision>{origin}<geometry>{geometry}</geometry></collision>\n"
        f"  </link>\n"
    )


def hand_urdf(
    tip_radius: float = FINGERTIP_RADIUS,
    torque_limit: float = TORQUE_LIMIT,
    armature: float | Sequence[float] = 0.0,
) -> str:
    """The hand as URDF text. The palm is the base link and its frame is the palm frame.

    armature: reflected motor inertia [kg m²] about each joint's axis, one value or 16 (driver order).
    """
    armatures = _armature_values(armature)
    parts = ['<?xml version="1.0"?>\n<robot name="allegro_hand_right">\n']
    palm_inertia = box_inertia(PALM_MASS, PALM_BOX_SIZE)
    parts.append(
        _link(
            "palm_link",
            PALM_MASS,
            f'<box size="{_fmt(PALM_BOX_SIZE)}"/>',
            (np.array(PALM_BOX_CENTRE), (0.0, 0.0, 0.0)),
            palm_inertia,
        )
    )
    for f, finger in enumerate(FINGERS):
        geometry = RIGHT_HAND[finger]
        parent = "palm_link"
        for j, joint in enumerate(geometry.joints):
            index = 4 * f + j
            link = f"link_{index}.0"
            to_next = np.array(geometry.joints[j + 1].xyz if j < 3 else geometry.tip_xyz, dtype=float)
            length = float(np.linalg.norm(to_next))
            if j == 3:
                # Stop the distal box below the tip sphere (see module docstring).
                length = max(length - tip_radius, 1e-3)
            size = (LINK_WIDTH, LINK_WIDTH, length)
            centre = to_next / np.linalg.norm(to_next) * length / 2
            rpy = _rpy_aligning_z(to_next)
            mass = geometry.link_masses[j]
            inertia = with_armature(box_inertia(mass, size), rpy, joint.axis, float(armatures[index]))
            parts.append(_link(link, mass, f'<box size="{_fmt(size)}"/>', (centre, rpy), inertia))
            parts.append(
                f'  <joint name="joint_{index}.0" type="revolute">\n'
                f'    <parent link="{parent}"/><child link="{link}"/>\n'
                f'    <origin xyz="{_fmt(joint.xyz)}" rpy="{_fmt(joint.rpy)}"/>\n'
                f'    <axis xyz="{_fmt(joint.axis)}"/>\n'
                f'    <limit lower="{joint.lower:.9g}" upper="{joint.upper:.9g}" effort="{torque_limit:.9g}" '
                f'velocity="{JOINT_VELOCITY_LIMIT:.9g}"/>\n'
                f"  </joint>\n"
            )
            parent = link
        tip = f"link_{4 * f + 3}.0_tip"
        tip_inertia = (0.4 * geometry.tip_mass * tip_radius**2,) * 3
        parts.append(
            _link(
                tip,
                geometry.tip_mass,
                f'<sphere radius="{tip_radius:.9g}"/>',
                (np.zeros(3), (0.0, 0.0, 0.0)),
                tip_inertia,
            )
        )
        parts.append(
            f'  <joint name="joint_{4 * f + 3}.0_tip" type="fixed">\n'
            f'    <parent link="{parent}"/><child link="{tip}"/>\n'
            f'    <origin xyz="{_fmt(geometry.tip_xyz)}" rpy="0 0 0"/>\n'
            f"  </joint>\n"
        )
    parts.append("</robot>\n")
    return "".join(parts)
