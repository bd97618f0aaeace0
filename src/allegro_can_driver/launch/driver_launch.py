"""Allegro V4 driver: `ros2 launch allegro_can_driver driver_launch.py [emulate:=true] [channel:=can0]`.

With emulate:=true the driver runs on a python-can virtual bus with the hand emulator in-process
(no hardware). autostart:=true configures and activates at start; otherwise use `ros2 lifecycle set`.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode


def generate_launch_description():
    config = os.path.join(get_package_share_directory("allegro_can_driver"), "config", "driver.yaml")
    channel = LaunchConfiguration("channel")
    autostart = LaunchConfiguration("autostart")
    common = {"package": "allegro_can_driver", "executable": "driver", "name": "allegro_can_driver", "namespace": ""}
    return LaunchDescription(
        [
            DeclareLaunchArgument("emulate", default_value="false", description="virtual bus + in-process emulator"),
            DeclareLaunchArgument("channel", default_value="can0", description="CAN channel"),
            DeclareLaunchArgument("autostart", default_value="false", description="configure and activate at start"),
            LifecycleNode(
                **common,
                parameters=[config, {"channel": channel, "autostart": autostart}],
                output="screen",
                condition=UnlessCondition(LaunchConfiguration("emulate")),
            ),
            LifecycleNode(
                **common,
                parameters=[config, {"interface": "virtual", "emulate_hand": True, "autostart": autostart}],
                output="screen",
                condition=IfCondition(LaunchConfiguration("emulate")),
            ),
        ]
    )
