"""The controller's RViz markers: virtual frame, reference, tolerance box, measured object pose, tip forces.

Built from one step's StepInfo (palm frame); the node publishes them on graph.CONTROLLER_MARKERS at
``marker_period``. Orientation coordinates are the law's XYZ Euler angles measured from its
attitude_base R_0, so a frame's axes are the columns of R_0 euler_xyz_matrix(x[3:]).
"""

from __future__ import annotations

import numpy as np
from blindgrasp_bringup.markers import MarkerBuilder
from builtin_interfaces.msg import Time
from visualization_msgs.msg import MarkerArray

from allegro_description.transforms import euler_xyz_matrix, quaternion_matrix
from blindgrasp_controller.law.controller import StepInfo

AXIS_LENGTH = 0.03  # m, the virtual frame's axes
FORCE_SCALE = 0.02  # m per N of commanded tip force
NO_BAND = 0.2  # m: a box side along an axis without a band (tolerance 0), about the hand's size
IN_BAND = (0.1, 0.8, 0.1, 0.25)
OUT_OF_BAND = (0.95, 0.55, 0.0, 0.25)
FORCE_COLOR = (0.95, 0.9, 0.1, 1.0)
AXES = ("x", "y", "z", "α", "β", "γ")


def tolerance_box_size(tolerance: np.ndarray) -> np.ndarray:
    """Box sides [m] of the position band: 2 × tolerance, NO_BAND where an axis has none (0)."""
    band = np.asarray(tolerance[:3], dtype=float)
    return np.where(band > 0.0, 2.0 * band, NO_BAND)


def status_text(info: StepInfo, controller: str) -> str:
    """Mode, task frame and the error per axis, ✓ where in its band."""
    errors = " ".join(
        f"{axis} {1e3 * e:+.1f}mm{'✓' if ok else ''}" if i < 3 else f"{axis} {e:+.3f}{'✓' if ok else ''}"
        for i, (axis, e, ok) in enumerate(zip(AXES, info.error, info.in_tolerance, strict=True))
    )
    return f"{controller} {info.mode.name} [{info.task_frame}]\n{errors}"


def controller_markers(
    info: StepInfo,
    stamp: Time,
    *,
    controller: str,
    object_pose: tuple[np.ndarray, np.ndarray] | None = None,
) -> MarkerArray:
    """The markers of one step; object_pose: the last measured (position, quaternion x y z w), if any."""
    build = MarkerBuilder(stamp)
    base = np.asarray(info.attitude_base, dtype=float)
    x = np.asarray(info.x, dtype=float)
    build.axes("virtual_frame", x[:3], base @ euler_xyz_matrix(x[3:]), AXIS_LENGTH)
    reference = np.asarray(info.reference, dtype=float)
    build.axes("reference", reference[:3], base @ euler_xyz_matrix(reference[3:]), AXIS_LENGTH, alpha=0.4)
    goal = np.asarray(info.reference_goal, dtype=float)
    build.axes("reference_goal", goal[:3], base @ euler_xyz_matrix(goal[3:]), 0.5 * AXIS_LENGTH, alpha=0.25)
    color = IN_BAND if info.all_in_tolerance else OUT_OF_BAND
    build.box("tolerance", reference[:3], tolerance_box_size(np.asarray(info.tolerance)), color)
    if object_pose is not None:
        position, quaternion = object_pose
        build.axes("object_pose", np.asarray(position, dtype=float), quaternion_matrix(quaternion), AXIS_LENGTH)
    for tip, force in zip(info.tips, info.tip_forces, strict=True):
        build.arrow("tip_forces", tip, tip + FORCE_SCALE * force, FORCE_COLOR)
    build.text("status", x[:3] + np.array([0.0, 0.0, 0.05]), status_text(info, controller))
    return build.array
