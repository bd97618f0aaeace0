# Parameters of the simulator node (ros2 run blindgrasp_sim sim --ros-args --params-file <this>).
blindgrasp_sim:
  ros__parameters:
    mode: lockstep            # lockstep | paced
    scenario: sphere          # paper-prism | sphere | cube | cylinder
    mass: 0.0                 # kg; <= 0 keeps the scenario's
    friction: 0.0             # object lateral friction; <= 0 keeps the scenario's
    object_size: [-1.0]       # m; sphere [r], cube [edge], prism [x, y, z], cylinder [r, length]; [<= 0] keeps the scenario's
    com_offset: [0.0, 0.0, 0.0]  # m, centre of mass from the object's centre (object frame)
    hold_time: -1.0           # s the object is held after a reset; < 0 keeps the scenario's (0.5)
    lockstep_timeout: 0.5     # wall s to wait for the tick's command
    paced_answer_window: 0.002  # paced, behind wall time: wall s a tick still waits for the answer
    command_timeout: 0.05     # simulated s a good command is held, then zero
    start_paused: false
    wait_for_grasp: true      # the world stands still at the grasp until the controller reports HOLD/TRACK (or the start service)
    diagnostics_period: 1.0   # wall s
    physics_step: 0.001       # s (start-up only)
    gravity: [0.0, 0.0, -9.81]  # m/s², palm frame (start-up only)
    viscous_friction: 0.001   # N·m·s/rad (start-up only)
    coulomb_friction: 0.0     # N·m (start-up only)
    joint_armature: [0.01]    # kg·m², reflected motor/gear inertia per joint, 1 or 16 values; an assumption (start-up only)
    torque_limit: 0.65        # N·m (start-up only)
    tip_friction: 1.0         # (start-up only)
    tip_rolling_friction: 0.002   # m, soft-tip rolling resistance lever (start-up only)
    tip_spinning_friction: 0.005  # m, soft-tip torsional friction lever (start-up only)
