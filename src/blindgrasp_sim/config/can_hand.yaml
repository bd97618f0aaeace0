# Parameters of the emulated CAN hand (ros2 run blindgrasp_sim can_hand --ros-args --params-file <this>).
# The world's parameters are the simulator's (config/sim.yaml: the same names, defaults and checks).
blindgrasp_can_hand:
  ros__parameters:
    interface: blindgrasp_loopback  # the loopback hub (python -m allegro_can_driver.loopback); socketcan for vcan0
    channel: /tmp/blindgrasp-can.sock  # the hub's socket path, or vcan0
    device_id: 0
    torque_scale: 1200.0      # PWM counts per N·m, as the driver's torque_scale
    serial: EMU00001
    scenario: sphere
    wait_for_grasp: true      # the world stands still until the controller reports HOLD/TRACK (or the start service)
    joint_armature: [0.01]    # kg·m², as sim.yaml
    diagnostics_period: 1.0   # wall s
    marker_period: 0.1        # s of the world's stamps, RViz markers on sim_markers (0: none)
