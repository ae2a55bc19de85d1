# PPO hyperparameters keyed by env id (rl-baselines3-zoo layout; see train/config.py).
# Run keys: n_timesteps, n_envs, policy, normalize, env_kwargs, train_scenarios, eval_*,
# chatter_coef, rescale_action, train_seed_range. Everything else goes to SB3 PPO.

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

# Residual on FTSMC-STA (100 Hz). The paper cases are drawn per episode (random start,
# disturbance_scale ~ U[0, 2], uncertainty_scale ~ U[0, 1.5]). Training episodes last 7 s
# instead of 10 s: 99 % of the IAE is in the first 2 s (the transient, where a residual can
# win), and 7 s > 2 pi still covers a full period of theta_d = sin t and d = sin t (3 s
# episodes were tried: the policy then fails in the unseen half-period, IAE +100 % in case 2).
# Evaluation during training uses the full 10 s. The agent sees [theta,
# thetadot, theta_d, thetadot_d, thetaddot_d, u_base/50]: the cart position/velocity run
# away (x_c reaches -170 m in case 2) and do not enter the pole's dynamics.
smc_gym/CartPoleResidual-v0:
  n_timesteps: !!float 4e5
  n_envs: 4
  policy: MlpPolicy
  env_kwargs: {duration: 7.0}
  eval_env_kwargs: {duration: 10.0}
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  obs_indices: [0, 1, 4, 5, 6, 7]
  chatter_coef: 0.0  # a du penalty made PPO park the mean in saturation (clipped noise is cheaper)
  action_coef: 0.3  # pulls the residual to zero where it does not pay (else it drifts to +5 N)
  abs_error_coef: 1.0
  abs_error_scale: 0.1
  termination_penalty: 50.0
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

# Pure RL on the plain cart-pole (agent acts in [-1, 1] -> u = 50 a N), same protocol and
# budget as the residual; sees [theta, thetadot, theta_d, thetadot_d, thetaddot_d].
smc_gym/CartPole-v0:
  n_timesteps: !!float 5e5
  n_envs: 4
  policy: MlpPolicy
  env_kwargs: {duration: 7.0}
  eval_env_kwargs: {duration: 10.0}
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  obs_indices: [0, 1, 4, 5, 6]
  chatter_coef: 0.05
  abs_error_coef: 1.0
  abs_error_scale: 0.1
  termination_penalty: 50.0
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
smc_gym/QTRAttitudeResidual-v0:
  n_timesteps: !!float 2e5
  n_envs: 8
  train_scenarios: [qtr_train]
  chatter_coef: 0.02
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

smc_gym/QuanserHover3DOFResidual-v0:
  n_timesteps: !!float 2e5
  n_envs: 8
  train_scenarios: [hover_train]
  chatter_coef: 0.02
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

smc_gym/USVFormationResidual-v0:
  n_timesteps: !!float 2e5
  n_envs: 4
  train_scenarios: [usv_train]
  n_steps: 256
  batch_size: 256
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0

# Parameter-shared residual over every USV follower (PettingZoo env -> SuperSuit vec env;
# n_envs copies of the formation, each contributing one entry per follower).
usv_formation_v0:
  n_timesteps: !!float 2e5
  n_envs: 2
  train_scenarios: [usv_train]
  n_steps: 256
  batch_size: 256
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
