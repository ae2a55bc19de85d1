# Recipe hover_rl_repeat: pure RL on the Quanser 3-DOF hover with action repeat (issue #19,
# "pure RL that stays up"). A --config overlay on the smc_gym/QuanserHover3DOF-v0 entries of
# ppo.yml and ppo.smc.yml (10 s training episodes, normalised observations and rewards, gamma
# 0.995, the hover_train/hover_track/hover_stab_mstw_ic mixture with random inertia and
# disturbance):
#
#   smc-train --env smc_gym/QuanserHover3DOF-v0 --config train/hyperparams/hover_rl_repeat.smc.yml --vec native
#
# smc-train's own keys only. Untrained as of this file (measured by the curve runs,
# scripts/curve_runs.py); docs/training.md#pure-rl-with-action-repeat.
smc_gym/QuanserHover3DOF-v0:
  # 10 control steps per agent step (10 ms at 1 kHz, the hover residual id's agent_period):
  # 1000 agent decisions per 10 s episode instead of 10000; gamma 0.995 is then a 2 s horizon.
  action_repeat: 10
  # Rewards are <= 0 (-dt [sum (e / 5 deg)^2 + ...]) and the episode ends at the 45 deg stops:
  # the shipped hover/rl hits them in every paper episode. The penalty is about what the rest
  # of a 10 s episode can cost while up (3 axes x (45 deg / 5 deg)^2 x 10 s ~ 2.4e3).
  termination_penalty: 2500.0
