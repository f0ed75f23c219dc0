# Parameters of hw_bridge_node (go1_hw_bridge). The node declares the same names and defaults
# (go1_hw_bridge/settings.py and the config classes it groups); a test keeps the two equal. All are read at
# start-up. Write floats with a decimal point: ROS refuses an integer where a double was declared.
# Use: hw_bridge_node --ros-args --params-file config/hw_bridge.yaml -p transport:=udp
hw_bridge:
  ros__parameters:
    # "udp": the Go1's low-level UDP interface through Unitree's SDK binding; "can": MIT-mode motors via python-can.
    transport: udp

    udp:
      # The Go1 motor-control board (SDK UDP_SERVER_IP_BASIC); 127.0.0.1 for go1_emulator.
      robot_ip: 192.168.123.10
      # Its low-level port (UDP_SERVER_PORT).
      robot_port: 8007
      # Our port (the SDK's UDP_CLIENT_PORT); must be free.
      local_port: 8080
      # Newtons per raw footForce unit. The Go1 reports raw sensor counts: calibrate on the robot. The emulator sends N.
      foot_force_scale: 1.0

    can:
      # python-can interface: socketcan (Linux, `ip link set can0 up type can bitrate 1000000`), pcan, kvaser, virtual...
      interface: socketcan
      # One bus per leg: at 1 Mbit/s and 500 Hz a bus carries at most ~8 motors (command + reply per cycle).
      channels: [can0, can1, can2, can3]
      # bit/s, for interfaces that set it themselves (socketcan's is set with `ip link`).
      bitrate: 1000000
      # Per joint, robot order (FR hip thigh calf, FL, RR, RL): index into channels,
      joint_bus: [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3]
      # the motor's CAN id on that bus,
      motor_ids: [1, 2, 3, 1, 2, 3, 1, 2, 3, 1, 2, 3]
      # +1.0 or -1.0 (q_joint = direction * p_motor + zero_offset),
      direction: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      # and the joint angle (rad) at motor position 0.
      zero_offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      # CAN id the motors reply to (CAN_MASTER).
      master_id: 0
      # s a frame may wait for room in the transmit queue; 0 = never block the 500 Hz loop (a full queue is counted).
      send_timeout: 0.0
      # MIT full-scale ranges of the motor firmware (mit_can_motor.md 2.5): rad, rad/s, N m/rad, N m s/rad, N m.
      # These are the Mini Cheetah defaults; AK70-10 e.g. has v +-50, t +-25.
      p_min: -12.5
      p_max: 12.5
      v_min: -65.0
      v_max: 65.0
      kp_min: 0.0
      kp_max: 500.0
      kd_min: 0.0
      kd_max: 5.0
      t_min: -18.0
      t_max: 18.0

    safety:
      # Clamp position targets into robot_spec SAFE_POSITION_LOWER/UPPER (inside both the URDF and the SDK limits).
      clamp_positions: true
      # rad kept clear of those limits.
      position_margin: 0.0
      # Fraction of robot_spec.TORQUE_LIMIT (23.7 / 23.7 / 35.55 N m) allowed per joint, (0, 1]. On a real robot start
      # from config/hw_bridge_real_go1.yaml (0.3); this file is the emulator's.
      torque_limit_scale: 1.0
      # Gain caps (N m/rad, N m s/rad). kp 300 = robot_spec.LOCK_KP, so that a locked-joint fault can be emulated.
      kp_max: 300.0
      kd_max: 10.0
      # SDK PowerProtect: trip when sum |tauEst * dq| exceeds 100 W x factor for 6 cycles; 1..10, 0 = off.
      # The SDK examples use 1; walk-these-ways runs the Go1 with 9.
      power_protect_factor: 9
      # Trunk tilt from vertical (deg) that trips to damping (robot_spec.FALL_TILT); 0 = off.
      tilt_limit_deg: 60.0
      # The torque limit holds for every true joint state within this error of the reported one: |q - q_r| <=
      # position_error + v state_age, any velocity |dq| <= v = |dq_r| + velocity_error (a robot reporting speed it
      # does not have gets its gains scaled down, never a push). rad, rad/s, s.
      position_error: 0.01
      velocity_error: 1.0
      state_age: 0.004

    supervisor:
      # The stop ladder of a late or dead policy (impaired_loco.stop_ladder; the sim bridge runs the same):
      # s without /joint_commands (while following them) before the last command's pose is held (mode
      # command_late; its velocity targets and feed-forward removed). Commands back within hold_timeout are
      # followed again; after it the robot crouches fast to a low stance (stopping: a walking robot halts on its
      # feet; standing still tipped it over at 1 m/s), stays settle_duration, lies down over lie_down_duration and
      # damps: damping at most command_timeout + hold_timeout + stop_duration + settle_duration + lie_down_duration
      # (3.3 s) after the last command.
      command_timeout: 0.1
      # s of the hold: covers a stall of the policy's process up to 180 ms (measured: up to 111 ms at SCHED_FIFO,
      # 134 ms at normal priority on a loaded machine, benchmarks/stall.json); every 50 ms held at 1 m/s costs the
      # stop about 5 degrees of pitch (measured in MuJoCo).
      hold_timeout: 0.1
      # s to the crouch (0.2 s pitched the walking robot 33-49 degrees, 0.1 s 17-42), and crouched still.
      stop_duration: 0.1
      settle_duration: 1.0
      # s without a valid robot state (LowState / all motor replies) before damping.
      state_timeout: 0.05
      # s of the stand-up ramp (measured pose -> robot_spec.DEFAULT_JOINT_POS, STAND_KP/KD) and the lie-down ramp.
      stand_up_duration: 2.0
      lie_down_duration: 2.0
      # rad between /joint_commands targets and the measured joints beyond which enable_commands refuses to switch.
      handover_max_error: 0.3
      # s a /joint_commands stamp may lie ahead of this clock before the command is refused (older than
      # command_timeout is refused too: a replayed bag, a wrong clock).
      future_tolerance: 0.05

    loop:
      # Low-level loop rate (1 / robot_spec.LOWLEVEL_DT).
      rate_hz: 500.0
      # s busy-waited before each deadline to take out the sleep's wake-up latency; 0 = sleep only (less CPU).
      spin_s: 0.0002
      # Send a new /joint_commands message at once instead of at the next deadline.
      send_on_command: true
      # Cycles in the timing statistics on /diagnostics (5 s at 500 Hz).
      stats_window: 2500
      # SCHED_FIFO priority for all the node's threads (the SDK's InitEnvironment uses 95); 0 = normal scheduling.
      # On the robot's computer set 80 (docs/real_go1.md): on a loaded machine it is the difference between ~0.6 ms
      # and ~4 ms period jitter (benchmarks/hw_bridge.json). Off by default: on a shared development machine the
      # bridge would preempt the emulator and the policy node it is tested with. Needs root, CAP_SYS_NICE or an
      # rtprio limit (`ulimit -r`); without, the node warns and runs normally.
      realtime_priority: 0
      # Pin every bridge thread to this CPU; -1 = any. On the robot, a core of its own (kernel isolcpus=N, nothing
      # else pinned there) with realtime_priority: a loop that never waits for another process's work on its core
      # (benchmarks/hw_bridge.json: sched_fifo_pinned against sched_fifo).
      cpu: -1
      # Hz of the standard state topics for tools (/joint_states, /imu/data, /foot_contacts); 0 = every state.
      # /low_state carries every state for the controller. The three at every state cost the loop thread ~0.15 ms
      # per state and 8 % of a core (benchmarks/hw_bridge.json: all_topics against default).
      state_topics_rate: 50.0

    plausibility:
      # A robot state that fails these is not published nor used (impaired_loco.plausibility); the cause is counted
      # (invalid_<cause> on /diagnostics). Joint values, motor errors and temperature damp at once; IMU and foot
      # force after soft_limit in a row.
      # rad beyond robot_spec POSITION_LOWER/UPPER (URDF) a reported joint may be.
      position_margin: 0.15
      # x robot_spec VELOCITY_LIMIT a reported joint velocity may reach.
      velocity_factor: 1.5
      # rad a joint may move between two states beyond what velocity limit x time explains.
      jump_slack: 0.05
      # s added to the time between two states in that check: a loaded computer reads queued packets late.
      jump_time_slack: 0.05
      # | |quaternion| - 1 | allowed.
      quaternion_tolerance: 0.1
      # Per axis, the full scale of a MEMS IMU (2000 deg/s, 24 g): a gyroscope (rad/s) or accelerometer (m/s^2)
      # reading beyond it, or not finite, is refused like a bad quaternion.
      gyro_max: 35.0
      acc_max: 240.0
      # N per foot (after udp.foot_force_scale).
      foot_force_max: 1000.0
      # deg C: a hotter motor is not driven (damping); /diagnostics warns from temperature_warn.
      temperature_max: 85.0
      temperature_warn: 70.0
      # consecutive states with a bad IMU or foot force before damping.
      soft_limit: 5

    inputs:
      # The one node whose /faults are applied at the motors (fully qualified name). Messages while another node
      # publishes /faults too cannot be told apart and are refused (counted: faults_<cause> on /diagnostics).
      faults_source: /fault_manager
      # Who may release a latched e-stop (any node may latch one with /estop): "remote" (reset_chord held on the
      # Go1 remote, read from LowState, udp only), "console" (go1_estop_release on the robot's computer: a Unix
      # socket of this user's), "service" (/estop_reset from any node on the graph: simulation and tests only).
      estop_reset_authority: [console]
      # The console's Unix socket; "" = /tmp/go1_hw_bridge-<uid>/domain<ROS_DOMAIN_ID>_hw_bridge.sock (a directory
      # only this user may enter), where go1_estop_release looks by default.
      console_socket: ""
      # Remote buttons held alone (no other button) on plausible frames for reset_hold s to release the e-stop.
      reset_chord: [L2, select]
      reset_hold: 1.0
      # Remote buttons that latch the e-stop (damping) from the bridge itself, whatever else is held: the remote
      # stops the robot even while /joy is refused (another node publishing it). L2+B as on the Go1's firmware
      # (udp only: a CAN bus carries no remote).
      estop_chord: [L2, B]
