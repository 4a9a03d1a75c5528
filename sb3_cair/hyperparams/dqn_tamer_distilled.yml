# DQN-TAMER on Robot Push Multi with discrete actions, taught by a trained-network oracle at a person's rate: +1 iff
# the action is the nearest entry of the action table to the distilled oracle's (the MLP shipped in
# sb3_cair/teachers/data, distilled from the scripted expert; the paper's perfect oracle is a trained agent), on 10%
# of the steps. The same learner as dqn_tamer.yml; only the oracle differs (there: the scripted expert).
#   python -m sb3_cair.train --algo dqn_tamer --env RobotPushMultiReachDiscrete-v0 -conf dqn_tamer_distilled
RobotPushMultiDiscrete-v0: &rpm-discrete
  env_wrapper:
    - sb3_cair.teachers.DiscreteOracleTeacher:
        policy: distilled
    - sb3_cair.teachers.SparseFeedback:
        prob: 0.1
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
