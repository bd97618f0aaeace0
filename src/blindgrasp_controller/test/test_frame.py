"""Virtual frame, S(γ), Ĝ and u_f against definitions and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.hand_model import HandModel
from blindgrasp_controller.law.frame import (
    compute_frame,
    euler_xyz,
    grasp_matrix,
    internal_force,
    p_matrix,
    rotation_xyz,
    s_matrix,
    s_solve,
    s_transpose_solve,
    virtual_frame,
    wrap_angle,
)

RNG = np.random.default_rng(3)
USED = [0, 1, 3]  # index, middle, thumb
# A reachable three-finger grasp of a 0.0375 m sphere at (0.08, 0.03, -0.04) in the model's palm frame.
GRASP_Q = np.array(
    [0.288, 1.281, 1.607, 1.142, 0.176, 1.341, 1.59, 1.117, 0, 1.2, 1.2, 1.0, 1.265, 0.988, 0.142, 0.518]
)


def vee(W: np.ndarray) -> np.ndarray:
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def random_tips(n: int = 3) -> np.ndarray:
    return RNG.normal(scale=0.05, size=(n, 3)) + np.array([0.08, 0.02, 0.0])


def test_s_matches_finite_differences_of_r():
    h = 1e-7
    for _ in range(20):
        gamma = RNG.uniform(-1.2, 1.2, 3)
        rate = RNG.normal(size=3)
        R = rotation_xyz(gamma)
        dR = (rotation_xyz(gamma + h * rate) - rotation_xyz(gamma - h * rate)) / (2 * h)
        np.testing.assert_allclose(vee(dR @ R.T), s_matrix(gamma) @ rate, atol=1e-7)
        np.testing.assert_allclose(p_matrix(gamma)[3:, 3:], s_matrix(gamma))
        np.testing.assert_allclose(p_matrix(gamma)[:3, :3], np.eye(3))


def test_closed_form_s_inverses():
    for _ in range(20):
        gamma = RNG.uniform(-1.3, 1.3, 3)
        v = RNG.normal(size=3)
        np.testing.assert_allclose(s_solve(gamma, v), np.linalg.solve(s_matrix(gamma), v), atol=1e-12)
        np.testing.assert_allclose(s_transpose_solve(gamma, v), np.linalg.solve(s_matrix(gamma).T, v), atol=1e-12)


def test_euler_round_trip_uses_asin_and_atan2():
    for _ in range(50):
        gamma = np.array([RNG.uniform(-3.1, 3.1), RNG.uniform(-1.5, 1.5), RNG.uniform(-3.1, 3.1)])
        np.testing.assert_allclose(euler_xyz(rotation_xyz(gamma)), gamma, atol=1e-9)
    # β = asin(ρz1): a frame tilted by -0.4 rad about y has β = -0.4, not sqrt(1 - ρz1²) = cos β.
    assert euler_xyz(rotation_xyz(np.array([0.0, -0.4, 0.0])))[1] == pytest.approx(-0.4)


def test_virtual_frame_of_a_known_triangle():
    # Tips 1, 2 along y, tip 3 in -x: ρy = +y, ρz = (p3-p1)×(p2-p1) = +z, ρx = +x: γ = 0.
    tips = np.array([[0.0, 0.02, 0.1], [0.0, -0.02, 0.1], [-0.03, 0.0, 0.1]])
    frame = compute_frame(tips)
    np.testing.assert_allclose(frame.centroid, tips.mean(axis=0))
    np.testing.assert_allclose(frame.rotation[:, 1], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(frame.rotation[:, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(frame.rotation[:, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(frame.euler, 0.0, atol=1e-12)
    np.testing.assert_allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(virtual_frame(tips), np.concatenate([frame.centroid, euler_xyz(frame.rotation)]))
    np.testing.assert_allclose(rotation_xyz(frame.euler), frame.rotation, atol=1e-12)


def test_frame_derivatives_match_finite_differences():
    h = 1e-7
    for n in (3, 4):
        tips = random_tips(n)
        frame = compute_frame(tips)
        jac = frame.task_jacobian_tips()
        for k in range(3 * n):
            d = np.zeros(3 * n)
            d[k] = h
            plus, minus = compute_frame(tips + d.reshape(n, 3)), compute_frame(tips - d.reshape(n, 3))
            dx = plus.x - minus.x
            dx[3:] = wrap_angle(dx[3:])
            np.testing.assert_allclose(jac[:, k], dx / (2 * h), atol=1e-5)
            dR = (plus.rotation - minus.rotation) / (2 * h)
            np.testing.assert_allclose(frame.d_columns[:, :, k], dR.T, atol=1e-5)
            np.testing.assert_allclose(frame.omega_map[:, k], vee(dR @ frame.rotation.T), atol=1e-5)


def test_columns_vjp_equals_the_transposed_column_derivatives():
    for n in (3, 4):
        frame = compute_frame(random_tips(n))
        weights = RNG.normal(size=(3, 3))
        expected = sum(frame.d_columns[c].T @ weights[:, c] for c in range(3))
        np.testing.assert_allclose(frame.columns_vjp(weights), expected, atol=1e-9)


def test_frame_velocity_matches_the_task_jacobian():
    frame = compute_frame(random_tips(3))
    rates = RNG.normal(size=(3, 3))
    np.testing.assert_allclose(frame.velocity(rates), frame.task_jacobian_tips() @ rates.reshape(-1), atol=1e-9)


def test_task_jacobian_in_joint_space_matches_finite_differences_of_x_of_q():
    model = HandModel()
    q = GRASP_Q.copy()
    kin = model.forward(q)
    frame = compute_frame(kin.tip_points[USED])
    jac = kin.tip_jacobians()
    J_t = np.zeros((9, 12))
    for i, f in enumerate(USED):
        J_t[3 * i : 3 * i + 3, 4 * i : 4 * i + 4] = jac[f]
    dxdq = frame.task_jacobian_tips() @ J_t
    columns = [j for f in USED for j in range(4 * f, 4 * f + 4)]
    h = 1e-7
    for k, joint in enumerate(columns):
        dq = np.zeros(16)
        dq[joint] = h
        dx = virtual_frame(model.fingertip_positions(q + dq)[USED]) - virtual_frame(
            model.fingertip_positions(q - dq)[USED]
        )
        dx[3:] = wrap_angle(dx[3:])
        np.testing.assert_allclose(dxdq[:, k], dx / (2 * h), atol=1e-5)
    assert np.linalg.matrix_rank(dxdq) == 6


def test_example_grasp_is_on_the_sphere():
    from blindgrasp_controller.grasps import SPHERE_CENTRE, SPHERE_RADIUS

    tips = HandModel().fingertip_positions(SPHERE_GRASP)[USED]
    np.testing.assert_allclose(np.linalg.norm(tips - SPHERE_CENTRE, axis=1), SPHERE_RADIUS + 0.012, atol=5e-4)
    assert np.linalg.cond(s_matrix(compute_frame(tips).euler)) < 2.0


def test_internal_force_lies_in_the_null_space_of_g():
    for n in (3, 4):
        tips = random_tips(n)
        centroid = tips.mean(axis=0)
        u_f = internal_force(tips, centroid, 80.0)
        np.testing.assert_allclose(grasp_matrix(tips, centroid) @ u_f, 0.0, atol=1e-12)
        # It squeezes: every tip force points at the centroid.
        for i in range(n):
            assert u_f[3 * i : 3 * i + 3] @ (centroid - tips[i]) > 0.0


def test_grasp_matrix_maps_forces_to_the_wrench_about_the_centroid():
    tips = random_tips(3)
    centroid = tips.mean(axis=0)
    forces = RNG.normal(size=(3, 3))
    wrench = grasp_matrix(tips, centroid) @ forces.reshape(-1)
    np.testing.assert_allclose(wrench[:3], forces.sum(axis=0))
    np.testing.assert_allclose(wrench[3:], sum(np.cross(tips[i] - centroid, forces[i]) for i in range(3)))


def test_wrap_angle_range():
    angles = np.array([-3 * np.pi, -np.pi, -0.1, 0.0, np.pi, 3 * np.pi + 0.2, 7.0])
    wrapped = wrap_angle(angles)
    assert np.all(wrapped > -np.pi)
    assert np.all(wrapped <= np.pi)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_degenerate_tips_are_refused():
    with pytest.raises(ValueError, match="collinear"):
        compute_frame(np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0]]))
    with pytest.raises(ValueError, match="shape"):
        compute_frame(np.zeros((2, 3)))
    frame = compute_frame(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.02], [0.0, 0.03, 0.0]]))  # ρz = ±x: β = ±π/2
    with pytest.raises(FloatingPointError, match="singular"):
        frame.task_jacobian_tips(min_cos_beta=0.1)
