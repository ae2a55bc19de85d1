# smc-train's own keys for SAC, keyed by env id like sac.yml (the zoo never reads this file;
# see ppo.smc.yml and train/config.py). Plain YAML: no anchors or aliases.

smc_gym/CartPoleResidual-v0:
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  chatter_coef: 0.02

smc_gym/CartPole-v0:
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  chatter_coef: 0.02
