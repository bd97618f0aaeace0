"""The hand in RViz: `ros2 launch blindgrasp_bringup display_launch.py [use_sim_time:=true]`.

robot_state_publisher turns joint_states into the hand's TF from the URDF the simulator loads;
RViz shows the hand, the controller's markers (virtual frame, reference, tolerance box, measured
object pose, fingertip forces) and the simulator's object. Beside a running bring-up, or use
`bringup_launch.py rviz:=true`. Nodes and parameters: blindgrasp_bringup/graph.py.
"""

from blindgrasp_bringup.launching import description


def generate_launch_description():
    return description("display_launch.py")
