"""attitude_frame: γ_a measured from the frame at x(0) ("grasp") instead of the palm ("palm", the paper)."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.timing import CONTROL_PERIOD
from allegro_description.transforms import euler_xyz_angles, euler_xyz_matrix
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.hand_model import HandModel
from blindgrasp_controller.law import ControllerConfig, Frame, Mode, ProposedController, compute_frame, make_controller
from blindgrasp_controller.law.controller import palm_moment

DT = CONTROL_PERIOD
USED = [0, 1, 3]  # index, middle, thumb
USED_JOINTS = [0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 14, 15]
MODEL = HandModel()


def _palm_rotation(q: np.ndarray) -> np.ndarray:
    return compute_frame(MODEL.fingertip_positions(q)[USED]).rotation


def _smooth_motion(seed: int, steps: int = 400) -> np.ndarray:
    """Joint angles (steps, 16) along a smooth random motion of the used fingers around the sphere grasp."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * DT
    q = np.tile(SPHERE_GRASP, (steps, 1))
    amplitude = rng.uniform(0.05, 0.15, size=len(USED_JOINTS))
    frequency = rng.uniform(0.5, 2.0, size=len(USED_JOINTS))
    phase = rng.uniform(0.0, 2.0 * np.pi, size=len(USED_JOINTS))
    q[:, USED_JOINTS] += amplitude * np.sin(2.0 * np.pi * frequency * t[:, None] + phase)
    return np.clip(q, MODEL.limits[:, 0], MODEL.limits[:, 1])


def _frames(controller: ProposedController, q: np.ndarray) -> np.ndarray:
    return np.array([controller.step(k * DT, q[k], np.zeros(16))[1].x for k in range(len(q))])


def test_the_sphere_grasp_sits_on_the_palm_frames_euler_wrap():
    # What makes the test below meaningful: α and γ of the paper's γ_a start at ±π.
    gamma = euler_xyz_angles(_palm_rotation(SPHERE_GRASP))
    assert abs(abs(gamma[0]) - np.pi) < 0.01
    assert abs(abs(gamma[2]) - np.pi) < 0.01


@pytest.mark.parametrize("seed", range(4))
def test_along_smooth_finger_motions_x_moves_only_as_much_as_the_motion_explains(seed):
    q = _smooth_motion(seed)
    x = _frames(ProposedController(ControllerConfig(attitude_frame="grasp")), q)
    step_x = np.abs(np.diff(x, axis=0))
    step_q = np.abs(np.diff(q, axis=0)).max(axis=1)
    # Rotating the tip triangle by θ needs joint motions of the same order: 20× is a generous bound.
    assert np.all(step_x[:, 3:].max(axis=1) <= 20.0 * step_q + 1e-9)
    # The paper's γ_a, on the same motion, jumps by ~2π where α or γ crosses the wrap.
    palm = _frames(ProposedController(ControllerConfig(attitude_frame="palm")), q)
    assert np.abs(np.diff(palm[:, 3:], axis=0)).max() > 6.0


def test_x0_has_zero_orientation_and_the_base_is_the_frame_at_x0():
    controller = ProposedController(ControllerConfig(attitude_frame="grasp"))
    q = _smooth_motion(0)
    for k in range(50):  # x is measured from the first frame seen until x(0) is taken
        controller.step(k * DT, q[k], np.zeros(16))
    ok, _ = controller.set_mode(Mode.HOLD)
    assert ok
    np.testing.assert_allclose(controller.x_initial[3:], 0.0, atol=1e-12)
    np.testing.assert_allclose(controller.attitude_base, _palm_rotation(q[49]), atol=1e-12)
    _, info = controller.step(50 * DT, q[49], np.zeros(16))
    np.testing.assert_allclose(info.x[3:], 0.0, atol=1e-12)
    np.testing.assert_allclose(info.attitude_base, _palm_rotation(q[49]), atol=1e-12)
    # Then x is the orientation relative to it: R_pa = R_0 R(γ_a).
    _, info = controller.step(51 * DT, q[120], np.zeros(16))
    np.testing.assert_allclose(info.attitude_base @ euler_xyz_matrix(info.x[3:]), _palm_rotation(q[120]), atol=1e-12)


