"""The stack's QoS profiles, one definition for every node (docs/architecture.md's table).

Only the nodes import this (it needs rclpy); the node graph in ``graph.py`` stays pure.
"""

from __future__ import annotations

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

# Published state and commands: every message delivered while the subscriber keeps up.
STATE_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
# Subscriptions on the 333 Hz control path: only the newest message matters, a late one is stale.
CONTROL_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
# Measurement streams the controller buffers (object pose, tactile contacts): a few may queue, none resent.
SENSOR_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
