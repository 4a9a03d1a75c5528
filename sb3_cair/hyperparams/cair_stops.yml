# CAIR with a teacher who stops: the shipped teacher of cair.yml until it has given a number of signals
# (FeedbackBudget), then silence. For the hand-over to Env (engagement_window, which lost): the paper says CAIR "can learn an
# optimal policy if a teacher stops engaging", which its blend does not do by itself (a silent teacher's Teach
# keeps its trust). The same learners as cair.yml; only the teacher differs.
#   python -m sb3_cair.train --algo cair --env RobotPushMultiReach-v0 -conf cair_stops
#   python -m sb3_cair.train --algo cair_handover --env BipedalWalker-v3 -conf cair_stops -params engagement_window:2000

# Robot Push Multi, the push teacher (it speaks on every step): silent from step 10,000, the middle of the quick
# profile's budget.
RobotPushMulti-v0: &rpm-push
  env_wrapper:
    - sb3_cair.teachers.PushTeacher
    - sb3_cair.teachers.FeedbackBudget:
        max_feedback: 10000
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
  # Not in the paper: pull Teach's actor towards the actions the teacher approved (learner study, RESULTS.md
  # 7.3; the paper's value, 0, is in cair_paper.yml).
  teach_bc_coef: 0.4
  # Env learns from the blend's data: as cair.yml's entry (issue 49)
  env_episode_share: 0.25
  policy_kwargs: "dict(net_arch=[64, 64], critic_layer_norm=True)"

# Reading B of Robot Push Multi (the episode ends when the ball reaches a goal; see the README): the same entry.
RobotPushMultiReach-v0: *rpm-push

# BipedalWalker-v3, the seeable teacher (it speaks on every step): silent from step 30,000, where the long
# profile's CAIR walkers are still learning to walk (they walk by 40,000).
BipedalWalker-v3:
  env_wrapper:
    - sb3_cair.teachers.SeeableTeacher
    - sb3_cair.teachers.FeedbackBudget:
        max_feedback: 30000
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
  policy_kwargs: "dict(net_arch=[400, 300])"
  kappa: 0.9
  teach_learning_rate: !!float 1e-3
  teach_ent_coef: 0.1
