# Recipe qtr_rl_repeat: pure RL on the QTR attitude plant with action repeat (issue #19, "pure
# RL that stays up"). A --config overlay on the smc_gym/QTRAttitude-v0 entries of ppo.yml and
# ppo.smc.yml (everything not set here is theirs: 5 s training episodes, normalised
# observations and rewards, gamma 0.995, the qtr_train/qtr_step x inertia mixture):
#
#   smc-train --env smc_gym/QTRAttitude-v0 --config train/hyperparams/qtr_rl_repeat.smc.yml --vec native
#
# smc-train's own keys only (the layout of <algo>.smc.yml; see train/config.py). Plain YAML.
# Untrained as of this file: the choices are argued, not yet measured (the curve runs,
# scripts/curve_runs.py, measure them); docs/training.md#pure-rl-with-action-repeat.
smc_gym/QTRAttitude-v0:
  # The agent acts every 10 control steps (10 ms at dt = 1 ms, the residual ids' agent_period):
  # a 5 s episode is 500 agent decisions instead of 5000, and gamma 0.995 per agent step is a
  # 2 s horizon instead of 0.2 s (the step transient lasts ~1 s). The shipped policy holds its
  # actor's output the same way (agents.learned.RLPolicy, policy.json action_repeat).
  action_repeat: 10
  # Every reward is <= 0 (-dt [sum e^2 + ...], e in deg), so ending an episode early paid: the
  # shipped qtr/rl falls in every paper episode. The penalty is what the rest of a 5 s episode
  # can cost at most while up (3 axes x (90 deg)^2 x 5 s ~ 1.2e5 deg^2 s), so falling never pays.
  termination_penalty: 120000.0
