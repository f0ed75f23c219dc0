"""Training of the fault-aware Go1 policy: vectorized MuJoCo env, random joint masking, teacher-student
joint status estimator, progressive curriculum, PPO, export and evaluation."""

import os

# torch's OpenMP threads spin while they wait for each other: on a shared two-core machine a spinning thread holds
# the core its partner needs, and the PPO update ran ~10x slower (one synthetic update 29.5 s spinning, 2.6-2.8 s
# passive, benchmarks/training.json). OpenMP reads this once, when torch loads it: set before training imports torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
