"""Allegro V4 driver: `ros2 launch allegro_can_driver driver_launch.py [emulate:=true] [channel:=can0]`.

With emulate:=true the driver runs on a python-can virtual bus with the hand emulator in-process
(no hardware). autostart:=true configures and activates at start; otherwise use `ros2 lifecycle set`.
Nodes, names and parameters: blindgrasp_bringup/graph.py.
"""

from blindgrasp_bringup.launching import description


def generate_launch_description():
    return description("driver_launch.py")
