"""Where one control step's time goes: cProfile of an env + its baseline, single or batched;
and where a fresh process's first step goes (import, make + reset, policy + first act, step).

    python -m bench.profile_step smc_gym/USVFormation-v0 [--policy usv/asofntsmc] [--num-envs N]
        [--steps 2000] [--top 20]
    python -m bench.profile_step smc_gym/USVFormation-v0 --first [--repeats 5] [--before TREE]

Prints the wall time per step without the profiler, then the functions sorted by own time.
The profiler inflates Python call overhead, so read shares, not absolute numbers (for wall
microseconds per piece of a step: ``python -m bench.profile_breakdown``).

``--first``: the wall time (s) of a fresh process's import + make + reset + baseline act + first
step, phase by phase (medians of ``--repeats`` processes; the interpreter's own start is not
counted), compiled (``SMC_GYM_JIT=on``) and pure (``off``), with numba's cache warm (after an
untimed run that fills it) and cold (an empty ``NUMBA_CACHE_DIR`` per run: the first run on a
machine compiles). ``--before TREE`` measures another source tree (its ``smc_gym/`` and
``agents/``, e.g. ``git archive HEAD smc_gym agents | tar -x -C TREE``) beside.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import agents
import smc_gym  # noqa: F401 - registers the ids

FIRST_STEP = (
    "import sys, time; c = [time.perf_counter()]; import gymnasium as gym, smc_gym, agents; c.append(time.perf_counter()); "
    "e = gym.make(sys.argv[1]); o, _ = e.reset(seed=0); c.append(time.perf_counter()); "
    "p = agents.make_policy(sys.argv[2], e); a = p.act(o); c.append(time.perf_counter()); "
    "e.step(a); c.append(time.perf_counter()); print(*(y - x for x, y in zip(c, c[1:])))"
)
PHASES = ("import", "make + reset", "policy + first act", "first step")


def first_step_s(env_id: str, policy: str, mode: str, repeats: int, cache_dir: str | None = None,
                 tree: str | None = None) -> tuple[float, list]:
    """``(total, phases)``: median wall times (s) over ``repeats`` fresh processes of import +
    make + reset + ``policy``'s first act + first step (:data:`PHASES`), ``SMC_GYM_JIT=mode``;
    ``cache_dir``: numba's cache folder (an empty one measures a cold first run); ``tree``: a
    source tree holding ``smc_gym`` and ``agents`` to measure instead of this one (the process
    runs in it, so its packages come first on ``sys.path``)."""
    env = {**os.environ, "SMC_GYM_JIT": mode}
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    cmd = [sys.executable, "-c", FIRST_STEP, env_id, policy]
    runs = []
    for _ in range(repeats):
        p = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True)
        if p.returncode:
            raise RuntimeError(f"first step of {env_id} + {policy} (SMC_GYM_JIT={mode}) failed:\n{p.stderr[-2000:]}")
        runs.append([float(v) for v in p.stdout.split()[-len(PHASES):]])
    return statistics.median(sum(r) for r in runs), [statistics.median(col) for col in zip(*runs)]


def first_steps(env_id: str, policy: str, modes, repeats: int, cold_repeats: int = 1, tree: str | None = None) -> dict:
    """``{mode: {"warm": s, "cold": s, "warm phases": [...], "cold phases": [...]}}``:
    :func:`first_step_s` with numba's cache warm (after an untimed run that fills it: an edited
    kernel source means a new cache folder, :func:`smc_gym.jit.cache_dir`) and cold (each run
    in a new empty cache folder; ``cold_repeats`` runs)."""
    out = {}
    for mode in modes:
        first_step_s(env_id, policy, mode, 1, tree=tree)
        colds = []
        for _ in range(cold_repeats):
            with tempfile.TemporaryDirectory() as cold:
                colds.append(first_step_s(env_id, policy, mode, 1, cold, tree))
        warm = first_step_s(env_id, policy, mode, repeats, tree=tree)
        out[mode] = {"warm": warm[0], "cold": statistics.median(c[0] for c in colds), "warm phases": warm[1],
                     "cold phases": [statistics.median(col) for col in zip(*(c[1] for c in colds))]}
    return out


def print_first(env_id: str, policy: str, repeats: int, before: str | None) -> None:
    from smc_gym import jit

    modes = ("on", "off") if jit.available() else ("off",)
    print(f"{env_id} + {policy}: a fresh process's first step (s; medians of {repeats} warm, 1 cold)")
    print(f"{'tree':<10} {'path':<9} {'cache':<5} " + " ".join(f"{p:>18}" for p in PHASES) + f" {'total':>8}")
    for name, tree in (("this", None), *((("before", before),) if before else ())):
        for mode, d in first_steps(env_id, policy, modes, repeats, 1, tree).items():
            for cache in ("warm", "cold"):
                print(f"{name:<10} {'compiled' if mode == 'on' else 'pure':<9} {cache:<5} "
                      + " ".join(f"{v:>18.3f}" for v in d[f"{cache} phases"]) + f" {d[cache]:>8.3f}")


def main(argv=None) -> int:
    from bench.bench_envs import BASELINE  # here: bench_envs imports this module

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("--policy", default=None, help="default: the env's paper baseline; 'none' for a zero action")
    ap.add_argument("--num-envs", type=int, default=0, help="0: one env through gym.make; N: the native vector env")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--top", type=int, default=20)
    ap.add_argument("--first", action="store_true", help="the first-step latency of fresh processes, phase by phase")
    ap.add_argument("--repeats", type=int, default=5, help="--first: fresh processes per warm figure")
    ap.add_argument("--before", default=None, help="--first: another source tree to measure beside")
    args = ap.parse_args(argv)
    name = BASELINE.get(args.env_id) if args.policy is None else (None if args.policy == "none" else args.policy)
    if args.first:
        if not name:
            ap.error("--first needs a policy (the env's baseline or --policy NAME)")
        print_first(args.env_id, name, args.repeats, args.before)
        return 0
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
