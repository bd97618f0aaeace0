import numpy as np
import pytest

from allegro_description.frame import tip_frame, virtual_frame, virtual_frame_pose
from allegro_description.transforms import euler_xyz_angles, euler_xyz_matrix

RNG = np.random.default_rng(7)


def test_a_known_triangle():
    # Tips 1, 2 along y, tip 3 in -x: ρy = +y, ρz = (p3-p1)×(p2-p1) = +z, ρx = +x: γ = 0.
    tips = np.array([[0.0, 0.02, 0.1], [0.0, -0.02, 0.1], [-0.03, 0.0, 0.1]])
    centre, rotation = virtual_frame_pose(tips)
    np.testing.assert_allclose(centre, [-0.01, 0.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(rotation, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(virtual_frame(tips), [-0.01, 0.0, 0.1, 0.0, 0.0, 0.0], atol=1e-15)


def test_a_turned_triangle_gives_its_turn_and_further_tips_only_move_the_centroid():
    base = np.array([[0.0, 0.02, 0.1], [0.0, -0.02, 0.1], [-0.03, 0.0, 0.1]])
    gamma = np.array([0.2, -0.4, 0.6])
    turned = base @ euler_xyz_matrix(gamma).T
    frame = tip_frame(turned)
    np.testing.assert_allclose(frame.rotation, euler_xyz_matrix(gamma), atol=1e-12)
    np.testing.assert_allclose(virtual_frame(turned)[3:], gamma, atol=1e-12)
    assert frame.dy_norm == pytest.approx(0.04)
    np.testing.assert_allclose(frame.cz / frame.cz_norm, frame.rotation[:, 2])
    four = np.vstack([turned, [[0.05, 0.05, 0.05]]])
    np.testing.assert_array_equal(virtual_frame_pose(four)[1], frame.rotation)
    np.testing.assert_allclose(virtual_frame_pose(four)[0], four.mean(axis=0))


def test_the_pose_and_x_are_one_frame():
    for _ in range(20):
        tips = RNG.normal(scale=0.05, size=(3, 3))
        centre, rotation = virtual_frame_pose(tips)
        x = virtual_frame(tips)
        np.testing.assert_array_equal(x[:3], centre)
        np.testing.assert_array_equal(x[3:], euler_xyz_angles(rotation))
        np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)


@pytest.mark.parametrize(
    "tips",
    [np.zeros((2, 3)), np.zeros((3, 2)), np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]]), np.zeros((3, 3))],
)
def test_an_undefined_frame_is_refused(tips):
    with pytest.raises(ValueError, match=r"tips|collinear"):
        tip_frame(tips)
