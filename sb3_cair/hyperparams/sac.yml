# SAC baselines on the tasks of sb3-cair (for BipedalWalker-v3 the zoo's own tuned entry is the baseline).
#   python -m sb3_cair.train --algo sac --env RobotPushMulti-v0

# Same Env-learner settings as CAIR's RobotPushMulti-v0 entry (cair.yml), so the only difference is the teacher.
RobotPushMulti-v0: &rpm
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
  policy_kwargs: "dict(net_arch=[256, 256])"

# SAC + HER on the goal-conditioned variant: the zoo's HER settings for Fetch tasks (sac.yml FetchReach:
# future strategy, 4 sampled goals, gamma 0.95, lr 1e-3), with the network and batch of the entries above.
# The 6-worker variant (the paper's "HER 6 workers") is sac_her6.yml.
RobotPushMultiGoal-v0: &rpm-goal
  monitor_kwargs: dict(info_keywords=('is_success', 'ever_at_goal', 'steps_at_goal', 'ball_off_table'))
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.005
  ent_coef: 'auto'
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReach-v0: *rpm
RobotPushMultiReachGoal-v0: *rpm-goal
