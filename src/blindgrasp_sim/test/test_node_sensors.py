"""The simulator node's sensor topics (object_pose, tactile_contacts) from a real sim process."""

from __future__ import annotations

import numpy as np
import pytest

from allegro_description.geometry import FINGERTIP_RADIUS
from allegro_description.joints import JOINT_NAMES

pytestmark = pytest.mark.integration

TICK_NS = 3_000_000
DEEP = 2000  # subscription queue: nothing is lost while the test's executor is busy


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class Probe:
    """Subscribes to the sensor topics (first: their callbacks run first when messages of a tick are
    ready together) and answers every joint state with a command stamped like it.

    For each object_pose, the newest joint-state stamp answered when it arrived: in lockstep the sim
    publishes tick P+1 only after the answer to P, so for a pose published at tick P that is P - 1 or P.
    """

    def __init__(self, node, effort=None) -> None:
        from geometry_msgs.msg import PoseStamped
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        from blindgrasp_msgs.msg import ObjectState, TactileContacts

        qos = QoSProfile(depth=DEEP, reliability=ReliabilityPolicy.RELIABLE)
        self.JointState = JointState
        self.poses: list = []
        self.pose_ticks: list[int] = []  # newest answered joint-state stamp at each pose's arrival
        self.tactile: list = []
        self.objects: list = []
        self.states: list = []
        self.effort = effort
        node.create_subscription(PoseStamped, "object_pose", self._on_pose, qos)
        node.create_subscription(TactileContacts, "tactile_contacts", self.tactile.append, qos)
        node.create_subscription(ObjectState, "object_state", self.objects.append, qos)
        self.pub = node.create_publisher(JointState, "effort_commands", 10)
        node.create_subscription(JointState, "joint_states", self._on_state, qos)

    def _on_pose(self, msg) -> None:
        self.poses.append(msg)
        self.pose_ticks.append(stamp_ns(self.states[-1]) if self.states else -1)

    def _on_state(self, msg) -> None:
        self.states.append(msg)
        cmd = self.JointState()
        cmd.header.stamp = msg.header.stamp
        cmd.name = list(JOINT_NAMES)
        cmd.effort = [float(v) for v in (np.zeros(16) if self.effort is None else self.effort(msg))]
        self.pub.publish(cmd)

    def sim_ns(self) -> int:
        return stamp_ns(self.states[-1]) if self.states else -1


def squeeze_pd():
    """τ = 2 (q_squeeze − q) − 0.002 q̇ + g(q) on the sphere's grasp (the README's joint PD), from a world here."""
    from blindgrasp_sim.physics import World, get_scenario

    world = World()
    plan = world.reset(get_scenario("sphere"))

    def effort(msg) -> np.ndarray:
        q, qd = np.asarray(msg.position), np.asarray(msg.velocity)
        return 2.0 * (plan.q_squeeze - q) - 0.002 * qd + world.gravity_torques(q)

    return world, effort


