# Commissioning parameters for a real Go1: load AFTER config/hw_bridge.yaml, which holds every default.
#   hw_bridge_node --ros-args --params-file config/hw_bridge.yaml --params-file config/hw_bridge_real_go1.yaml
# Start here on a new robot (docs/real_go1.md "Commissioning"). Raise step by step, with the robot on a stand
# first, and only after a trial at the current step ran without a safety trip:
#   torque_limit_scale 0.3 -> 0.5 -> 0.7 -> 1.0; power_protect_factor 1 (100 W) -> 3 -> 6 -> 9 (walking gaits need
#   a few hundred W; walk-these-ways runs with 9).
hw_bridge:
  ros__parameters:
    transport: udp
    udp:
      robot_ip: 192.168.123.10
    safety:
      # 30 % of robot_spec.TORQUE_LIMIT: 7.1 / 7.1 / 10.7 N m, enough to stand and hold, not to hurt.
      torque_limit_scale: 0.3
      # As the SDK examples: PowerProtect(cmd, state, 1), 100 W.
      power_protect_factor: 1
    inputs:
      # The operator's own devices release an e-stop, never the network: L2+select held 1 s on the remote, or
      # go1_estop_release on the robot's computer (docs/real_go1.md "E-stop").
      estop_reset_authority: [remote, console]
    loop:
      # On the robot's computer (root or CAP_SYS_NICE): SCHED_FIFO for every bridge thread.
      realtime_priority: 80
      # ... on a core of its own (every computer of a Go1 has 4 or more; best with the kernel's isolcpus=3):
      # command -> packet p99 0.71-1.52 ms in four runs against 1.3-1.8 unpinned, period jitter p99 0.26-0.43 ms
      # (benchmarks/hw_bridge.json, sched_fifo_pinned). -1 where the computer has fewer cores.
      cpu: 3
