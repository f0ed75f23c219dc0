"""ROS 2 bridge that runs the Go1 MuJoCo model and exposes the same topics and services as the hardware bridge.
"""
