# PPO hyperparameters for ShovelSoil-v0 (DEM backend), in rl-baselines3-zoo's format:
#   python -m rl_zoo3.train --algo ppo --env ShovelSoil-v0 --gym-packages shovel_env \
#       --conf-file agents/hyperparams/ppo.yml
# train.py reads the same file. The default budget is small: 2048 steps on 1.5 m bins took
# 34 s of training on a 2-core machine in session 12 (60.8 env steps/s with two workers), the
# whole `python train.py` 55 s. The committed policy (agents/pretrained) is this file with
# --timesteps 49152 --seed 1 (880 s; agents/pretrained/config.json).
ShovelSoil-v0:
  n_envs: 2
  n_timesteps: !!float 2048
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    bin_length_m: 1.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