def test_object_pose_and_tactile_contacts_of_a_squeezed_grasp(ros_process, rclpy_node, spin):
    world, effort = squeeze_pd()
    try:
        # The physics runs at once; the object stays in the start-up hold (10 s) while the PD squeezes.
        sim = ros_process(
            "blindgrasp_sim",
            "sim",
            params={"scenario": "sphere", "lockstep_timeout": 5.0, "wait_for_grasp": False, "hold_time": 10.0},
        )
        probe = Probe(rclpy_node, effort)
        assert spin(rclpy_node, lambda: probe.sim_ns() >= 2_040_000_000, timeout=300), sim.output()
    finally:
        world.close()
    # Spin a little longer for the sensor messages of the last ticks.
    spin(rclpy_node, lambda: bool(probe.tactile) and stamp_ns(probe.tactile[-1]) >= probe.sim_ns(), timeout=10)

    stamps = np.array([stamp_ns(m) for m in probe.poses])
    assert np.all(np.diff(stamps) > 0)
    assert np.all(stamps % TICK_NS == 0)  # measured at a tick of simulated time
    # 30 measurements per simulated second (the default camera), counted by their stamps.
    per_second = np.bincount(stamps // 1_000_000_000)
    assert list(per_second[:2]) == [30, 30], per_second
    # Published 30 ms after the measurement: the publication tick P is the newest answered tick or the next.
    seen = np.array(probe.pose_ticks) - stamps
    assert set(seen.tolist()) <= {27_000_000, 30_000_000}, sorted(set(seen.tolist()))
    assert {m.header.frame_id for m in probe.poses} == {"palm_link"}
    # The pose is the object's (the sphere's centre, its CoM): within the 1 mm / 0.01 rad noise of the truth.
    truth = {stamp_ns(o): o for o in probe.objects}
    errors, angles = [], []
    measured = [m for m in probe.poses if stamp_ns(m) in truth]  # not the first ticks' truth, before discovery
    assert len(measured) > 50
    for m in measured:
        o = truth[stamp_ns(m)].pose
        errors.append(np.subtract([m.pose.position.x, m.pose.position.y, m.pose.position.z],
                                  [o.position.x, o.position.y, o.position.z]))  # fmt: skip
        q = np.array([m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-9)
        dot = abs(q @ [o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w])
        angles.append(2 * np.arccos(min(1.0, dot)))
    assert np.abs(errors).max() < 0.005
    assert 0.0005 < np.std(errors) < 0.0015
    assert max(angles) < 0.06

    # tactile_contacts every tick, stamped with the tick; all four fingers listed.
    t_stamps = np.array([stamp_ns(m) for m in probe.tactile])
    assert np.all(np.diff(t_stamps) == TICK_NS)
    squeezed = [m for m in probe.tactile if stamp_ns(m) >= 1_000_000_000]
    assert len(squeezed) > 300
    for m in squeezed:
        by_finger = {c.finger: c for c in m.contacts}
        assert sorted(by_finger) == ["index", "middle", "ring", "thumb"]
        assert [by_finger[f].valid for f in ("index", "middle", "ring", "thumb")] == [True, True, False, True]
        for f in ("index", "middle", "thumb"):
            c = by_finger[f]
            assert c.normal_force > 0.1
            # On the tip sphere's surface, in the fingertip frame (noise 0.5 mm, penetration).
            assert np.linalg.norm([c.point.x, c.point.y, c.point.z]) == pytest.approx(FINGERTIP_RADIUS, abs=2.5e-3)


def test_sensors_report_the_frozen_grasp_while_waiting_and_follow_their_parameters(ros_process, rclpy_node, spin):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    bad = ros_process("blindgrasp_sim", "sim", params={"object_pose_dropout": 0.9, "object_pose_dropout_burst": 2.0})
    assert bad.proc.wait(timeout=120) != 0
    assert "object_pose_dropout 0.9 cannot come in bursts" in bad.output()

    # No controller here: the world waits for the grasp for ever; the sensors see it standing still.
    sim = ros_process(
        "blindgrasp_sim",
        "sim",
        params={"scenario": "sphere", "lockstep_timeout": 5.0, "object_pose_rate": 100.0, "object_pose_latency": 0.0,
                "object_pose_position_noise": 0.0, "object_pose_orientation_noise": 0.0, "tactile_force_noise": 0.0},
    )  # fmt: skip
    probe = Probe(rclpy_node)
    assert spin(rclpy_node, lambda: len(probe.poses) >= 40 and len(probe.tactile) >= 100, timeout=120), sim.output()
    assert all(o.held for o in probe.objects)
    stamps = np.array([stamp_ns(m) for m in probe.poses])
    # 100 Hz on 3 ms ticks: sample k at the first tick at or after k x 10 ms, none left out.
    k = stamps // 10_000_000
    assert np.all(stamps - k * 10_000_000 < TICK_NS)
    assert np.all(np.diff(k) == 1)
    positions = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in probe.poses])
    assert np.all(positions == positions[0])  # noise off, the world frozen: the same pose every time
    o = probe.objects[0].pose.position
    np.testing.assert_allclose(positions[0], [o.x, o.y, o.z], atol=1e-12)
    contacts = [[(c.finger, c.valid, c.point.x, c.normal_force) for c in m.contacts] for m in probe.tactile[5:]]
    assert all(c == contacts[0] for c in contacts)
    assert not any(c[1] for c in contacts[0])  # the tips rest on the object with zero force: under the threshold

    client = rclpy_node.create_client(SetParameters, "blindgrasp_sim/set_parameters")

    def set_double(name, value):
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        request = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
        assert spin(rclpy_node, client.service_is_ready, timeout=30)
        future = client.call_async(request)
        assert spin(rclpy_node, future.done, timeout=30)
        return future.result().results[0]

    refused = set_double("tactile_force_threshold", -1.0)
    assert not refused.successful
    assert "tactile_force_threshold" in refused.reason
    assert set_double("object_pose_rate", 0.0).successful  # the camera is switched off
    ticks = probe.sim_ns()
    assert spin(rclpy_node, lambda: probe.sim_ns() > ticks + 300_000_000, timeout=120)
    late = [m for m in probe.poses if stamp_ns(m) > ticks + 10_000_000]
    assert late == []
    assert stamp_ns(probe.tactile[-1]) > ticks + 290_000_000  # tactile goes on
