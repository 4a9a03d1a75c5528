# CAIR hyperparameters for rl-zoo3:  python -m sb3_cair.train --algo cair --env ENV_ID
# Keys CAIR adds to SAC's (see README): kappa, trust_measure, env_episode_share, teach_learning_rate, teach_gamma,
# teach_ent_coef, teach_buffer_size, feedback_key, feedback_horizon; its policy adds critic_layer_norm. The teacher
# enters through env_wrapper.
# Variants that change only the teacher are files of their own: cair_pg.yml, cair_noisy.yml, cair_sparse.yml,
# cair_oracle.yml (pick one with `-conf cair_pg`). The paper's setting, as shipped before the learner study
# (benchmarks/RESULTS.md section 7) changed two things below, is cair_paper.yml (`-conf cair_paper`).

# Robot Push Multi with the push teacher (the paper's main setting).
# Both learners as in the authors' research code: lr 1e-3, batch 256, tau 0.005, gamma 0.99, one gradient step
# each per env step, buffers 1e6 (Env) and 1e5 (Teach), Teach entropy 0.1, kappa 0.9; the networks (256x256 there)
# and the two settings that let Env learn from the blend's data are this project's (below).
# Env entropy: SAC's 'auto' (the reference's fixed 0.5 is for BipedalWalker's reward scale). Not tuned here.
RobotPushMulti-v0: &rpm-push
  env_wrapper:
    - sb3_cair.teachers.PushTeacher
  monitor_kwargs: dict(info_keywords=('is_success', 'ever_at_goal', 'steps_at_goal', 'ball_off_table'))
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  ent_coef: 'auto'
  kappa: 0.9
  teach_learning_rate: !!float 1e-3
  teach_gamma: 0.99
  teach_ent_coef: 0.1
  teach_buffer_size: 100000
  # Not in the paper: pull Teach's actor towards the actions the teacher approved (learner study, RESULTS.md
  # 7.3; the paper's value, 0, is in cair_paper.yml).
  teach_bc_coef: 0.4
  # Not in the paper: Env learns from the blend's data (issue 49, docs/results/env_learning.md): LayerNorm in both
  # learners' critics (RLPD) and Env's actor acting a quarter of the training episodes alone (Jump-Start RL), with
  # 64x64 networks; chosen on seeds 0-2 of reading B, confirmed on seeds 13-15. The paper's networks and blend in
  # every episode: policy_kwargs "dict(net_arch=[256, 256])" and env_episode_share 0 (cair_paper.yml).
  env_episode_share: 0.25
  policy_kwargs: "dict(net_arch=[64, 64], critic_layer_norm=True)"

# BipedalWalker-v3 with the seeable teacher (thresholds of the reference code, SeeableTeacher's defaults).
# Env learner: the zoo's tuned SAC entry for BipedalWalker-v3 (sac.yml of rl-zoo3 2.9) without its gSDE
# exploration (use_sde, log_std_init=-3, use_expln), as the reference code: with gSDE, Env's sigma, and so the
# trust, are gSDE's (learner study, RESULTS.md 7.3; the entry with gSDE is in cair_paper.yml). Teach learner and
# kappa: the reference code (lr 1e-3, entropy 0.1, kappa 0.9).
BipedalWalker-v3:
  env_wrapper:
    - sb3_cair.teachers.SeeableTeacher
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.98
  tau: 0.02
  train_freq: 64
  gradient_steps: 64
  learning_starts: 10000
  policy_kwargs: "dict(net_arch=[400, 300])"
  kappa: 0.9
  teach_learning_rate: !!float 1e-3
  teach_ent_coef: 0.1

# Pendulum-v1 with PendulumTeacher, for quick checks. The zoo's SAC entry (20k steps, lr 1e-3).
Pendulum-v1:
  env_wrapper:
    - sb3_cair.teachers.PendulumTeacher
  n_timesteps: 20000
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  kappa: 0.9

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReach-v0: *rpm-push
