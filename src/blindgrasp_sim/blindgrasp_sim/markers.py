"""The simulator's RViz markers (ground truth): the object's shape at its pose, the tip contacts.

The node publishes them on graph.SIM_MARKERS at ``marker_period``; palm frame, as every topic.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from blindgrasp_bringup.markers import MarkerBuilder
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker, MarkerArray

from allegro_description.transforms import quaternion_matrix
from blindgrasp_sim.physics.objects import ObjectSpec
from blindgrasp_sim.physics.world import ContactInfo

OBJECT_COLOR = (0.55, 0.6, 0.7, 0.6)
CONTACT_COLOR = (0.95, 0.2, 0.9, 0.9)
AXIS_LENGTH = 0.02  # m


def object_extent(spec: ObjectSpec) -> tuple[int, tuple[float, float, float]]:
    """The marker type and full extents along the object's own axes of a primitive object."""
    s = spec.size
    if spec.shape == "sphere":
        return Marker.SPHERE, (2 * s[0],) * 3
    if spec.shape == "cube":
        return Marker.CUBE, (s[0],) * 3
    if spec.shape == "prism":
        return Marker.CUBE, (s[0], s[1], s[2])
    if spec.shape == "cylinder":  # its axis is the object's z axis, as RViz's cylinder
        return Marker.CYLINDER, (2 * s[0], 2 * s[0], s[1])
    raise ValueError(f"no marker for object shape {spec.shape!r}")


def contact_diameter(normal_force: float) -> float:
    """A contact's sphere: 3 mm plus 1 mm per N, at most 15 mm."""
    return min(0.003 + 0.001 * max(normal_force, 0.0), 0.015)


def sim_markers(
    spec: ObjectSpec, centre: np.ndarray, quaternion: np.ndarray, contacts: Sequence[ContactInfo], stamp: Time
) -> MarkerArray:
    """The object (its primitive, or its mesh file) and its axes, and each tip contact with its normal force."""
    build = MarkerBuilder(stamp)
    kind, extent = object_extent(spec)
    body = build.shape("object", kind, (centre, quaternion), extent, OBJECT_COLOR)
    if spec.mesh:
        body.type = Marker.MESH_RESOURCE
        body.mesh_resource = f"file://{spec.mesh}"
        body.scale.x = body.scale.y = body.scale.z = 1.0
    build.axes("object_axes", np.asarray(centre, dtype=float), quaternion_matrix(quaternion), AXIS_LENGTH)
    for contact in contacts:
        if not contact.in_contact:
            continue
        diameter = contact_diameter(contact.normal_force)
        upright = (contact.position, np.array([0.0, 0.0, 0.0, 1.0]))
        build.shape("contacts", Marker.SPHERE, upright, (diameter,) * 3, CONTACT_COLOR)
        build.text("contact_forces", contact.position + np.array([0.0, 0.0, 0.01]), f"{contact.normal_force:.2f} N")
    return build.array
