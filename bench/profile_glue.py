"""The per-step glue cost of batched training: SB3VecEnv over a batched residual id at N.

    python -m bench.profile_glue [ids ...] [--num-envs 64] [--repeats 5] [--seconds 1.0]

Times ``venv.step(actions)`` of :class:`train.vec_env.SB3VecEnv` over
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point",
autoreset_mode=AutoresetMode.SAME_STEP)`` (uniform random residuals in [-1, 1], seeded), in
microseconds per agent step, the median over ``--repeats`` runs of about ``--seconds`` each
(the machine is shared: compare figures of one run only), and splits it into

* ``sb3 glue``: SB3VecEnv's own work (the per-env info dicts, observation copy, rewards);
* ``residual``: :class:`~smc_gym.wrappers.residual_vector.ResidualVectorSMC`'s own work over
  its ``agent_period`` control steps (residual, hold, rewards, the infos handed out);
* ``inner env`` and ``base``: the plain vector env's steps and the batched base law's ``act``
  (a reset env's first base action, ``act_rows``, counts to ``residual``),

from wrappers on the instances' methods (this process only). The peer of the glue figures is
the inner env's time in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import smc_gym
from train.vec_env import SB3VecEnv

PARTS = ("residual", "inner", "base")


def _timed(acc: dict, key: str, fn):
    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        acc[key] += time.perf_counter() - t0
        return out

    return timed


def measure(env_id: str, n: int, repeats: int, seconds: float) -> dict:
    """Medians in microseconds per agent step: ``total`` and its parts (see the docstring)."""
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                       autoreset_mode=AutoresetMode.SAME_STEP)
    env = SB3VecEnv(vec)
    env.seed(0)
    env.reset()
    acc = dict.fromkeys(PARTS, 0.0)
    vec.step = _timed(acc, "residual", vec.step)
    vec.env.step = _timed(acc, "inner", vec.env.step)
    vec.base_policy.act = _timed(acc, "base", vec.base_policy.act)
    actions = np.random.default_rng(0).uniform(-1, 1, (256, n, *env.action_space.shape)).astype(np.float32)
    t0, k = time.perf_counter(), 0
    while time.perf_counter() - t0 < min(0.3, seconds):  # warm-up and calibration
        env.step(actions[k % 256])
        k += 1
    steps = max(5, int(seconds * k / (time.perf_counter() - t0)))
    runs, ends = [], 0
    for _ in range(repeats):
        acc.update(dict.fromkeys(PARTS, 0.0))
        t0 = time.perf_counter()
        for s in range(steps):
            ends += int(env.step(actions[s % 256])[2].sum())
        runs.append({"total": time.perf_counter() - t0, **acc})
    med = {key: statistics.median(r[key] for r in runs) / steps * 1e6 for key in runs[0]}
    return {
        "id": env_id, "num_envs": n, "steps": steps, "episode_ends": ends,
        "total": med["total"], "sb3 glue": med["total"] - med["residual"],
        "residual": med["residual"] - med["inner"] - med["base"],
        "inner env": med["inner"], "base": med["base"],
    }


def report(r: dict) -> str:
    cols = ("total", "sb3 glue", "residual", "inner env", "base")
    parts = "  ".join(f"{c} {r[c]:8.0f}" for c in cols)
    return f"{r['id']:36s} N={r['num_envs']}: {parts} us/agent step ({r['episode_ends']} episode ends)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ids", nargs="*", default=list(smc_gym.RESIDUAL_ENVS), help="residual ids (default: all)")
    ap.add_argument("--num-envs", type=int, default=64, help="envs in the batch")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per id (the median is shown)")
    ap.add_argument("--seconds", type=float, default=1.0, help="about how long one run lasts (s)")
    args = ap.parse_args(argv)
    for env_id in args.ids:
        print(report(measure(env_id, args.num_envs, args.repeats, args.seconds)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
