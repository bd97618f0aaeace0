"""Hardware rehearsal: `ros2 launch blindgrasp_bringup can_rehearsal_launch.py [scenario:=sphere] [autostart:=true]`.

The stack as on the lab PC, against an emulated hand: the loopback CAN hub (a bus between
processes on a Unix socket, every frame logged to can_log), the emulated V4 whose joints are the
simulator's world (blindgrasp_sim can_hand, it publishes the ground truth), the Allegro CAN driver
on that bus (lifecycle node; autostart:=true configures and activates it driver_delay seconds
after the launch, else `ros2 lifecycle set /allegro_can_driver configure` and `activate`) and the
controller on wall time. The world stands still at the grasp until the controller takes it
(set_mode HOLD). Nodes, names and parameters: blindgrasp_bringup/graph.py.
"""

from blindgrasp_bringup.launching import description


def generate_launch_description():
    return description("can_rehearsal_launch.py")
