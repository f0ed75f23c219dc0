"""The control loop of the impaired-joint locomotion stack: the policy node (policy, joint status estimator,
deadline loop) and the fault manager.

The logic lives in the rclpy-free core package `impaired_loco`; the nodes here only wire topics, services
and parameters. Driving is impaired_loco_teleop, recording impaired_loco_recording, starting it all
impaired_loco_bringup.
"""
