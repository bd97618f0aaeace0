"""Task-frame sources: the object-pose estimator against known trajectories, contacts, fallbacks, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.timing import CONTROL_PERIOD
from allegro_description.transforms import euler_xyz_angles
from blindgrasp_controller.grasps import SPHERE_GRASP
from blindgrasp_controller.hand_model import HandModel
from blindgrasp_controller.law import ControllerConfig, ConventionalController, Mode, PidGains, ProposedController
from blindgrasp_controller.law.frame import wrap_angle
from blindgrasp_controller.law.task_frame import (
    ObjectPoseEstimator,
    contact_arrays,
    quaternion_matrix,
    rotation_exp,
    rotation_log,
)

DT = CONTROL_PERIOD
USED = [0, 1, 3]


def rz(angle: float) -> np.ndarray:
    return rotation_exp(np.array([0.0, 0.0, angle]))


def quaternion(r: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix (for well-conditioned test rotations)."""
    w = np.sqrt(max(1.0 + np.trace(r), 1e-12)) / 2.0
    return np.array([(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w])


def test_rotation_helpers_invert_each_other_and_match_quaternions():
    rng = np.random.default_rng(1)
    for _ in range(50):
        v = rng.normal(size=3) * rng.uniform(0.0, 3.0)
        r = rotation_exp(v)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(rotation_exp(rotation_log(r)), r, atol=1e-9)
        np.testing.assert_allclose(quaternion_matrix(quaternion(r)), r, atol=1e-9)
    near_pi = rotation_exp([0.0, 0.0, np.pi - 1e-8])
    np.testing.assert_allclose(rotation_exp(rotation_log(near_pi)), near_pi, atol=1e-7)


class Trajectory:
    """A hand frame turning at `hand_rate` about z and an object turning at `object_rate` (rolling)."""

    def __init__(self, hand_rate: float, object_rate: float) -> None:
        self.hand_rate, self.object_rate = hand_rate, object_rate
        self.p0 = np.array([0.02, 0.03, 0.10])
        self.v = np.array([0.0, 0.0, 0.01])
        self.object_offset = np.array([0.005, -0.004, 0.002])  # object centre from p_a at t = 0
        self.r_object0 = rotation_exp(np.array([0.3, -0.2, 1.0]))  # the object's frame: anything

    def hand(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.p0 + self.v * t, rz(self.hand_rate * t)

    def object(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        turn = rz(self.object_rate * t)
        return self.p0 + self.v * t + turn @ self.object_offset, turn @ self.r_object0

    def tracked(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The body-fixed frame that coincided with the hand frame at t = 0, as the object moves it."""
        p_o0, r_o0 = self.object(0.0)
        point, frame = r_o0.T @ (self.p0 - p_o0), r_o0.T @ np.eye(3)
        p_o, r_o = self.object(t)
        return p_o + r_o @ point, r_o @ frame


def run(
    traj: Trajectory,
    latency: float,
    period: float,
    correction_time: float,
    end: float = 1.0,
    *,
    learn_rolling: bool = True,
    noise: float = 0.0,
    est: ObjectPoseEstimator | None = None,
):
    """Feed the estimator as the controller does; returns (t, estimate, truth) per control cycle."""
    est = est or ObjectPoseEstimator(timeout=0.2, correction_time=correction_time, learn_rolling=learn_rolling)
    rng = np.random.default_rng(7)
    out = []
    next_sample, queue = 0.0, []
    for k in range(int(end / DT)):
        t = k * DT
        while next_sample <= t + 1e-12:  # measured at next_sample, delivered `latency` later
            queue.append(next_sample)
            next_sample += period
        for stamp in [s for s in queue if s + latency <= t + 1e-12]:
            p, r = traj.object(stamp)
            r = rotation_exp(rng.normal(size=3) * noise) @ r
            assert est.offer(stamp, p, quaternion(r)) == ""
            queue.remove(stamp)
        p_a, r_a = traj.hand(t)
        estimate = est.update(t, p_a, r_a, DT)
        out.append((t, estimate, traj.tracked(t)))
    return out


def test_a_rigidly_held_object_is_tracked_exactly_despite_latency():
    """Object and hand turn together: pairing each late sample with the hand at its own stamp is exact."""
    traj = Trajectory(hand_rate=0.6, object_rate=0.6)
    results = run(traj, latency=0.03, period=1 / 30, correction_time=0.0)
    tracked = [(e, truth) for _, e, truth in results if e is not None]
    assert len(tracked) > 300
    for estimate, (p, r) in tracked:
        np.testing.assert_allclose(estimate.position, p, atol=1e-9)
        np.testing.assert_allclose(estimate.rotation, r, atol=1e-9)
        np.testing.assert_allclose(estimate.x[3:], euler_xyz_angles(r), atol=1e-9)


def test_a_rolling_object_is_followed_within_what_one_period_and_the_latency_explain():
    traj = Trajectory(hand_rate=0.3, object_rate=0.6)  # the object turns twice as far as the tips
    results = run(traj, latency=0.03, period=1 / 30, correction_time=0.0)
    errors = [np.linalg.norm(rotation_log(e.rotation.T @ r)) for t, e, (_, r) in results if e is not None and t > 0.1]
    bound = (0.6 - 0.3) * (1 / 30 + 0.03 + DT)
    assert max(errors) <= bound
    # The fingertip frame alone is 0.3 rad off after 1 s: the estimate is 15 x closer.
    assert max(errors) < 0.3 / 15
    # Blending (τ = 0.1 s) trades a lag for smoothness, still far closer than the fingertips.
    blended = run(traj, latency=0.03, period=1 / 30, correction_time=0.1)
    final_error = np.linalg.norm(rotation_log(blended[-1][1].rotation.T @ blended[-1][2][1]))
    assert final_error < 0.06


def test_the_rolling_is_learned_so_a_slow_blend_does_not_lag():
    """The object turns twice as fast as the tips: b -> 1, and the blended estimate keeps up with it."""
    traj = Trajectory(hand_rate=0.3, object_rate=0.6)
    learned = ObjectPoseEstimator(timeout=0.2, correction_time=0.3)
    results = run(traj, latency=0.03, period=1 / 30, correction_time=0.3, end=2.0, est=learned)
    assert abs(learned.rolling - 1.0) < 0.05
    assert results[-1][1].rolling == learned.rolling
    final = np.linalg.norm(rotation_log(results[-1][1].rotation.T @ results[-1][2][1]))
    rigid = run(traj, latency=0.03, period=1 / 30, correction_time=0.3, end=2.0, learn_rolling=False)
    final_rigid = np.linalg.norm(rotation_log(rigid[-1][1].rotation.T @ rigid[-1][2][1]))
    # Rigid propagation lags by about the relative rate x the blend's time constant (0.3 x 0.3 rad).
    assert final_rigid > 0.06
    assert final < 0.005


def test_tips_sliding_over_a_still_object_are_learned_as_b_minus_one_so_x_does_not_lag():
    """The tips turn, the object does not (they slide over its faces): b -> -1, x stays on the object."""
    traj = Trajectory(hand_rate=0.3, object_rate=0.0)
    sliding = ObjectPoseEstimator(timeout=0.2, correction_time=0.3)
    results = run(traj, latency=0.03, period=1 / 30, correction_time=0.3, end=3.0, est=sliding)
    assert abs(sliding.rolling + 1.0) < 0.05
    final = np.linalg.norm(rotation_log(results[-1][1].rotation.T @ results[-1][2][1]))
    # At b = -0.5 the propagation moved x half the tips' turn and the blend pulled it back: a lag
    # of about 0.5 x 0.3 rad/s x 0.3 s.
    assert final < 0.01


def test_the_rolling_learned_from_noisy_samples_stays_near_the_truth_and_a_still_hand_teaches_nothing():
    noisy = ObjectPoseEstimator(timeout=0.2, correction_time=0.3)
    run(Trajectory(hand_rate=0.3, object_rate=0.45), latency=0.03, period=1 / 30, correction_time=0.3,
        end=3.0, noise=0.01, est=noisy)  # fmt: skip
    assert abs(noisy.rolling - 0.5) < 0.15
    still = ObjectPoseEstimator(timeout=0.2, correction_time=0.3)
    run(Trajectory(hand_rate=0.0, object_rate=0.0), latency=0.03, period=1 / 30, correction_time=0.3,
        end=2.0, noise=0.01, est=still)  # fmt: skip
    assert still.rolling == 0.0  # no turn of the tips, no regressor: noise alone never moves b


def test_a_stale_stream_falls_back_to_the_fingertips_without_a_jump_and_comes_back():
    traj = Trajectory(hand_rate=0.3, object_rate=0.6)
    est = ObjectPoseEstimator(timeout=0.2, correction_time=0.05)
    previous = None
    fresh_flags = []
    for k in range(int(1.5 / DT)):
        t = k * DT
        streaming = t < 0.5 or t > 1.0
        if streaming and k % 10 == 0:
            p, r = traj.object(t)
            est.offer(t, p, quaternion(r))
        estimate = est.update(t, *traj.hand(t), DT)
        if estimate is None:
            continue
        fresh_flags.append((t, estimate.fresh))
        if previous is not None:  # tick to tick: the object's motion plus at most the correction rate
            step = np.linalg.norm(rotation_log(previous.rotation.T @ estimate.rotation))
            assert step <= (0.6 + 1.0) * DT + 1e-9, f"x jumped by {step} rad at t = {t:.3f}"
        previous = estimate
    stale = [t for t, fresh in fresh_flags if not fresh]
    assert stale, "the estimate must report the stale stream"
    last_sample = max(k * DT for k in range(0, int(0.5 / DT) + 1, 10) if k * DT < 0.5)
    assert last_sample + 0.2 < min(stale) <= last_sample + 0.2 + DT + 1e-9  # stale exactly after the timeout
    assert max(stale) < 1.02  # fresh again with the first sample after the outage (t = 1.02 s)
    assert fresh_flags[-1][1]


@pytest.mark.parametrize(
    ("stamp", "position", "quat", "text"),
    [
        (0.1, [np.nan, 0, 0], [0, 0, 0, 1], "NaN"),
        (0.1, [0, 0, 0], [0, 0, 0, 1.2], "norm"),
        (0.1, [0, 0], [0, 0, 0, 1], "3-vector"),
        (5.0, [0, 0, 0], [0, 0, 0, 1], "future"),
    ],
)
def test_bad_poses_are_refused_counted_and_change_nothing(stamp, position, quat, text):
    est = ObjectPoseEstimator()
    est.update(0.3, np.zeros(3), np.eye(3), DT)
    assert text in est.offer(stamp, np.array(position, dtype=float), np.array(quat, dtype=float))
    assert est.refused == 1
    assert est.update(0.303, np.zeros(3), np.eye(3), DT) is None  # nothing was taken
    assert est.offer(0.2, np.zeros(3), np.array([0, 0, 0, 1.0])) == ""
    assert "older than the previous" in est.offer(0.1, np.zeros(3), np.array([0, 0, 0, 1.0]))


def test_contact_readings_become_finger_ordered_arrays_or_a_reason():
    points, valid, reason = contact_arrays([("thumb", True, (0.0, 0.0, 0.01)), ("index", False, (0.001, 0.0, 0.0))])
    assert reason == ""
    np.testing.assert_array_equal(valid, [False, False, False, True])
    np.testing.assert_allclose(points[3], [0.0, 0.0, 0.01])
    np.testing.assert_allclose(points[0], [0.001, 0.0, 0.0])
    assert "unknown finger 'pinky'" in contact_arrays([("pinky", True, (0.0, 0.0, 0.0))])[2]
    assert "listed twice" in contact_arrays([("index", False, (0, 0, 0)), ("index", True, (0, 0, 0))])[2]


# ------------------------------------------------------------------------------------ the law


def config(**changes: object) -> ControllerConfig:
    gains = PidGains(np.array([500.0] * 3 + [0.28] * 3), np.zeros(6), np.array([0.008] * 3 + [0.16] * 3))
    return ControllerConfig(gains=gains, **changes)  # type: ignore[arg-type]


def hold(controller_cls: type, cfg: ControllerConfig) -> ProposedController:
    controller = controller_cls(cfg)
    controller.step(0.0, SPHERE_GRASP, np.zeros(16))
    assert controller.set_mode(Mode.HOLD)[0]
    return controller


def frame_pose(q: np.ndarray = SPHERE_GRASP) -> tuple[np.ndarray, np.ndarray]:
    from blindgrasp_controller.law import compute_frame

    frame = compute_frame(HandModel().fingertip_positions(q)[USED])
    return frame.centroid, frame.rotation


def test_object_pose_drives_the_error_and_switching_back_is_bumpless():
    controller = hold(ProposedController, config(task_frame="object_pose", pose_correction_time=0.0))
    p_a, r_a = frame_pose()
    r_object0 = rotation_exp(np.array([0.4, 0.1, -0.7]))
    t = 0.0
    info = None
    for k in range(1, 200):
        t = k * DT
        turn = rz(0.1) if t > 0.2 else np.eye(3)  # the object turns 0.1 rad about the frame's z, the tips do not
        if k % 10 == 0:
            assert (
                controller.offer_object_pose(t, p_a + np.array([0.004, 0.0, 0.0]), quaternion(turn @ r_object0)) == ""
            )
        _, info = controller.step(t, SPHERE_GRASP, np.zeros(16))
    assert info.task_frame == "object_pose"
    x_ft = np.concatenate([p_a, euler_xyz_angles(r_a)])
    expected = euler_xyz_angles(rz(0.1) @ r_a)  # the frame that coincided with the virtual frame, turned
    np.testing.assert_allclose(info.x[3:], expected, atol=1e-6)
    assert abs(info.error[5] - 0.1) < 0.02 or abs(np.linalg.norm(info.error[3:]) - 0.1) < 0.02
    assert np.linalg.norm(info.x[3:] - x_ft[3:]) > 0.05
    # task_frame back to fingertips in HOLD: x jumps by the object's turn, e does not.
    before = info.error.copy()
    controller.config = controller.config.with_(task_frame="fingertips")
    _, after = controller.step(t + DT, SPHERE_GRASP, np.zeros(16))
    assert after.task_frame == "fingertips"
    np.testing.assert_allclose(after.error, before, atol=1e-6)
    assert controller.reanchored == 1


def test_a_stopped_pose_stream_mid_hold_falls_back_without_a_jump_in_the_command():
    controller = hold(ProposedController, config(task_frame="object_pose", object_pose_timeout=0.1))
    p_a, _ = frame_pose()
    taus, sources = [], []
    for k in range(1, 150):
        t = k * DT
        if k % 10 == 0 and t < 0.2:
            controller.offer_object_pose(t, p_a, np.array([0.0, 0.0, 0.0, 1.0]))
        tau, info = controller.step(t, SPHERE_GRASP, np.zeros(16))
        taus.append(tau)
        sources.append(info.task_frame)
    assert "object_pose" in sources
    assert sources[-1] == "fingertips"
    assert np.max(np.abs(np.diff(np.array(taus), axis=0))) < 1e-6  # static hand: the command never moved


def test_contact_points_replace_the_tip_points_and_their_loss_is_bumpless():
    controller = hold(ProposedController, config(task_frame="contacts"))
    model = HandModel()
    kin = model.forward(SPHERE_GRASP)
    p_a, _ = frame_pose()
    # Contacts on each tip's surface toward the tip centroid, in the fingertip frames.
    points = np.zeros((4, 3))
    for f in USED:
        direction = p_a - kin.tip_frames[f]
        points[f] = kin.tip_rotations[f].T @ (0.012 * direction / np.linalg.norm(direction))
    valid = np.array([True, True, False, True])
    assert controller.offer_contacts(DT, points, valid) == ""
    _, with_contacts = controller.step(DT, SPHERE_GRASP, np.zeros(16))
    assert with_contacts.task_frame == "contacts"
    palm_points = np.array([kin.tip_frames[f] + kin.tip_rotations[f] @ points[f] for f in USED])
    np.testing.assert_allclose(with_contacts.x[:3], palm_points.mean(axis=0), atol=1e-12)
    assert np.linalg.norm(with_contacts.x[:3] - p_a) > 1e-3
    np.testing.assert_allclose(with_contacts.error, 0.0, atol=1e-9)  # re-anchored on the switch
    # The contacts go stale: back to the tip points, e continuous.
    _, lost = controller.step(DT + 0.1, SPHERE_GRASP, np.zeros(16))
    assert lost.task_frame == "fingertips"
    np.testing.assert_allclose(lost.error, with_contacts.error, atol=1e-9)
    assert "lies more than" in controller.offer_contacts(0.2, np.full((4, 3), 0.2), valid)
    assert controller.contacts_refused == 1


def test_the_baseline_refuses_the_object_pose_frame():
    with pytest.raises(ValueError, match="object_pose needs proposed"):
        ConventionalController(config(task_frame="object_pose"))
    with pytest.raises(ValueError, match="task_frame must be one of"):
        config(task_frame="vision")


def test_a_flickering_contact_neither_switches_the_source_nor_moves_the_reference():
    """A reading that drops a finger every other cycle (force near the threshold) is held, not a loss."""
    controller = hold(ProposedController, config(task_frame="contacts"))
    points = np.zeros((4, 3))
    points[:, 2] = 0.006  # on each tip's surface, in its fingertip frame
    sources = []
    for k in range(1, 60):
        valid = np.array([True, k % 2 == 0, False, True])  # the middle finger flickers
        assert controller.offer_contacts(k * DT, points, valid) == ""
        _, info = controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
        sources.append(info.task_frame)
    assert sources[5:] == ["contacts"] * len(sources[5:])
    assert controller.reanchored <= 1  # once, onto the contacts
    np.testing.assert_allclose(info.error, 0.0, atol=1e-9)


def test_a_lost_contact_is_held_on_its_fingertip_and_neither_the_reference_nor_x_jumps():
    """A finger's contact lost for longer than contact_timeout while the hand moves, then back.

    Switching to the tip centres and back re-anchored the reference twice by the moving difference
    between the two frames: over a trial's losses the goal wandered by tenths of a radian.
    """
    controller = hold(ProposedController, config(task_frame="contacts"))
    points = np.zeros((4, 3))
    points[:, 2] = 0.006  # on each tip's surface, in its fingertip frame
    moved = points.copy()
    moved[1] = [0.003, -0.002, 0.005]  # where the middle finger's contact has rolled to meanwhile
    q = SPHERE_GRASP.copy()
    infos = []
    for k in range(1, 260):
        t = k * DT
        lost = 60 <= k < 100  # 0.12 s without the middle finger's contact (timeout 0.05 s)
        valid = np.array([True, not lost, False, True])
        assert controller.offer_contacts(t, moved if k >= 100 else points, valid) == ""
        q[[1, 2, 5, 6, 13, 14]] += 1e-4  # the fingers curl on: the two frames' difference changes
        _, info = controller.step(t, q, np.zeros(16))
        infos.append(info)
    sources = [info.task_frame for info in infos]
    assert sources[20:60] == ["contacts"] * 40
    assert "fingertips" in sources[60:100]  # stale: reported and warned as the fallback
    assert sources[-1] == "contacts"  # back
    assert controller.reanchored <= 1  # once, onto the contacts at the start
    goals = np.array([info.reference_goal for info in infos[20:]])
    np.testing.assert_allclose(goals - goals[0], 0.0, atol=1e-12)  # the reference never moved
    x = np.array([info.x for info in infos[20:]])
    steps = np.diff(x, axis=0)
    steps[:, 3:] = wrap_angle(steps[:, 3:])
    # No tick moves x as a switch to the tip centres would (millimetres, tenths of a radian): the
    # fingers move it by ~10 µm and ~0.1 mrad a tick, the contact that rolled 3.6 mm blends in over 0.2 s.
    assert np.max(np.abs(steps[:, :3])) < 5e-5
    assert np.max(np.abs(steps[:, 3:])) < 2e-3
    # ... and it did blend in: x ends where the new contact puts the frame, not where the held one did.
    kin = HandModel().forward(q)
    palm = np.array([kin.tip_frames[f] + kin.tip_rotations[f] @ moved[f] for f in USED])
    np.testing.assert_allclose(x[-1][:3], palm.mean(axis=0), atol=2e-4)


def test_object_pose_applies_no_dither_unless_asked_also_through_a_fallback():
    """The dither lets the object slide over the tips, which a loop on its measured pose chases (pose_dither)."""
    p_a, r_a = frame_pose()

    def run_turn(**changes: object) -> tuple[list[np.ndarray], list[bool], list[str]]:
        settings = {"dither_enabled": True, "tolerance": np.full(6, 0.01), **changes}
        controller = hold(ProposedController, config(**settings))
        assert controller.set_reference(0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.3], duration=0.2).accepted
        assert controller.set_mode(Mode.TRACK)[0]
        taus, dithered, sources = [], [], []
        for k in range(1, 120):
            t = k * DT
            if k % 10 == 0 and t < 0.2:  # the stream stops at 0.2 s: fingertips from 0.4 s on
                assert controller.offer_object_pose(t, p_a, quaternion(r_a)) == ""
            tau, info = controller.step(t, SPHERE_GRASP, np.zeros(16))
            taus.append(tau)
            dithered.append(info.dither_active)
            sources.append(info.task_frame)
        return taus, dithered, sources

    quiet, dithered, sources = run_turn(task_frame="object_pose", object_pose_timeout=0.2)
    assert {"object_pose", "fingertips"} <= set(sources)
    assert not any(dithered)
    plain, _, _ = run_turn(task_frame="object_pose", object_pose_timeout=0.2, dither_enabled=False)
    np.testing.assert_array_equal(np.array(quiet), np.array(plain))
    _, asked, _ = run_turn(task_frame="object_pose", object_pose_timeout=0.2, pose_dither=True)
    assert all(asked)
    _, blind, _ = run_turn(task_frame="fingertips", pose_dither=False)  # the blind law keeps the paper's dither
    assert all(blind)


def test_x_dot_keeps_half_the_tips_turn_rate_when_the_object_does_not_follow():
    """b = -1 (tips sliding): x does not turn with the tips, but K_d must still damp the fingers' motion."""
    p_a, r_a = frame_pose()
    qdot = np.zeros(16)
    qdot[[0, 1, 5, 13]] = [0.3, -0.2, 0.25, 0.4]
    blind = hold(ProposedController, config())
    controller = hold(ProposedController, config(task_frame="object_pose"))
    for k in range(1, 21):
        if k in (10, 20):
            assert controller.offer_object_pose(k * DT, p_a, quaternion(r_a)) == ""
        controller.step(k * DT, SPHERE_GRASP, np.zeros(16))
        blind.step(k * DT, SPHERE_GRASP, np.zeros(16))
    controller.pose_estimator.rolling = -1.0
    _, tips = blind.step(21 * DT, SPHERE_GRASP, qdot)
    _, info = controller.step(21 * DT, SPHERE_GRASP, qdot)
    assert info.task_frame == "object_pose"
    np.testing.assert_allclose(info.x, tips.x, atol=1e-9)  # the object frame sits on the fingertip frame
    np.testing.assert_allclose(info.x_dot[:3], tips.x_dot[:3], atol=1e-12)
    np.testing.assert_allclose(info.x_dot[3:], 0.5 * tips.x_dot[3:], atol=1e-12)
    assert np.linalg.norm(tips.x_dot[3:]) > 0.01


@pytest.mark.parametrize("scaled", [True, False])
def test_under_contacts_the_rotational_damping_keeps_the_fingertip_frames_joint_damping(scaled):
    """K_d's rotational part × (ℓ_c/ℓ_t)²: the same moment on the contacts' smaller triangle needs forces ∝ 1/ℓ."""
    gains = PidGains(np.zeros(6), np.zeros(6), np.array([0.01, 0.01, 0.01, 0.2, 0.2, 0.2]))
    cfg = ControllerConfig(task_frame="contacts", gains=gains, contact_damping_scale=scaled)
    controller = hold(ProposedController, cfg)
    kin = HandModel().forward(SPHERE_GRASP)
    tips = kin.tip_points[USED]
    points = np.zeros((4, 3))
    for f in USED:  # on each tip's surface toward the tips' centroid: a smaller triangle
        direction = tips.mean(axis=0) - kin.tip_frames[f]
        points[f] = kin.tip_rotations[f].T @ (0.012 * direction / np.linalg.norm(direction))
    valid = np.array([True, True, False, True])
    qdot = np.zeros(16)
    qdot[[0, 4, 12]] = [0.3, -0.2, 0.4]  # abduction: the frame turns
    assert controller.offer_contacts(DT, points, valid) == ""
    _, info = controller.step(DT, SPHERE_GRASP, qdot)
    assert info.task_frame == "contacts"
    contacts = info.tips
    ratio = np.sqrt(np.mean(np.sum((contacts - contacts.mean(axis=0)) ** 2, axis=1))) / np.sqrt(
        np.mean(np.sum((tips - tips.mean(axis=0)) ** 2, axis=1))
    )
    assert 0.5 < ratio < 0.9  # the contacts' triangle is smaller
    factor = ratio**2 if scaled else 1.0
    kd = gains.kd * np.repeat([1.0, factor], 3)
    assert np.linalg.norm(info.error_rate[3:]) > 0.05
    np.testing.assert_allclose(info.manipulation_wrench, -kd * info.error_rate, rtol=1e-9, atol=1e-12)
