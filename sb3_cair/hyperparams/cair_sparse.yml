# CAIR on Robot Push Multi, with a sparse push teacher: it speaks on 30% of the steps.
# Same learners as the RobotPushMulti-v0 entry of cair.yml; only the teacher differs.
# python -m sb3_cair.train --algo cair --env RobotPushMulti-v0 -conf cair_sparse

RobotPushMulti-v0: &rpm
  env_wrapper:
    - sb3_cair.teachers.PushTeacher
    - sb3_cair.teachers.SparseFeedback:
        prob: 0.3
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
  teach_bc_coef: 0.4
  # Env learns from the blend's data: as cair.yml's entry (issue 49)
  env_episode_share: 0.25
  policy_kwargs: "dict(net_arch=[64, 64], critic_layer_norm=True)"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReach-v0: *rpm
