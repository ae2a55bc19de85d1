# PPO hyperparameters keyed by env id, an rl-baselines3-zoo file (see train/config.py):
#   python -m rl_zoo3.train --algo ppo --env smc_gym/CartPoleResidual-v0 --gym-packages smc_gym \
#     -conf train/hyperparams/ppo.yml
# Only keys the zoo reads are here: its run keys (n_timesteps, n_envs, policy, normalize,
# env_kwargs) and SB3 PPO keywords. smc-train's own keys for the same ids (scenario mixtures,
# warm start, reward terms, evaluation set-up) are in ppo.smc.yml, with the comments on each
# recipe; smc-train merges the two entries. Plain YAML: no anchors or aliases.

default:
  n_timesteps: !!float 2e5
  n_envs: 8
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

# Residual on FTSMC-STA (100 Hz); 7 s training episodes. The low learning rate and small
# noise fine-tune smc-train's warm start (ppo.smc.yml).
smc_gym/CartPoleResidual-v0:
  n_timesteps: !!float 4e5
  n_envs: 4
  policy: MlpPolicy
  env_kwargs: {duration: 7.0}
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -3.0

# Pure RL on the plain cart-pole (agent acts in [-1, 1] -> u = 50 a N), same budget as the residual.
smc_gym/CartPole-v0:
  n_timesteps: !!float 5e5
  n_envs: 4
  policy: MlpPolicy
  env_kwargs: {duration: 7.0}
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

# 1 kHz attitude plants: agent_period 10 -> 100 agent steps per simulated second.
# QTR residual on LFNTSM+ESO: normalised observations, a small initial std (log_std_init -3),
# SB3's orthogonal init (initial mean ~0: the base alone) and a low learning rate.
smc_gym/QTRAttitudeResidual-v0:
  n_timesteps: !!float 4e5
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -3.0

# Hover residual on MSTW, as for the QTR.
smc_gym/QuanserHover3DOFResidual-v0:
  n_timesteps: !!float 4e5
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -3.0

# Pure RL on the 1 kHz attitude plants (the agent acts every 1 ms step, a in [-1, 1] rescaled
# to the torque box): 5 s training episodes (the step transient).
smc_gym/QTRAttitude-v0:
  n_timesteps: !!float 1.4e6
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  env_kwargs: {duration: 5.0}
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0

smc_gym/QuanserHover3DOF-v0:
  n_timesteps: !!float 1.3e6
  n_envs: 8
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  env_kwargs: {duration: 10.0}
  n_steps: 1024
  batch_size: 512
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -2.0

smc_gym/USVFormationResidual-v0:
  n_timesteps: !!float 2e5
  n_envs: 4
  policy: MlpPolicy
  n_steps: 256
  batch_size: 256
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

# Parameter-shared residual over every USV follower (a PettingZoo env, trained by smc-train
# only: the zoo makes Gymnasium ids). n_envs copies of the formation, each contributing one
# entry per follower; normalised observations (positions in m, speeds).
usv_formation_v0:
  n_timesteps: !!float 6e5
  n_envs: 4
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0}
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: !!float 3e-5
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -3.0
