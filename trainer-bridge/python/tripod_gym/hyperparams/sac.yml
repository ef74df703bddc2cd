# SAC hyperparameters per env id, in rl-zoo3's format (see ppo.yml).
tripod_gym/Stand-v0:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 2000
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-3, net_arch=[256, 256])"

tripod_gym/Walk-v0:
  n_envs: 4
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 7.3e-4
  buffer_size: 1000000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-3, net_arch=[256, 256])"

tripod_gym/LiftLeg-v0:
  n_envs: 4
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 7.3e-4
  buffer_size: 500000
  batch_size: 256
  gamma: 0.98
  tau: 0.02
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  ent_coef: 'auto'
  policy_kwargs: "dict(log_std_init=-3, net_arch=[256, 256])"
