"""Lab-PC bring-up: `ros2 launch blindgrasp_trials bringup_launch.py [use_sim:=true|false] ...`.

use_sim:=true  the pybullet simulator (paced on wall time, publishes /clock) and the controller on
               simulated time (use_sim_time), e.g. scenario:=sphere mass:=0.2.
use_sim:=false the Allegro V4 CAN driver (lifecycle node, autostarted) and the controller on wall
               time: the hand is the clock. Never both: exactly one publisher of joint_states.

Then command the grasp as in the trial runner:
  ros2 service call set_mode blindgrasp_msgs/srv/SetControllerMode "{mode: 1}"
  ros2 service call set_reference blindgrasp_msgs/srv/SetReference \
      "{frame: 0, rotation: [0.0, 0.0, 0.6], tolerance: [0.008, 0.008, 0.008, 0.06, 0.06, 0.06]}"
  ros2 service call set_mode blindgrasp_msgs/srv/SetControllerMode "{mode: 2}"
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node, SetParameter


def _config(package, name):
    path = os.path.join(get_package_share_directory(package), "config", name)
    return [path] if os.path.isfile(path) else []


def generate_launch_description():
    use_sim = LaunchConfiguration("use_sim")
    sim = Node(
        package="blindgrasp_sim",
        executable="sim",
        name="blindgrasp_sim",
        output="screen",
        # The simulator itself runs on wall time and publishes /clock (ros2-conventions.md).
        parameters=[
            *_config("blindgrasp_sim", "sim.yaml"),
            {
                "scenario": LaunchConfiguration("scenario"),
                "mode": LaunchConfiguration("sim_mode"),
            },
        ],
        condition=IfCondition(use_sim),
    )
    driver = LifecycleNode(
        package="allegro_can_driver",
        executable="driver",
        name="allegro_can_driver",
        namespace="",
        output="screen",
        parameters=[
            *_config("allegro_can_driver", "driver.yaml"),
            {"channel": LaunchConfiguration("channel"), "autostart": True},
        ],
        condition=UnlessCondition(use_sim),
    )
    controller_params = [
        *_config("blindgrasp_controller", "controller.yaml"),
        {
            "controller": LaunchConfiguration("controller"),
            "gain_profile": LaunchConfiguration("gain_profile"),
        },
    ]
    simulated_controller = GroupAction(
        [
            SetParameter(name="use_sim_time", value=True),
            Node(
                package="blindgrasp_controller",
                executable="controller",
                name="blindgrasp_controller",
                output="screen",
                parameters=controller_params,
            ),
        ],
        condition=IfCondition(use_sim),
        scoped=True,
    )
    hardware_controller = Node(
        package="blindgrasp_controller",
        executable="controller",
        name="blindgrasp_controller",
        output="screen",
        parameters=controller_params,
        condition=UnlessCondition(use_sim),
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "use_sim", default_value="true", description="simulator (true) or CAN driver (false)"
            ),
            DeclareLaunchArgument("scenario", default_value="sphere", description="simulator scenario"),
            DeclareLaunchArgument("sim_mode", default_value="paced", description="simulator clocking: paced|lockstep"),
            DeclareLaunchArgument("channel", default_value="can0", description="SocketCAN channel of the hand"),
            DeclareLaunchArgument("controller", default_value="proposed", description="proposed|conventional"),
            DeclareLaunchArgument("gain_profile", default_value="paper_hardware", description="controller gains"),
            sim,
            driver,
            simulated_controller,
            hardware_controller,
        ]
    )
