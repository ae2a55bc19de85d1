# TD3 hyperparameters keyed by env id, an rl-baselines3-zoo file (-conf train/hyperparams/td3.yml;
# see train/config.py): the zoo's run keys (noise_type/noise_std included: its action noise) and
# SB3 TD3 keywords only; smc-train's own keys are in td3.smc.yml.

default:
  n_timesteps: !!float 5e4
  n_envs: 1
  policy: MlpPolicy
  noise_type: normal
  noise_std: 0.1
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]

smc_gym/CartPoleResidual-v0:
  n_timesteps: !!float 1e5
  n_envs: 1
  policy: MlpPolicy
  noise_type: normal
  noise_std: 0.1
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  train_freq: 4
  gradient_steps: 2
  policy_kwargs:
    net_arch: [64, 64]
