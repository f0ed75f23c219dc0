"""QoS profiles of docs/INTERFACES.md for this package's nodes and scripts (one definition, not one per file)."""

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

# /joint_states, /imu/data, /foot_contacts, /odom, /joint_commands: best effort, keep last 10.
SENSOR_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=10)
# /cmd_vel, /joint_status, /diagnostics: reliable, keep last 10.
RELIABLE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
