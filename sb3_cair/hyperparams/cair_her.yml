# CAIR with HER relabelling for the Env learner (issue 24's "Env learning from what Teach makes happen", not in the
# paper): the goal-conditioned variant of Robot Push Multi (a Dict observation), the push teacher, and Env's buffer
# a HerReplayBuffer (the zoo's Fetch settings: future strategy, 4 sampled goals), so that the goals Teach's pushes
# bring the ball to teach Env too. Everything else is cair.yml's Robot Push Multi entry as it was when this option
# lost (256x256 networks, no LayerNorm, the blend in every episode); Teach's buffer holds the feedback transitions as
# they came (no relabelling: the feedback is about the goal the episode had).
# python -m sb3_cair.train --algo cair --env RobotPushMultiReachGoal-v0 -conf cair_her

RobotPushMultiGoal-v0: &rpm-her
  env_wrapper:
    - sb3_cair.teachers.PushTeacher
  monitor_kwargs: dict(info_keywords=('is_success', 'ever_at_goal', 'steps_at_goal', 'ball_off_table'))
  n_timesteps: !!float 1e5
  policy: 'MultiInputPolicy'
  learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  ent_coef: 'auto'
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  kappa: 0.9
  teach_learning_rate: !!float 1e-3
  teach_gamma: 0.99
  teach_ent_coef: 0.1
  teach_buffer_size: 100000
  teach_bc_coef: 0.4
  policy_kwargs: "dict(net_arch=[256, 256])"

# Reading B (the episode ends when the ball reaches a goal): the same entry.
RobotPushMultiReachGoal-v0: *rpm-her
