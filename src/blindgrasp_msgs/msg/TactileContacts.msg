# Measured fingertip contacts of the hand, one message per sensor cycle (docs/architecture.md).
std_msgs/Header header             # stamp: time of the measurement (used for staleness); frame_id unused
TactileContact[] contacts          # any order, each finger at most once; a finger not listed has no contact
