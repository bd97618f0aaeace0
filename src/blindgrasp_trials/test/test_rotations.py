import numpy as np
import pytest

from blindgrasp_trials.analysis.rotations import (
    euler_xyz_from_matrix,
    matrix_from_euler_xyz,
    matrix_from_quaternion,
    quaternion_from_matrix,
    wrap_angle,
)


def test_wrap_angle_maps_to_half_open_interval() -> None:
    wrapped = wrap_angle([0.0, np.pi, -np.pi, 3 * np.pi, 2 * np.pi + 0.1, -2 * np.pi - 0.1, 7.0])
    np.testing.assert_allclose(wrapped, [0.0, np.pi, np.pi, np.pi, 0.1, -0.1, 7.0 - 2 * np.pi], atol=1e-12)
    assert np.all(wrapped > -np.pi)
    assert np.all(wrapped <= np.pi)


def test_euler_xyz_is_rx_ry_rz_and_round_trips() -> None:
    a, b, g = 0.3, -0.4, 1.2

    def rx(t: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])

    def ry(t: float) -> np.ndarray:
        return np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])

    def rz(t: float) -> np.ndarray:
        return np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])

    r = matrix_from_euler_xyz([a, b, g])
    np.testing.assert_allclose(r, rx(a) @ ry(b) @ rz(g), atol=1e-12)
    np.testing.assert_allclose(euler_xyz_from_matrix(r), [a, b, g], atol=1e-12)
    rng = np.random.default_rng(1)
    angles = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(50, 3))
    np.testing.assert_allclose(euler_xyz_from_matrix(matrix_from_euler_xyz(angles)), angles, atol=1e-9)


def test_quaternion_round_trip_and_bad_input() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q = q if q[3] >= 0 else -q
        np.testing.assert_allclose(quaternion_from_matrix(matrix_from_quaternion(q)), q, atol=1e-9)
    # 90 degrees about z.
    r = matrix_from_quaternion([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="non-zero"):
        matrix_from_quaternion([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        matrix_from_quaternion([np.nan, 0.0, 0.0, 1.0])
