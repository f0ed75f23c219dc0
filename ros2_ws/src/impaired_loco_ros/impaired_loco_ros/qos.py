"""The QoS profiles of docs/INTERFACES.md, for every node, script and test of the stack.

One definition: a best-effort publisher and a reliable subscriber on the same topic never connect, which is the
kind of silent mismatch that a copy per package invites.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# /low_state, /joint_states, /imu/data, /foot_contacts, /odom, /joint_commands: high rate, the newest sample counts.
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
# /cmd_vel, /joint_status, /diagnostics: low rate, each message matters.
RELIABLE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# /faults: latched, so that a bridge or recorder started later still gets the faults in force.
FAULTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# /clock: the simulator's time; only the newest matters, but it must arrive.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)

# /tf: as tf2's TransformBroadcaster (reliable, depth 100); /tf_static and /robot_description: latched, as
# tf2's StaticTransformBroadcaster and robot_state_publisher, so RViz or a recorder started later gets them.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Every service and client of the stack (/inject_fault, ~/stand, /estop, ...): rclpy's default keeps 10, and a burst
# of callers beyond that lost requests with no answer and no log line (of 50 at once on /inject_fault, 10 were
# handled); on a client, answers to a burst were lost the same way. 1000 is what rclpy's own parameter services keep
# for the same reason (qos_profile_parameters). test_service_burst.py fires 50 at once.
SERVICE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Each topic of docs/INTERFACES.md and its profile, for code that handles topics as data (the trial recorder).
TOPIC_QOS: dict[str, QoSProfile] = {
    "/low_state": SENSOR_QOS,
    "/joint_states": SENSOR_QOS,
    "/imu/data": SENSOR_QOS,
    "/foot_contacts": SENSOR_QOS,
    "/odom": SENSOR_QOS,
    "/joint_commands": SENSOR_QOS,
    "/cmd_vel": RELIABLE_QOS,
    "/joint_status": RELIABLE_QOS,
    "/diagnostics": RELIABLE_QOS,
    "/faults": FAULTS_QOS,
    "/clock": CLOCK_QOS,
    "/tf": TF_QOS,
    "/tf_static": LATCHED_QOS,
    "/robot_description": LATCHED_QOS,
    # /joy is published reliable (as the joy package does); best effort here receives it and a best-effort one.
    "/joy": SENSOR_QOS,
}
