# go1_baseline from scratch: the paper's baseline (legged_gym-style PPO: no masking, no estimator, no
# curriculum) under the same randomization and the same PPO budget as recipes/go1_fault_aware.yaml, so that
# Table I compares the methods and nothing else. The shipped bundle came by another road (docs/training.md:
# an earlier bundle fine-tuned 600 iterations under this randomization).
#
#   make train RECIPE=go1_baseline [ARGS="--resume"]
name: go1_baseline
description: >-
  the paper's baseline (no masking, no estimator) from scratch under go1_fault_aware's randomization
  and budget

seeds:
  # Every set explicit and disjoint from the others (validated at load). The report seeds are the shipped
  # bundles' (policies/*/metadata.json report_seeds), so the recipe's bundle is compared on the same episodes.
  selection: {evaluation: [3000, 3001], grid: [3002, 3003, 3004], fall_screen: [3005, 3006, 3007, 3008]}
  report: {evaluation: [2000], grid: [2001, 2002, 2003], fall_screen: [2004, 2005, 2006, 2007]}

stages:
  - name: ppo
    kind: train
    variant: baseline
    iterations: 3000
    seed: 0
    num_envs: 1024
    checkpoint_interval: 50
    candidates: [2500, 2750, 3000]           # checkpoints handed to the selection
    env:                                     # the transfer randomization (docs/training.md, "Training for transfer")
      episode_length_s: 20.0
      friction_range: [0.2, 1.25]
      restitution_range: [0.0, 0.4]
      added_mass_range: [-1.0, 3.0]
      com_offset: 0.04
      motor_strength_range: [0.9, 1.1]
      kp_error_range: [0.85, 1.15]
      kd_error_range: [0.7, 1.3]
      joint_damping_range: [0.05, 2.0]
      armature_scale_range: [0.8, 1.5]
      joint_friction_range: [0.0, 0.6]
      full_contact_share: 0.5
      elliptic_cone_share: 0.5
      model_variant: training
      max_latency_substeps: 5
      max_state_age_substeps: 0
      push_interval_s: 8.0
      push_velocity: 0.5
      noise_joint_pos: 0.01
      noise_joint_vel: 1.5
      noise_gyro: 0.2
      noise_quat: 0.02
      bias_joint_pos: 0.02
      bias_gyro: 0.05
      bias_tilt: 0.03
      noise_foot_force: 0.3
      foot_force_dropout: 0.05
      p_onset_at_reset: 0.5
      lock_random_angle_prob: 0.5
      lock_angle_span: [0.3, 0.5, 0.5]
      fault_end_prob: 0.3
      fault_duration_range: [1.0, 6.0]
      adaptive_faults: 0.5
    ppo:
      num_steps_per_env: 24
      num_epochs: 5
      num_minibatches: 4
      clip_param: 0.2
      gamma: 0.99
      lam: 0.95
      learning_rate: 0.001
      desired_kl: 0.01
      entropy_coef: 0.01
      value_loss_coef: 1.0
      max_grad_norm: 1.0
      init_std: 1.0
      actor_hidden: [256, 128, 64]
      critic_hidden: [256, 128, 64]
      latent_dim: 8
      student_learning_rate: 0.001
      student_fraction: 0.5
      student_batch: 4096
      status_loss_coef: 0.1
      action_match_coef: 1.0

  - name: select
    kind: select
    from: ppo                      # no student to distill
    episodes: 4
    fall_screen_episodes: 16
    rank: [falls, fault_max_rmse, -grid_passed, fault_avg_rmse]

  - name: export
    kind: export
    from: select
    description: Go1 velocity policy, variant 'baseline' (no masking, no estimator), from recipes/go1_baseline.yaml

  - name: evaluate
    kind: evaluate
    episodes: 10
    suites: [table, commands, grid, fall_screen]
    fall_screen_episodes: 16
