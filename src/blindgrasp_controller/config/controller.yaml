# Parameters of the blindgrasp controller node (node name `controller`).
# Two ready gain profiles (gain_profile):
#   paper_hardware    K_p = (500, 500, 500, 0.28, 0.28, 0.28), K_i = (50 x3, 0.6 x3), K_d = (0.008 x3, 0.16 x3)
#   paper_simulation  the epsilon rule with M_bar = diag(1, 1, 1, .01, .01, .01), K1 = I, K2 = 2.5 I, epsilon = 0.008:
#                     K_p = 313.5 / 3.135, K_i = 125 / 1.25, K_d = 127.5 / 1.275 (translation / rotation)
# and custom (kp/ki/kd below) or custom_epsilon (m_bar/k1/k2/epsilon). kp_scale/ki_scale/kd_scale multiply any
# profile per axis: the paper's simulation K_d is unstable when sampled at 333 Hz with real contacts; a pybullet run
# will want e.g. kd_scale: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1].
controller:
  ros__parameters:
    controller: proposed            # proposed | conventional
    gain_profile: paper_hardware    # paper_hardware | paper_simulation | custom | custom_epsilon
    kp: [500.0, 500.0, 500.0, 0.28, 0.28, 0.28]
    ki: [50.0, 50.0, 50.0, 0.6, 0.6, 0.6]
    kd: [0.008, 0.008, 0.008, 0.16, 0.16, 0.16]
    m_bar: [1.0, 1.0, 1.0, 0.01, 0.01, 0.01]
    k1: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    k2: [2.5, 2.5, 2.5, 2.5, 2.5, 2.5]
    epsilon: 0.008
    kp_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    ki_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    kd_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    internal_force_gain: 80.0       # k_f [N/m], the paper's value for both laws
    fingers: [index, middle, thumb]
    startup_mode: "OFF"             # OFF | HOLD | TRACK (quoted: YAML would read OFF as false)
    nominal_object_mass: 0.1        # m_hat_o [kg], the paper's deliberately wrong nominal mass
    gravity: [0.0, 0.0, -9.81]      # palm frame [m/s^2]; palm +z up
    hand_gravity_compensation: true
    dither_enabled: false           # the paper's hardware runs used it: set true on the real hand
    dither_frequency: 150.0
    tolerance: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # default tolerance band; 0 = none (requests can set it)
    tolerance_gating: true
    gating_fraction: 1.0            # gate closes inside this fraction of the band, opens outside it (1 = the paper)
    crossing_reset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # fraction of each axis's integral dropped at its first zero crossing (ours); zeros = the paper
    integral_limit: [5.0, 5.0, 5.0, 0.3, 0.3, 0.3]
    freeze_integrator_on_saturation: true
    torque_limit: 0.65              # [N m], applied last to every joint
    park_position: [0.0, 1.2, 1.2, 1.0]   # unused (ring) finger posture [rad]
    park_kp: [0.3, 0.3, 0.3, 0.3]
    park_kd: [0.003, 0.003, 0.003, 0.003]
    ramp_duration: 2.0
    max_ramp_duration: 60.0
    max_translation: 0.05
    max_rotation: 1.0
    max_abs_beta: 1.3
    min_cos_beta: 0.1
    max_dt: 0.05
    null_space_stiffness: 0.0       # K_n [N m/rad], null-space posture of the redundant joints (ours); 0 = the paper's law
    null_space_damping: 0.0         # D_n [N m s/rad]
    task_frame: fingertips          # fingertips | contacts (tactile_contacts) | object_pose (vision/mocap)
    squeeze_friction: 0.0           # > 0: k_f grows to keep each tip's force in a cone of this mu (ours); 0 = the paper
    attitude_frame: palm            # palm (the paper's gamma_a) | grasp (measured from the frame at x(0): gamma_a(0) = 0)
    object_pose_timeout: 0.2        # s; older: x follows the fingertips alone (no jump), WARN
    pose_correction_time: 0.3       # s, blending of each pose sample (averages the camera noise)
    pose_learn_rolling: true        # learn the object's turn per turn of the tips (rolling), propagate with it
    pose_dither: false              # object_pose: no dither (it lets the object slide over the tips)
    contact_timeout: 0.05           # s
    contact_damping_scale: true     # contacts: rotational K_d x (l_c/l_t)^2 (the fingertips' joint damping)
    palm_frame: palm_link           # frame_id object_pose must carry
    check_reach: true               # set_reference refuses goals the fingers cannot reach (controller's model)
    reach_margin: 0.01              # rad kept from the joint limits along the motion
    allow_unreachable: false        # true: accept such goals with a warning
    max_grasp_condition: 1000000.0  # cond(G G^T) above which the manipulation term is off (sphere grasp: 2.8e3)
    joint_damping: -1.0             # conventional: < 0 = matched (the proposed law's K_d de/dt through G^+)
    attitude_gain: -1.0             # conventional: < 0 = mean rotational K_p / 2
    posture_file: ""                # POSTURE's table of named postures; "" = share/blindgrasp_controller/config/postures.yaml
    posture_kp: 0.5                 # POSTURE joint stiffness [N m/rad]
    posture_kd: 0.005               # POSTURE joint damping [N m s/rad]
    posture_speed: 1.0              # POSTURE ramp's peak joint speed [rad/s]
    mode_torque_rate: 2.0           # N m/s: torque rate limit after a change into or out of POSTURE/GRAVITY/GRASP
    grasp_stiffness: 200.0          # GRASP: tip spring toward its closing point [N/m]
    grasp_damping: 1.0              # GRASP: tip damping [N s/m]
    grasp_speed: 0.05               # GRASP: closing points' speed toward the tips' centroid [m/s]
    grasp_stop_speed: 0.005         # GRASP: a tip slower than this has stopped [m/s]
    grasp_contact_time: 0.2         # GRASP: all tips stopped and pressing this long: HOLD [s]
    grasp_min_spread: 0.02          # GRASP: tips stopped closer than this hold nothing [m]
    grasp_min_torque: 0.05          # GRASP: a stopped finger presses on something only with this joint torque [N m]
    grasp_timeout: 5.0              # GRASP: no contact this long: POSTURE grasp_open_posture [s]
    grasp_open_posture: open        # GRASP: the posture opened to without contact
    joint_state_timeout: 0.05
    clock_wall_timeout: 5.0         # s, with use_sim_time: no joint state for this long (sim stalled or gone): zero effort, WARN
    watchdog_period: 0.01
    diagnostics_period: 1.0
    marker_period: 0.1              # s, RViz markers on controller_markers (0: none)
    executor: events
