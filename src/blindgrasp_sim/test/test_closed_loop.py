"""The stack's controller node, unchanged, holds each scenario's object: sim and controller processes."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.integration
# An unbuilt controller fails the test (the root conftest's executable_path), it never skips it.


@pytest.mark.parametrize("scenario", ["sphere", "paper-prism", "cube", "cylinder"])
def test_controller_node_holds_the_object_for_2s_after_release(ros_process, rclpy_node, spin, scenario):
    from std_srvs.srv import SetBool

    from blindgrasp_msgs.msg import ObjectState
    from blindgrasp_msgs.srv import SetControllerMode

    sim = ros_process("blindgrasp_sim", "sim", params={"scenario": scenario, "start_paused": True})
    controller = ros_process(
        "blindgrasp_controller",
        "controller",
        params={"startup_mode": "HOLD", "use_sim_time": True, "kd_scale": "[1.0, 1.0, 1.0, 0.1, 0.1, 0.1]"},
    )
    objects: list[ObjectState] = []
    rclpy_node.create_subscription(ObjectState, "object_state", objects.append, 10)
    pause = rclpy_node.create_client(SetBool, "pause")
    mode = rclpy_node.create_client(SetControllerMode, "set_mode")
    # Both up and discovered before time starts, so the controller sees the first tick.
    assert spin(rclpy_node, lambda: pause.service_is_ready() and mode.service_is_ready(), timeout=60), (
        sim.output() + controller.output()
    )
    spin(rclpy_node, lambda: False, timeout=1.0)
    future = pause.call_async(SetBool.Request(data=False))
    assert spin(rclpy_node, future.done, timeout=10)

    def seconds(msg: ObjectState) -> float:
        return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9

    # Hold 0.5 s, then 2 s on the controller alone.
    assert spin(rclpy_node, lambda: bool(objects) and seconds(objects[-1]) >= 2.5, timeout=120), (
        sim.output() + controller.output()
    )
    released = [o for o in objects if not o.held]
    assert released
    assert seconds(released[-1]) - seconds(released[0]) >= 1.9
    assert not objects[-1].dropped, f"dropped at {objects[-1].drop_time:.3f} s"
    assert min(o.contacts for o in released) >= 2
    assert objects[-1].contacts == 3
