# TD3 baseline on Robot Push Multi (for BipedalWalker-v3 the zoo's own tuned entry is the baseline).
#   python -m sb3_cair.train --algo td3 --env RobotPushMulti-v0
# Network, lr, batch and buffer as the SAC and CAIR entries; exploration noise as the zoo's TD3 entries (normal, 0.1).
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
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReach-v0: *rpm
