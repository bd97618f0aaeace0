"""Both control laws at a fixed grasp: wrench mapping, compensators, modes, references, safety, crossing_reset."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.joints import FINGER_JOINTS, FINGERS
from allegro_description.postures import PARKED_FINGER
from allegro_description.timing import CONTROL_PERIOD
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.hand_model import HandModel
from blindgrasp_controller.law import (
    ControllerConfig,
    ConventionalController,
    Frame,
    Mode,
    PidGains,
    ProposedController,
    compute_frame,
    make_controller,
)
from blindgrasp_controller.law.frame import p_matrix, rotation_xyz, wrap_angle

USED = [0, 1, 3]
USED_JOINTS = [0, 1, 2, 3, 4, 5, 6, 7, 12, 13, 14, 15]
RING = [8, 9, 10, 11]
DT = CONTROL_PERIOD
BARE = {"internal_force_gain": 0.0, "hand_gravity_compensation": False, "park_kp": 0.0, "park_kd": 0.0}
BIG_LIMIT = {"torque_limit": 1e6}


def bare(**changes: object) -> ControllerConfig:
    """A config with every term off except what the test turns on, and no torque limit."""
    base = {**BARE, **BIG_LIMIT, "gains": PidGains(np.zeros(6), np.zeros(6), np.zeros(6))}
    base.update(changes)
    return ControllerConfig(**base)  # type: ignore[arg-type]


def started(controller_cls: type, config: ControllerConfig, mode: Mode = Mode.TRACK, q: np.ndarray = SPHERE_GRASP):
    controller = controller_cls(config)
    controller.step(0.0, q, np.zeros(16))
    ok, message = controller.set_mode(mode)
    assert ok, message
    return controller


def tip_forces(tau: np.ndarray, q: np.ndarray = SPHERE_GRASP) -> np.ndarray:
    """Recover the fingertip forces (9,) from the used joints' torques (J_t has full row rank)."""
    jac = HandModel().jacobians(q)
    J_t = np.zeros((9, 12))
    for i, f in enumerate(USED):
        J_t[3 * i : 3 * i + 3, 4 * i : 4 * i + 4] = jac[f]
    forces, *_ = np.linalg.lstsq(J_t.T, tau[USED_JOINTS], rcond=None)
    np.testing.assert_allclose(J_t.T @ forces, tau[USED_JOINTS], atol=1e-9)  # torques are in range(J_tᵀ)
    return forces


def wrench_of(forces: np.ndarray, q: np.ndarray = SPHERE_GRASP) -> np.ndarray:
    frame = compute_frame(HandModel().fingertip_positions(q)[USED])
    return frame.grasp_matrix() @ forces


def test_proposed_law_maps_u_m_through_pt_g_pseudo_inverse():
    gains = PidGains(np.array([500, 400, 300, 0.3, 0.2, 0.1]), np.zeros(6), np.zeros(6))
    controller = started(ProposedController, bare(gains=gains))
    assert controller.set_reference(Frame.INITIAL, [0.004, -0.002, 0.003], [0.05, -0.03, 0.02], duration=0.001).accepted
    tau, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(info.manipulation_wrench, -gains.kp * info.error)
    frame = compute_frame(HandModel().fingertip_positions(SPHERE_GRASP)[USED])
    forces = tip_forces(tau)
    np.testing.assert_allclose(
        p_matrix(frame.euler).T @ frame.grasp_matrix() @ forces, info.manipulation_wrench, atol=1e-9
    )
    np.testing.assert_allclose(tau[RING], 0.0)


def test_internal_force_squeezes_without_net_wrench():
    controller = started(ProposedController, bare(internal_force_gain=80.0))
    tau, _ = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    forces = tip_forces(tau)
    np.testing.assert_allclose(wrench_of(forces), 0.0, atol=1e-9)
    tips = HandModel().fingertip_positions(SPHERE_GRASP)[USED]
    for i in range(3):
        np.testing.assert_allclose(forces[3 * i : 3 * i + 3], 80.0 * (tips.mean(axis=0) - tips[i]), atol=1e-9)


def test_weight_compensation_pushes_against_gravity():
    g = np.array([0.0, -3.0, -9.0])
    controller = started(ProposedController, bare(nominal_object_mass=0.1, gravity=g))
    tau, _ = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    wrench = wrench_of(tip_forces(tau))
    np.testing.assert_allclose(wrench[:3], -0.1 * g, atol=1e-9)  # up: opposes the weight m̂_o g
    np.testing.assert_allclose(wrench[3:], 0.0, atol=1e-9)


def test_hand_gravity_compensation_and_parked_ring_finger():
    config = bare(hand_gravity_compensation=True, park_kp=0.3, park_kd=0.003)
    controller = started(ProposedController, config)
    q = SPHERE_GRASP.copy()
    q[RING] += 0.1
    qdot = np.zeros(16)
    qdot[RING] = 0.5
    tau, _ = controller.step(DT, q, qdot)
    gravity = HandModel().gravity_torques(q)
    np.testing.assert_allclose(tau[USED_JOINTS], gravity[USED_JOINTS], atol=1e-12)
    np.testing.assert_allclose(tau[RING], gravity[RING] - 0.3 * 0.1 - 0.003 * 0.5, atol=1e-12)


