abs_error_coef: 1.0
abs_error_scale: 0.1
action_coef: 0.0
batch_size: 256
chatter_coef: 0.0
clip_range: 0.2
ent_coef: 0.0
env_kwargs:
  duration: 7.0
eval_env_kwargs:
  duration: 10.0
eval_episodes: 10
eval_scenarios: null
eval_seeds:
- 900
- 1000
gae_lambda: 0.95
gamma: 0.99
learning_rate: 3.0e-05
max_wall_time_s: null
n_envs: 4
n_epochs: 10
n_steps: 1024
n_timesteps: 400000
noise_std: 0.1
noise_type: null
normalize: false
obs_indices:
- 0
- 1
- 4
- 5
- 6
- 7
policy: MlpPolicy
policy_kwargs:
  log_std_init: -3.0
  net_arch:
  - 64
  - 64
rescale_action: true
termination_penalty: 50.0
train_scenarios:
- cartpole_paper_case1_train
- cartpole_paper_case2_train
train_seed_range:
- 0
- 900
train_variants: null
warm_start:
  epochs: 30
  expert: pd
  kp: 30.0
  log_std: -3.0
  r:
  - 2
  steps: 8000
  y:
  - 0
