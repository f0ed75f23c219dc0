# Parameters of tf_publisher (impaired_loco_bringup). The node declares the same names and defaults
# (impaired_loco_bringup/tf_publisher_node.py, TfPublisherConfig); a test keeps the two equal.
tf_publisher:
  ros__parameters:
    # URDF to publish on /robot_description and to take the joint tree from; empty = the Go1's
    # impaired_loco/assets/go1.urdf (generated from the MJCF).
    robot_description: ""
    # Hz of /tf (the joint states come at 250-500 Hz; RViz and Foxglove need far less).
    rate: 50.0
    # Link frames from /joint_states on /tf, and the fixed frames on /tf_static. false on a full install where
    # the standard robot_state_publisher does this (this node then publishes only odom -> base_link).
    publish_joint_frames: true
    # odom -> base_link on /tf from /odom (the sim bridge's ground truth).
    publish_odom: true