def test_under_palm_nothing_changes():
    controller = ProposedController(ControllerConfig())
    _, info = controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_array_equal(info.attitude_base, np.eye(3))
    np.testing.assert_array_equal(info.x[3:], euler_xyz_angles(_palm_rotation(SPHERE_GRASP)))


def test_x_dot_is_the_rate_of_the_relative_euler_angles():
    controller = ProposedController(ControllerConfig(attitude_frame="grasp"))
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    controller.set_mode(Mode.HOLD)
    rng = np.random.default_rng(3)
    qdot = np.zeros(16)
    qdot[USED_JOINTS] = rng.normal(scale=0.3, size=len(USED_JOINTS))
    q = SPHERE_GRASP + 0.02 * qdot
    h = 1e-6
    _, info = controller.step(DT, q, qdot)
    _, ahead = controller.step(2 * DT, q + h * qdot, qdot)
    np.testing.assert_allclose(info.x_dot, (ahead.x - info.x) / h, atol=1e-4)


def test_the_moment_map_keeps_power_ru_dot_gamma_equals_moment_dot_omega():
    # u on γ̇ and the palm moment Y = R_0 S(γ)⁻ᵀ u do the same work for any motion: u·γ̇ = Y·ω_a.
    rng = np.random.default_rng(5)
    base = euler_xyz_matrix(rng.uniform(-2.0, 2.0, 3))
    gamma = np.array([0.3, -0.4, 0.7])
    u, gamma_dot = rng.normal(size=3), rng.normal(size=3)
    h = 1e-7
    rotation, ahead = base @ euler_xyz_matrix(gamma), base @ euler_xyz_matrix(gamma + h * gamma_dot)
    spin = (ahead - rotation) / h @ rotation.T  # [ω]× in the palm frame
    omega = np.array([spin[2, 1], spin[0, 2], spin[1, 0]])
    assert palm_moment(gamma, u, base) @ omega == pytest.approx(u @ gamma_dot, rel=1e-5)


@pytest.mark.parametrize("kind", ["proposed", "conventional"])
def test_a_turn_about_the_frames_z_axis_asks_the_same_rotation_under_both(kind):
    goals = {}
    for attitude in ("palm", "grasp"):
        controller = make_controller(kind, ControllerConfig(attitude_frame=attitude))
        controller.step(0.0, SPHERE_GRASP, np.zeros(16))
        controller.set_mode(Mode.HOLD)
        result = controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, 0.3])
        assert result.accepted, result.message
        goals[attitude] = controller.palm_rotation(result.reference_goal[3:])
    np.testing.assert_allclose(goals["grasp"], goals["palm"], atol=1e-12)


def test_an_absolute_rotation_is_given_in_the_palm_frame():
    controller = ProposedController(ControllerConfig(attitude_frame="grasp"))
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    controller.set_mode(Mode.HOLD)
    palm_now = euler_xyz_angles(_palm_rotation(SPHERE_GRASP))
    target = euler_xyz_angles(_palm_rotation(SPHERE_GRASP) @ euler_xyz_matrix([0.0, 0.0, 0.2]))
    p0 = controller.x_initial[:3]
    result = controller.set_reference(Frame.ABSOLUTE, p0, target)
    assert result.accepted, result.message
    np.testing.assert_allclose(result.reference_goal[3:], [0.0, 0.0, 0.2], atol=1e-9)
    assert not np.allclose(palm_now, result.reference_goal[3:])


def test_an_unknown_attitude_frame_is_refused():
    with pytest.raises(ValueError, match="attitude_frame"):
        ControllerConfig(attitude_frame="world")
