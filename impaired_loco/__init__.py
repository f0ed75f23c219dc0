"""Core of the impaired-joint locomotion stack: robot spec, model, observation, faults, policy runtime.

Nothing in this package imports rclpy, so it is shared by training, the ROS nodes and the tests.
"""
