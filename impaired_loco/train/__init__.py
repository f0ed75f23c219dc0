"""Training of the fault-aware Go1 policy: vectorized MuJoCo env, random joint masking, teacher-student
joint status estimator, progressive curriculum, PPO, export and evaluation."""
