# Deep TAMER on RobotPushMultiDiscrete-v0 (feedback only, greedy on H), taught by the perfect oracle at a person's
# rate, as dqn_tamer.yml. H's settings are DQN-TAMER's; there is no Q, no epsilon and no reward buffer.
#   python -m sb3_cair.train --algo deep_tamer --env RobotPushMultiDiscrete-v0
RobotPushMultiDiscrete-v0: &rpm-discrete
  env_wrapper:
    - sb3_cair.teachers.DiscreteOracleTeacher
    - sb3_cair.teachers.SparseFeedback:
        prob: 0.1
  monitor_kwargs: dict(info_keywords=('is_success', 'ever_at_goal', 'steps_at_goal', 'ball_off_table'))
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  h_learning_rate: !!float 1e-4
  h_buffer_size: 10000
  h_batch_size: 16
  h_train_freq: 10
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReachDiscrete-v0: *rpm-discrete
