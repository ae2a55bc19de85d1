abs_error_coef: 0.0
abs_error_scale: 1.0
action_coef: 0.1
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
learning_rate: 0.0001
n_envs: 8
n_epochs: 10
n_steps: 512
n_timesteps: 578776
noise_std: 0.1
noise_type: null
normalize:
  clip_obs: 10.0
  norm_obs: true
  norm_reward: true
obs_indices: null
policy: MlpPolicy
policy_kwargs:
  log_std_init: -2.5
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
