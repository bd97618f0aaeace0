"""entry.run_node: init, node, spin, and always destroy + shut down (no ROS graph: rclpy stubbed)."""

from __future__ import annotations

from typing import Any

import pytest

from blindgrasp_sim import entry


class _Executor:
    def __init__(self) -> None:
        self.nodes: list[Any] = []

    def add_node(self, node: Any) -> None:
        self.nodes.append(node)


class _Node:
    def __init__(self) -> None:
        self.destroyed = 0

    def destroy_node(self) -> None:
        self.destroyed += 1


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    seen: list[str] = []
    monkeypatch.setattr(entry.rclpy, "init", lambda args=None: seen.append(f"init {args}"))
    monkeypatch.setattr(entry.rclpy, "try_shutdown", lambda: seen.append("shutdown"))
    monkeypatch.setattr(entry, "SingleThreadedExecutor", _Executor)
    return seen


@pytest.mark.parametrize("stop", [KeyboardInterrupt, entry.ExternalShutdownException])
def test_ctrl_c_or_shutdown_is_a_normal_exit_and_the_node_is_destroyed(calls: list[str], stop: type) -> None:
    node = _Node()
    spun: list[tuple[Any, Any]] = []

    def spin(n: _Node, executor: _Executor) -> None:
        spun.append((n, executor))
        raise stop

    entry.run_node(lambda: node, spin, ["--ros-args"])
    assert calls == ["init ['--ros-args']", "shutdown"]
    assert spun[0][0] is node
    assert spun[0][1].nodes == [node]
    assert node.destroyed == 1


def test_a_failure_while_spinning_propagates_after_the_node_is_destroyed(calls: list[str]) -> None:
    node = _Node()

    def spin(n: _Node, executor: _Executor) -> None:
        raise RuntimeError("physics gone")

    with pytest.raises(RuntimeError, match="physics gone"):
        entry.run_node(lambda: node, spin, None)
    assert node.destroyed == 1
    assert calls[-1] == "shutdown"


def test_a_node_that_fails_to_start_is_not_destroyed_but_rclpy_is_shut_down(calls: list[str]) -> None:
    def make() -> _Node:
        raise ValueError("bad parameter")

    with pytest.raises(ValueError, match="bad parameter"):
        entry.run_node(make, lambda n, e: None, None)
    assert calls == ["init None", "shutdown"]
