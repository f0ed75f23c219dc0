# go1_fault_aware from scratch: the paper's method (random joint masking, teacher-student estimator, progressive
# curriculum) under the transfer randomization of the shipped line, then its student distilled on its own
# rollouts, the candidate chosen on selection seeds, exported, and reported on seeds selection never saw.
#
#   make train RECIPE=go1_fault_aware [ARGS="--resume"]       (python -m impaired_loco.train.recipe run ...)
#   make train RECIPE=go1_fault_aware ARGS=--smoke            (every stage tiny: the line works)
#
# The shipped bundle came by another road (docs/training.md: 4,400 iterations without this randomization, then
# fine-tunes t3 to t11, 250 iterations at the end, then this distillation); this recipe runs the same settings in
# one line from scratch. Settings not named take the code's defaults (the commands and the terrain of env.py);
# the run records every setting it used (recipe_state.json, the bundle's metadata `recipe`).
name: go1_fault_aware
description: >-
  the paper's method from scratch under the transfer randomization, student distilled, chosen on
  selection seeds

seeds:
  # Every set explicit and disjoint from the others (validated at load). The report seeds are the shipped
  # bundles' (policies/*/metadata.json report_seeds), so the recipe's bundle is compared on the same episodes.
  selection: {evaluation: [3000, 3001], grid: [3002, 3003, 3004], fall_screen: [3005, 3006, 3007, 3008]}
  report: {evaluation: [2000], grid: [2001, 2002, 2003], fall_screen: [2004, 2005, 2006, 2007]}

stages:
  - name: ppo
    kind: train
    variant: fault_aware
    iterations: 3000
    seed: 0
    num_envs: 1024
    checkpoint_interval: 50
    curriculum_thresholds: [1.4, 1.2, 1.1]   # reward per second to add the next joint type (Algorithm 1)
    curriculum_min_iterations: 100
    candidates: [2500, 2750, 3000]           # checkpoints handed to the distillation and the selection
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

  - name: distill
    kind: distill
    from: ppo
    # The shipped bundle's distillation (docs/training.md, "Half the faults by difficulty"): one 400-iteration
    # run, 4 warm-up rollouts, the learning rate falling linearly to 5 %, half of the faults by difficulty.
    # No status-head calibration follows: the distilled student's own head is the shipped one.
    iterations: 400
    num_steps: 24
    num_envs: 1024
    seed: 2
    warmup_iterations: 4
    learning_rate: null            # the PPO student rate
    final_lr_fraction: 0.05
    elliptic_cone_share: null      # the run's
    adaptive_faults: 0.5

  - name: select
    kind: select
    from: distill
    episodes: 4                    # per condition and selection evaluation seed
    fall_screen_episodes: 16       # per fault, seed and command
    rank: [falls, fault_max_rmse, -grid_passed, fault_avg_rmse]

  - name: export
    kind: export
    from: select
    description: Go1 velocity policy, variant 'fault_aware', from recipes/go1_fault_aware.yaml
    diagnosis_filter: {tau_s: 0.1, hold_s: 0.04, confidence: 0.5}   # the shipped bundle's

  - name: evaluate
    kind: evaluate
    episodes: 10
    suites: [table, commands, grid, fall_screen]
    fall_screen_episodes: 16
