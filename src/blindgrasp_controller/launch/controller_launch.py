"""Start the blindgrasp controller on a lab PC: `ros2 launch blindgrasp_controller controller_launch.py`."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    config = os.path.join(get_package_share_directory("blindgrasp_controller"), "config", "controller.yaml")
    args = [
        DeclareLaunchArgument("controller", default_value="proposed", description="proposed | conventional"),
        DeclareLaunchArgument("gain_profile", default_value="paper_hardware", description="gain profile"),
        DeclareLaunchArgument("dither_enabled", default_value="true", description="static-friction dither"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="true with the simulator"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the hand's topics"),
    ]
    node = Node(
        package="blindgrasp_controller",
        executable="controller",
        name="controller",
        namespace=LaunchConfiguration("namespace"),
        output="screen",
        parameters=[
            config,
            {
                "controller": LaunchConfiguration("controller"),
                "gain_profile": LaunchConfiguration("gain_profile"),
                "dither_enabled": ParameterValue(LaunchConfiguration("dither_enabled"), value_type=bool),
                "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool),
            },
        ],
    )
    return LaunchDescription([*args, node])
