# smc-train's own keys for PPO, keyed by env id like ppo.yml (see train/config.py). The zoo
# never reads this file (its -conf is ppo.yml), so keys that rl_zoo3 would pass to PPO() live
# here: train_scenarios, train_variants, eval_*, reward terms (chatter_coef, action_coef,
# abs_error_*, termination_penalty), obs_indices, warm_start, base_action_in_obs, select_by,
# max_wall_time_s, ... smc-train merges an id's entry here over its ppo.yml entry (each file
# falls back to its own `default`). Only these keys are allowed here; the zoo's keys and PPO's
# keywords stay in ppo.yml. Plain YAML: no anchors or aliases.

# Residual on FTSMC-STA (100 Hz). The paper cases are drawn per episode (random start,
# disturbance_scale ~ U[0, 2], uncertainty_scale ~ U[0, 1.5]). Training episodes last 7 s
# instead of 10 s (ppo.yml env_kwargs): 99 % of the IAE is in the first 2 s (the transient,
# where a residual can win), and 7 s > 2 pi still covers a full period of theta_d = sin t and
# d = sin t (3 s episodes were tried: the policy then fails in the unseen half-period, IAE
# +100 % in case 2). Evaluation during training uses the full 10 s. The agent sees [theta,
# thetadot, theta_d, thetadot_d, thetaddot_d, u_base/50]: the cart position/velocity run
# away (x_c reaches -170 m in case 2) and do not enter the pole's dynamics.
# PPO from a zero residual (lr 3e-4, action penalty 0.3) passed 14 of 18 acceptance settings
# (IAE 1.36-1.51 of the base in case 2 with large uncertainty); so the run starts from a
# behaviour-cloned P correction on the observed angle error, kp 30 N/rad (scripts/
# residual_bounds.py --plant cartpole --kp 30: IAE 0.39-0.52 of the base with a CI at most
# 1.10x on all 18 settings; kp 100 raised the CI 1.27-1.37x at disturbance factor 2), then
# low-learning-rate PPO with small noise (ppo.yml: lr 3e-5, log_std_init -3).
smc_gym/CartPoleResidual-v0:
  eval_env_kwargs: {duration: 10.0}
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  obs_indices: [0, 1, 4, 5, 6, 7]
  warm_start: {expert: pd, y: [0], r: [2], kp: 30.0, steps: 8000, epochs: 30, log_std: -3.0}
  chatter_coef: 0.0
  action_coef: 0.0
  abs_error_coef: 1.0
  abs_error_scale: 0.1
  termination_penalty: 50.0

# Pure RL on the plain cart-pole, same protocol as the residual; sees [theta, thetadot,
# theta_d, thetadot_d, thetaddot_d].
smc_gym/CartPole-v0:
  eval_env_kwargs: {duration: 10.0}
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  obs_indices: [0, 1, 4, 5, 6]
  chatter_coef: 0.05
  abs_error_coef: 1.0
  abs_error_scale: 0.1
  termination_penalty: 50.0

# QTR residual on LFNTSM+ESO. Earlier attempts (scripts/train_shipped.sh) saw the return worsen
# with training and noise added where the base is near-perfect, so: normalised observations,
# a small initial std (log_std_init -2.5: 0.08 x 2 N m of exploration), SB3's orthogonal
# init (action head gain 0.01: the initial mean is ~0, i.e. the base alone), a low learning
# rate, an action penalty pulling the residual to zero where it does not pay; training over
# the acceptance range: the paper step scenarios and the random steps of qtr_train crossed
# with inertia factors 0.82 / U[0.88, 1.12] / 1.18 (disturbance_scale ~ U[0, 2] per episode).
# PPO from a zero residual (lr 1e-4, action_coef 0.1) reached ISE 0.84-0.97 of the base in
# 24 min; so the run starts from a behaviour-cloned PD correction on the observed angle
# error (kp 20 N m/rad, the hand-set gain of scripts/residual_bounds.py: ISE 0.40-0.61 of the
# base) and fine-tunes with a low learning rate and small noise (3e-5, log std -3: lr 1e-4
# eroded the warm start in scripts/experiments/qtr_residual_warmstart.py); no action penalty.
smc_gym/QTRAttitudeResidual-v0:
  max_wall_time_s: 1320  # <= 22 min of training on this machine (issue: <= 30 min)
  train_scenarios: [qtr_train, qtr_step]
  train_variants: [{inertia_scale: 0.82, disturbance_scale: random}, {inertia_scale: random, disturbance_scale: random},
                   {inertia_scale: 1.18, disturbance_scale: random}]
  eval_scenarios: [qtr_step, qtr_train]
  eval_episodes: 8
  warm_start: {expert: pd, y: [0, 1, 2], r: [3, 4, 5], kp: 20.0, steps: 8000, epochs: 30, log_std: -3.0}
  chatter_coef: 0.0
  action_coef: 0.0

