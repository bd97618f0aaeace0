# Parameters of the simulator node (ros2 run blindgrasp_sim sim --ros-args --params-file <this>).
blindgrasp_sim:
  ros__parameters:
    mode: lockstep            # lockstep | paced
    scenario: sphere          # paper-prism | sphere | cube | cylinder
    mass: 0.0                 # kg; <= 0 keeps the scenario's
    friction: 0.0             # object lateral friction; <= 0 keeps the scenario's
    object_size: [-1.0]       # m; sphere [r], cube [edge], prism [x, y, z], cylinder [r, length]; [<= 0] keeps the scenario's
    com_offset: [0.0, 0.0, 0.0]  # m, centre of mass from the object's centre (object frame)
    object_shape: ""          # sphere | cube | box/prism | cylinder (with object_size); "" keeps the scenario's
    object_mesh: ""           # an .obj/.stl mesh for collision and visuals; "" none
    reach: [0.0]              # motions (6 values each, Δr) the grasp is planned to keep reachable; [0.0]: the scenario's
    hold_time: -1.0           # s the object is held after a reset; < 0 keeps the scenario's (0.5)
    start: grasp              # grasp: formed grasp | open: the hand at the pre-grasp posture, the object in its fixture until a grasp is reported or release_object
    pregrasp_distance: 0.03   # m each tip backs off from its planned contact in the open start (as far as the joints allow)
    lockstep_timeout: 0.5     # wall s to wait for the tick's command
    paced_answer_window: 0.01   # paced: wall s past a tick's wall time it still waits for the answer
    command_timeout: 0.05     # simulated s a good command is held, then zero
    start_paused: false
    wait_for_grasp: true      # the world stands still at the grasp until the controller reports HOLD/TRACK (or the start service)
    diagnostics_period: 1.0   # wall s
    marker_period: 0.1        # s of the world's stamps, RViz markers on sim_markers (0: none)
    physics_step: 0.001       # s (start-up only)
    gravity: [0.0, 0.0, -9.81]  # m/s², palm frame (start-up only)
    viscous_friction: 0.001   # N·m·s/rad (start-up only)
    coulomb_friction: 0.0     # N·m (start-up only)
    joint_armature: [0.01]    # kg·m², reflected motor/gear inertia per joint, 1 or 16 values; an assumption (start-up only)
    torque_limit: 0.65        # N·m (start-up only)
    tip_friction: 1.0         # (start-up only)
    tip_rolling_friction: 0.002   # m, soft-tip rolling resistance lever (start-up only)
    tip_spinning_friction: 0.005  # m, soft-tip torsional friction lever (start-up only)
    # Sensor models (object_pose: a camera/mocap pipeline; tactile_contacts: tactile fingertips)
    object_pose_rate: 30.0              # Hz of simulated time; 0: no object_pose
    object_pose_latency: 0.03           # s from the measurement (the stamp) to publication
    object_pose_position_noise: 0.001   # m, std per palm axis
    object_pose_orientation_noise: 0.01 # rad, std per palm axis (a small rotation composed with the true one)
    object_pose_dropout: 0.0            # fraction of samples lost, [0, 1)
    object_pose_dropout_burst: 0.0      # mean number of consecutive lost samples (>= 1); 0: independent losses
    tactile_enabled: true               # tactile_contacts every tick
    tactile_position_noise: 0.0005      # m, std per fingertip axis
    tactile_force_threshold: 0.1        # N; a contact is valid only above it
    tactile_force_noise: 0.05           # N, std
    tactile_measure_force: true         # false: normal_force NaN (a sensor without force)
    sensor_seed: 0                      # the same seed, the same noise and dropouts
