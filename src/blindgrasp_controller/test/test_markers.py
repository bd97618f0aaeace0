"""markers.py: what RViz is shown of one controller step."""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from allegro_description.transforms import euler_xyz_matrix
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.law import Frame, Mode, make_controller
from blindgrasp_controller.markers import FORCE_SCALE, NO_BAND, controller_markers, tolerance_box_size
from blindgrasp_controller.params import config_from, defaults

STAMP = Time(sec=12, nanosec=3_000_000)


def tracking_step():
    controller = make_controller("proposed", config_from(defaults()))
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert controller.set_mode(Mode.TRACK)[0]
    result = controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.004], [0.0, 0.0, 0.3], duration=1.0)
    assert result.accepted, result.message
    _, info = controller.step(0.5, SPHERE_GRASP, np.zeros(16))
    return info


def by_namespace(array) -> dict[str, list[Marker]]:
    out: dict[str, list[Marker]] = {}
    for marker in array.markers[1:]:
        out.setdefault(marker.ns, []).append(marker)
    return out


def start_end(marker: Marker) -> tuple[np.ndarray, np.ndarray]:
    a, b = marker.points
    return np.array([a.x, a.y, a.z]), np.array([b.x, b.y, b.z])


def test_the_frame_axes_reference_box_forces_and_status_of_one_step():
    info = tracking_step()
    array = controller_markers(info, STAMP, controller="proposed")
    assert array.markers[0].action == Marker.DELETEALL  # markers no longer known disappear
    assert all(m.header.frame_id == "palm_link" and m.header.stamp == STAMP for m in array.markers)
    markers = by_namespace(array)
    rotation = euler_xyz_matrix(info.x[3:])
    for axis, marker in enumerate(markers["virtual_frame"]):
        start, end = start_end(marker)
        np.testing.assert_allclose(start, info.x[:3], atol=1e-12)
        np.testing.assert_allclose((end - start) / np.linalg.norm(end - start), rotation[:, axis], atol=1e-12)
    reference_start, _ = start_end(markers["reference"][0])
    np.testing.assert_allclose(reference_start, info.reference[:3], atol=1e-12)
    assert not np.allclose(info.reference[:3], info.reference_goal[:3])  # mid-ramp: two frames to show
    (box,) = markers["tolerance"]
    assert box.type == Marker.CUBE
    np.testing.assert_allclose([box.scale.x, box.scale.y, box.scale.z], tolerance_box_size(info.tolerance))
    assert len(markers["tip_forces"]) == 3
    for marker, tip, force in zip(markers["tip_forces"], info.tips, info.tip_forces, strict=True):
        start, end = start_end(marker)
        np.testing.assert_allclose(start, tip, atol=1e-12)
        np.testing.assert_allclose(end - start, FORCE_SCALE * force, atol=1e-12)
    (status,) = markers["status"]
    assert "proposed TRACK [fingertips]" in status.text
    assert "object_pose" not in markers  # none given
    ids = [(m.ns, m.id) for m in array.markers[1:]]
    assert len(ids) == len(set(ids)), "a marker id used twice replaces the first in RViz"


def test_a_measured_object_pose_is_drawn_where_it_was_measured():
    info = tracking_step()
    half = np.sqrt(0.5)
    array = controller_markers(
        info, STAMP, controller="proposed", object_pose=(np.array([0.05, 0.01, 0.07]), np.array([0, 0, half, half]))
    )
    x_axis = by_namespace(array)["object_pose"][0]
    start, end = start_end(x_axis)
    np.testing.assert_allclose(start, [0.05, 0.01, 0.07])
    np.testing.assert_allclose((end - start) / np.linalg.norm(end - start), [0.0, 1.0, 0.0], atol=1e-12)


def test_an_axis_without_a_band_spans_the_hand():
    np.testing.assert_allclose(tolerance_box_size(np.array([0.0, 0.002, 0.008, 0, 0, 0.06])), [NO_BAND, 0.004, 0.016])
