"""markers.py: the simulator's ground truth as RViz markers."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from blindgrasp_sim.markers import contact_diameter, object_extent, sim_markers
from blindgrasp_sim.physics.objects import ObjectSpec
from blindgrasp_sim.physics.world import ContactInfo

STAMP = Time(sec=3, nanosec=0)


@pytest.mark.parametrize(
    ("spec", "kind", "extent"),
    [
        (ObjectSpec("sphere", (0.0375,), 0.2), Marker.SPHERE, (0.075, 0.075, 0.075)),
        (ObjectSpec("cube", (0.06,), 0.2), Marker.CUBE, (0.06, 0.06, 0.06)),
        (ObjectSpec("prism", (0.03, 0.05, 0.07), 0.1), Marker.CUBE, (0.03, 0.05, 0.07)),
        (ObjectSpec("cylinder", (0.025, 0.08), 0.1), Marker.CYLINDER, (0.05, 0.05, 0.08)),
    ],
)
def test_each_shape_is_drawn_with_its_full_extents(spec, kind, extent):
    assert object_extent(spec) == (kind, pytest.approx(extent))


def test_the_object_at_its_pose_and_only_touching_tips_by_force():
    spec = ObjectSpec("cube", (0.06,), 0.2)
    centre, quaternion = np.array([0.07, 0.02, 0.0]), np.array([0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)])
    contacts = [
        ContactInfo("index", True, 2.0, 0.0, np.array([0.07, 0.05, 0.0])),
        ContactInfo("middle", False, 0.0, 0.0, np.zeros(3)),
        ContactInfo("thumb", True, 30.0, 0.0, np.array([0.07, -0.01, 0.0])),
    ]
    array = sim_markers(spec, centre, quaternion, contacts, STAMP)
    assert array.markers[0].action == Marker.DELETEALL
    (body,) = [m for m in array.markers if m.ns == "object"]
    assert [body.pose.position.x, body.pose.position.y, body.pose.position.z] == pytest.approx(centre.tolist())
    assert [body.pose.orientation.z, body.pose.orientation.w] == pytest.approx(quaternion[2:].tolist())
    x_axis = next(m for m in array.markers if m.ns == "object_axes")
    direction = np.array([x_axis.points[1].x, x_axis.points[1].y, x_axis.points[1].z]) - centre
    np.testing.assert_allclose(direction / np.linalg.norm(direction), [0.0, 1.0, 0.0], atol=1e-12)  # turned 90° on z
    spheres = [m for m in array.markers if m.ns == "contacts"]
    assert [m.pose.position.y for m in spheres] == pytest.approx([0.05, -0.01])  # the middle finger touches nothing
    assert [m.scale.x for m in spheres] == pytest.approx([contact_diameter(2.0), contact_diameter(30.0)])
    assert [m.text for m in array.markers if m.ns == "contact_forces"] == ["2.00 N", "30.00 N"]


def test_contact_size_grows_with_force_and_is_capped():
    assert contact_diameter(0.0) == pytest.approx(0.003)
    assert contact_diameter(-1.0) == pytest.approx(0.003)
    assert contact_diameter(2.0) == pytest.approx(0.005)
    assert contact_diameter(100.0) == pytest.approx(0.015)


def test_a_mesh_object_is_drawn_from_its_file():
    spec = ObjectSpec("cube", (0.06,), 0.2, mesh="/data/mug.obj")
    array = sim_markers(spec, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), [], STAMP)
    (body,) = [m for m in array.markers if m.ns == "object"]
    assert body.type == Marker.MESH_RESOURCE
    assert body.mesh_resource == "file:///data/mug.obj"