def test_an_unused_finger_parks_by_default_where_the_simulator_forms_the_grasp_with_the_ring():
    park = ControllerConfig().park_position
    for finger in FINGERS:
        np.testing.assert_array_equal(park[list(FINGER_JOINTS[finger])], PARKED_FINGER)


def test_off_commands_zero_and_still_tracks_the_frame():
    controller = ProposedController()
    tau, info = controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_array_equal(tau, 0.0)
    assert info.mode == Mode.OFF
    np.testing.assert_allclose(info.x, compute_frame(HandModel().fingertip_positions(SPHERE_GRASP)[USED]).x)


def test_leaving_off_needs_a_measurement_and_captures_x0():
    controller = ProposedController()
    ok, message = controller.set_mode(Mode.TRACK)
    assert not ok
    assert "joint state" in message
    assert controller.mode == Mode.OFF
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert controller.set_mode(Mode.HOLD)[0]
    x0 = compute_frame(HandModel().fingertip_positions(SPHERE_GRASP)[USED]).x
    np.testing.assert_allclose(controller.x_initial, x0)
    _, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(info.error, 0.0, atol=1e-12)
    assert not controller.set_mode(7)[0]


def test_hold_freezes_reference_at_current_frame_and_keeps_the_integral_unless_asked():
    """TRACK -> HOLD keeps ∫e (it carries (m - m̂)·g: dropping it would drop the object's weight in one tick)."""
    config = ControllerConfig(gains=PidGains(np.full(6, 100.0), np.full(6, 10.0), np.zeros(6)), **BIG_LIMIT)
    controller = started(ProposedController, config)
    q = SPHERE_GRASP.copy()
    q[1] += 0.05
    for k in range(1, 20):
        controller.step(k * DT, q, np.zeros(16))
    carried = controller._integral.copy()
    assert np.any(carried != 0.0)
    ok, message = controller.set_mode(Mode.HOLD)
    assert ok
    assert "integrator kept" in message
    np.testing.assert_array_equal(controller._integral, carried)
    assert controller.set_mode(Mode.HOLD, reset_integrator=True)[0]
    np.testing.assert_allclose(controller._integral, 0.0)
    _, info = controller.step(20 * DT, q, np.zeros(16))
    np.testing.assert_allclose(info.error, 0.0, atol=1e-12)
    np.testing.assert_allclose(info.reference_goal[:3], info.x[:3])


def test_reference_frames_ramp_and_no_derivative_kick():
    gains = PidGains(np.full(6, 100.0), np.zeros(6), np.full(6, 5.0))
    controller = started(ProposedController, bare(gains=gains))
    x0 = controller.x_initial.copy()
    tau_before, _ = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    result = controller.set_reference(Frame.INITIAL, [0.0, -0.01, 0.005], [0.0, 0.0, 0.3], duration=1.0)
    assert result.accepted, result.message
    np.testing.assert_allclose(result.reference_goal[:3], x0[:3] + np.array([0.0, -0.01, 0.005]))
    np.testing.assert_allclose(result.reference_goal[3:], wrap_angle(x0[3:] + np.array([0.0, 0.0, 0.3])))
    tau_after, info = controller.step(2 * DT, SPHERE_GRASP, np.zeros(16))
    # The ramp starts at rest: one tick later r has moved by ~h·(10 (T/T)³) and ṙ is tiny, no kick.
    assert np.max(np.abs(tau_after - tau_before)) < 1e-3
    assert np.max(np.abs(info.error)) < 1e-6
    for k in range(3, 400):
        _, info = controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(info.reference, result.reference_goal, atol=1e-12)
    relative = controller.set_reference(Frame.CURRENT, [0.0, 0.0, -0.005], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(relative.reference_goal[:3], result.reference_goal[:3] + np.array([0, 0, -0.005]))
    absolute = controller.set_reference(Frame.ABSOLUTE, x0[:3], x0[3:])
    np.testing.assert_allclose(absolute.reference_goal, x0)


def test_bad_references_are_refused_and_change_nothing():
    controller = ProposedController(ControllerConfig(max_translation=0.03, max_rotation=0.8))
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert "OFF" in controller.set_reference(Frame.INITIAL, [0, 0, 0.01], [0, 0, 0]).message
    controller.set_mode(Mode.TRACK)
    goal = controller.goal.copy()
    cases = [
        ([np.nan, 0, 0], [0, 0, 0], None, None, "NaN"),
        ([0, 0, 0.04], [0, 0, 0], None, None, "max_translation"),
        ([0, 0, 0], [0, 0, 0.9], None, None, "max_rotation"),
        ([0, 0, 0], [0, 0, 0], [-1, 0, 0, 0, 0, 0], None, ">= 0"),
        ([0, 0, 0], [0, 0, 0], None, np.inf, "duration"),
        ([0, 0, 0], [0, 0, 0], None, 1e4, "max_ramp_duration"),
        ([0, 0], [0, 0, 0], None, None, "translation"),
        ([0, 0, 0], [0, 0, 6.0], None, None, "max_rotation"),  # not wrapped to -0.28 first
        ([0, 0, 0], [0, 0, 0], [0.008] * 5 + [4e-322], None, "element missing"),  # short array, padded
        ([0, 0, 4e-322], [0, 0, 0], None, None, "element missing"),
        ([0, 0, 0], [0, 0, 0], [0.2] * 3 + [0.06] * 3, None, "exceeds max_translation"),
    ]
    for translation, rotation, tolerance, duration, text in cases:
        result = controller.set_reference(Frame.INITIAL, translation, rotation, tolerance=tolerance, duration=duration)
        assert not result.accepted
        assert text in result.message
        np.testing.assert_array_equal(result.reference_goal, goal)
        np.testing.assert_array_equal(controller.goal, goal)
    assert not controller.set_reference(9, [0, 0, 0], [0, 0, 0]).accepted
    beta_far = controller.set_reference(Frame.ABSOLUTE, controller.x_initial[:3], [0.0, 1.45, 0.0])
    assert not beta_far.accepted


def test_tolerances_zero_keep_current_and_positive_replace():
    controller = started(ProposedController, ControllerConfig(tolerance=np.full(6, 0.01)))
    kept = controller.set_reference(Frame.CURRENT, [0, 0, 0], [0, 0, 0], tolerance=np.zeros(6))
    np.testing.assert_allclose(kept.tolerance, 0.01)
    new = controller.set_reference(
        Frame.CURRENT, [0, 0, 0], [0, 0, 0], tolerance=[0.008, 0.008, 0.008, 0.06, 0.06, 0.06]
    )
    np.testing.assert_allclose(new.tolerance, [0.008] * 3 + [0.06] * 3)


def test_angle_errors_are_wrapped_near_pi():
    controller = started(ProposedController, bare())
    x0 = controller.x_initial
    target = x0[3:] + np.array([0.0, 0.0, 0.1])  # may cross ±π: the error must still be small
    controller.set_reference(Frame.ABSOLUTE, x0[:3], wrap_angle(target), duration=0.001)
    _, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(info.error[3:], [0.0, 0.0, -0.1], atol=1e-9)


def test_torque_limit_holds_and_saturation_is_reported():
    gains = PidGains(np.full(6, 1e5), np.zeros(6), np.zeros(6))
    controller = started(ProposedController, ControllerConfig(gains=gains, torque_limit=0.65))
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.02], [0.0, 0.0, 0.0], duration=0.001)
    q = SPHERE_GRASP.copy()
    for k in range(1, 5):
        tau, info = controller.step(k * DT, q, np.full(16, 3.0))
        assert np.max(np.abs(tau)) <= 0.65
        assert info.saturated
        assert info.saturated_joints == np.count_nonzero(np.abs(info.tau_unsaturated) > 0.65)
    np.testing.assert_allclose(tau, np.clip(info.tau_unsaturated, -0.65, 0.65))


