#!/usr/bin/env bash
# The exact commands that produced the shipped policies in agents/trained/ (run from the repo
# root with the project's venv active). Each agents/trained/*/run.json records the command,
# the resolved config (config.yml, = the merge of the train/hyperparams/ppo.yml and ppo.smc.yml entries of its env id) and the
# seeds; policy.json the model file shipped and its timesteps. Runs on the 2-core build machine,
# two at a time under `nice -n 5`, torch 1 thread, DummyVecEnv (812 agent steps/s against 621
# for SubprocVecEnv on the QTR residual, 4 envs, alone on the machine). The runs with
# max_wall_time_s end as done past that much training wall time (run.json:
# stopped_at_wall_limit).
set -euo pipefail
RUNS=${RUNS:-runs/shipped}
mkdir -p "$RUNS"

# train ENV_ID TIMESTEPS SEED RUN_NAME FREQ: one PPO run into $RUNS/RUN_NAME, evaluated and
# checkpointed every FREQ steps
train() {
  python -m train --env "$1" --algo ppo --timesteps "$2" --seed "$3" \
    --out "$RUNS/$4" --eval-freq "$5" --checkpoint-freq "$5" --no-progress
}

# 1. The four residuals (warm start = behaviour cloning of a scripted correction, then PPO at
#    lr 3e-5; train/warmstart.py and the comments of the ppo.yml entries). Runs of 2026-12-15
#    (cart-pole, QTR: /work/runs_v3) and 2026-12-16 (hover, USV: /work/runs_v4).
train smc_gym/CartPoleResidual-v0 400000 2 cartpole_residual 50000
train smc_gym/QTRAttitudeResidual-v0 400000 0 qtr_residual 80000
train smc_gym/QuanserHover3DOFResidual-v0 400000 0 hover_residual 100000
# (run as --set warm_start.dagger_rounds=4 --set max_wall_time_s=900 on the entry of the time;
# both are the entry's values now)
train usv_formation_v0 600000 0 usv_residual 100000

# 2. Pure RL, same CLI (2026-12-12/13: /work/runs_ship, /work/runs_v2); the QTR and hover runs
#    end at max_wall_time_s = 1320 s of training.
train smc_gym/CartPole-v0 500000 2 cartpole_rl 50000
train smc_gym/QTRAttitude-v0 5000000 0 qtr_rl 300000
train smc_gym/QuanserHover3DOF-v0 5000000 0 hover_rl 300000

# 3. Before shipping, each residual's best_model.zip was scored on the acceptance grid
#    (the held-out seed 200000; the same grid the tests judge, so it is not an untouched test
#    set: the experts' gains and the entries were chosen with it; the leaderboard's heldout
#    suite, seeds 100000+, is the out-of-grid evidence):
for p in cartpole qtr hover usv; do
  python scripts/check_acceptance.py "$RUNS/${p}_residual" --plant "$p" --workers 2
done

# 4. Export (state_dict + plain JSON) the best model of each run (best_model.zip: the best
#    periodic evaluation on the fixed seeds 900.., by return or by select_by) and record the
#    held-out evaluation that tests/test_shipped_policies.py reproduces and judges.
python - <<PY
from train.runner import export_policy, record_shipped_eval
from agents.learned import TRAINED_DIR
if __name__ == "__main__":  # workers > 1 use processes
    for plant in ("cartpole", "qtr", "hover", "usv"):
        for kind in ("residual", "rl"):
            if plant == "usv" and kind == "rl":
                continue
            export_policy(f"$RUNS/{plant}_{kind}", TRAINED_DIR / f"{plant}_{kind}", model_file="best_model.zip")
    record_shipped_eval("cartpole", "residual", base="cartpole/ftsmc_sta")
    record_shipped_eval("cartpole", "rl")  # its base rows: the residual's eval.json
    # the QTR outcome depends on the seed (random disturbance phases): three held-out seeds
    record_shipped_eval("qtr", "residual", base="qtr/lfntsm_eso", seeds=(200000, 200001, 200002))
    record_shipped_eval("qtr", "rl")
    record_shipped_eval("hover", "residual", base="hover/mstw", workers=2)
    record_shipped_eval("hover", "rl", workers=2)
    record_shipped_eval("usv", "residual", base="usv/asofntsmc")
PY

# 5. The README's table of shipped policies
python scripts/shipped_table.py

# Superseded residual attempts (PPO from a zero residual, 2026-12-12/13; none met the
# acceptance; the entries of that time differ from today's ppo.yml): cart-pole 14/18 settings
# (IAE 0.55-1.51 of the base), QTR 3/18 (ISE 0.84-0.97, 579 k steps, 24 min), hover 6/45
# (MQE 0.87-1.22, 372 k steps, 19 min), USV 0/9 (IAE_z 0.97-1.03, 1.11 M steps, 22 min). Of
# today's: the hover run selected by mean return (before select_by: log_iae) picked a PPO model
# at 201 k steps with hover_track/motor_off MQE 6-9x the base (18/45); the USV clone that saw
# the base's torques had CI up to 1.42x the base, without DAgger it missed the 10 % at
# disturbance factor 2 (7/9), and with two DAgger rounds PPO's selected model (205 k steps) reached
# 0.901 there (8/9).
