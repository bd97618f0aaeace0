"""Running trials: the one trial protocol, on ROS processes (runner, recorder) or in one process (inprocess)."""
