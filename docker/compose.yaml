# The stack as containers of one image (docker/Dockerfile.onboard, built once by the `policy` service), on the
# host's network. Run from the repository root; docs/onboard.md ("Run") has the
# whole recipe (host setup, CAN, what each variable does).
#   docker compose -f docker/compose.yaml build
#   docker compose -f docker/compose.yaml --profile robot up      # hw_bridge + policy + fault_manager + recorder
#   docker compose -f docker/compose.yaml --profile sim up        # the same with sim instead of hw_bridge
#   docker compose -f docker/compose.yaml down                    # SIGTERM: the bag closes, the bridge damps
# Each service runs its node executable directly under tini (the image's entrypoint), never `ros2 run`, so the
# stop signal reaches the node. The commands start the nodes as `python -m impaired_loco_bringup.cli bringup`
# and bringup.launch.py do (same executables, parameter files and overrides; test_onboard_image.py compares).
# Not run on the development machine (no Docker engine there): docker/README.md says what was checked.

x-onboard: &onboard
  image: impaired-loco/onboard:latest
  # UDP to the robot (192.168.123.0/24), DDS discovery and SocketCAN interfaces all live in the host's network
  # namespace.
  network_mode: host
  # The stack's nodes talk over UDP alone (below); the host's IPC namespace and user still let a shared-memory
  # client outside (a `ros2 topic echo` with Fast DDS's defaults) and the bags' owner be the host user.
  ipc: host
  user: "${HOST_UID:-1000}:${HOST_GID:-1000}"
  # Real time: SCHED_FIFO for the nodes' threads. CAP_SYS_NICE for a root user; the rtprio limit is what lets the
  # non-root user above set SCHED_FIFO (up to 99); memlock: pages of a real-time process stay in RAM.
  cap_add: [SYS_NICE]
  ulimits:
    rtprio: 99
    memlock: -1
  working_dir: /opt/impaired_loco
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    # The graph stays on this computer, discovered over UDP alone: the project's Fast DDS profile, as the
    # launcher and the tests give the nodes (processes.localhost_discovery). Not LOCALHOST, which adds Fast DDS's
    # shared-memory transport: its discovery of a joining node (each `docker compose run ... ros2 service call`)
    # stops a node's sends for ~0.33 s, and the walking robot damps (docs/real_go1.md, "Who can command the
    # robot"). Deliberately not read from the shell's ROS_* variables, where LOCALHOST is common. An operator
    # laptop: DISCOVERY_RANGE=SUBNET FASTDDS_PROFILE= ROS_STATIC_PEERS=<laptop IP> (docs/real_go1.md).
    ROS_AUTOMATIC_DISCOVERY_RANGE: ${DISCOVERY_RANGE:-SYSTEM_DEFAULT}
    FASTRTPS_DEFAULT_PROFILES_FILE: ${FASTDDS_PROFILE-/opt/impaired_loco/ros2_ws/install/impaired_loco_ros/share/impaired_loco_ros/config/fastdds_localhost_udp.xml}
    ROS_STATIC_PEERS: ${ROS_STATIC_PEERS:-}
    ROS_PYTHON_CHECK_FIELDS: "1"
    # Writable places for a user that may have no home in the image.
    ROS_LOG_DIR: /tmp/ros_log
    MPLCONFIGDIR: /tmp/matplotlib
  volumes:
    - ../policies:/opt/impaired_loco/policies:ro
  # SIGTERM (tini forwards it), then this long before SIGKILL: the recorder closes its bag, a bridge damps.
  stop_signal: SIGTERM
  stop_grace_period: 15s
  restart: "no"

services:
  policy:
    <<: *onboard
    build:
      context: ..
      dockerfile: docker/Dockerfile.onboard
    command: [ros2_ws/install/impaired_loco_controller/lib/impaired_loco_controller/policy_node, --ros-args,
              --params-file, ros2_ws/install/impaired_loco_controller/share/impaired_loco_controller/config/policy_node.yaml,
              -p, "policy:=${POLICY:-go1_fault_aware}", -p, "autostart:=false", -p, "realtime_priority:=10"]

  fault_manager:
    <<: *onboard
    pull_policy: never  # the image `policy` builds; not in any registry
    command: [ros2_ws/install/impaired_loco_controller/lib/impaired_loco_controller/fault_manager, --ros-args,
              --params-file, ros2_ws/install/impaired_loco_controller/share/impaired_loco_controller/config/fault_manager.yaml]

  # /robot_description, /tf_static, /tf: the robot in RViz or Foxglove, and in the recorded bags.
  tf:
    <<: *onboard
    pull_policy: never  # the image `policy` builds; not in any registry
    command: [ros2_ws/install/impaired_loco_bringup/lib/impaired_loco_bringup/tf_publisher, --ros-args,
              --params-file, ros2_ws/install/impaired_loco_bringup/share/impaired_loco_bringup/config/tf_publisher.yaml]

  recorder:
    <<: *onboard
    pull_policy: never  # the image `policy` builds; not in any registry
    command: [ros2_ws/install/impaired_loco_recording/lib/impaired_loco_recording/trial_recorder, --ros-args,
              --params-file, ros2_ws/install/impaired_loco_recording/share/impaired_loco_recording/config/trial_recorder.yaml]
    volumes:
      - ../policies:/opt/impaired_loco/policies:ro
      - ../bags:/opt/impaired_loco/bags

  # The real Go1 over low-level UDP (or MIT CAN motors with TRANSPORT=can and can0 up on the host). Starts in
  # damping, with the commissioning parameters loaded over the defaults (hw_bridge_real_go1.yaml: PowerProtect 1,
  # the loop pinned to CPU 3; docs/real_go1.md, "Safety first"); TORQUE_LIMIT_SCALE 0.3 for the first sessions.
  hw_bridge:
    <<: *onboard
    pull_policy: never  # the image `policy` builds; not in any registry
    profiles: [robot]
    command: [ros2_ws/install/go1_hw_bridge/lib/go1_hw_bridge/hw_bridge_node, --ros-args,
              --params-file, ros2_ws/install/go1_hw_bridge/share/go1_hw_bridge/config/hw_bridge.yaml,
              --params-file, ros2_ws/install/go1_hw_bridge/share/go1_hw_bridge/config/hw_bridge_real_go1.yaml,
              -p, "transport:=${TRANSPORT:-udp}", -p, "udp.robot_ip:=${GO1_IP:-192.168.123.10}",
              -p, "udp.robot_port:=${GO1_PORT:-8007}", -p, "udp.local_port:=${LOCAL_PORT:-8080}",
              -p, "safety.torque_limit_scale:=${TORQUE_LIMIT_SCALE:-0.3}",
              -p, "loop.realtime_priority:=${BRIDGE_RT_PRIORITY:-80}", -p, "loop.cpu:=${BRIDGE_CPU:-3}"]

  sim:
    <<: *onboard
    pull_policy: never  # the image `policy` builds; not in any registry
    profiles: [sim]
    command: [chrt, --fifo, "10", ros2_ws/install/go1_sim_bridge/lib/go1_sim_bridge/sim_bridge_node, --ros-args,
              --params-file, ros2_ws/install/go1_sim_bridge/share/go1_sim_bridge/config/sim_bridge.yaml]
