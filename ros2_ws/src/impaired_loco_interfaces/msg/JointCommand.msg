# Low-level command for the 12 joints of the Go1, one PD + feed-forward target per joint.
#
# Arrays are in robot order, the Go1 SDK motor order (motor index 0..11):
#   FR_hip, FR_thigh, FR_calf, FL_hip, FL_thigh, FL_calf, RR_hip, RR_thigh, RR_calf, RL_hip, RL_thigh, RL_calf
# The motor applies
#   tau_out = kp * (q - q_meas) + kd * (dq - dq_meas) + tau
# where q_meas, dq_meas are the measured joint position and velocity.

# Stamp: when the command was computed; frame_id unused.
std_msgs/Header header
# Target joint positions (rad).
float64[12] q
# Target joint velocities (rad/s).
float64[12] dq
# Position gains (N m/rad).
float64[12] kp
# Velocity gains (N m s/rad).
float64[12] kd
# Feed-forward torques (N m).
float64[12] tau
