# The robot's low-level state of one bridge tick, for the controller: joints, IMU and feet in one message.
#
# Both bridges (go1_sim_bridge, go1_hw_bridge) publish it on /low_state after every state they get, so the
# policy node takes one message per tick instead of three (JointState, Imu, FootContacts); the standard topics
# stay, for tools, at the bridge's state_topics_rate (docs/INTERFACES.md).
# Arrays are in robot order, the Go1 SDK motor order (motor index 0..11), not by name:
#   FR_hip, FR_thigh, FR_calf, FL_hip, FL_thigh, FL_calf, RR_hip, RR_thigh, RR_calf, RL_hip, RL_thigh, RL_calf

# Stamp: when the state was measured (sim time in simulation); frame_id unused.
std_msgs/Header header
# Joint positions (rad), velocities (rad/s) and torques (N m: applied in simulation, estimated on the robot).
float64[12] position
float64[12] velocity
float64[12] effort
# False when the bridge has no IMU reading (e.g. the CAN transport); then the next three fields are zero.
bool imu_valid
# Trunk orientation as a unit quaternion in geometry_msgs/Quaternion order (x, y, z, w), frame imu.
float64[4] orientation
# Angular velocity (rad/s) and linear acceleration (m/s^2) in the imu frame (REP-103).
float64[3] angular_velocity
float64[3] linear_acceleration
# False when the bridge has no foot force reading; then the next two fields are zero / false.
bool feet_valid
# Normal force on each foot (N), leg order FR, FL, RR, RL, and contact: force > robot_spec.FOOT_CONTACT_FORCE.
float64[4] foot_force
bool[4] foot_contact