def test_integrator_anti_windup_clamps_the_integral_term():
    gains = PidGains(np.zeros(6), np.full(6, 50.0), np.zeros(6))
    limit = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
    config = bare(gains=gains, integral_limit=limit, freeze_integrator_on_saturation=False)
    controller = started(ProposedController, config)
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.02], [0.0, 0.0, 0.2], duration=0.001)
    for k in range(1, 400):
        _, info = controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
    assert info.integrator_frozen
    np.testing.assert_allclose(np.abs(gains.ki * info.integrator)[[2, 5]], limit[[2, 5]])
    assert np.all(np.abs(gains.ki * info.integrator) <= limit + 1e-12)


def test_integrator_does_not_wind_up_while_saturated():
    gains = PidGains(np.full(6, 1e4), np.full(6, 50.0), np.zeros(6))
    controller = started(ProposedController, ControllerConfig(gains=gains))
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.02], [0.0, 0.0, 0.0], duration=0.001)
    _, first = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    assert first.saturated
    for k in range(2, 50):
        _, info = controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(info.integrator, first.integrator)  # held from the first saturated tick on


def test_tolerance_gates_integrator_and_dither():
    gains = PidGains(np.zeros(6), np.full(6, 10.0), np.zeros(6))
    config = bare(gains=gains, dither_enabled=True, tolerance=np.full(6, 0.01))
    controller = started(ProposedController, config)
    _, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    assert info.all_in_tolerance
    assert info.integrator_frozen
    assert not info.dither_active
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.03], [0.0, 0.0, 0.0], duration=0.001)
    _, info = controller.step(2 * DT, SPHERE_GRASP, np.zeros(16))
    assert not info.all_in_tolerance
    assert info.dither_active
    assert info.integrator[2] != 0.0


def test_a_zero_tolerance_means_no_band_on_that_axis_and_the_others_still_gate():
    """The paper's bands are on r_z and r_ψ only: [0, 0, 0.008, 0, 0, 0.06] must gate the integrator."""
    gains = PidGains(np.zeros(6), np.full(6, 10.0), np.zeros(6))
    config = bare(gains=gains, dither_enabled=True, tolerance=np.array([0, 0, 0.008, 0, 0, 0.06]))
    controller = started(ProposedController, config)
    q = SPHERE_GRASP.copy()
    q[1] += 0.02  # some error on the unbanded axes, none beyond the bands
    _, info = controller.step(DT, q, np.zeros(16))
    assert np.all(np.abs(info.error[[2, 5]]) <= [0.008, 0.06])
    assert np.any(np.abs(info.error[[0, 1, 3, 4]]) > 0.0)
    assert info.all_in_tolerance
    assert info.integrator_frozen
    assert not info.dither_active
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.03], [0.0, 0.0, 0.0], duration=0.001)
    _, info = controller.step(2 * DT, q, np.zeros(16))
    assert not info.all_in_tolerance  # outside the z band
    assert info.dither_active
    none = started(ProposedController, bare(gains=gains, dither_enabled=True))  # no band at all: never gated
    _, info = none.step(DT, SPHERE_GRASP, np.zeros(16))
    assert not info.all_in_tolerance
    assert info.dither_active


