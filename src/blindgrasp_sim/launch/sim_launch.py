"""The simulator with its parameter file: `ros2 launch blindgrasp_sim sim_launch.py [mode:=paced] [scenario:=cube]`.

Nodes, names and parameters: blindgrasp_bringup/graph.py.
"""

from blindgrasp_bringup.launching import description


def generate_launch_description():
    return description("sim_launch.py")
