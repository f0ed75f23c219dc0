# Parameters of policy_node (impaired_loco_controller). The node declares the same names and defaults
# (impaired_loco_controller/controller.py, ControllerConfig); a test keeps the two equal.
# Use: --ros-args --params-file config/policy_node.yaml (ros2 run / launch / the project CLI pass it).
# Every parameter is read at start-up only: the running node refuses a change (ros2 param set), use_sim_time too.
policy_node:
  ros__parameters:
    # Policy bundle: a name under policies/ or a directory path.
    policy: go1_fault_aware
    # onnxruntime runs the bundle's actor.onnx (exported and checked against TorchScript at export; no torch
    # needed; about half torchscript's inference time in the running node, benchmarks/runtime.json);
    # torchscript runs actor.pt.
    inference_backend: onnxruntime
    # true: stand up once the state is steady (autostart_settle), then walk once the stand-up ramp is done.
    # A short state gap only pauses it (a hold); after a forced damping (long gap, fall) it stays damped and
    # says so: recovery needs ~/stand, ~/walk.
    autostart: false
    # s of continuously fresh joint state, IMU and foot contacts before autostart stands up (a graph that
    # is still discovering its nodes can stall a bridge for tens of ms right after start-up).
    autostart_settle: 1.0
    # s without /cmd_vel before the command falls back to zero (a teleop that died stops the robot), reached
    # at the slew rates below.
    cmd_vel_timeout: 0.5
    # Slew-rate limits of the command the policy sees, per component: vx, vy (m/s^2) and yaw rate (rad/s^2).
    # A full-stick reversal handed over in one step made the simulated robot fall; at these rates no reversal
    # between the bundle's range corners did (benchmarks/command_slew.json). A stale command's zero and a new
    # command are both reached at these rates.
    slew_rate_vx: 1.0
    slew_rate_vy: 1.0
    slew_rate_yaw: 2.0
    # The ladder (docs/runtime_controller.md): s without joint state (in walk also IMU and foot contacts)
    # before the node holds its last command (it says so, and resumes when the state is back). At most 0.1.
    state_timeout: 0.05
    # s without that state before the hold ends in damping. > state_timeout, at most 0.5.
    state_damp_timeout: 0.25
    # s of the stand-up ramp from the measured pose to the default pose.
    stand_duration: 2.0
    # Nudge the 50 Hz grid (<= 0.1 ms per step) so each step runs just after a joint state arrives.
    align_to_state: true
    # Torch threads for inference; batch-1 inference is fastest on one and leaves the cores to others.
    torch_threads: 1
    # SCHED_FIFO priority of all the node's threads (needs CAP_SYS_NICE or an rtprio limit); 0 = off.
    realtime_priority: 0
    # s between /diagnostics messages.
    diagnostics_period: 1.0
    # Path of a CSV with every step's timing, written at exit; empty = off. Kept in memory until then
    # (about 40 MB per hour): for benchmarks and trials, not for a robot that runs all day.
    timing_log: ""
