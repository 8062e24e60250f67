"""MCAP recording, reading and recovery in rosbag2's ``ros2`` profile (no ROS import needed)."""
