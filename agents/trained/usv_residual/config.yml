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
- usv_paper_ex1
- usv_train
- usv_paper_ex1_pos
- usv_paper_ex1_alt4
eval_seeds:
- 900
- 1000
gae_lambda: 0.95
gamma: 0.995
learning_rate: 0.0001
max_wall_time_s: 1320
n_envs: 4
n_epochs: 10
n_steps: 512
n_timesteps: 3000000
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
- usv_train
train_seed_range:
- 0
- 900
train_variants: null
