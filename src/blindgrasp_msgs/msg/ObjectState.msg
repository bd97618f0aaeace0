# Ground-truth state of the grasped object (simulator only; for evaluation, never for control).
std_msgs/Header header             # frame_id: the palm frame
geometry_msgs/Pose pose            # centre of mass in the palm frame [m], orientation quaternion
geometry_msgs/Twist twist          # linear [m/s] and angular [rad/s] velocity in the palm frame
bool held                          # still fixed by the start-up hold (released at hold_time)
bool dropped                       # true once the object has been judged lost (latched until reset)
float64 drop_time                  # simulated time of the drop [s], or -1 if not dropped
uint8 contacts                     # number of fingertips touching the object
