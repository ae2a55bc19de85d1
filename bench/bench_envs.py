"""Steps per second of every smc_gym env next to gymnasium's CartPole-v1, measured in one run.

    python -m bench.bench_envs [--seconds 1.0] [--out bench/results.md] [--envs ...]

For each env: single env through ``gym.make`` with a fixed action and with its paper
baseline in the loop (the baseline's ``act`` counted), and the native vector env at
N = 1, 64, 1024 with and without the batched baseline. The peers, in the same process:
``CartPole-v1`` through ``gym.make`` with pre-drawn actions, and gymnasium's
``CartPoleVectorEnv`` at N = 1024. Ratios are to those peers. Timings are medians of
``--repeats`` timed runs of at least ``--seconds`` each.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import smc_gym

BASELINE = {
    "smc_gym/CartPole-v0": "cartpole/ftsmc_sta",
    "smc_gym/QTRAttitude-v0": "qtr/lfntsm_eso",
    "smc_gym/QuanserHover3DOF-v0": "hover/mstw",
    "smc_gym/USVFormation-v0": "usv/asofntsmc",
}


def _rate(fn, seconds: float, repeats: int) -> float:
    """Median calls/s of ``fn(n) -> steps done`` over ``repeats`` runs of >= ``seconds``."""
    fn(50)  # warm-up
    rates = []
    for _ in range(repeats):
        n, steps, t0 = 64, 0, time.perf_counter()
        while True:
            steps += fn(n)
            el = time.perf_counter() - t0
            if el >= seconds:
                break
            n = min(n * 2, 1 << 16)
        rates.append(steps / el)
    return statistics.median(rates)


def single_rate(env_id: str, policy: str | None, seconds: float, repeats: int) -> float:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    pol = agents.make_policy(policy, env) if policy else None
    a0 = np.zeros(env.action_space.shape)
    state = {"obs": obs}

    def run(n):
        obs = state["obs"]
        for _ in range(n):
            a = pol.act(obs) if pol else a0
            obs, r, te, tr, _ = env.step(a)
            if te or tr:
                obs, _ = env.reset()
                if pol:
                    pol.reset()
        state["obs"] = obs
        return n

    return _rate(run, seconds, repeats)


def vector_rate(env_id: str, n_envs: int, policy: str | None, seconds: float, repeats: int) -> float:
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=0)
    pol = agents.make_policy(policy, venv) if policy else None
    a0 = np.zeros((n_envs,) + venv.single_action_space.shape)
    state = {"obs": obs}

    def run(n):
        obs = state["obs"]
        k = max(1, n // n_envs)
        for _ in range(k):
            obs, r, te, tr, _ = venv.step(pol.act(obs) if pol else a0)
            d = te | tr
            if pol is not None and d.any():
                pol.reset(np.flatnonzero(d))
        state["obs"] = obs
        return k * n_envs

    return _rate(run, seconds, repeats)


def peer_single(seconds: float, repeats: int) -> float:
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, size=1 << 16).tolist()

    def run(n):
        for i in range(n):
            _, _, te, tr, _ = env.step(acts[i & 0xFFFF])
            if te or tr:
                env.reset()
        return n

    return _rate(run, seconds, repeats)


def peer_vector(n_envs: int, seconds: float, repeats: int) -> float:
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    venv = CartPoleVectorEnv(num_envs=n_envs)
    venv.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, size=(64, n_envs))

    def run(n):
        k = max(1, n // n_envs)
        for i in range(k):
            venv.step(acts[i & 63])
        return k * n_envs

    return _rate(run, seconds, repeats)


def usv_fleet(n: int):
    """A chain formation of n followers behind the leader (each hears the leader and its predecessor)."""
    from smc_gym.scenarios.usv import formation_scenario

    A = [[0.0] * (n + 1) for _ in range(n + 1)]
    for i in range(1, n + 1):
        A[i][0] = 1.0
        if i > 1:
            A[i][i - 1] = 1.0
    offsets = [(-4.0 * i, 4.0 * (1 if i % 2 else -1), 0.0) for i in range(1, n + 1)]
    x0 = [(-4.0 * i + 1.0, 3.0 + 2.0 * (1 if i % 2 else -1), 0.0, 0.0, 0.0, 0.0) for i in range(1, n + 1)]
    return formation_scenario(f"bench_chain{n}", A, offsets, x0)


def usv_parallel_rate(n: int, with_policy: bool, seconds: float, repeats: int) -> float:
    """PettingZoo parallel env steps/s (one step = all n followers) for a chain of n followers."""
    from smc_gym.envs import usv_formation_v0

    env = usv_formation_v0.parallel_env(scenario=usv_fleet(n))
    obs, _ = env.reset(seed=0)
    pols = {a: agents.make_policy("usv/asofntsmc", env, agent=a) for a in env.possible_agents} if with_policy else None
    zero = {a: np.zeros(3) for a in env.possible_agents}
    state = {"obs": obs}

    def run(k):
        obs = state["obs"]
        for _ in range(k):
            act = {a: pols[a].act(obs[a]) for a in env.agents} if pols else {a: zero[a] for a in env.agents}
            obs, r, te, tr, _ = env.step(act)
            if not env.agents:
                obs, _ = env.reset()
                if pols:
                    for p in pols.values():
                        p.reset()
        state["obs"] = obs
        return k

    return _rate(run, seconds, repeats)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="bench/results.md")
    ap.add_argument("--envs", nargs="*", default=None)
    ap.add_argument("--sizes", nargs="*", type=int, default=[1, 64, 1024])
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    s, r = args.seconds, args.repeats
    peer1 = peer_single(s, r)
    peerN = peer_vector(1024, s, r)
    rows = []
    envs = [e for e in (args.envs or smc_gym.ENVS) if e in smc_gym.ENVS]
    for env_id in envs:
        try:
            gym.make(env_id).close()
        except Exception as exc:  # noqa: BLE001 - report and continue
            rows.append({"env": env_id, "error": f"{type(exc).__name__}: {exc}"})
            continue
        pol = BASELINE[env_id]
        row = {"env": env_id, "baseline": pol}
        row["single"] = single_rate(env_id, None, s, r)
        row["single+baseline"] = single_rate(env_id, pol, s, r)
        has_vec = gym.spec(env_id).vector_entry_point is not None
        for n in args.sizes:
            if has_vec:
                row[f"N={n}"] = vector_rate(env_id, n, None, s, r)
                row[f"N={n}+baseline"] = vector_rate(env_id, n, pol, s, r)
        rows.append(row)
    usv_rows = []
    if args.envs is None or "usv_formation_v0" in (args.envs or []):
        for n in (2, 10):
            try:
                usv_rows.append({"followers": n, "env": usv_parallel_rate(n, False, s, r),
                                 "env+baseline": usv_parallel_rate(n, True, s, r)})
            except Exception as exc:  # noqa: BLE001 - report and continue
                usv_rows.append({"followers": n, "error": f"{type(exc).__name__}: {exc}"})
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "smc_gym": smc_gym.__version__,
        "machine": f"{platform.machine()}, {__import__('os').cpu_count()} cores",
        "peer CartPole-v1 (gym.make) steps/s": peer1,
        "peer CartPoleVectorEnv N=1024 env-steps/s": peerN,
    }
    lines = ["# smc-gym benchmark", "", f"Command: `python -m bench.bench_envs --seconds {s} --repeats {r}`", ""]
    lines += [f"- {k}: {v:,.0f}" if isinstance(v, float) else f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "Single env through gym.make (steps/s; ratio to CartPole-v1 in the same run):", "",
              "| env | fixed action | ratio | with baseline | ratio |", "| --- | ---: | ---: | ---: | ---: |"]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['env']} | error: {row['error']} | | | |")
            continue
        lines.append(
            f"| {row['env']} | {row['single']:,.0f} | {row['single'] / peer1:.3f} | "
            f"{row['single+baseline']:,.0f} | {row['single+baseline'] / peer1:.3f} |"
        )
    lines += ["", "Native vector env (env-steps/s; ratio to CartPoleVectorEnv N=1024 in the same run):", "",
              "| env | " + " | ".join(f"N={n} | N={n} + baseline" for n in args.sizes) + " |",
              "| --- |" + " ---: |" * (2 * len(args.sizes))]
    for row in rows:
        if "error" in row or f"N={args.sizes[0]}" not in row:
            continue
        cells = []
        for n in args.sizes:
            a, b = row[f"N={n}"], row[f"N={n}+baseline"]
            cells += [f"{a:,.0f} ({a / peerN:.3f})", f"{b:,.0f} ({b / peerN:.3f})"]
        lines.append(f"| {row['env']} | " + " | ".join(cells) + " |")
    if usv_rows:
        lines += ["", "PettingZoo USV parallel env (steps/s, one step = every follower; ratio to CartPole-v1):", "",
                  "| followers | env | ratio | env + ASOFNTSMC per follower | ratio |", "| ---: | ---: | ---: | ---: | ---: |"]
        for u in usv_rows:
            if "error" in u:
                lines.append(f"| {u['followers']} | error: {u['error']} | | | |")
            else:
                lines.append(f"| {u['followers']} | {u['env']:,.0f} | {u['env'] / peer1:.3f} | "
                             f"{u['env+baseline']:,.0f} | {u['env+baseline'] / peer1:.3f} |")
    text = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({"meta": meta, "rows": rows, "usv_parallel": usv_rows}, indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
