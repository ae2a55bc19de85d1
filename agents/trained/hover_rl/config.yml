abs_error_coef: 0.0
abs_error_scale: 1.0
action_coef: 0.0
batch_size: 512
chatter_coef: 0.01
clip_range: 0.2
ent_coef: 0.0
env_kwargs:
  duration: 10.0
eval_env_kwargs:
  disturbance_scale: random
  duration: 20.0
  inertia_scale: random
eval_episodes: 4
eval_scenarios:
- hover_track
- hover_stab_mstw_ic
eval_seeds:
- 900
- 1000
gae_lambda: 0.95
gamma: 0.995
learning_rate: 0.0003
max_wall_time_s: 1320
n_envs: 8
n_epochs: 5
n_steps: 1024
n_timesteps: 5000000
noise_std: 0.1
noise_type: null
normalize:
  clip_obs: 10.0
  norm_obs: true
  norm_reward: true
obs_indices: null
policy: MlpPolicy
policy_kwargs:
  log_std_init: -2.0
  net_arch:
  - 64
  - 64
rescale_action: true
termination_penalty: 0.0
train_scenarios:
- hover_train
- hover_track
- hover_stab_mstw_ic
train_seed_range:
- 0
- 900
train_variants:
- disturbance_scale: random
  inertia_scale: random
