# The paper's CAIR, as shipped before the learner study changed the defaults (benchmarks/RESULTS.md, section 7):
#   python -m sb3_cair.train --algo cair --env RobotPushMulti-v0 -conf cair_paper
# No term pulls Teach towards approved actions (teach_bc_coef 0), and BipedalWalker-v3's Env learner is the zoo's
# tuned SAC entry, gSDE included; Env learns only from the blend's data (no LayerNorm in the critics, the blend acts
# in every episode). For the P+G teacher with these learners:
#   python -m sb3_cair.train --algo cair --env RobotPushMulti-v0 -conf cair_pg \
#     -params teach_bc_coef:0.0 env_episode_share:0.0 "policy_kwargs:dict(net_arch=[256, 256])"

# Robot Push Multi with the push teacher (the paper's main setting).
# Both learners as in the authors' research code: lr 1e-3, 256x256, batch 256, tau 0.005, gamma 0.99,
# one gradient step each per env step, buffers 1e6 (Env) and 1e5 (Teach), Teach entropy 0.1, kappa 0.9.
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
  policy_kwargs: "dict(net_arch=[256, 256])"

# BipedalWalker-v3 with the seeable teacher (thresholds of the reference code, SeeableTeacher's defaults).
# Env learner: the zoo's tuned SAC entry for BipedalWalker-v3 (sac.yml of rl-zoo3 2.9); Teach learner and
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
  use_sde: True
  policy_kwargs: "dict(log_std_init=-3, net_arch=[400, 300], use_expln=True)"
  kappa: 0.9
  teach_learning_rate: !!float 1e-3
  teach_ent_coef: 0.1

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReach-v0: *rpm-push
