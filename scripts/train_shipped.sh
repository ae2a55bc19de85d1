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
record_shipped_eval("cartpole", "rl")  # its base rows: the residual's eval.json
PY

# 4. QTR, hover and USV (2026-12-13, runs in /work/runs_v2 on this 2-core machine, two at a
#    time under `nice -n 5`, torch 1 thread, DummyVecEnv: 812 agent steps/s against 621 for
#    SubprocVecEnv on the QTR residual, 4 envs, alone on the machine). Hyperparameters: the
#    entries of train/hyperparams/ppo.yml (each run's config.yml holds the resolved config).
#    The two residual runs below started before the entries had max_wall_time_s; they were
#    stopped with SIGINT (checkpoint) at 23.7 min (QTR, 578 776 steps) and 19.3 min (hover,
#    372 416 steps, its evaluation return falling since 102 k) and finished without further
#    training by the resume commands (final model, statistics and evaluation).
python -m train --env smc_gym/QTRAttitudeResidual-v0 --algo ppo --timesteps 700000 --seed 0 \
  --out "$RUNS/qtr_residual" --eval-freq 100000 --checkpoint-freq 100000 --no-progress  # SIGINT at 23.7 min
python -m train --resume "$RUNS/qtr_residual" --timesteps 578776 --no-progress
python -m train --env smc_gym/QuanserHover3DOFResidual-v0 --algo ppo --timesteps 550000 --seed 0 \
  --out "$RUNS/hover_residual" --eval-freq 100000 --checkpoint-freq 100000 --no-progress  # SIGINT at 19.3 min
python -m train --resume "$RUNS/hover_residual" --timesteps 372416 --no-progress
# the next ones end at max_wall_time_s = 1320 s of training (run.json: stopped_at_wall_limit)
python -m train --env usv_formation_v0 --algo ppo --timesteps 3000000 --seed 0 \
  --out "$RUNS/usv_residual" --eval-freq 150000 --checkpoint-freq 150000 --no-progress
python -m train --env smc_gym/QTRAttitude-v0 --algo ppo --timesteps 5000000 --seed 0 \
  --out "$RUNS/qtr_rl" --eval-freq 300000 --checkpoint-freq 300000 --no-progress
python -m train --env smc_gym/QuanserHover3DOF-v0 --algo ppo --timesteps 5000000 --seed 0 \
  --out "$RUNS/hover_rl" --eval-freq 300000 --checkpoint-freq 300000 --no-progress
# not shipped: a second QTR residual, learning rate 3e-4 (3x), stopped with SIGINT at 13 min
# (409 600 steps): evaluation return -135.2, -134.9, -139.0, -142.6 against the base's -136.3
# on the same plan (the first run, lr 1e-4: -132.7, -131.3, -129.6, -128.4, -127.7, final -126.5)
# python -m train --env smc_gym/QTRAttitudeResidual-v0 --algo ppo --timesteps 5000000 --seed 1 \
#   --set learning_rate=3e-4 --out "$RUNS/qtr_residual_lr3e-4" --eval-freq 100000 --checkpoint-freq 100000 --no-progress

# export (model file per run: the checkpoint with the best evaluation return on the fixed
# seeds 900.., except the QTR residual, whose final model scored better there) and record the
# held-out evaluation (seed 200000) on the acceptance grid that the tests reproduce
python - <<PY
from train.runner import export_policy, record_shipped_eval
from agents.learned import TRAINED_DIR
if __name__ == "__main__":  # the hover rl record uses worker processes
    export_policy("$RUNS/qtr_residual", TRAINED_DIR / "qtr_residual", model_file="model.zip")
    for plant, kind in (("qtr", "rl"), ("hover", "residual"), ("hover", "rl"), ("usv", "residual")):
        export_policy(f"$RUNS/{plant}_{kind}", TRAINED_DIR / f"{plant}_{kind}", model_file="best_model.zip")
    record_shipped_eval("qtr", "residual", base="qtr/lfntsm_eso")
    record_shipped_eval("qtr", "rl")  # base rows: the residual's eval.json
    record_shipped_eval("hover", "residual", base="hover/mstw")
    record_shipped_eval("hover", "rl", workers=2)
    record_shipped_eval("usv", "residual", base="usv/asofntsmc")
PY

# Earlier attempts, not shipped (1 kHz attitude plants, agent_period 10; runs of 2026-12-13 on this machine, two
# runs sharing the 2 cores at ~550-690 agent steps/s): none beat its base SMC on the paper grid
# (paper scenarios x disturbance_scale {0,1,2} x inertia_scale {0.82,1,1.18} / {0.85,1,1.15},
# full durations, paper seed 200000); the ones shipped above replaced them.
#   QTR on qtr/lfntsm_eso, 350 k steps (best_model: eval at 143 k, exported with the final
#   VecNormalize statistics), 509 s: ISE ratio 0.994-0.997 on 12
#   settings, 1.06-1.09 on qtr_step at ds 1 and 2; CI ratio 0.98-1.00. (A first run with the
#   yml defaults + normalize was stopped at 401 k: eval return fell from -250 to -463, base -199;
#   a third, yml defaults without normalize, was stopped at 154 k: -221, -238, -280.)
# python -m train --env smc_gym/QTRAttitudeResidual-v0 --algo ppo --timesteps 350000 --seed 0 \
#   --set normalize=true --set chatter_coef=0.0 --set action_coef=0.1 --set learning_rate=1e-4 \
#   --set policy_kwargs.log_std_init=-2.0 --out "$RUNS/qtr_residual" --eval-freq 70000 \
#   --checkpoint-freq 35000 --no-progress
#   Hover on hover/mstw, 502 k steps, 911 s: MQE ratio 0.17-0.26 on hover_mass_manual but
#   89-184 on hover_track / hover_motor_off (base MQE 0.0016-0.0023 deg^2, residual 0.26-0.41);
#   CI ratio 1.06-1.15. (A second run, + --set action_coef=0.3, 252 k steps, 386 s: hover_track
#   MQE 0.63 deg^2 against the base's 0.0017.)
# python -m train --env smc_gym/QuanserHover3DOFResidual-v0 --algo ppo --timesteps 500000 --seed 0 \
#   --set normalize=true --out "$RUNS/hover_residual" --eval-freq 100000 --checkpoint-freq 50000 --no-progress
