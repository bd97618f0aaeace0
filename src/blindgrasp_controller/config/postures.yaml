# Named hand postures for the controller's POSTURE mode: 16 joint angles [rad] each, in driver order
# (joint_0.0 ... joint_15.0: index 0-3, middle 4-7, ring 8-11, thumb 12-15; joint 0 of a finger is its
# abduction, of the thumb its roll). Either a list of 16 values or a map joint name -> angle naming all
# 16. Every angle must lie inside allegro_description's joint limits. The ring finger stays parked
# (0, 1.2, 1.2, 1.0) in all of them: the three-finger grasps never use it.
# Your own table: copy this file and set the controller's `posture_file` parameter to its path.
postures:
  # Fingers nearly straight, thumb rolled half-way in: a relaxed rest posture.
  home: [0.0, 0.2, 0.2, 0.2,   0.0, 0.2, 0.2, 0.2,   0.0, 1.2, 1.2, 1.0,   0.7, 0.2, 0.2, 0.2]
  # Slightly flexed, thumb opposed: half-way to a three-finger grasp of a ~75 mm object.
  ready: [0.1, 0.6, 0.6, 0.4,  0.1, 0.6, 0.6, 0.4,  0.0, 1.2, 1.2, 1.0,   1.2, 0.5, 0.1, 0.3]
  # Index and middle extended, thumb opposed and extended: room to place an object.
  open: [0.0, 0.0, 0.0, 0.0,   0.0, 0.0, 0.0, 0.0,   0.0, 1.2, 1.2, 1.0,   1.0, 0.2, 0.0, 0.0]
