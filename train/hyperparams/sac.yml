# SAC hyperparameters keyed by env id, an rl-baselines3-zoo file (-conf train/hyperparams/sac.yml;
# see train/config.py): the zoo's run keys and SB3 SAC keywords only; smc-train's own keys are in
# sac.smc.yml.
# SAC runs ~85 timesteps/s here (1 torch thread): 30 min ~ 150 k steps; train_freq/gradient_steps
# below trade sample efficiency for speed.

default:
  n_timesteps: !!float 5e4
  n_envs: 1
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64, 64]

smc_gym/CartPoleResidual-v0:
  n_timesteps: !!float 1e5
  n_envs: 1
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 4
  gradient_steps: 2
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0

smc_gym/CartPole-v0:
  n_timesteps: !!float 1e5
  n_envs: 1
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 4
  gradient_steps: 2
  policy_kwargs:
    net_arch: [64, 64]