# The dither against the paper's literal table: test_dither_paper_table.py (not this module's constants).


def test_bad_measurements_raise_and_change_nothing():
    gains = PidGains(np.zeros(6), np.full(6, 10.0), np.zeros(6))
    controller = started(ProposedController, bare(gains=gains))
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.01], [0.0, 0.0, 0.0], duration=0.001)
    controller.step(DT, SPHERE_GRASP, np.zeros(16))
    state = (controller._time, controller._t_last, controller._integral.copy())
    bad_q = SPHERE_GRASP.copy()
    bad_q[4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        controller.step(2 * DT, bad_q, np.zeros(16))
    with pytest.raises(ValueError, match="shape"):
        controller.step(2 * DT, SPHERE_GRASP[:12], np.zeros(12))
    with pytest.raises(ValueError, match="t is"):
        controller.step(np.inf, SPHERE_GRASP, np.zeros(16))
    assert (controller._time, controller._t_last) == state[:2]
    np.testing.assert_array_equal(controller._integral, state[2])


def test_time_gaps_and_jumps_do_not_integrate():
    gains = PidGains(np.zeros(6), np.full(6, 10.0), np.zeros(6))
    controller = started(ProposedController, bare(gains=gains, max_dt=0.05))
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.01], [0.0, 0.0, 0.0], duration=0.001)
    _, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    before = info.integrator.copy()
    _, info = controller.step(5.0, SPHERE_GRASP, np.zeros(16))  # a 5 s gap
    assert info.dt == 0.0
    np.testing.assert_allclose(info.integrator, before)
    _, info = controller.step(1.0, SPHERE_GRASP, np.zeros(16))  # the clock went backwards
    assert info.dt == 0.0
    _, info = controller.step(1.0 + DT, SPHERE_GRASP, np.zeros(16))
    assert info.dt == pytest.approx(DT)


def test_conventional_attitude_term_has_zero_net_force():
    config = bare(gains=PidGains(np.array([0.0, 0, 0, 0.28, 0.28, 0.28]), np.zeros(6), np.zeros(6)), joint_damping=0.0)
    controller = started(ConventionalController, config)
    x0 = controller.x_initial
    controller.set_reference(Frame.INITIAL, [0, 0, 0], [0.1, -0.05, 0.2], duration=0.001)
    tau, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    wrench = wrench_of(tip_forces(tau))
    np.testing.assert_allclose(wrench[:3], 0.0, atol=1e-9)
    frame = compute_frame(HandModel().fingertip_positions(SPHERE_GRASP)[USED])
    desired = rotation_xyz(wrap_angle(x0[3:] + np.array([0.1, -0.05, 0.2])))
    expected = 0.14 * sum(np.cross(frame.rotation[:, c], desired[:, c]) for c in range(3))
    np.testing.assert_allclose(info.manipulation_wrench[3:], expected, atol=1e-12)
    # The attitude forces are the gradient of the potential: the tips' moment equals K_o Σ ρ_l × ρ_l^d.
    np.testing.assert_allclose(wrench[3:], expected, atol=1e-9)
    assert np.linalg.norm(expected) > 0.01


def test_conventional_position_spring_and_gain_matching():
    gains = PidGains(np.array([500.0, 500, 500, 0.28, 0.28, 0.28]), np.zeros(6), np.array([0.008] * 3 + [0.16] * 3))
    controller = started(ConventionalController, bare(gains=gains))
    assert controller.attitude_gain == pytest.approx(0.14)
    assert controller.joint_damping is None  # matched: the proposed law's derivative action
    controller.set_reference(Frame.INITIAL, [0.0, 0.002, -0.004], [0, 0, 0], duration=0.001)
    tau, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    wrench = wrench_of(tip_forces(tau))
    np.testing.assert_allclose(wrench[:3], 500.0 * np.array([0.0, 0.002, -0.004]), atol=1e-9)
    np.testing.assert_allclose(info.manipulation_wrench[:3], wrench[:3], atol=1e-9)
    qdot = np.zeros(16)
    qdot[USED_JOINTS] = 1.0
    tau_moving, _ = controller.step(2 * DT, SPHERE_GRASP, qdot)
    # The damping the joints feel equals the proposed law's for the same motion (gains matched).
    proposed = started(ProposedController, bare(gains=PidGains(np.zeros(6), np.zeros(6), gains.kd)))
    p_static, _ = proposed.step(DT, SPHERE_GRASP, np.zeros(16))
    p_moving, _ = proposed.step(2 * DT, SPHERE_GRASP, qdot)
    np.testing.assert_allclose(tau_moving - tau, p_moving - p_static, atol=1e-9)
    assert np.linalg.norm((tau_moving - tau)[USED_JOINTS]) > 1e-3
    joint = started(ConventionalController, bare(gains=gains, joint_damping=0.01))
    j_static, _ = joint.step(DT, SPHERE_GRASP, np.zeros(16))
    j_moving, _ = joint.step(2 * DT, SPHERE_GRASP, qdot)
    np.testing.assert_allclose(j_moving[USED_JOINTS] - j_static[USED_JOINTS], -0.01, atol=1e-9)


