abs_error_coef: 0.0
abs_error_scale: 1.0
action_coef: 0.0
batch_size: 256
chatter_coef: 0.0
clip_range: 0.2
ent_coef: 0.0
env_kwargs: {}
eval_env_kwargs: {}
eval_episodes: 8
eval_scenarios:
- qtr_step
- qtr_train
eval_seeds:
- 900
- 1000
gae_lambda: 0.95
gamma: 0.99
learning_rate: 3.0e-05
max_wall_time_s: 1320
n_envs: 8
n_epochs: 10
n_steps: 256
n_timesteps: 400000
noise_std: 0.1
noise_type: null
normalize:
  clip_obs: 10.0
  norm_obs: true
  norm_reward: true
obs_indices: null
policy: MlpPolicy
policy_kwargs:
  log_std_init: -3.0
  net_arch:
  - 64
  - 64
rescale_action: true
termination_penalty: 0.0
train_scenarios:
- qtr_train
- qtr_step
train_seed_range:
- 0
- 900
train_variants:
- disturbance_scale: random
  inertia_scale: 0.82
- disturbance_scale: random
  inertia_scale: random
- disturbance_scale: random
  inertia_scale: 1.18
warm_start:
  epochs: 30
  expert: pd
  kp: 20.0
  log_std: -3.0
  r:
  - 3
  - 4
  - 5
  steps: 8000
  y:
  - 0
  - 1
  - 2
