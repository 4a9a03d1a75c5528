# SAC + HER with 6 parallel environments (the paper's 6-worker HER): six environments feed one learner,
# one gradient step per vectorized step (6 env steps). Otherwise as RobotPushMultiGoal-v0 in sac.yml.
#   python -m sb3_cair.train --algo sac --env RobotPushMultiGoal-v0 -conf sac_her6

RobotPushMultiGoal-v0: &rpm-goal
  monitor_kwargs: dict(info_keywords=('is_success', 'ever_at_goal', 'steps_at_goal', 'ball_off_table'))
  n_envs: 6
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.005
  ent_coef: 'auto'
  train_freq: 1
  gradient_steps: 1
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReachGoal-v0: *rpm-goal
