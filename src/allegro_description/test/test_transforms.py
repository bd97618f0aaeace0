import numpy as np
import pytest

from allegro_description.transforms import axis_angle_matrix, rpy_matrix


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
