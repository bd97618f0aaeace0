# Contact between one fingertip and the object (simulator only; for evaluation).
string finger                      # "index", "middle", "ring" or "thumb"
bool in_contact                    # at least one contact point between this fingertip and the object
float64 normal_force               # sum of normal forces [N]
float64 slip_speed                 # tangential relative speed at the contact [m/s]
geometry_msgs/Point position       # mean contact point in the palm frame [m]
