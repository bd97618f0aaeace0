"""The step's fast helpers against the plain NumPy formulas they replace, on random inputs (to round-off)."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.frame import tip_frame
from allegro_description.transforms import euler_xyz_angles, wrap_angle
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.hand_model import HandModel, cross
from blindgrasp_controller.law.frame import (
    compute_frame,
    grasp_gram_eigenvalues,
    grasp_matrix,
    grasp_solve_forces,
    s_solve,
    symmetric3_eigenvalue_range,
    wrap_angles3,
)
from blindgrasp_controller.law.reference import QuinticRamp

RNG = np.random.default_rng(16)


def _tips(n: int = 3) -> np.ndarray:
    return RNG.normal(scale=0.05, size=(n, 3)) + np.array([0.0, 0.0, 0.1])


def _plain_forward(model: HandModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """The chain joint by joint with Rodrigues' formula: the straightforward forward pass."""
    out = {"origins": np.zeros((4, 4, 3)), "axes": np.zeros((4, 4, 3)), "coms": np.zeros((4, 5, 3))}
    out["tip_points"], out["tip_frames"], out["tip_rotations"] = np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3, 3))
    for f in range(4):
        rot, pos = np.eye(3), np.zeros(3)
        for j in range(4):
            pos = pos + rot @ model.joint_xyz[f, j]
            fixed = rot @ model._fixed_rot[f, j]
            axis = model.joint_axes[f, j]
            k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
            angle = q[4 * f + j]
            rot = fixed @ (np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k))
            out["origins"][f, j], out["axes"][f, j] = pos, fixed @ axis
            out["coms"][f, j] = pos + rot @ model.link_coms[f, j]
        out["tip_frames"][f] = pos + rot @ model.tip_offsets[f]
        out["tip_points"][f] = pos + rot @ (model.tip_offsets[f] + model.tip_points[f])
        out["coms"][f, 4] = pos + rot @ (model.tip_offsets[f] + model.link_coms[f, 4])
        out["tip_rotations"][f] = rot
    return out


def test_batched_cross_is_np_cross():
    a, b = RNG.normal(size=(3, 4, 3)), RNG.normal(size=(3, 4, 3))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    np.testing.assert_allclose(cross(a[0, 0], b[0, 0]), np.cross(a[0, 0], b[0, 0]), rtol=1e-15)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("use_compiled", [False, True])
def test_forward_and_gravity_match_the_plain_chain(seed, use_compiled):
    model = HandModel()
    if use_compiled and not model.compiled:
        pytest.skip("numba is not installed")
    model.compiled = use_compiled
    q = SPHERE_GRASP + np.random.default_rng(seed).normal(scale=0.3, size=16)
    kin = model.forward(q)
    plain = _plain_forward(model, q)
    np.testing.assert_allclose(kin.joint_origins, plain["origins"], atol=1e-15)
    np.testing.assert_allclose(kin.joint_axes, plain["axes"], atol=1e-15)
    np.testing.assert_allclose(kin.coms, plain["coms"], atol=1e-15)
    np.testing.assert_allclose(kin.tip_points, plain["tip_points"], atol=1e-15)
    np.testing.assert_allclose(kin.tip_frames, plain["tip_frames"], atol=1e-15)
    np.testing.assert_allclose(kin.tip_rotations, plain["tip_rotations"], atol=1e-15)
    # Gravity: Σ_k c_k × w_k - o_j × Σ_k w_k over the bodies k >= j, projected on the axis.
    g = np.array([0.3, -2.0, -9.5])
    plain_tau = np.zeros(16)
    for f in range(4):
        for j in range(4):
            weights = model.link_masses[f, j:, None] * g
            moment = np.cross(kin.coms[f, j:], weights).sum(axis=0) - np.cross(kin.joint_origins[f, j], weights.sum(0))
            plain_tau[4 * f + j] = -kin.joint_axes[f, j] @ moment
    np.testing.assert_allclose(model.gravity_torques_from(kin, g), plain_tau, rtol=1e-12, atol=1e-16)