def test_make_controller_and_config_validation():
    assert isinstance(make_controller("proposed"), ProposedController)
    assert isinstance(make_controller("conventional"), ConventionalController)
    with pytest.raises(ValueError, match="unknown controller"):
        make_controller("pid")
    with pytest.raises(ValueError, match="fingers"):
        ControllerConfig(fingers=("index", "index", "thumb"))
    with pytest.raises(ValueError, match="torque_limit"):
        ControllerConfig(torque_limit=-1.0)
    with pytest.raises(ValueError, match="gravity"):
        ControllerConfig(gravity=np.array([0.0, np.nan, -9.81]))
    four = ProposedController(ControllerConfig(fingers=("index", "middle", "thumb", "ring")))
    tau, info = four.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert info.x.shape == (6,)
    np.testing.assert_array_equal(tau, 0.0)


class _BrokenGravityModel(HandModel):
    """Fault injection: a model whose gravity torques come out NaN (e.g. a numerical failure)."""

    def gravity_torques_from(self, kin, g):
        return np.full(16, np.nan)


def test_a_non_finite_torque_never_leaves_the_controller():
    gains = PidGains(np.full(6, 100.0), np.full(6, 10.0), np.zeros(6))
    controller = ProposedController(ControllerConfig(gains=gains), model=_BrokenGravityModel())
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    controller.set_mode(Mode.TRACK)
    controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.01], [0.0, 0.0, 0.0], duration=0.001)
    tau, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_array_equal(tau, 0.0)
    assert "non-finite" in info.fault
    np.testing.assert_array_equal(controller._integral, 0.0)


def test_singular_frame_switches_the_manipulation_wrench_off():
    # The example grasp has cos β ≈ 0.94: with min_cos_beta = 0.99 it counts as singular.
    controller = ProposedController(bare(min_cos_beta=0.99, internal_force_gain=80.0))
    _, info = controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert info.singular
    ok, message = controller.set_mode(Mode.TRACK)
    assert not ok
    assert "singular" in message
    regular = started(
        ProposedController, bare(internal_force_gain=80.0, gains=PidGains(np.full(6, 100.0), np.zeros(6), np.zeros(6)))
    )
    regular.config = regular.config.with_(min_cos_beta=0.99)
    regular.set_reference(Frame.INITIAL, [0.0, 0.0, 0.01], [0.0, 0.0, 0.0], duration=0.001)
    tau, info = regular.step(DT, SPHERE_GRASP, np.zeros(16))
    assert info.singular
    np.testing.assert_array_equal(info.manipulation_wrench, 0.0)
    np.testing.assert_allclose(wrench_of(tip_forces(tau)), 0.0, atol=1e-9)  # only the squeeze remains


def test_reference_set_in_hold_ramps_when_track_is_entered():
    controller = started(ProposedController, bare(), mode=Mode.HOLD)
    result = controller.set_reference(Frame.INITIAL, [0.0, 0.0, 0.01], [0.0, 0.0, 0.0], duration=0.3)
    assert result.accepted
    assert "TRACK" in result.message
    _, info = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    np.testing.assert_allclose(info.reference, controller.x_initial, atol=1e-12)  # HOLD: not moving yet
    assert controller.set_mode(Mode.TRACK)[0]
    references = [controller.step(k * DT, SPHERE_GRASP, np.zeros(16))[1].reference[2] for k in range(2, 200)]
    assert references[0] == pytest.approx(controller.x_initial[2], abs=1e-6)
    # references[i] is 0.003 (i + 1) s into the ramp: half-way at i = 49 (0.15 s of 0.3 s).
    assert references[49] == pytest.approx(controller.x_initial[2] + 0.005, abs=1e-9)
    assert references[-1] == pytest.approx(result.reference_goal[2], abs=1e-12)


def test_virtual_frame_of_joints_is_what_the_controller_sees():
    from blindgrasp_controller.law import virtual_frame_of_joints

    q = SPHERE_GRASP + 0.01
    _, info = ProposedController().step(0.0, q, np.zeros(16))
    np.testing.assert_allclose(virtual_frame_of_joints(q), info.x, atol=1e-15)


@pytest.mark.parametrize("controller_cls", [ProposedController, ConventionalController])
def test_null_space_posture_moves_joints_without_tip_force(controller_cls):
    config = bare(null_space_stiffness=0.2, null_space_damping=0.01)
    controller = started(controller_cls, config, mode=Mode.HOLD)  # posture := SPHERE_GRASP
    bent = SPHERE_GRASP.copy()
    bent[USED_JOINTS] += np.linspace(-0.05, 0.05, 12)
    qdot = np.zeros(16)
    qdot[USED_JOINTS] = np.linspace(0.3, -0.2, 12)
    tau, _ = controller.step(DT, bent, qdot)
    jac = HandModel().jacobians(bent)
    for i, f in enumerate(USED):
        tau_f = tau[USED_JOINTS[4 * i : 4 * i + 4]]
        assert np.linalg.norm(tau_f) > 1e-4  # there is a posture torque ...
        np.testing.assert_allclose(jac[f] @ tau_f, 0.0, atol=1e-12)  # ... in the null space of Ĵᵀ: no tip force
    # Restoring: the torque does negative work against the posture error's null-space part.
    assert tau[USED_JOINTS] @ (bent - SPHERE_GRASP)[USED_JOINTS] < 0.0
    # Off by default: the paper's law, to the last bit.
    plain = started(controller_cls, bare(), mode=Mode.HOLD)
    assert not np.any(plain.step(DT, bent, qdot)[0])
    with pytest.raises(ValueError, match="null_space_stiffness"):
        bare(null_space_stiffness=-1.0)


