"""Start the simulator with the package's parameter file: ros2 launch blindgrasp_sim sim_launch.py."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    params = os.path.join(get_package_share_directory("blindgrasp_sim"), "config", "sim.yaml")
    mode = LaunchConfiguration("mode")
    scenario = LaunchConfiguration("scenario")
    return LaunchDescription(
        [
            DeclareLaunchArgument("mode", default_value="lockstep", description="lockstep | paced"),
            DeclareLaunchArgument(
                "scenario", default_value="sphere", description="paper-prism | sphere | cube | cylinder"
            ),
            Node(
                package="blindgrasp_sim",
                executable="sim",
                name="blindgrasp_sim",
                output="screen",
                parameters=[params, {"mode": mode, "scenario": scenario}],
            ),
        ]
    )
