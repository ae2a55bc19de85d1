"""Example 2: train a residual policy on top of an SMC controller with Stable-Baselines3 PPO.

    python examples/02_train_residual.py                     # 4096 PPO steps (~15 s)
    python examples/02_train_residual.py --timesteps 1024    # quicker
    SMC_EXAMPLES_QUICK=1 python examples/02_train_residual.py

``smc_gym/CartPoleResidual-v0`` is the cart-pole env with its base controller (FTSMC-STA,
``cartpole/ftsmc_sta``) inside: the agent acts in [-1, 1] and the applied force is
``clip(u_base + 5 N * a)``; the agent's observation is the env's plus ``u_base / 50 N``. A zero
action reproduces the base controller exactly, which is how it is compared below.

A few thousand steps only show the mechanics; they do not make a good policy. The project's
trainer does the full recipe (400k steps, a behaviour-cloned warm start, shaped reward, training
scenario mixture, periodic evaluation on fixed seeds, checkpoints) from one command::

    smc-train --env smc_gym/CartPoleResidual-v0 --algo ppo --seed 0 --out runs/cartpole_residual

(see examples/04_evaluate_own_checkpoint.py for loading and scoring such a run).
"""

from __future__ import annotations

import argparse
import os

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import smc_gym  # noqa: F401 - registers the ids
from smc_gym import metrics

ENV_ID = "smc_gym/CartPoleResidual-v0"
# a paper case with randomised episodes: start state, disturbance_scale ~ U[0, 2] and
# uncertainty_scale ~ U[0, 1.5] are drawn from the reset seed
SCENARIO = "cartpole_paper_case2_train"
QUICK = os.environ.get("SMC_EXAMPLES_QUICK") == "1"


def theta_iae(env, act, seed: int) -> tuple[float, float]:
    """One episode with ``act(obs) -> residual action``: (IAE of theta - theta_d in rad s, return)."""
    obs, info = env.reset(seed=seed)
    base = env.unwrapped  # the cart-pole env under the residual wrapper
    i = base.position_index[0]  # theta
    errors, ret = [], 0.0
    while True:
        obs, r, terminated, truncated, info = env.step(act(obs))
        errors.append(info["state"][i] - info["reference"][0])
        ret += float(r)
        if terminated or truncated:
            return float(metrics.iae(np.array(errors), base.dt)), ret


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=1024 if QUICK else 4096, help="PPO training steps")
    p.add_argument("--duration", type=float, default=3.0, help="episode length in s (the paper cases: 10 s)")
    p.add_argument("--seeds", type=int, nargs="+", default=[900, 901], help="evaluation seeds")
    args = p.parse_args()
    torch.set_num_threads(1)  # small MLP: one thread is fastest (and polite on a shared machine)

    # 1. Train. make_vec_env calls gym.make(ENV_ID, **env_kwargs) per sub-env (kwargs such as
    #    duration, scenario or disturbance_scale reach the cart-pole env; base= and scale= the
    #    residual wrapper). Each sub-env's episodes draw their own seeds from SB3's seeding.
    venv = make_vec_env(ENV_ID, n_envs=2, seed=0, env_kwargs={"scenario": SCENARIO, "duration": args.duration})
    model = PPO(
        "MlpPolicy", venv, n_steps=256, batch_size=128, n_epochs=5, learning_rate=3e-4, seed=0, device="cpu",
        # start with a small exploration noise: the base controller is already good, the residual
        # should only correct it (std 0.05 of the 5 N scale)
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -3.0}, verbose=0,
    )
    model.learn(total_timesteps=args.timesteps)
    print(f"trained PPO for {model.num_timesteps} steps on {ENV_ID}, scenario {SCENARIO} ({args.duration} s episodes)")

    # 2. Compare on fixed evaluation seeds (the project keeps seeds >= 900 for evaluation).
    #    The same residual env runs both: the trained residual, and a zero residual (= the base SMC).
    env = gym.make(ENV_ID, scenario=SCENARIO, duration=args.duration)
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    print(f"{'seed':>6} {'IAE base SMC':>14} {'IAE residual':>14}   (rad s, lower is better)")
    rows = []
    for seed in args.seeds:
        iae_base, _ = theta_iae(env, lambda obs: zero, seed)
        iae_res, _ = theta_iae(env, lambda obs: model.predict(obs, deterministic=True)[0], seed)
        rows.append((iae_base, iae_res))
        print(f"{seed:>6} {iae_base:>14.5f} {iae_res:>14.5f}")
    b, r = np.mean(rows, axis=0)
    print(f"mean IAE: base {b:.5f}, residual {r:.5f} (ratio {r / b:.3f})")
    env.close()

    # 3. Save it. (A model saved this way has no sidecar, so agents.load_run needs the run
    #    folder of smc-train, which writes one; see example 04.)
    model.save("residual_ppo.zip")
    print("saved residual_ppo.zip (load with PPO.load('residual_ppo.zip'))")
    print("smc-train equivalent: smc-train --env smc_gym/CartPoleResidual-v0 --algo ppo "
          f"--timesteps {args.timesteps} --set n_steps=256 --n-envs 2 --out runs/my_residual")
    print("  (smc-train adds its recipe from train/hyperparams/ppo.smc.yml: warm start, scenario mix, reward terms)")


if __name__ == "__main__":
    main()