def test_null_space_posture_is_taken_on_entering_hold():
    controller = started(ProposedController, bare(null_space_stiffness=0.2), mode=Mode.HOLD)
    moved = SPHERE_GRASP.copy()
    moved[USED_JOINTS] += 0.03
    tau, _ = controller.step(DT, moved, np.zeros(16))
    assert np.linalg.norm(tau) > 1e-4
    assert controller.set_mode(Mode.HOLD)[0]  # HOLD again: the current posture is the new one
    tau, _ = controller.step(2 * DT, moved, np.zeros(16))
    np.testing.assert_allclose(tau, 0.0, atol=1e-12)


def collinear_model(offset: float) -> HandModel:
    """A model whose thumb point lies `offset` [m] off the line through the index and middle points."""
    base = HandModel()
    kin = base.forward(SPHERE_GRASP)
    p1, p2 = kin.tip_points[0], kin.tip_points[1]
    normal = np.cross(p2 - p1, kin.tip_points[3] - p1)
    normal /= np.linalg.norm(normal)
    wanted = p1 + 0.5 * (p2 - p1) + offset * normal
    tip_points = np.zeros((4, 3))
    tip_points[3] = kin.tip_rotations[3].T @ (wanted - kin.tip_frames[3])
    return HandModel(tip_points=tip_points)


def test_a_nearly_collinear_grasp_switches_the_manipulation_off_before_forces_blow_up():
    gains = PidGains(np.array([500.0] * 3 + [0.28] * 3), np.zeros(6), np.zeros(6))
    forces = {}
    for offset in (1e-2, 1e-5):
        controller = ProposedController(ControllerConfig(gains=gains, nominal_object_mass=0.1), collinear_model(offset))
        controller.step(0.0, SPHERE_GRASP, np.zeros(16))
        assert controller.set_mode(Mode.TRACK)[0]
        assert controller.set_reference(Frame.INITIAL, [0, 0, 0], [0, 0, 0.2], duration=0.001).accepted
        for k in (1, 2):
            _, info = controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
        forces[offset] = info
    assert not forces[1e-2].ill_conditioned
    assert np.any(forces[1e-2].manipulation_wrench != 0.0)
    ill = forces[1e-5]
    assert ill.ill_conditioned
    np.testing.assert_array_equal(ill.manipulation_wrench, 0.0)
    assert np.all(np.abs(ill.tau_unsaturated) < 1.0)  # only the squeeze and gravity: no 1/offset forces


def test_set_reference_refuses_a_goal_the_fingers_cannot_reach_and_says_why():
    controller = started(ProposedController, ControllerConfig(**BIG_LIMIT, check_reach=True), mode=Mode.HOLD)
    goal = controller.goal.copy()
    near = controller.set_reference(Frame.INITIAL, [0, 0, 0.005], [0, 0, 0.05])
    assert near.accepted, near.message
    far = controller.set_reference(Frame.INITIAL, [0, 0, 0.049], [0, 0, 0.0])
    assert not far.accepted
    assert "not reachable from this grasp" in far.message
    assert "joint" in far.message or "cannot reach" in far.message
    np.testing.assert_array_equal(controller.goal, near.reference_goal)  # the refusal changed nothing
    assert not np.array_equal(controller.goal, goal)
    lenient = started(
        ProposedController, ControllerConfig(**BIG_LIMIT, check_reach=True, allow_unreachable=True), mode=Mode.HOLD
    )
    taken = lenient.set_reference(Frame.INITIAL, [0, 0, 0.049], [0, 0, 0.0])
    assert taken.accepted
    assert "WARNING: not reachable" in taken.message


def test_the_reach_check_goes_the_short_way_round_across_the_angle_wrap():
    """A frame at γ ≈ π turning by +0.05 reaches a wrapped goal ≈ −π + 0.05: no 2π detour."""
    from blindgrasp_controller.law.reach import check_motion

    model = HandModel()
    x = compute_frame(model.fingertip_positions(SPHERE_GRASP)[USED]).x
    x_from = x.copy()
    x_from[5] = np.pi - 0.02
    goal = x_from.copy()
    goal[5] = wrap_angle(goal[5] + 0.05)
    assert goal[5] < 0.0
    short = check_motion(model, SPHERE_GRASP, ("index", "middle", "thumb"), x_from, goal, margin=0.0)
    direct = check_motion(
        model, SPHERE_GRASP, ("index", "middle", "thumb"), x_from, x_from + np.array([0, 0, 0, 0, 0, 0.05]), margin=0.0
    )
    assert short.margin == pytest.approx(direct.margin, abs=1e-9)


