"""Example 4: train a tiny run with ``smc-train``, then evaluate your own checkpoint.

    python examples/04_evaluate_own_checkpoint.py                  # tiny run + evaluation (~15-25 s)
    python examples/04_evaluate_own_checkpoint.py --leaderboard    # also a quick leaderboard (~20 s more)
    python examples/04_evaluate_own_checkpoint.py --run runs/my_run   # evaluate an existing run folder

Three ways to use a run folder of ``smc-train`` (``model.zip`` + its plain-JSON sidecar
``model.zip.json``, ``run.json``, ``config.yml``):

1. ``agents.load_run(RUN, env)``: a policy with ``reset()``/``act(obs)`` on the PLAIN env
   (``smc_gym/CartPole-v0``); the residual base controller, the observation selection and the
   normalisation run inside it. Nothing in the zip is unpickled (no code runs).
2. ``smc-eval leaderboard --policy mine=RUN``: your run ranked against the papers' controllers.
3. The SB3 route: ``train.make_env(RUN)`` rebuilds the env the model was trained on (the residual
   env, with the run's observation entries) and ``PPO.load(RUN/"model.zip")`` the model
   (SB3's loader unpickles: use it on your own files only).
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import smc_gym  # noqa: F401 - registers the ids
from smc_gym import metrics
from smc_gym.rollout import rollout

PLAIN_ID = "smc_gym/CartPole-v0"  # the env the run's policy acts on (via agents.load_run)
TRAIN_ID = "smc_gym/CartPoleResidual-v0"  # the env the run was trained on (base: cartpole/ftsmc_sta)
SCENARIO = "cartpole_paper_case2_train"  # randomised paper case 2: each seed draws start, disturbance, uncertainty
QUICK = os.environ.get("SMC_EXAMPLES_QUICK") == "1"


def train_tiny_run(out: Path, timesteps: int) -> None:
    """A deliberately tiny smc-train run (seconds, not hours). Its recipe for this id
    (train/hyperparams/ppo.smc.yml) starts from a behaviour-cloned warm start, shrunk here too."""
    args = ["--env", TRAIN_ID, "--algo", "ppo", "--timesteps", str(timesteps), "--seed", "0",
            "--n-envs", "2", "--set", "n_steps=256",          # PPO rollout: 2 envs x 256 steps
            "--set", "warm_start.steps=2000", "--set", "warm_start.epochs=10",  # smaller warm start
            "--set", "eval_episodes=2", "--eval-freq", "0",   # evaluate once, at the end
            "--out", str(out), "--no-progress"]
    print("$ smc-train " + shlex.join(args))
    # `python -m train` is the smc-train command (programmatically: train.cli.main(args))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "train", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"smc-train failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    print(f"  trained in {time.perf_counter() - t0:.1f} s; run folder {out}: {sorted(p.name for p in out.iterdir())}")


def theta_iae(traj) -> float:
    """IAE of the pole angle error theta - theta_d over t_1..t_K (rad s): the cart-pole
    leaderboard's primary metric (eval/protocol.py)."""
    e = traj.states[1:, 0] - traj.references[1:, 0]  # cart-pole state 0 is theta
    return float(metrics.iae(e, traj.dt))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", type=Path, default=None, help="an existing run folder (skips training)")
    p.add_argument("--out", type=Path, default=Path("runs/example_tiny"), help="where the tiny run goes")
    p.add_argument("--timesteps", type=int, default=512, help="PPO steps of the tiny run")
    p.add_argument("--seeds", type=int, nargs="+", default=[900, 901] if QUICK else [900, 901, 902])
    p.add_argument("--duration", type=float, default=5.0 if QUICK else 10.0, help="evaluation episode length in s")
    p.add_argument("--leaderboard", action="store_true", help="also run `smc-eval leaderboard --quick` on it")
    args = p.parse_args()

    # 0. A run folder: yours, or a tiny one trained now.
    run = args.run
    if run is None:
        run = args.out
        if (run / "model.zip").is_file():  # smc-train refuses to overwrite a run folder
            print(f"reusing the run in {run} (delete it, or pass --out DIR, to train a new one)")
        else:
            train_tiny_run(run, args.timesteps)

    # 1. agents.load_run: the checkpoint as a policy on the plain env, against the base SMC.
    env = gym.make(PLAIN_ID, scenario=SCENARIO, duration=args.duration)
    mine = agents.load_run(run, env)
    base_name = mine.spec.base or "cartpole/ftsmc_sta"  # the sidecar names the residual's base
    base = agents.make_policy(base_name, env)
    print(f"loaded {run} with agents.load_run: trained on {mine.spec.trained_env_id}, acts on {mine.spec.env_id}")
    print(f"{'seed':>6} {'IAE ' + base_name:>24} {'IAE mine':>10}   (rad s, lower is better)")
    res = []
    for seed in args.seeds:
        tb = rollout(env, base, seed=seed)  # rollout() calls policy.reset(), then act(obs) each step
        tm = rollout(env, mine, seed=seed)
        res.append((theta_iae(tb), theta_iae(tm)))
        print(f"{seed:>6} {res[-1][0]:>24.5f} {res[-1][1]:>10.5f}" + ("  diverged" if tm.diverged else ""))
    b, m = np.mean(res, axis=0)
    print(f"mean IAE over {len(res)} seed(s): base {b:.5f}, mine {m:.5f} (ratio {m / b:.3f})")

    # 2. The SB3 route: the run's own env and SB3's model; must give the same episode.
    from stable_baselines3 import PPO

    import train

    model_file = "best_model.zip" if (run / "best_model.zip").exists() else "model.zip"  # as load_run
    senv = train.make_env(run, scenario=SCENARIO, env_kwargs={"duration": args.duration})
    model = PPO.load(run / model_file, device="cpu")
    norm = train.obs_normalizer(run, model_file)  # None: this run did not normalise observations
    obs, info = senv.reset(seed=args.seeds[0])
    errors = []
    while True:
        action, _ = model.predict(norm(obs) if norm else obs, deterministic=True)
        obs, r, terminated, truncated, info = senv.step(action)  # residual action in [-1, 1]
        errors.append(info["state"][0] - info["reference"][0])
        if terminated or truncated:
            break
    iae_sb3 = float(metrics.iae(np.array(errors), senv.unwrapped.dt))
    print(f"SB3 route (train.make_env + PPO.load({model_file})), seed {args.seeds[0]}: IAE {iae_sb3:.5f} "
          f"(load_run: {res[0][1]:.5f}, agent obs {senv.observation_space.shape})")

    # 3. The leaderboard: your run against every registered controller of the env.
    cmd = ["smc-eval", "leaderboard", "--quick", "--envs", PLAIN_ID, "--policy", f"mine={run}",
           "--out", "results/example_leaderboard", "--workers", "1", "--no-plots"]
    print("$ " + shlex.join(cmd))
    if not args.leaderboard:
        print("  (not run; pass --leaderboard to run it here, ~20 s)")
        return
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "eval", *cmd[1:]], capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"smc-eval failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    print(proc.stdout.rstrip())
    print(f"  leaderboard in {time.perf_counter() - t0:.1f} s; tables in results/example_leaderboard/leaderboard.md")


if __name__ == "__main__":
    main()
