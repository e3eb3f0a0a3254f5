"""rosbag2-compatible (Jazzy, MCAP) recording, reading, recovery and playback timing (no ROS)."""
