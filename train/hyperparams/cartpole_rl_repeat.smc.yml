# Recipe cartpole_rl_repeat: pure RL on the cart-pole with action repeat (issue #19). A
# --config overlay on the smc_gym/CartPole-v0 entries of ppo.yml and ppo.smc.yml (7 s training
# episodes, the two paper cases, observation [theta, thetadot, theta_d, thetadot_d,
# thetaddot_d], chatter and absolute-error terms, termination penalty 50):
#
#   smc-train --env smc_gym/CartPole-v0 --config train/hyperparams/cartpole_rl_repeat.smc.yml --vec native
#
# smc-train's own keys only. Untrained as of this file (measured by the curve runs,
# scripts/curve_runs.py); docs/training.md#pure-rl-with-action-repeat.
smc_gym/CartPole-v0:
  # The plant already runs at 100 Hz (dt = 10 ms) and the shipped cartpole/rl stays up
  # without a repeat; 2 (an agent decision every 20 ms, 350 per 7 s episode) halves the
  # credit-assignment horizon while the pole's time constant (sqrt(4 l / (3 g)) ~ 0.26 s) stays
  # about thirteen agent steps long. The curve runs compare it with the plain recipe (repeat 1).
  action_repeat: 2
