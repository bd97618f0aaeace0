"""RViz markers from arrays, shared by the controller's and the simulator's marker topics.

Message construction only (visualization_msgs, no rclpy): the nodes pass palm-frame arrays and a
stamp, and publish the MarkerArray. Every marker is in the palm frame (graph.PALM_FRAME); a marker
array replaces the previous one (DELETEALL first), so a marker that is no longer known disappears.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Quaternion
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from blindgrasp_bringup.graph import PALM_FRAME

Rgba = tuple[float, float, float, float]
RED: Rgba = (0.9, 0.1, 0.1, 1.0)
GREEN: Rgba = (0.1, 0.8, 0.1, 1.0)
BLUE: Rgba = (0.1, 0.3, 0.95, 1.0)
AXIS_COLORS = (RED, GREEN, BLUE)


class MarkerBuilder:
    """Builds one MarkerArray: ids counted per namespace, one stamp and frame for all."""

    def __init__(self, stamp: Time, frame_id: str = PALM_FRAME) -> None:
        self.stamp = stamp
        self.frame_id = frame_id
        clear = Marker()
        clear.header.frame_id = frame_id
        clear.header.stamp = stamp
        clear.action = Marker.DELETEALL
        self.array = MarkerArray(markers=[clear])
        self._ids: dict[str, int] = {}

    def _marker(self, ns: str, kind: int, color: Rgba) -> Marker:
        marker = Marker()
        marker.header.frame_id = self.frame_id
        marker.header.stamp = self.stamp
        marker.ns = ns
        marker.id = self._ids.get(ns, 0)
        self._ids[ns] = marker.id + 1
        marker.type = kind
        marker.action = Marker.ADD
        marker.pose.orientation.w = 1.0
        marker.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=color[3])
        self.array.markers.append(marker)
        return marker

    def arrow(self, ns: str, start: np.ndarray, end: np.ndarray, color: Rgba, shaft: float = 0.002) -> Marker:
        """An arrow from start to end [m]."""
        marker = self._marker(ns, Marker.ARROW, color)
        marker.points = [_point(start), _point(end)]
        marker.scale.x, marker.scale.y, marker.scale.z = shaft, 2.0 * shaft, 3.0 * shaft
        return marker

    def axes(self, ns: str, origin: np.ndarray, rotation: np.ndarray, length: float, alpha: float = 1.0) -> None:
        """A frame's x, y, z axes as red, green, blue arrows (rotation: columns are the axes)."""
        for axis, color in enumerate(AXIS_COLORS):
            self.arrow(ns, origin, origin + length * rotation[:, axis], (*color[:3], alpha), shaft=0.0015)

    def box(self, ns: str, centre: np.ndarray, size: Sequence[float], color: Rgba) -> Marker:
        """An axis-aligned box (palm axes)."""
        marker = self._marker(ns, Marker.CUBE, color)
        marker.pose.position = _point(centre)
        marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in size)
        return marker

    def shape(
        self, ns: str, kind: int, pose: tuple[np.ndarray, np.ndarray], size: Sequence[float], color: Rgba
    ) -> Marker:
        """A SPHERE, CUBE or CYLINDER at a pose (centre, quaternion x y z w); size: full extents on its axes."""
        centre, quaternion = pose
        marker = self._marker(ns, kind, color)
        marker.pose.position = _point(centre)
        x, y, z, w = (float(v) for v in quaternion)
        marker.pose.orientation = Quaternion(x=x, y=y, z=z, w=w)
        marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in size)
        return marker

    def text(self, ns: str, position: np.ndarray, text: str, height: float = 0.006) -> Marker:
        """A label facing the viewer."""
        marker = self._marker(ns, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0, 1.0))
        marker.pose.position = _point(position)
        marker.scale.z = height
        marker.text = text
        return marker


def _point(v: np.ndarray) -> Point:
    x, y, z = (float(c) for c in v)
    return Point(x=x, y=y, z=z)
