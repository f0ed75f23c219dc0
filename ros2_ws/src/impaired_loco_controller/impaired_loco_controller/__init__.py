"""ROS 2 nodes of the impaired-joint locomotion stack: policy, estimator, fault injection, trial recording.

The logic lives in the rclpy-free core package `impaired_loco`; the nodes here only wire topics, services
and parameters.
"""
