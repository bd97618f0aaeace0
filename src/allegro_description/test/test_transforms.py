import numpy as np
import pytest

from allegro_description import transforms
from allegro_description.transforms import axis_angle_matrix, euler_xyz_matrix, rpy_matrix


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (0.0, -1.65806, -1.5708), (-0.0873, 0.0, 0.0)])
def test_rpy_is_fixed_axis_z_y_x(rpy):
    r, p, y = rpy
    np.testing.assert_allclose(rpy_matrix(rpy), _rz(y) @ _ry(p) @ _rx(r), atol=1e-12)


def test_axis_angle_matches_elementary_rotations_and_normalises():
    np.testing.assert_allclose(axis_angle_matrix((0, 0, 2.0), 0.7), _rz(0.7), atol=1e-12)
    np.testing.assert_allclose(axis_angle_matrix((-1, 0, 0), 0.4), _rx(-0.4), atol=1e-12)
    R = axis_angle_matrix((1, 2, 3), 1.1)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_quaternion_matrix_is_the_rotation_of_a_ros_quaternion():
    half = np.sqrt(0.5)
    quarter_turn_z = transforms.quaternion_matrix(np.array([0.0, 0.0, half, half]))  # x, y, z, w
    np.testing.assert_allclose(quarter_turn_z, transforms.axis_angle_matrix((0.0, 0.0, 1.0), np.pi / 2), atol=1e-12)
    np.testing.assert_allclose(transforms.quaternion_matrix(np.array([0.0, 0.0, 0.0, 1.0])), np.eye(3))
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        r = transforms.quaternion_matrix(q)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(transforms.quaternion_matrix(-q), r, atol=1e-12)  # q and -q: one rotation
        axis = q[:3] / np.linalg.norm(q[:3])
        np.testing.assert_allclose(r @ axis, axis, atol=1e-12)  # the axis stays put


def test_one_euler_rotation_in_floats_equals_the_batched_form_and_the_axis_product():
    rng = np.random.default_rng(5)
    angles = rng.normal(scale=2.0, size=(50, 3))
    batched = euler_xyz_matrix(angles)
    for a, r in zip(angles, batched, strict=True):
        single = euler_xyz_matrix(a)
        np.testing.assert_allclose(single, r, rtol=0.0, atol=1e-15)
        rx, ry, rz = (axis_angle_matrix(axis, v) for axis, v in zip(np.eye(3), a, strict=True))
        np.testing.assert_allclose(single, rx @ ry @ rz, atol=1e-12)  # R = Rx(α) Ry(β) Rz(γ)
