"""The simulator's sensor models (pure): object pose camera/mocap and tactile fingertips."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from blindgrasp_sim.physics.sensors import (
    ObjectPoseSensor,
    TactileSensor,
    quaternion_angle,
    quaternion_multiply,
    rotation_vector_quaternion,
)

TICK_NS = 3_000_000


def trajectory(t_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """A known pose: moving along x at 0.1 m/s, turning about z at 1 rad/s."""
    t = t_ns * 1e-9
    return np.array([0.1 * t, 0.02, 0.0]), np.array([0.0, 0.0, math.sin(t / 2), math.cos(t / 2)])


def run(sensor: ObjectPoseSensor, seconds: float, start_ns: int = 0) -> list[tuple[int, object]]:
    """(publication tick, sample) of every sample delivered over `seconds` of 3 ms ticks."""
    out = []
    for k in range(round(seconds * 1e9 / TICK_NS)):
        t_ns = start_ns + k * TICK_NS
        out.extend((t_ns, s) for s in sensor.update(t_ns, *trajectory(t_ns)))
    return out


def test_rate_latency_and_stamps_are_exact_on_the_simulators_ticks():
    sensor = ObjectPoseSensor(position_noise=0.0, orientation_noise=0.0)  # 30 Hz, 30 ms
    start = 7 * TICK_NS
    delivered = run(sensor, 3.0, start_ns=start)
    stamps = np.array([s.stamp_ns for _, s in delivered])
    # Each sample is taken at the first tick at or after its nominal time start + k/30 s.
    nominal = start + np.round(np.arange(len(stamps)) * 1e9 / 30).astype(np.int64)
    expected = start + np.ceil((nominal - start) / TICK_NS).astype(np.int64) * TICK_NS
    np.testing.assert_array_equal(stamps, expected)
    assert np.all((stamps - start) % TICK_NS == 0)
    assert np.all(stamps - nominal < TICK_NS)
    # Exactly 30 measurements per simulated second of the schedule.
    per_second = np.bincount((stamps - start) // 1_000_000_000)
    assert list(per_second[:2]) == [30, 30]
    # Published 30 ms (= 10 ticks) after the measurement, with the true pose of the measured tick.
    for published, s in delivered:
        assert published - s.stamp_ns == 30_000_000
        assert s.publish_ns == published
        p, q = trajectory(s.stamp_ns)
        np.testing.assert_allclose(s.position, p, atol=1e-15)
        np.testing.assert_allclose(s.quaternion, q, atol=1e-15)
    assert sensor.sampled == sensor.delivered == len(delivered) == 90
    # A sample taken in the last 30 ms is still in flight.
    last = start + 1000 * TICK_NS
    assert sensor.update(last, *trajectory(last)) == []
    assert sensor.sampled == 91


def test_latency_rounds_up_to_the_next_tick_and_zero_latency_publishes_at_once():
    late = ObjectPoseSensor(rate=100.0, latency=0.0101, position_noise=0.0, orientation_noise=0.0)
    assert {pub - s.stamp_ns for pub, s in run(late, 1.0)} == {12_000_000}  # 10.1 ms -> 4 ticks
    now = ObjectPoseSensor(rate=100.0, latency=0.0, position_noise=0.0, orientation_noise=0.0)
    delivered = run(now, 1.0)
    assert all(pub == s.stamp_ns for pub, s in delivered)
    assert len(delivered) == 100


def test_a_rate_above_the_tick_rate_samples_every_tick_and_rate_zero_is_off():
    fast = ObjectPoseSensor(rate=1000.0, latency=0.0)
    assert len(run(fast, 0.3)) == 100
    off = ObjectPoseSensor(rate=0.0)
    assert not off.enabled
    assert run(off, 1.0) == []
    assert off.sampled == 0


def test_noise_statistics_and_unit_quaternions():
    sensor = ObjectPoseSensor(rate=1000.0, latency=0.0, seed=4)  # 1 mm, 0.01 rad
    delivered = [s for _, s in run(sensor, 12.0)]  # 4000 samples
    n = len(delivered)
    assert n == 4000
    pos_err = np.array([s.position - trajectory(s.stamp_ns)[0] for s in delivered])
    # Mean within 4 standard errors, std within 5 % (4000 samples: relative std error 1.1 %).
    assert np.all(np.abs(pos_err.mean(axis=0)) < 4 * 0.001 / math.sqrt(n))
    np.testing.assert_allclose(pos_err.std(axis=0), 0.001, rtol=0.05)
    norms = np.array([np.linalg.norm(s.quaternion) for s in delivered])
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)
    # The noise rotation, q_meas ⊗ q_true⁻¹, as a rotation vector in the palm frame: std 0.01 rad per axis.
    rotvec = []
    for s in delivered:
        q_true = trajectory(s.stamp_ns)[1]
        d = quaternion_multiply(s.quaternion, [-q_true[0], -q_true[1], -q_true[2], q_true[3]])
        d = d if d[3] >= 0 else -d
        angle = 2 * math.atan2(np.linalg.norm(d[:3]), d[3])
        rotvec.append(d[:3] / max(np.linalg.norm(d[:3]), 1e-300) * angle)
    rotvec = np.array(rotvec)
    assert np.all(np.abs(rotvec.mean(axis=0)) < 4 * 0.01 / math.sqrt(n))
    np.testing.assert_allclose(rotvec.std(axis=0), 0.01, rtol=0.05)
    angles = [quaternion_angle(s.quaternion, trajectory(s.stamp_ns)[1]) for s in delivered]
    assert max(angles) < 0.06  # no flips: the noise is small


def test_the_same_seed_gives_the_same_measurements_and_another_seed_others():
    a = [s.position for _, s in run(ObjectPoseSensor(seed=3), 1.0)]
    b = [s.position for _, s in run(ObjectPoseSensor(seed=3), 1.0)]
    c = [s.position for _, s in run(ObjectPoseSensor(seed=5), 1.0)]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_dropout_fraction_independent_and_in_bursts():
    n = 20000
    for burst in (0.0, 5.0):
        sensor = ObjectPoseSensor(rate=1000.0, latency=0.0, dropout=0.2, dropout_burst=burst, seed=1)
        delivered = run(sensor, n * TICK_NS * 1e-9)
        assert sensor.sampled == n
        kept = np.zeros(n, dtype=bool)
        kept[[round(s.stamp_ns / TICK_NS) for _, s in delivered]] = True
        fraction = 1.0 - kept.mean()
        # Binomial std error 0.0028 for independent drops; bursts correlate them (about 3x wider).
        assert fraction == pytest.approx(0.2, abs=0.02 if burst else 0.012)
        assert sensor.dropped == n - len(delivered)
        # Mean length of a run of consecutive drops: 1 / (1 - p) = 1.25 independent, the burst otherwise.
        edges = np.diff(np.concatenate([[0], (~kept).astype(int), [0]]))
        runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
        assert runs.mean() == pytest.approx(burst or 1.25, rel=0.1)


def test_clear_forgets_samples_in_flight_and_restarts_the_schedule():
    sensor = ObjectPoseSensor(position_noise=0.0, orientation_noise=0.0)
    run(sensor, 0.02)
    sensor.clear()
    delivered = run(sensor, 0.1, start_ns=1_000_000_000)
    assert delivered[0][1].stamp_ns == 1_000_000_000


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rate": -1.0}, "rate"),
        ({"latency": math.nan}, "latency"),
        ({"position_noise": -0.1}, "position_noise"),
        ({"orientation_noise": math.inf}, "orientation_noise"),
        ({"dropout": 1.0}, "dropout"),
        ({"dropout_burst": 0.5}, "dropout_burst"),
        ({"dropout": 0.9, "dropout_burst": 2.0}, "bursts"),
    ],
)
def test_bad_pose_sensor_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ObjectPoseSensor(**kwargs)


def test_rotation_helpers():
    q = rotation_vector_quaternion([0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(q, [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)])
    np.testing.assert_allclose(rotation_vector_quaternion([0.0, 0.0, 0.0]), [0.0, 0.0, 0.0, 1.0])
    # Two quarter turns about z make a half turn.
    np.testing.assert_allclose(quaternion_multiply(q, q), [0.0, 0.0, 1.0, 0.0], atol=1e-15)
    assert quaternion_angle(q, [0.0, 0.0, 0.0, 1.0]) == pytest.approx(math.pi / 2)


@dataclass
class Contact:
    finger: str
    in_contact: bool = False
    normal_force: float = 0.0
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))


def tip_frames() -> tuple[np.ndarray, np.ndarray]:
    positions = np.array([[0.1, 0.0, 0.05], [0.1, -0.05, 0.05], [0.1, -0.1, 0.05], [0.05, 0.0, -0.02]])
    rotations = np.tile(np.eye(3), (4, 1, 1))
    # The index's tip frame turned by +90° about palm z: its x axis is palm +y, its y axis palm -x.
    rotations[0] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    return positions, rotations


def test_tactile_point_in_the_fingertip_frame_against_a_hand_computed_case():
    sensor = TactileSensor(position_noise=0.0, force_noise=0.0)
    positions, rotations = tip_frames()
    contacts = [
        # 12 mm from the index tip centre along palm +x (the tip frame's -y).
        Contact("index", True, 2.0, np.array([0.112, 0.0, 0.05])),
        Contact("thumb", True, 1.5, np.array([0.05, 0.0, -0.008])),  # 12 mm along palm z = tip z
        Contact("ring", False),
    ]
    readings = sensor.measure(contacts, positions, rotations)
    assert [r.finger for r in readings] == ["index", "middle", "ring", "thumb"]
    index, middle, ring, thumb = readings
    assert index.valid
    np.testing.assert_allclose(index.point, [0.0, -0.012, 0.0], atol=1e-15)
    assert index.normal_force == 2.0
    assert thumb.valid
    np.testing.assert_allclose(thumb.point, [0.0, 0.0, 0.012], atol=1e-15)
    assert not middle.valid  # not listed: no contact
    assert not ring.valid
    np.testing.assert_array_equal(ring.point, np.zeros(3))
    assert ring.normal_force == 0.0


def test_tactile_force_threshold_noise_and_no_force_measurement():
    positions, rotations = tip_frames()
    exact = TactileSensor(position_noise=0.0, force_noise=0.0)  # threshold 0.1 N
    light = [Contact("index", True, 0.09, positions[0] + [0.0, 0.0, 0.012]),
             Contact("thumb", True, 0.11, positions[3] + [0.0, 0.0, 0.012])]  # fmt: skip
    index, _, _, thumb = exact.measure(light, positions, rotations)
    assert not index.valid  # touching, but under the threshold: the contact is lost
    assert index.normal_force == pytest.approx(0.09)  # the force is still reported
    assert thumb.valid
    blind = TactileSensor(measure_force=False)
    assert all(math.isnan(r.normal_force) for r in blind.measure(light, positions, rotations))

    noisy = TactileSensor(seed=2)  # 0.5 mm, 0.05 N
    contact = [Contact("middle", True, 2.0, positions[1] + [0.012, 0.0, 0.0])]
    readings = [noisy.measure(contact, positions, rotations)[1] for _ in range(3000)]
    points = np.array([r.point for r in readings])
    forces = np.array([r.normal_force for r in readings])
    assert all(r.valid for r in readings)
    assert np.all(np.abs(points.mean(axis=0) - [0.012, 0.0, 0.0]) < 4 * 0.0005 / math.sqrt(3000))
    np.testing.assert_allclose(points.std(axis=0), 0.0005, rtol=0.06)
    assert abs(forces.mean() - 2.0) < 4 * 0.05 / math.sqrt(3000)
    assert forces.std() == pytest.approx(0.05, rel=0.06)
    again = TactileSensor(seed=2)
    np.testing.assert_array_equal(again.measure(contact, positions, rotations)[1].point, readings[0].point)


def test_bad_tactile_settings_are_refused():
    with pytest.raises(ValueError, match="force_threshold"):
        TactileSensor(force_threshold=-0.1)
    with pytest.raises(ValueError, match="position_noise"):
        TactileSensor(position_noise=math.nan)


def test_world_fingertip_frames_object_pose_and_tactile_points_on_a_formed_grasp(world):
    import pybullet as p

    from allegro_description.geometry import FINGERTIP_RADIUS
    from blindgrasp_sim.physics import get_scenario

    sphere = get_scenario("sphere")
    plan = world.reset(sphere)
    positions, rotations = world.fingertip_frames()
    np.testing.assert_allclose(positions, world.fingertip_positions(), atol=1e-12)
    for R in rotations:
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-6)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-6)
    # The tip frame's z axis points from the distal joint to the tip centre (the vendor's tip offset is along z).
    distal = p.getLinkState(world.hand, world.tip_links["index"] - 1, computeForwardKinematics=1,
                            physicsClientId=world.client)  # fmt: skip
    along = positions[0] - np.asarray(distal[4])
    np.testing.assert_allclose(rotations[0][:, 2], along / np.linalg.norm(along), atol=1e-6)
    # Squeezed (a joint PD toward q_squeeze, the object in the start-up hold): the index, middle and
    # thumb contacts read as points on the tip spheres, above the 0.1 N threshold.
    for _ in range(30):
        reading = world.read()
        q, qd = reading.position, reading.velocity
        world.write(2.0 * (plan.q_squeeze - q) - 0.002 * qd + world.gravity_torques(q))
    readings = TactileSensor(position_noise=0.0, force_noise=0.0).measure(world.contacts(), *world.fingertip_frames())
    assert [r.valid for r in readings] == [True, True, False, True], world.contacts()
    for r in readings:
        if r.valid:
            assert np.linalg.norm(r.point) == pytest.approx(FINGERTIP_RADIUS, abs=1.5e-3)
            assert r.normal_force > 0.1
    # The object's frame is its geometric centre, not its centre of mass (placed with the sphere's plan:
    # a centre-of-mass offset would need a grasp planned of its own).
    shifted = sphere.with_overrides(com_offset=(0.01, 0.0, -0.005))
    world._place(shifted, plan)
    centre, quat = world.object_pose()
    np.testing.assert_allclose(centre, plan.object_position, atol=1e-7)
    state = world.object_state()
    R = np.reshape(p.getMatrixFromQuaternion(quat), (3, 3))
    np.testing.assert_allclose(state.position - centre, R @ [0.01, 0.0, -0.005], atol=1e-7)
    np.testing.assert_allclose(quat, state.orientation)
    world.reset(sphere)
    np.testing.assert_allclose(world.object_pose()[0], world.object_state().position, atol=1e-12)


def test_sensor_models_from_the_nodes_parameters():
    from blindgrasp_sim.physics.sensors import SENSOR_PARAMETERS, sensor_models

    pose, tactile = sensor_models({})
    assert (pose.rate, pose.latency, pose.position_noise, pose.orientation_noise) == (30.0, 0.03, 0.001, 0.01)
    assert tactile is not None
    assert (tactile.position_noise, tactile.force_threshold, tactile.measure_force) == (0.0005, 0.1, True)
    pose, tactile = sensor_models({"object_pose_rate": 0.0, "tactile_enabled": False, "sensor_seed": 7, "mode": "x"})
    assert not pose.enabled
    assert pose.seed == 7
    assert tactile is None
    with pytest.raises(ValueError, match="object_pose_latency must be"):
        sensor_models({"object_pose_latency": -0.1})
    with pytest.raises(ValueError, match="tactile_force_threshold must be"):
        sensor_models({"tactile_force_threshold": math.nan})
    with pytest.raises(ValueError, match="sensor_seed"):
        sensor_models({"sensor_seed": -1})
    assert set(SENSOR_PARAMETERS) >= {"object_pose_rate", "object_pose_latency", "object_pose_position_noise",
                                      "object_pose_orientation_noise", "object_pose_dropout",
                                      "tactile_position_noise", "tactile_force_threshold", "sensor_seed"}  # fmt: skip
