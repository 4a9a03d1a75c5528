# DQN-TAMER on Robot Push Multi with discrete actions (RobotPushMultiDiscrete-v0), taught by the perfect oracle at a
# person's rate: +1 iff the action is the discrete expert's, on 10% of the steps (2.5 signals a second at the task's
# 25 steps a second). The paper's Figure 2a best case short of "superhuman" (dqn_tamer_superhuman.yml).
#   python -m sb3_cair.train --algo dqn_tamer --env RobotPushMultiDiscrete-v0
# DQN's settings are those of dqn.yml (the plain-DQN row), so that the rows differ in the learner only, except
# epsilon (DQN-TAMER's 0.3 to 0.1, over the same 12% of training). H's settings are DQNTAMER's defaults (their sources
# are in its docstring).
RobotPushMultiDiscrete-v0: &rpm-discrete
  env_wrapper:
    - sb3_cair.teachers.DiscreteOracleTeacher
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
