#!/usr/bin/env bash
# The exact commands that produced the shipped policies in agents/trained/ (run from the repo
# root with the project's venv active). Each agents/trained/*/run.json records the command,
# the git commit, the resolved config (config.yml) and the seeds. The runs went to
# /work/runs_pilot/C1 (residual) and /work/runs_ship/cartpole_rl (pure RL) on the 2-core build
# machine (shared with other jobs). The --set flags of the residual command are now also the
# defaults of train/hyperparams/ppo.yml. Both ship best_model.zip: the checkpoint with the best
# mean return on the fixed evaluation seeds 900-909 (full 10 s episodes, training scenarios).
set -euo pipefail
RUNS=${RUNS:-runs/shipped}
mkdir -p "$RUNS"

# 1. cart-pole residual on FTSMC-STA: PPO, 400 k agent steps (best at 213 k), ~5 min here
python -m train --env smc_gym/CartPoleResidual-v0 --algo ppo --timesteps 400000 --seed 2 \
  --set chatter_coef=0.0 --set action_coef=0.3 \
  --out "$RUNS/cartpole_residual" --eval-freq 50000 --checkpoint-freq 50000 --no-progress

# 2. pure-RL cart-pole, same protocol (7 s training episodes, both paper cases randomised):
#    PPO, 500 k steps (best at 373 k), ~9.5 min here
python -m train --env smc_gym/CartPole-v0 --algo ppo --timesteps 500000 --seed 2 \
  --out "$RUNS/cartpole_rl" --eval-freq 50000 --checkpoint-freq 50000 --no-progress

# 3. export (state_dict + plain JSON) and record the evaluation the tests reproduce
python - <<PY
from train.runner import export_policy, record_shipped_eval
from agents.learned import TRAINED_DIR
export_policy("$RUNS/cartpole_residual", TRAINED_DIR / "cartpole_residual", model_file="best_model.zip")
export_policy("$RUNS/cartpole_rl", TRAINED_DIR / "cartpole_rl", model_file="best_model.zip")
record_shipped_eval("cartpole", "residual", base="cartpole/ftsmc_sta")
record_shipped_eval("cartpole", "rl", base="cartpole/ftsmc_sta")
PY
