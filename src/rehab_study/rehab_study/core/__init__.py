"""ROS-free study math: the trial plan, aggregation, effect sizes, bootstrap intervals."""
