abs_error_coef: 0.0
abs_error_scale: 1.0
action_coef: 0.0
base_action_in_obs: false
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
learning_rate: 3.0e-05
max_wall_time_s: 900
n_envs: 4
n_epochs: 10
n_steps: 512
n_timesteps: 600000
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
select_by: log_iae
termination_penalty: 0.0
train_scenarios:
- usv_train
- usv_paper_ex1
- usv_paper_ex1_pos
- usv_paper_ex1_alt4
train_seed_range:
- 0
- 900
train_variants:
- disturbance_scale: random
warm_start:
  dagger_epochs: 30
  dagger_rounds: 4
  dagger_steps: 6000
  epochs: 60
  expert: usv_pd
  kd:
  - -3000.0
  - -3000.0
  - -1000.0
  kp:
  - 10000.0
  - 10000.0
  - 10000.0
  log_std: -3.0
  steps: 12000
