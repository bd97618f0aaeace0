# Per-fingertip contact state, published by the simulator every control cycle.
std_msgs/Header header             # frame_id: the palm frame
FingertipContact[] fingertips      # one entry per fingertip, fixed order index, middle, ring, thumb
