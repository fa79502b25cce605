# PPO hyperparameters for ShovelSoil-v0 with the regression backend (the paper's Eq. 13/14
# as loads): the rediscovery of the paper's optimum. rl-baselines3-zoo format.
ShovelSoil-v0:
  n_envs: 4
  n_timesteps: !!float 3e4
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 1e-3
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    backend: 'regression'
    shaft_speed_range_rpm: [65, 140]
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[32, 32], vf=[64, 64]))"
