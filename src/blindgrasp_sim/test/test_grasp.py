"""A user's box gets a grasp the hand can close: pinched across its thinnest side, its long side along the fingers."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.transforms import rpy_matrix
from blindgrasp_sim.physics.grasp import RING_SIDE_EXTENT, GraspSpec, box_grasp, solve_grasp
from blindgrasp_sim.physics.objects import ObjectSpec
from blindgrasp_sim.physics.scenarios import get_scenario
from blindgrasp_sim.physics.world import MAX_IK_RESIDUAL

TIP_RADIUS = 0.012


@pytest.mark.parametrize(
    "size", [(0.20, 0.0354, 0.0354), (0.05, 0.04, 0.06), (0.03, 0.10, 0.04), (0.04, 0.05, 0.12), (0.06, 0.02, 0.03)]
)
def test_the_thinnest_side_is_pinched_and_the_longest_lies_along_the_fingers(size):
    half = np.asarray(size) / 2
    rpy, point = box_grasp(half)
    r = rpy_matrix(rpy)  # object axes in G = [u v w]
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    across = np.abs(r.T @ [1.0, 0.0, 0.0])  # the object axis along u, the thumb's closing line
    along = r.T @ [0.0, 1.0, 0.0]  # the object axis along +v, index beside middle
    assert half[np.argmax(across)] == pytest.approx(half.min())
    assert half[np.argmax(np.abs(along))] == pytest.approx(half.max())
    # Toward the ring finger (-v) the box reaches at most RING_SIDE_EXTENT past the contacts.
    long_axis = int(np.argmax(half))
    toward_ring = half[long_axis] + np.sign(along[long_axis]) * point[long_axis]
    assert toward_ring == pytest.approx(min(half[long_axis], RING_SIDE_EXTENT))


def test_a_cube_keeps_the_identity_and_its_centre():
    assert box_grasp(np.full(3, 0.03)) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_a_long_box_a_user_gives_is_reachable_where_the_default_orientation_is_not():
    """The paper prism's size as a user's box (`--object box:x=0.2,...`): before, no tilt reached its faces."""
    scenario = get_scenario("cube").with_overrides(shape="prism", size=(0.20, 0.0354, 0.0354), mass=0.1)
    obj, spec = scenario.object, scenario.grasp
    residuals = [solve_grasp(obj, spec, tilt, TIP_RADIUS).residual for tilt in spec.tilts]
    assert min(residuals) <= MAX_IK_RESIDUAL, residuals
    unturned = GraspSpec(reach=spec.reach)  # the object's x across the pinch, as every new shape had
    assert min(solve_grasp(obj, unturned, tilt, TIP_RADIUS).residual for tilt in unturned.tilts) > 0.01


def test_the_paper_prism_keeps_its_own_grasp():
    """A scenario's own object keeps the scenario's grasp (the paper's placement, 0.05 m off the centre)."""
    scenario = get_scenario("paper-prism").with_overrides(mass=0.2)
    assert scenario.grasp == get_scenario("paper-prism").grasp
    assert scenario.object == ObjectSpec("prism", (0.20, 0.0354, 0.0354), mass=0.2)
