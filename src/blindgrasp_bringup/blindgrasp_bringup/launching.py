"""Launch actions from the node graph (graph.py): what every launch file of the stack returns.

Imports launch and launch_ros, which a lab PC with ROS from apt has and the package index has not.
"""

from __future__ import annotations

import os
from typing import Any

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, TimerAction
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import ExecutableInPackage

from blindgrasp_bringup.graph import LAUNCHES, NAMESPACE, Arg, Launch, NodeSpec, ShareFile, Viewer


def config_path(spec: NodeSpec) -> str:
    """The node's installed parameter file."""
    return os.path.join(get_package_share_directory(spec.package), "config", spec.config)


def share_path(item: ShareFile) -> str:
    """Where an installed file is."""
    return os.path.join(get_package_share_directory(item.package), item.path)


def _value(value: Any) -> Any:
    if isinstance(value, ShareFile):
        if not value.text:
            return share_path(value)
        with open(share_path(value), encoding="utf-8") as handle:
            return handle.read()
    if not isinstance(value, Arg):
        return value
    text = LaunchConfiguration(value.name)
    return text if value.kind is str else ParameterValue(text, value_type=value.kind)


def _condition(when: tuple[str, bool] | None) -> dict[str, Any]:
    if when is None:
        return {}
    condition = IfCondition if when[1] else UnlessCondition
    return {"condition": condition(LaunchConfiguration(when[0]))}


def _viewer(viewer: Viewer) -> Node:
    return Node(
        package=viewer.package,
        executable=viewer.executable,
        name=viewer.name,
        namespace=LaunchConfiguration(NAMESPACE.name),
        output="screen",
        parameters=[{key: _value(v) for key, v in viewer.parameters.items()}],
        arguments=[_value(a) for a in viewer.arguments],
        **_condition(viewer.when),
    )


def description(file: str) -> LaunchDescription:
    """The LaunchDescription of one launch file of graph.LAUNCHES."""
    launch: Launch = LAUNCHES[file]
    entities: list[Any] = [
        DeclareLaunchArgument(arg.name, default_value=arg.default, description=arg.description) for arg in launch.args
    ]
    for process in launch.processes:
        command = [ExecutableInPackage(process.executable, process.package)]
        command += [LaunchConfiguration(a.name) if isinstance(a, Arg) else a for a in process.arguments]
        entities.append(ExecuteProcess(cmd=command, output="screen"))
    for item in launch.nodes:
        kwargs: dict[str, Any] = {
            "package": item.spec.package,
            "executable": item.spec.executable,
            "name": item.spec.name,
            "namespace": LaunchConfiguration(NAMESPACE.name),
            "output": "screen",
            "parameters": [config_path(item.spec), {key: _value(v) for key, v in item.overrides.items()}],
            **_condition(item.when),
        }
        action = (LifecycleNode if item.spec.lifecycle else Node)(**kwargs)
        if item.delay is not None:
            action = TimerAction(period=LaunchConfiguration(item.delay.name), actions=[action])
        entities.append(action)
    entities += [_viewer(viewer) for viewer in launch.viewers]
    return LaunchDescription(entities)
