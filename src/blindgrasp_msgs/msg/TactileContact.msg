# One fingertip's measured contact, as a tactile fingertip driver fills it.
string finger                      # "index", "middle", "ring" or "thumb"
bool valid                         # a contact is measured (false: no contact, or the sensor has none)
geometry_msgs/Point point          # contact point in the fingertip frame [m]: origin at the fingertip
                                   # sphere centre (URDF link_*_tip), axes of the distal link
float64 normal_force               # normal force [N]; NaN when the sensor does not measure it
