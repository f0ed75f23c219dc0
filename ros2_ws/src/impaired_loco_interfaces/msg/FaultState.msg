# The joint faults in force, one entry per joint in robot order (Go1 SDK motor order):
#   FR_hip, FR_thigh, FR_calf, FL_hip, FL_thigh, FL_calf, RR_hip, RR_thigh, RR_calf, RL_hip, RL_thigh, RL_calf

# Values of mode[i].
# Joint works normally.
uint8 NORMAL=0
# Motor outputs no torque: the joint swings freely.
uint8 ZERO_TORQUE=1
# Joint is held at lock_position[i].
uint8 LOCKED=2

# Stamp: when this state was published; frame_id unused.
std_msgs/Header header
# Fault mode of each joint: NORMAL, ZERO_TORQUE or LOCKED.
uint8[12] mode
# Position a LOCKED joint is held at (rad); NaN when the joint is not locked.
float64[12] lock_position
# When each fault began; zero (sec = 0, nanosec = 0) when the joint is NORMAL.
builtin_interfaces/Time[12] onset
# How long each fault lasts from its onset (s); 0 = until cleared.
float64[12] duration
