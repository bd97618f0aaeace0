"""A separate ROS process for tests/test_ros_interprocess.py: publishes and serves custom types."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from blindgrasp_msgs.msg import ControllerState
from blindgrasp_msgs.srv import SetReference


class InterfacePeer(Node):
    """Publishes ControllerState at 100 Hz; SetReference adds the request to a stored goal."""

    def __init__(self) -> None:
        super().__init__("interface_peer")
        self._goal = [0.0] * 6
        self._cycle = 0
        self._pub = self.create_publisher(ControllerState, "controller_state", 10)
        self.create_service(SetReference, "set_reference", self._on_set_reference)
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        self._cycle += 1
        msg = ControllerState(controller="peer", cycle=self._cycle, mode=ControllerState.MODE_TRACK)
        msg.reference_goal = self._goal
        msg.header.stamp = self.get_clock().now().to_msg()
        self._pub.publish(msg)

    def _on_set_reference(
        self, request: SetReference.Request, response: SetReference.Response
    ) -> SetReference.Response:
        if request.frame != SetReference.Request.FRAME_CURRENT:
            response.accepted = False
            response.message = "peer only knows FRAME_CURRENT"
            response.reference_goal = self._goal
            return response
        delta = list(request.translation) + list(request.rotation)
        self._goal = [g + d for g, d in zip(self._goal, delta, strict=True)]
        response.accepted = True
        response.message = "ok"
        response.reference_goal = self._goal
        return response


def main() -> None:
    rclpy.init()
    node = InterfacePeer()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
