# State of the manipulation controller, published once per control cycle (333 Hz).
# Task-frame vectors are (p_a x, y, z [m], gamma_a alpha, beta, gamma [rad]): the grasp centroid in the
# palm frame and the XYZ Euler angles of R_0^T R_pa, R_pa the virtual frame's orientation in the palm
# frame and R_0 = attitude_base (the identity under attitude_frame "palm", the paper's gamma_a; the
# frame's orientation when x(0) was taken under "grasp", so that x(0) has gamma_a = 0).

uint8 MODE_OFF = 0     # zero effort is commanded
uint8 MODE_HOLD = 1    # reference frozen at the virtual frame seen when hold was entered
uint8 MODE_TRACK = 2   # reference follows the last accepted SetReference request
uint8 MODE_POSTURE = 3 # joint PD with gravity compensation to a named posture (field posture)
uint8 MODE_GRAVITY = 4 # hand gravity compensation only
uint8 MODE_GRASP = 5   # closing the used fingers on an object (HOLD follows by itself on contact)

std_msgs/Header header             # stamp: time of the joint state the command was computed from
string controller                  # "proposed" (Shaw-Cortez et al.) or "conventional" (Tahara et al. 2010)
string task_frame                  # source of x this cycle: "fingertips", "contacts" or "object_pose"
string task_frame_requested        # the task_frame parameter; differs from task_frame while falling back
uint8 mode                         # one of MODE_*
uint64 cycle                       # control cycles since start
string posture                     # MODE_POSTURE: the posture being approached; empty otherwise
bool torque_rate_limited           # a mode change's torque rate limit shaped this cycle's command
string event                       # a mode change the controller made by itself this cycle (GRASP's outcome); usually empty

float64[6] x                       # virtual frame x = (p_a [m], gamma_a [rad])
geometry_msgs/Quaternion attitude_base  # R_0 in the palm frame: R_pa = R_0 Rx(alpha) Ry(beta) Rz(gamma)
float64[6] x_dot                   # task-frame velocity dx/dt [m/s, rad/s]
float64[6] x_initial               # x(0): virtual frame when the controller took the grasp [m, rad]
float64[6] reference               # reference r(t) in force this cycle (ramped) [m, rad]
float64[6] reference_goal          # end point of the reference ramp [m, rad]
float64[6] error                   # e = x - r, angles wrapped to (-pi, pi] [m, rad]
float64[6] error_rate              # de/dt [m/s, rad/s]
float64[6] manipulation_wrench     # u_m: force [N] and moment [N m] on the virtual frame
float64[6] integrator              # integral of e dt [m s, rad s]
float64[6] tolerance               # per-axis set-point tolerance [m, rad]
bool[6] in_tolerance               # |e_i| <= tolerance_i
bool all_in_tolerance              # every axis in tolerance
bool integrator_frozen             # integrator held (in tolerance, or anti-windup)
bool dither_active                 # static-friction dither applied this cycle
bool saturated                     # at least one joint torque was clipped this cycle
uint8 saturated_joints             # number of joints clipped this cycle
float64 internal_force_gain        # k_f [N/m]

float64 loop_period                # time since the previous cycle [s]
float64 compute_time               # time spent computing this cycle's command [s]
