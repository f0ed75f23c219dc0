# Foot contact of the four feet of the Go1, from the foot force readings.
#
# Arrays are in leg order FR, FL, RR, RL (the order of the legs in the Go1 SDK motor order).

# Stamp: when the forces were measured; frame_id unused.
std_msgs/Header header
# Normal force on each foot (N), >= 0. On the real Go1 the foot force sensor reading converted to newtons;
# in simulation the MuJoCo touch sensor at the foot.
float64[4] force
# True when the foot is in contact with the ground: force > impaired_loco.robot_spec.FOOT_CONTACT_FORCE.
bool[4] contact
