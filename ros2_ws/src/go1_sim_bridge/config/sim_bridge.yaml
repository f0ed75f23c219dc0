# Parameters of sim_bridge_node (go1_sim_bridge). The node declares the same names and defaults
# (go1_sim_bridge/settings.py, SimBridgeConfig); a test keeps the two equal.
# Use: --ros-args --params-file config/sim_bridge.yaml (ros2 run / launch pass it; so can the pip world).
# Add `use_sim_time: true` to stamp messages with sim time and publish /clock.
sim_bridge:
  ros__parameters:
    # MuJoCo model: "full" = the model as written (elliptic cones, condim-6 feet, self-collisions), what
    # policies/EVAL.md reports; "training" = the contact/solver simplifications of most training envs (its PD
    # servos turned back into torque motors, the PD law runs in the bridge).
    model_variant: full
    # true: advance exactly CONTROL_DECIMATION (5) physics steps per /joint_commands message (deterministic tests).
    lockstep: false
    # s of sim time without a /joint_commands message before the motors go to damping (kp 0, kd DAMPING_KD).
    command_timeout: 0.1
    # Raise the MuJoCo Newton solver's iteration cap to at least this. The training variant's cap of 4 diverged
    # within 3-10 s of the robot lying on the floor; Newton stops at its tolerance first whenever it converges
    # (about 2 iterations while standing), so a higher cap only changes the hard steps. The full model has 100.
    min_solver_iterations: 10
    # true: open the MuJoCo passive viewer (needs a display).
    viewer: false
    # Offscreen video: a directory for PNG frames, or a .gif file; empty = off. Headless: MUJOCO_GL=osmesa.
    video_path: ""
    # One video frame every N physics steps (10 -> 25 frames per sim second; fewer if the renderer is slow).
    video_every_n_steps: 10
    # Video frame size, px.
    video_width: 320
    video_height: 240
    # Publish ground-truth /odom (odom -> base_link, twist in base_link).
    publish_odom: true
    # "lying" = on the floor in robot_spec.LYING_JOINT_POS, as a real Go1 powers up (the policy node stands it
    # up); "standing" = the home keyframe (a standing robot in passive sags to the floor first).
    initial_pose: lying
    # Sim seconds per wall second (ignored in lock-step).
    realtime_factor: 1.0
    # Hz of /joint_states, /imu/data and /foot_contacts, the state for tools (recorder, rviz); 0 = every
    # physics step. /low_state, the controller's input, goes out at every step whatever this says.
    state_topics_rate: 50.0
    # The one node whose /joint_commands are taken, fully qualified (/policy_node); "" = the first node seen
    # publishing them alone, followed from then on (across its restarts). While several nodes publish, none is.
    command_source: ""
    # The one node whose /faults are applied (fully qualified); any other publisher's are refused and counted.
    faults_source: /fault_manager
