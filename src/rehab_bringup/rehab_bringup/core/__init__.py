"""ROS-free core: numpy in, numpy out; no rclpy import here."""
