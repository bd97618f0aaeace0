"""Lab-PC bring-up: `ros2 launch blindgrasp_bringup bringup_launch.py [use_sim:=true|false] ...`.

use_sim:=true  the simulator (paced on wall time, publishes /clock) and the controller on simulated
               time; the simulator holds the object still in its grasp until the controller takes
               it (set_mode HOLD), so a person can take their time.
use_sim:=false the Allegro V4 CAN driver (lifecycle node, autostarted) and the controller on wall
               time. Never both: exactly one publisher of joint_states.
Nodes, names and parameters: blindgrasp_bringup/graph.py.
"""

from blindgrasp_bringup.launching import description


def generate_launch_description():
    return description("bringup_launch.py")
