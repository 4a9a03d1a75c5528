# DQN on Robot Push Multi with discrete actions (RobotPushMultiDiscrete-v0: "stay" and 8 directions at 0.5 and 1.0),
# the plain-DQN row beside DQN-TAMER (issue 12).
#   python -m sb3_cair.train --algo dqn --env RobotPushMultiDiscrete-v0
# The zoo's DQN entry for LunarLander-v3 (target updates every 250 steps, train every 4 with as many gradient steps,
# epsilon from 1 to 0.1 over the first 12% of training), with the network width, learning rate, batch, buffer and
# learning_starts of the SAC and CAIR entries of RobotPushMulti-v0, so that the rows differ in the learner only.
RobotPushMultiDiscrete-v0: &rpm-discrete
  monitor_kwargs: dict(info_keywords=('is_success', 'ever_at_goal', 'steps_at_goal', 'ball_off_table'))
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 250
  train_freq: 4
  gradient_steps: -1
  exploration_fraction: 0.12
  exploration_final_eps: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReachDiscrete-v0: *rpm-discrete
