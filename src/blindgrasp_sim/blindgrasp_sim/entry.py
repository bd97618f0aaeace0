"""The console scripts' common start and stop: one node on a SingleThreadedExecutor (sim, can_hand)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

N = TypeVar("N", bound=Node)


def run_node(
    make_node: Callable[[], N], spin: Callable[[N, SingleThreadedExecutor], None], args: list[str] | None
) -> None:
    """rclpy.init, make the node, spin(node, executor) until Ctrl-C or shutdown, then destroy and shut down.

    The node is destroyed even when spinning fails (its destroy_node closes the physics client), and
    Ctrl-C or an external shutdown is a normal exit, not a traceback.
    """
    rclpy.init(args=args)
    node: N | None = None
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
