"""ROS-facing modules."""