@pytest.mark.parametrize("n", [3, 4])
def test_compute_frame_is_the_shared_tip_frame(n):
    for _ in range(20):
        tips = _tips(n)
        frame, shared = compute_frame(tips), tip_frame(tips)
        np.testing.assert_allclose(frame.centroid, shared.centroid, rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(frame.rotation, shared.rotation, atol=1e-15)
        np.testing.assert_allclose(frame.euler, euler_xyz_angles(shared.rotation), atol=1e-14)
        assert frame._dy_norm == pytest.approx(shared.dy_norm, rel=1e-15)
        assert frame._cz_norm == pytest.approx(shared.cz_norm, rel=1e-15)
        # ẋ in floats against the NumPy composition it replaces.
        velocities = RNG.normal(scale=0.1, size=(n, 3))
        plain = np.concatenate([velocities.mean(axis=0), s_solve(frame.euler, frame.angular_velocity(velocities))])
        np.testing.assert_allclose(frame.velocity(velocities), plain, rtol=1e-13, atol=1e-16)
    with pytest.raises(ValueError, match="collinear"):
        compute_frame(np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]))


@pytest.mark.parametrize("n", [3, 4])
@pytest.mark.parametrize("shifted", [False, True])
def test_grasp_closed_forms_match_eigvalsh_and_solve(n, shifted):
    for _ in range(20):
        tips = _tips(n)
        origin = tips.mean(axis=0) + (RNG.normal(scale=0.01, size=3) if shifted else 0.0)
        G = grasp_matrix(tips, origin)
        eigen = np.linalg.eigvalsh(G @ G.T)
        low, high = grasp_gram_eigenvalues(tips, origin)
        assert low == pytest.approx(eigen[0], rel=1e-10)
        assert high == pytest.approx(eigen[-1], rel=1e-12)
        wrench = RNG.normal(size=6)
        np.testing.assert_allclose(
            grasp_solve_forces(tips, origin, wrench), G.T @ np.linalg.solve(G @ G.T, wrench), rtol=1e-10, atol=1e-12
        )


def test_nearly_collinear_tips_keep_their_small_eigenvalue():
    base = _tips(3)
    for offset in (1e-2, 1e-3, 1e-4, 1e-6):
        tips = base.copy()
        tips[2] = 0.5 * (tips[0] + tips[1]) + offset * np.array([0.0, 0.0, 1.0])
        G = grasp_matrix(tips, tips.mean(axis=0))
        eigen = np.linalg.eigvalsh(G @ G.T)
        low, high = grasp_gram_eigenvalues(tips, tips.mean(axis=0))
        if offset >= 1e-4:  # eigvalsh's λ_min is good to ~1e-15 absolute: compare where that is small
            assert low == pytest.approx(eigen[0], rel=1e-5)
            assert high / low == pytest.approx(eigen[-1] / eigen[0], rel=1e-5)
        else:  # both far past max_grasp_condition (1e6)
            assert high / low > 1e10
            assert eigen[-1] / eigen[0] > 1e10


def test_symmetric3_eigenvalue_range():
    for _ in range(50):
        a = RNG.normal(size=(3, 3))
        m = a @ a.T
        low, high = symmetric3_eigenvalue_range(m.reshape(-1).tolist())
        eigen = np.linalg.eigvalsh(m)
        assert (low, high) == pytest.approx((eigen[0], eigen[-1]), rel=1e-9, abs=1e-12)
    assert symmetric3_eigenvalue_range([2.0, 0, 0, 0, 1.0, 0, 0, 0, 3.0]) == (1.0, 3.0)


def test_wrap_angles3_is_wrap_angle():
    for values in (RNG.uniform(-20, 20, size=3), np.array([np.pi, -np.pi, 0.0]), np.array([3 * np.pi, -1e-300, 7.0])):
        np.testing.assert_array_equal(wrap_angles3(values), wrap_angle(values))


def test_quintic_evaluate_matches_horner():
    ramp = QuinticRamp(0.3, 1.7, RNG.normal(size=6), RNG.normal(size=6), v0=RNG.normal(size=6), a0=RNG.normal(size=6))
    c = ramp._coeffs
    for t in np.linspace(0.0, 2.5, 40):
        s = min(max(t - ramp.start, 0.0), ramp.duration)
        pos = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
        vel = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
        acc = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
        r, rdot, rddot = ramp.evaluate(t)
        if t - ramp.start >= ramp.duration:
            vel, acc = np.zeros(6), np.zeros(6)
        np.testing.assert_allclose(r, pos, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(rdot, vel, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(rddot, acc, rtol=1e-13, atol=1e-12)


def test_attitude_moment_is_the_sum_of_the_column_cross_products():
    from allegro_description.transforms import euler_xyz_matrix
    from blindgrasp_controller.law.controller import attitude_moment

    for _ in range(20):
        a, b = euler_xyz_matrix(RNG.normal(size=3)), euler_xyz_matrix(RNG.normal(size=3))
        np.testing.assert_allclose(attitude_moment(a, b), np.cross(a.T, b.T).sum(axis=0), rtol=0, atol=1e-15)
