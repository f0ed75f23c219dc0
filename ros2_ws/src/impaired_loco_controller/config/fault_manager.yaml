# Parameters of fault_manager (impaired_loco_controller). The node declares the same names and defaults
# (impaired_loco_controller/fault_manager_node.py, FaultManagerConfig); a test keeps the two equal.
# Use: --ros-args --params-file config/fault_manager.yaml
fault_manager:
  ros__parameters:
    # s between periodic /faults messages (2 Hz); one is also sent on every change. Read at start-up only.
    publish_period: 0.5
    # s: lock_position NaN ("lock where it is") needs a /joint_states message at most this old.
    joint_state_max_age: 0.5
