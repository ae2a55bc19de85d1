#!/usr/bin/env bash
# The exact commands that produced the shipped policies in agents/trained/ (run from the repo
# root with the project's venv active). Hyperparameters: train/hyperparams/ppo.yml at the
# commit recorded in each agents/trained/*/run.json. Runs went to /work/runs_ship on the
# 2-core build machine (shared with 5 other jobs); set RUNS to put them elsewhere.
set -euo pipefail
RUNS=${RUNS:-/work/runs_ship}
mkdir -p "$RUNS"

# 1. cart-pole residual on FTSMC-STA (PPO, 500 k agent steps, both paper cases randomised)
python -m train --env smc_gym/CartPoleResidual-v0 --algo ppo --timesteps 500000 --seed 2 \
  --out "$RUNS/cartpole_residual" --eval-freq 50000 --checkpoint-freq 50000 --no-progress

# 2. pure-RL cart-pole, same protocol and budget
python -m train --env smc_gym/CartPole-v0 --algo ppo --timesteps 500000 --seed 2 \
  --out "$RUNS/cartpole_rl" --eval-freq 50000 --checkpoint-freq 50000 --no-progress

# 3. export (state_dict + plain JSON) and record the evaluation the tests reproduce
python - <<PY
from train.runner import export_policy, record_shipped_eval
from agents.learned import TRAINED_DIR
export_policy("$RUNS/cartpole_residual", TRAINED_DIR / "cartpole_residual", model_file="model.zip")
export_policy("$RUNS/cartpole_rl", TRAINED_DIR / "cartpole_rl", model_file="model.zip")
record_shipped_eval("cartpole", "residual", base="cartpole/ftsmc_sta")
record_shipped_eval("cartpole", "rl", base="cartpole/ftsmc_sta")
PY