# Hover residual on MSTW: the base is near-perfect on the smooth paper tracks (MQE ~ 0.002
# deg^2), where a residual from scratch added noise (0.87-1.22 of the base after 19 min with an
# action penalty of 1.0). As for the QTR: a warm start from the PD correction of
# scripts/residual_bounds.py (kp 2 N m/rad, kd 0.2 N m s/rad on the measured rates: MQE
# 0.17-0.84 of the base on the whole grid), then low-learning-rate PPO with small noise over
# the paper scenarios (inertia_scale ~ U[0.85, 1.15], disturbance_scale ~ U[0, 2] per episode).
# The fit is relative (loss: relative): cloned with a plain squared error, the tiny corrections
# on hover_track/hover_motor_off (~0.007 of the scale) came out ~4x the base's MQE there.
# The best model is picked by the mean log IAE of the evaluation episodes (select_by: log_iae):
# the mean return is ~all hover_stab (MQE ~12 deg^2) and picked a PPO model at 201 k steps
# whose hover_track/motor_off MQE had grown to 6-9x the base (0.0016 -> 0.013 deg^2).
smc_gym/QuanserHover3DOFResidual-v0:
  max_wall_time_s: 1320  # <= 22 min of training on this machine (issue: <= 30 min)
  select_by: log_iae
  train_scenarios: [hover_train, hover_track, hover_motor_off, hover_mass_manual, hover_stab_mstw_ic]
  train_variants: [{inertia_scale: random, disturbance_scale: random}]
  eval_scenarios: [hover_track, hover_motor_off, hover_mass_manual, hover_stab_mstw_ic, hover_stab_stw_ic]
  eval_env_kwargs: {inertia_scale: random, disturbance_scale: random}
  eval_episodes: 5
  warm_start: {expert: pd, y: [0, 1, 2], r: [6, 7, 8], yd: [3, 4, 5], rd: [9, 10, 11], kp: 2.0, kd: 0.2,
               steps: 8000, epochs: 30, log_std: -3.0, loss: relative, rel_eps: 0.02}
  chatter_coef: 0.0
  action_coef: 0.0

# Pure RL on the 1 kHz attitude plants: 5 s training episodes (ppo.yml env_kwargs),
# full-length evaluation.
smc_gym/QTRAttitude-v0:
  max_wall_time_s: 1320  # <= 22 min of training on this machine (issue: <= 30 min)
  eval_env_kwargs: {duration: 20.0}
  train_scenarios: [qtr_train, qtr_step]
  train_variants: [{inertia_scale: 0.82, disturbance_scale: random}, {inertia_scale: random, disturbance_scale: random},
                   {inertia_scale: 1.18, disturbance_scale: random}]
  eval_scenarios: [qtr_step, qtr_train]
  eval_episodes: 4
  chatter_coef: 0.01

smc_gym/QuanserHover3DOF-v0:
  max_wall_time_s: 1320  # <= 22 min of training on this machine (issue: <= 30 min)
  train_scenarios: [hover_train, hover_track, hover_stab_mstw_ic]
  train_variants: [{inertia_scale: random, disturbance_scale: random}]
  eval_scenarios: [hover_track, hover_stab_mstw_ic]
  eval_env_kwargs: {duration: 20.0, inertia_scale: random, disturbance_scale: random}
  eval_episodes: 4
  chatter_coef: 0.01

smc_gym/USVFormationResidual-v0:
  train_scenarios: [usv_train]

# Parameter-shared residual over every USV follower (PettingZoo env -> SuperSuit vec env).
# Training mixture: usv_train (perturbed initial states) and the three paper scenarios (the
# formation offsets of usv_paper_ex1_pos are seen nowhere else: cloned on usv_train alone, the
# warm start left its IAE_z at 0.98-0.99 of the base), disturbance_scale ~ U[0, 2] per episode;
# periodic evaluation on the paper scenario and usv_train. PPO from a zero residual reached
# IAE_z 0.97-1.03 of the base in 22 min; so the run starts from a behaviour-cloned saturated PD
# correction on the observed formation error (scripts/usv_residual_bound.py: kp 1e4, kd
# -3000/-3000/-1000, i.e. close to -scale sign(R^T z(t - 0.3 s)); IAE_z 0.79-0.87 of the base,
# CI 0.80-0.94 on the 9 acceptance settings), then low-learning-rate PPO with small noise and
# no action penalty.
# Measured on the acceptance grid (scripts/check_acceptance.py, the warm start alone): cloned
# with the base's torques in the agent's observation, the clone copied their chattering (CI
# 1.09-1.42x the base at disturbance factor 1), so the agent does not see them
# (base_action_in_obs: false; CI 0.91-1.06x); the plain clone then missed the 10 % at factor 2
# (IAE_z 0.90-0.91: its own errors lead it where the expert's data is thin), so DAgger rounds
# relabel the states the clone visits: two rounds gave 9/9 (IAE_z 0.79-0.90) as a warm start,
# but PPO then picked a model at 205 k steps at 0.901 on usv_paper_ex1 ds 2 (8/9); four rounds
# (this entry, shipped): the warm start stayed the best model by mean log IAE_z (9/9, 0.80-0.89).
# 15 min in all (9.5 of them the warm start's 288 k env steps).
usv_formation_v0:
  max_wall_time_s: 900  # the run's whole wall time, warm start included (issue: <= 30 min)
  base_action_in_obs: false
  select_by: log_iae
  train_scenarios: [usv_train, usv_paper_ex1, usv_paper_ex1_pos, usv_paper_ex1_alt4]
  train_variants: [{disturbance_scale: random}]
  eval_scenarios: [usv_paper_ex1, usv_train, usv_paper_ex1_pos, usv_paper_ex1_alt4]
  eval_episodes: 8
  warm_start: {expert: usv_pd, kp: [10000.0, 10000.0, 10000.0], kd: [-3000.0, -3000.0, -1000.0],
               steps: 12000, epochs: 60, log_std: -3.0, dagger_rounds: 4, dagger_steps: 6000, dagger_epochs: 30}
  action_coef: 0.0
