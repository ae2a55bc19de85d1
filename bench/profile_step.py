"""Where one control step's time goes: cProfile of an env + its baseline, single or batched.

    python -m bench.profile_step smc_gym/USVFormation-v0 [--policy usv/asofntsmc] [--num-envs N]
        [--steps 2000] [--top 20]

Prints the wall time per step without the profiler, then the functions sorted by own time.
The profiler inflates Python call overhead, so read shares, not absolute numbers.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

import gymnasium as gym
import numpy as np

import agents
import smc_gym  # noqa: F401 - registers the ids
from bench.bench_envs import BASELINE


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("--policy", default=None, help="default: the env's paper baseline; 'none' for a zero action")
    ap.add_argument("--num-envs", type=int, default=0, help="0: one env through gym.make; N: the native vector env")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--top", type=int, default=20)
    args = ap.parse_args(argv)
    name = BASELINE.get(args.env_id) if args.policy is None else (None if args.policy == "none" else args.policy)
    if args.num_envs:
        env = gym.make_vec(args.env_id, num_envs=args.num_envs, vectorization_mode="vector_entry_point")
        zero = np.zeros((args.num_envs,) + env.single_action_space.shape)
    else:
        env = gym.make(args.env_id)
        zero = np.zeros(env.action_space.shape)
    obs, _ = env.reset(seed=0)
    pol = agents.make_policy(name, env) if name else None
    state = {"obs": obs}

    def run(n: int) -> None:
        obs = state["obs"]
        for _ in range(n):
            obs, _, te, tr, _ = env.step(pol.act(obs) if pol else zero)
            if args.num_envs:
                d = te | tr
                if pol is not None and d.any():
                    pol.reset(np.flatnonzero(d))
            elif te or tr:
                obs, _ = env.reset()
                if pol is not None:
                    pol.reset()
        state["obs"] = obs

    run(50)
    t0 = time.perf_counter()
    run(args.steps)
    per = (time.perf_counter() - t0) / args.steps
    n = max(1, args.num_envs)
    where = f"N = {args.num_envs}" if args.num_envs else "single env"
    print(f"{args.env_id} + {name or 'zero action'}, {where}: "
          f"{per * 1e6:,.1f} us per step ({n / per:,.0f} env-steps/s)")
    prof = cProfile.Profile()
    prof.runcall(run, args.steps)
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(args.top)
    print(buf.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
