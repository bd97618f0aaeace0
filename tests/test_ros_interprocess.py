"""Two separate processes exchange a custom message and a service call over localhost discovery."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration
PEER = Path(__file__).parent / "peers" / "interface_peer.py"


def test_custom_message_and_service_between_processes(ros_env, rclpy_node, spin, tmp_path):
    from blindgrasp_msgs.msg import ControllerState
    from blindgrasp_msgs.srv import SetReference

    log = open(tmp_path / "peer.log", "w")  # noqa: SIM115
    peer = subprocess.Popen([sys.executable, str(PEER)], env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    try:
        received: list[ControllerState] = []
        rclpy_node.create_subscription(ControllerState, "controller_state", received.append, 10)
        client = rclpy_node.create_client(SetReference, "set_reference")
        assert spin(rclpy_node, lambda: len(received) >= 3 and client.service_is_ready(), timeout=30), (
            tmp_path / "peer.log"
        ).read_text()
        assert received[-1].controller == "peer"
        assert received[-1].cycle > received[0].cycle

        request = SetReference.Request(frame=SetReference.Request.FRAME_CURRENT)
        request.translation = [0.0, -0.01, -0.02]
        request.rotation = [0.0, 0.0, 0.6]
        future = client.call_async(request)
        assert spin(rclpy_node, future.done, timeout=10)
        response = future.result()
        assert response.accepted
        np.testing.assert_allclose(response.reference_goal, [0.0, -0.01, -0.02, 0.0, 0.0, 0.6])

        # The peer publishes the new goal: the custom message carries it back.
        def goal_seen() -> bool:
            return bool(received) and np.allclose(received[-1].reference_goal, response.reference_goal)

        assert spin(rclpy_node, goal_seen, timeout=10)

        refused = client.call_async(SetReference.Request(frame=SetReference.Request.FRAME_ABSOLUTE))
        assert spin(rclpy_node, refused.done, timeout=10)
        assert not refused.result().accepted
        assert "FRAME_CURRENT" in refused.result().message
    finally:
        peer.terminate()
        peer.wait(timeout=10)
        log.close()
