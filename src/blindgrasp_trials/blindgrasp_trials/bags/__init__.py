"""A trial's data: the time series (trialdata) and their rosbag2 MCAP bags (bagfile); no rclpy."""
