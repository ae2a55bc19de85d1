# smc-train's own keys for TD3, keyed by env id like td3.yml (the zoo never reads this file;
# see ppo.smc.yml and train/config.py). noise_type/noise_std stay in td3.yml: the zoo reads
# them too (its action noise). Plain YAML: no anchors or aliases.

smc_gym/CartPoleResidual-v0:
  train_scenarios: [cartpole_paper_case1_train, cartpole_paper_case2_train]
  chatter_coef: 0.02
