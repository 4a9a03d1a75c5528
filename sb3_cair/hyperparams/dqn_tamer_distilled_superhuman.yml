# DQN-TAMER on Robot Push Multi with discrete actions, "TAMER Superhuman" with a trained-network oracle: the
# distilled oracle of dqn_tamer_distilled.yml on every step. The same learner as dqn_tamer.yml.
#   python -m sb3_cair.train --algo dqn_tamer --env RobotPushMultiReachDiscrete-v0 -conf dqn_tamer_distilled_superhuman
RobotPushMultiDiscrete-v0: &rpm-discrete
  env_wrapper:
    - sb3_cair.teachers.DiscreteOracleTeacher:
        policy: distilled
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
  exploration_initial_eps: 0.3
  exploration_final_eps: 0.1
  alpha_q: 1.0
  alpha_h: 1.0
  alpha_h_decay: 0.9999
  h_learning_rate: !!float 1e-4
  h_buffer_size: 10000
  h_batch_size: 16
  h_train_freq: 10
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReachDiscrete-v0: *rpm-discrete
