!!python/object/apply:collections.OrderedDict
- - - batch_size
    - 256
  - - buffer_size
    - 1000000
  - - ent_coef
    - auto
  - - gamma
    - 0.99
  - - learning_rate
    - 0.001
  - - learning_starts
    - 1000
  - - monitor_kwargs
    - dict(info_keywords=('is_success',))
  - - n_timesteps
    - 100000.0
  - - normalize
    - gamma: 0.99
      norm_obs: true
      norm_reward: false
  - - policy
    - MlpPolicy
  - - policy_kwargs
    - dict(net_arch=[256, 256])
  - - tau
    - 0.005
