# Output of the joint status estimator: which joint, if any, is impaired.
#
# Classes: 0 = all joints normal; k in 1..12 = the joint with motor index k-1 (Go1 SDK motor order
#   FR_hip, FR_thigh, FR_calf, FL_hip, FL_thigh, FL_calf, RR_hip, RR_thigh, RR_calf, RL_hip, RL_thigh, RL_calf)
# is impaired.

# Stamp: time of the observation the estimate was computed from; frame_id unused.
std_msgs/Header header
# Probability of each class (sums to 1), the estimator's output at this step.
float32[13] probability
# The diagnosis: the probabilities through impaired_loco.diagnosis (an average over about 0.1 s and a hold before
# it changes; the evaluation scores the same filter): 0 = normal, k = motor index k-1 impaired.
uint8 status
# Short name of the impaired joint for status k (e.g. "FL_calf"); empty when status is 0.
string impaired_joint
# The averaged probability of the diagnosed class.
float32 confidence
# The estimator's latent estimate z_hat that the policy consumes (length set by the trained model).
float32[] latent
