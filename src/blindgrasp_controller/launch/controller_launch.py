"""The controller with its parameter file: `ros2 launch blindgrasp_controller controller_launch.py`.

Nodes, names and parameters: blindgrasp_bringup/graph.py.
"""

from blindgrasp_bringup.launching import description


def generate_launch_description():
    return description("controller_launch.py")