def test_the_gate_closes_deep_inside_the_band_and_opens_only_outside_it():
    gains = PidGains(np.zeros(6), np.full(6, 10.0), np.zeros(6))
    config = bare(gains=gains, tolerance=np.full(6, 0.01), gating_fraction=0.5)
    controller = started(ProposedController, config)
    states = []
    for k, offset in enumerate([0.007, 0.004, 0.007, 0.012, 0.007], start=1):
        controller.set_reference(Frame.INITIAL, [0.0, 0.0, offset], [0.0, 0.0, 0.0], duration=0.001)
        _, info = controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
        states.append((info.all_in_tolerance, info.integrator_frozen))
    # 7 mm: in the band, not deep enough; 4 mm: gate closes; 7 mm again: stays closed; 12 mm: opens; 7 mm: open.
    assert states == [(True, False), (True, True), (True, True), (False, False), (True, False)]


@pytest.mark.parametrize("controller_cls", [ProposedController, ConventionalController])
def test_step_info_reports_the_tip_points_and_the_forces_the_torques_apply(controller_cls):
    gains = PidGains(np.array([500, 400, 300, 0.3, 0.2, 0.1]), np.zeros(6), np.array([5, 5, 5, 0.01, 0.01, 0.01]))
    controller = started(controller_cls, bare(gains=gains, internal_force_gain=60.0, nominal_object_mass=0.1))
    assert controller.set_reference(Frame.INITIAL, [0.004, -0.002, 0.003], [0.05, -0.03, 0.02], duration=0.001).accepted
    qdot = np.linspace(-0.2, 0.2, 16)
    tau, info = controller.step(DT, SPHERE_GRASP, qdot)
    np.testing.assert_allclose(info.tips, HandModel().fingertip_positions(SPHERE_GRASP)[USED], atol=1e-12)
    np.testing.assert_allclose(info.tip_forces.reshape(-1), tip_forces(tau), atol=1e-9)
    assert np.abs(info.tip_forces).max() > 0.1  # not a zero placeholder
    _, off = controller_cls(bare()).step(0.0, SPHERE_GRASP, np.zeros(16))
    assert off.tips.shape == (3, 3)
    np.testing.assert_array_equal(off.tip_forces, 0.0)  # OFF commands nothing


def test_the_friction_aware_squeeze_keeps_every_tip_inside_its_cone():
    from blindgrasp_controller.law.controller import squeeze_factor

    tips = HandModel().fingertip_positions(SPHERE_GRASP)[USED]
    centroid = tips.mean(axis=0)
    k_f, mu = 80.0, 0.5
    squeeze = k_f * (centroid - tips)
    assert squeeze_factor(tips, centroid, np.zeros(9), k_f, mu) == 1.0  # the squeeze alone is inside every cone
    rng = np.random.default_rng(2)
    for _ in range(20):
        manipulation = rng.normal(scale=3.0, size=9)
        s = squeeze_factor(tips, centroid, manipulation, k_f, mu)
        assert s >= 1.0
        total = (s * squeeze).reshape(-1, 3) + manipulation.reshape(-1, 3)
        n = (centroid - tips) / np.linalg.norm(centroid - tips, axis=1)[:, None]
        normal = np.einsum("ij,ij->i", total, n)
        tangential = np.linalg.norm(total - normal[:, None] * n, axis=1)
        assert np.all(tangential <= mu * normal + 1e-9)
        if s > 1.0:  # and no more than needed: one tip sits on its cone's edge
            assert np.min(mu * normal - tangential) == pytest.approx(0.0, abs=1e-9)


# ---- crossing_reset: the integral wound up through static friction is dropped where the error first crosses zero

TURN = 0.2  # commanded yaw [rad]


class FrameProbe:
    """x of joint angles as the test's controllers see it: γ_a from the grasp's frame (attitude_frame grasp)."""

    def __init__(self) -> None:
        self.law = ProposedController(ControllerConfig(attitude_frame="grasp"))
        self.t = 0.0
        self.x(SPHERE_GRASP)  # R_0 is the frame at the grasp: x(SPHERE_GRASP) has γ_a = 0

    def x(self, q: np.ndarray) -> np.ndarray:
        self.t += DT
        return self.law.step(self.t, q, np.zeros(16))[1].x


def frame_moved(delta: np.ndarray) -> np.ndarray:
    """Joint angles whose virtual frame is x(SPHERE_GRASP) + delta (Newton steps on the frame's Jacobian)."""
    probe = FrameProbe()
    goal = probe.x(SPHERE_GRASP) + delta
    q = SPHERE_GRASP.copy()
    for _ in range(8):
        x = probe.x(q)
        jac = np.empty((6, 16))
        for j in range(16):
            dq = np.zeros(16)
            dq[j] = 1e-6
            jac[:, j] = (probe.x(q + dq) - x) / 1e-6
        q = q + np.linalg.lstsq(jac, goal - x, rcond=None)[0]
    np.testing.assert_allclose(probe.x(q), goal, atol=1e-9)
    return q


def crossing_controller(reset: float, tolerance: float = 0.02) -> ProposedController:
    """Only the integral acts (K_i 1 on every axis), no torque limit, a band on every axis."""
    config = bare(
        torque_limit=np.full(16, 1e6),
        gains=PidGains(np.zeros(6), np.ones(6), np.zeros(6)),
        integral_limit=np.full(6, 1e6),
        tolerance=np.full(6, tolerance),
        tolerance_gating=False,
        attitude_frame="grasp",
        crossing_reset=np.array([0.0, 0.0, 0.0, 0.0, 0.0, reset]),
    )
    law = ProposedController(config)
    law.step(0.0, SPHERE_GRASP, np.zeros(16))
    ok, message = law.set_mode(Mode.TRACK)
    assert ok, message
    law.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, TURN], duration=0.001)
    return law


