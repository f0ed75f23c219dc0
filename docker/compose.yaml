# Simulation, policy and trial recorder as three containers on one host, talking ROS 2 over the host network.
# They use the onboard image (full ROS 2 Jazzy from apt) because `ros2 run` exists only there.
#   ROS_DOMAIN_ID=42 docker compose -f docker/compose.yaml up --build
# The node executables are written by the engineers who own those packages; see README.md "Status".
# Not run on the development machine (no Docker engine there): see docker/README.md.

x-ros-node: &ros-node
  image: impaired-loco/onboard:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile.onboard
  # DDS discovery over the host's interfaces; the same ROS_DOMAIN_ID as any host tools that should see them.
  network_mode: host
  # FastDDS uses shared memory between participants it sees on the same host: share the IPC namespace.
  ipc: host
  environment:
    ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-42}
    MUJOCO_GL: osmesa
  restart: "no"

services:
  sim:
    <<: *ros-node
    command: ["ros2", "run", "go1_sim_bridge", "sim_bridge_node"]

  policy:
    <<: *ros-node
    command: ["ros2", "run", "impaired_loco_controller", "policy_node"]
    depends_on: [sim]
    volumes:
      - ../policies:/opt/impaired_loco/policies:ro

  tf:
    <<: *ros-node
    # /robot_description, /tf_static, /tf: the robot in RViz or Foxglove, and in the recorded bags.
    command: ["ros2", "run", "impaired_loco_controller", "tf_publisher"]
    depends_on: [sim]

  recorder:
    <<: *ros-node
    command: ["ros2", "run", "impaired_loco_controller", "trial_recorder"]
    depends_on: [sim]
    working_dir: /opt/impaired_loco
    volumes:
      - ../bags:/opt/impaired_loco/bags
