"""ROS 2 bridge to the real Go1: low-level UDP (SDK v3.8) transport, protocol codec, watchdog and the ROS wiring.
"""