def integrals(law: ProposedController, q: np.ndarray, start: int, ticks: int) -> list[np.ndarray]:
    """The integral after each of ``ticks`` steps at joint angles q, from tick ``start``."""
    return [law.step((start + k) * DT, q, np.zeros(16))[1].integrator.copy() for k in range(ticks)]


BEYOND = frame_moved(np.array([0.0, 0.0, 0.0, 0.0, 0.0, TURN + 0.05]))  # 0.05 rad past the goal
SHORT = frame_moved(np.array([0.0, 0.0, 0.0, 0.0, 0.0, TURN - 0.05]))  # 0.05 rad short of it


@pytest.mark.parametrize("fraction", [1.0, 0.5])
def test_the_first_crossing_drops_the_fraction_of_the_wound_up_integral(fraction):
    law = crossing_controller(fraction)
    wound = integrals(law, SPHERE_GRASP, 1, 200)[-1]  # stuck at the start: e = -0.2, ∫e winds down
    assert wound[5] == pytest.approx(-TURN * 200 * DT, rel=0.02)
    after = integrals(law, BEYOND, 201, 1)[0]  # the frame is past the goal: e = +0.05 while -K_i ∫e still pushes on
    assert after[5] == pytest.approx((1.0 - fraction) * wound[5] + 0.05 * DT, abs=1e-9)  # then this tick's e dt
    np.testing.assert_allclose(after[:5], wound[:5], atol=0.05 * DT)  # the other axes are not touched
    # Once per reference: the next crossings integrate as the paper's law does.
    again = integrals(law, SHORT, 202, 1)[0]
    assert again[5] == pytest.approx(after[5] - 0.05 * DT, abs=1e-9)
    back = integrals(law, BEYOND, 203, 1)[0]
    assert back[5] == pytest.approx(again[5] + 0.05 * DT, abs=1e-9)


def test_off_by_default_and_the_paper_keeps_the_wound_up_integral():
    law = crossing_controller(0.0)
    wound = integrals(law, SPHERE_GRASP, 1, 200)[-1]
    after = integrals(law, BEYOND, 201, 1)[0]
    assert after[5] == pytest.approx(wound[5] + 0.05 * DT, abs=1e-9)


def test_an_error_that_never_left_its_band_keeps_its_integral():
    law = crossing_controller(1.0, tolerance=0.5)  # the 0.2 rad turn is inside a 0.5 rad band
    wound = integrals(law, SPHERE_GRASP, 1, 200)[-1]
    after = integrals(law, BEYOND, 201, 1)[0]
    assert after[5] == pytest.approx(wound[5] + 0.05 * DT, abs=1e-9)


def test_a_crossing_the_integral_does_not_push_through_keeps_it():
    """Crossing the goal with -K_i ∫e pulling back toward it (e.g. a disturbance pushed the frame over)."""
    law = crossing_controller(1.0)
    integrals(law, SPHERE_GRASP, 1, 200)
    law._integral[5] = 0.3  # the integral on the far side of zero: it pulls the frame back
    integral = integrals(law, BEYOND, 201, 1)[0]  # e goes -0.2 -> +0.05
    assert integral[5] == pytest.approx(0.3 + 0.05 * DT, abs=1e-9)


def test_a_new_reference_arms_the_reset_again():
    law = crossing_controller(1.0)
    integrals(law, SPHERE_GRASP, 1, 200)
    assert integrals(law, BEYOND, 201, 1)[0][5] == pytest.approx(0.05 * DT, abs=1e-9)  # reset, then this tick's e dt
    law.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, 2 * TURN + 0.1], duration=0.001)
    wound = integrals(law, BEYOND, 202, 100)[-1]  # 0.25 rad short of the new goal
    assert wound[5] < -0.04
    past = frame_moved(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 2 * TURN + 0.15]))
    assert integrals(law, past, 302, 1)[0][5] == pytest.approx(0.05 * DT, abs=1e-6)


@pytest.mark.parametrize("bad", [[0.0] * 5, [0, 0, 0, 0, 0, 1.5], [0, 0, 0, 0, 0, -0.1]])
def test_crossing_reset_must_be_six_fractions(bad):
    with pytest.raises(ValueError, match="crossing_reset"):
        ControllerConfig(crossing_reset=np.array(bad, dtype=float))


def test_the_baseline_takes_the_same_configuration_and_has_no_integral_to_reset():
    """The best-known configuration sets crossing_reset for both laws (the sweep runs it on the baseline)."""
    config = ControllerConfig(crossing_reset=np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]), tolerance=np.full(6, 0.02))
    law = ConventionalController(config)
    law.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert law.set_mode(Mode.TRACK)[0]
    law.set_reference(Frame.INITIAL, [0.0, 0.0, 0.0], [0.0, 0.0, TURN], duration=0.001)
    for k, q in enumerate([SPHERE_GRASP] * 5 + [BEYOND] * 5, start=1):
        tau, info = law.step(k * DT, q, np.zeros(16))
        assert np.all(np.isfinite(tau))
    assert info.error[5] == pytest.approx(0.05, abs=1e-9)
    np.testing.assert_array_equal(info.integrator, np.zeros(6))
