"""Steps per second of every smc_gym env next to gymnasium's CartPole-v1, measured in one run.

    python -m bench.bench_envs [--seconds 0.25] [--repeats 12] [--out bench/results.md] [--envs ...]

For each env: single env through ``gym.make`` with a fixed action and with its paper
baseline in the loop (the baseline's ``act`` counted), and the native vector env at
N = 1, 64, 1024 with and without the batched baseline. The peers, in the same process:
``CartPole-v1`` through ``gym.make`` with pre-drawn actions, and gymnasium's
``CartPoleVectorEnv`` at N = 1024. Timings are medians of ``--repeats`` timed runs of at
least ``--seconds`` each; every run is preceded by a run of its peer, and a ratio is the median
of those paired ratios (a machine whose speed drifts during the run, as shared cores do, still
gives fair ratios). With numba installed (the ``fast`` extra) the envs with compiled kernels
(hover, USV) are also measured single with them forced on and off, with the wall time of a
fresh process's first step, warm and cold numba cache (:mod:`smc_gym.jit`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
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


def _timed(fn, seconds: float) -> float:
    """Calls/s of ``fn(n) -> steps done`` over one run of >= ``seconds``."""
    n, steps, t0 = 64, 0, time.perf_counter()
    while True:
        steps += fn(n)
        el = time.perf_counter() - t0
        if el >= seconds:
            return steps / el
        n = min(n * 2, 1 << 16)


def _rate(fn, seconds: float, repeats: int, peer=None):
    """Median calls/s of ``fn(n) -> steps done`` over ``repeats`` runs of >= ``seconds``.

    With ``peer`` (a peer's run function) each run is preceded by a run of the peer and the
    result is ``(median rate, median of the paired ratios)``: the ratio of each run to the
    peer measured just before it, so that a machine whose speed drifts during the benchmark
    (shared cores) still gives fair ratios.
    """
    fn(50)  # warm-up
    if peer is not None:
        peer(50)
    rates, ratios = [], []
    for _ in range(repeats):
        p = _timed(peer, seconds) if peer is not None else None
        v = _timed(fn, seconds)
        rates.append(v)
        if p is not None:
            ratios.append(v / p)
    if peer is None:
        return statistics.median(rates)
    return statistics.median(rates), statistics.median(ratios)


def single_rate(env_id: str, policy: str | None, seconds: float, repeats: int, peer=None):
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

    return _rate(run, seconds, repeats, peer)


def vector_rate(env_id: str, n_envs: int, policy: str | None, seconds: float, repeats: int,
                share_time: bool = True, peer=None):
    venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point")
    if not share_time:  # per-env time arrays, as after unequal episode ends
        venv.unwrapped.share_time = False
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

    return _rate(run, seconds, repeats, peer)


def peer_single_run():
    """Run function of the single-env peer: CartPole-v1 through gym.make, pre-drawn actions."""
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, size=1 << 16).tolist()

    def run(n):
        for i in range(n):
            _, _, te, tr, _ = env.step(acts[i & 0xFFFF])
            if te or tr:
                env.reset()
        return n

    return run


def peer_single(seconds: float, repeats: int) -> float:
    return _rate(peer_single_run(), seconds, repeats)


def peer_vector_run(n_envs: int):
    """Run function of the batched peer: gymnasium's CartPoleVectorEnv with N = n_envs."""
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    venv = CartPoleVectorEnv(num_envs=n_envs)
    venv.reset(seed=0)
    acts = np.random.default_rng(0).integers(0, 2, size=(64, n_envs))

    def run(n):
        k = max(1, n // n_envs)
        for i in range(k):
            venv.step(acts[i & 63])
        return k * n_envs

    return run


def peer_vector(n_envs: int, seconds: float, repeats: int) -> float:
    return _rate(peer_vector_run(n_envs), seconds, repeats)


PEER_SIZES = (256, 1024, 4096)
# Peer figures of the reference machine class (quiet, medians; see
# docs/performance.md#against-the-projects-speed-targets)
ANCHOR_SINGLE = 162_000.0  # CartPole-v1 through gym.make, steps/s
ANCHOR_VECTOR = {256: 5.8e6, 4096: 24e6}  # CartPoleVectorEnv env-steps/s
# Issue #8 targets: single env + baseline as a ratio to CartPole-v1; batched N = 1024 + baseline
# in env-steps/s on the reference machine
SINGLE_TARGETS = {"smc_gym/CartPole-v0": 0.1, "smc_gym/QTRAttitude-v0": 0.25,
                  "smc_gym/QuanserHover3DOF-v0": 0.25, "smc_gym/USVFormation-v0": 0.1}
BATCH_TARGETS = {"smc_gym/CartPole-v0": 0.2e6, "smc_gym/QTRAttitude-v0": 1e6, "smc_gym/QuanserHover3DOF-v0": 1e6}


def machine_factors(peer1: float, peers_vec: dict) -> dict:
    """How much faster the ANCHORS machine ran each peer than this run did.

    The factor is not one number: interpreter-bound work (one env, small batches) slowed more
    here than array-bound work (large batches). At N = 1024, between the two ANCHORS sizes, the
    geometric mean of the N = 256 and N = 4096 factors is used.
    """
    f = {"CartPole-v1": ANCHOR_SINGLE / peer1}
    for n, v in ANCHOR_VECTOR.items():
        f[f"CartPoleVectorEnv N={n}"] = v / peers_vec[n]
    f["CartPoleVectorEnv N=1024 (geometric mean)"] = (f["CartPoleVectorEnv N=256"] * f["CartPoleVectorEnv N=4096"]) ** 0.5
    return f


def target_lines(rows: list, peer1: float, peerN: float, factors: dict) -> list:
    """Issue #8's targets next to this run's figures, raw and converted through the peers."""
    f1024 = factors["CartPoleVectorEnv N=1024 (geometric mean)"]
    out = ["Issue #8 targets. Single env: the target is a ratio to CartPole-v1 (paired runs, see above).",
           "Batched: the targets are env-steps/s on the ANCHORS machine, which ran the peer",
           f"CartPoleVectorEnv {f1024:.2f}x faster than this run did (N = 1024, interpolated between its",
           "N = 256 and N = 4096 figures); so each batched target is also given as the same ratio to the peer.", "",
           "| target | measured | ratio to peer | target as ratio | met |", "| --- | ---: | ---: | ---: | --- |"]
    by = {row["env"]: row for row in rows if "error" not in row}
    for env_id, t in SINGLE_TARGETS.items():
        if env_id in by:
            v, q = by[env_id]["single+baseline"], by[env_id]["single+baseline ratio"]
            out.append(f"| single + baseline, {env_id} >= {t}x CartPole-v1 | {v:,.0f} | {q:.3f} | {t:.3f} | "
                       f"{'yes' if q >= t else 'no'} |")
    for env_id, t in BATCH_TARGETS.items():
        row = by.get(env_id, {})
        if "N=1024+baseline" in row:
            v, q, tr = row["N=1024+baseline"], row["N=1024+baseline ratio"], t / (f1024 * peerN)
            out.append(f"| N = 1024 + baseline, {env_id} >= {t / 1e6:g} M/s (reference machine) | {v:,.0f} | "
                       f"{q:.3f} | {tr:.3f} | {'yes' if q >= tr else 'no'} as a ratio; "
                       f"{'yes' if v >= t else 'no'} in absolute terms here |")
    return out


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


def usv_parallel_rate(n: int, with_policy: bool, seconds: float, repeats: int, peer=None):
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

    return _rate(run, seconds, repeats, peer)


USV_ID = "smc_gym/USVFormation-v0"
JIT_ENVS = ("smc_gym/QuanserHover3DOF-v0", USV_ID)  # envs/baselines with compiled kernels (smc_gym.jit)
FIRST_STEP = (
    "import sys, time; t0 = time.perf_counter(); import gymnasium as gym, smc_gym, agents; "
    "e = gym.make(sys.argv[1]); o, _ = e.reset(seed=0); p = agents.make_policy(sys.argv[2], e); e.step(p.act(o)); "
    "print(time.perf_counter() - t0)"
)


def first_step_s(env_id: str, mode: str, repeats: int, cache_dir: str | None = None) -> float:
    """Median wall time (s) of a fresh process's import + make + reset + baseline act + first
    step; ``cache_dir``: numba's cache folder (an empty one measures a cold first run)."""
    env = {**os.environ, "SMC_GYM_JIT": mode}
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    cmd = [sys.executable, "-c", FIRST_STEP, env_id, BASELINE[env_id]]
    out = [float(subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1])
           for _ in range(repeats)]
    return statistics.median(out)


def jit_rows(env_ids, seconds: float, repeats: int, peer) -> dict:
    """Each env single, with its compiled kernels (smc_gym.jit) and in pure Python, and the
    first-step latency: pure, compiled with a warm cache, compiled with a cold one."""
    import tempfile

    from smc_gym import jit

    if not jit.available():
        return {}
    old = os.environ.get(jit.ENV_VAR)
    out = {}
    try:
        for env_id in env_ids:
            out[env_id] = {}
            for mode in ("on", "off"):
                os.environ[jit.ENV_VAR] = mode
                a, ra = single_rate(env_id, None, seconds, repeats, peer)
                b, rb = single_rate(env_id, BASELINE[env_id], seconds, repeats, peer)
                out[env_id][mode] = {"single": a, "single ratio": ra, "single+baseline": b, "single+baseline ratio": rb,
                                     "first step s": first_step_s(env_id, mode, repeats)}
            with tempfile.TemporaryDirectory() as cold:
                out[env_id]["on"]["first step s, cold cache"] = first_step_s(env_id, "on", 1, cold)
    finally:
        if old is None:
            os.environ.pop(jit.ENV_VAR, None)
        else:
            os.environ[jit.ENV_VAR] = old
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.25)
    ap.add_argument("--repeats", type=int, default=12)
    ap.add_argument("--out", default="bench/results.md")
    ap.add_argument("--envs", nargs="*", default=None)
    ap.add_argument("--sizes", nargs="*", type=int, default=[1, 64, 1024])
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    s, r = args.seconds, args.repeats
    peer1 = peer_single(s, r)
    peers_vec = {n: peer_vector(n, s, r) for n in PEER_SIZES}
    peerN = peers_vec[1024]
    # every figure below is paired with a peer run just before it (ratios robust to drift)
    p1, pN = peer_single_run(), peer_vector_run(1024)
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
        row["single"], row["single ratio"] = single_rate(env_id, None, s, r, p1)
        row["single+baseline"], row["single+baseline ratio"] = single_rate(env_id, pol, s, r, p1)
        has_vec = gym.spec(env_id).vector_entry_point is not None
        for n in args.sizes:
            if has_vec:
                row[f"N={n}"], row[f"N={n} ratio"] = vector_rate(env_id, n, None, s, r, peer=pN)
                row[f"N={n}+baseline"], row[f"N={n}+baseline ratio"] = vector_rate(env_id, n, pol, s, r, peer=pN)
        if has_vec and 1024 in args.sizes:
            k = "N=1024+baseline, per-env time"
            row[k], row[k + " ratio"] = vector_rate(env_id, 1024, pol, s, r, share_time=False, peer=pN)
        rows.append(row)
    usv_rows = []
    if args.envs is None or "usv_formation_v0" in (args.envs or []):
        for n in (2, 10):
            try:
                a, ra = usv_parallel_rate(n, False, s, r, p1)
                b, rb = usv_parallel_rate(n, True, s, r, p1)
                usv_rows.append({"followers": n, "env": a, "env ratio": ra, "env+baseline": b, "env+baseline ratio": rb})
            except Exception as exc:  # noqa: BLE001 - report and continue
                usv_rows.append({"followers": n, "error": f"{type(exc).__name__}: {exc}"})
    jits = jit_rows([e for e in JIT_ENVS if e in envs], s, r, p1)
    from smc_gym import jit

    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "gymnasium": gym.__version__,
        "smc_gym": smc_gym.__version__,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "compiled kernels (smc_gym.jit)": (f"numba {__import__('numba').__version__}, SMC_GYM_JIT={jit.mode()}, "
                                           f"used: {jit.enabled()}") if jit.available() else "numba not installed",
        "peer CartPole-v1 (gym.make) steps/s": peer1,
        **{f"peer CartPoleVectorEnv N={n} env-steps/s": v for n, v in peers_vec.items()},
    }
    factors = machine_factors(peer1, peers_vec)
    meta["machine factor (ANCHORS figure / this run's peer)"] = ", ".join(f"{k} {v:.2f}" for k, v in factors.items())
    lines = ["# smc-gym benchmark", "", f"Command: `python -m bench.bench_envs --seconds {s} --repeats {r}`", ""]
    lines += [f"- {k}: {v:,.0f}" if isinstance(v, float) else f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "Single env through gym.make (steps/s; ratio to CartPole-v1 run just before each measurement):", "",
              "| env | fixed action | ratio | with baseline | ratio |", "| --- | ---: | ---: | ---: | ---: |"]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['env']} | error: {row['error']} | | | |")
            continue
        lines.append(
            f"| {row['env']} | {row['single']:,.0f} | {row['single ratio']:.3f} | "
            f"{row['single+baseline']:,.0f} | {row['single+baseline ratio']:.3f} |"
        )
    lines += ["", "Native vector env (env-steps/s; ratio to CartPoleVectorEnv N=1024 run just before each measurement):", "",
              "| env | " + " | ".join(f"N={n} | N={n} + baseline" for n in args.sizes) + " |",
              "| --- |" + " ---: |" * (2 * len(args.sizes))]
    for row in rows:
        if "error" in row or f"N={args.sizes[0]}" not in row:
            continue
        cells = []
        for n in args.sizes:
            a, b = row[f"N={n}"], row[f"N={n}+baseline"]
            cells += [f"{a:,.0f} ({row[f'N={n} ratio']:.3f})", f"{b:,.0f} ({row[f'N={n}+baseline ratio']:.3f})"]
        lines.append(f"| {row['env']} | " + " | ".join(cells) + " |")
    if usv_rows:
        lines += ["", "PettingZoo USV parallel env (steps/s, one step = every follower; ratio to CartPole-v1):", "",
                  "| followers | env | ratio | env + ASOFNTSMC per follower | ratio |", "| ---: | ---: | ---: | ---: | ---: |"]
        for u in usv_rows:
            if "error" in u:
                lines.append(f"| {u['followers']} | error: {u['error']} | | | |")
            else:
                lines.append(f"| {u['followers']} | {u['env']:,.0f} | {u['env ratio']:.3f} | "
                             f"{u['env+baseline']:,.0f} | {u['env+baseline ratio']:.3f} |")
    stag = [row for row in rows if "N=1024+baseline, per-env time" in row]
    if stag:
        lines += ["", "N = 1024 + baseline when the envs' clocks differ (after unequal episode ends the hooks get",
                  "per-env time arrays instead of one shared float time; same values):", "",
                  "| env | shared time | per-env time |", "| --- | ---: | ---: |"]
        for row in stag:
            a, b = row["N=1024+baseline"], row["N=1024+baseline, per-env time"]
            ra, rb = row["N=1024+baseline ratio"], row["N=1024+baseline, per-env time ratio"]
            lines.append(f"| {row['env']} | {a:,.0f} ({ra:.3f}) | {b:,.0f} ({rb:.3f}) |")
    if jits:
        lines += ["", "Compiled kernels (SMC_GYM_JIT=on) vs pure Python (off), single env, same floats; first step = a",
                  "fresh process's import + make + reset + baseline act + first step, with numba's cache warm, and",
                  "cold (an empty cache: the first run on a machine compiles):", "",
                  "| env | path | fixed action | ratio | with baseline | ratio | first step (s) |",
                  "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
        for env_id, j in jits.items():
            for mode, name in (("on", "compiled (numba)"), ("off", "pure Python")):
                m = j[mode]
                first = f"{m['first step s']:.2f}"
                if "first step s, cold cache" in m:
                    first += f" (cold {m['first step s, cold cache']:.1f})"
                lines.append(f"| {env_id} | {name} | {m['single']:,.0f} | {m['single ratio']:.3f} | "
                             f"{m['single+baseline']:,.0f} | {m['single+baseline ratio']:.3f} | {first} |")
    lines += ["", *target_lines(rows, peer1, peerN, factors)]
    training = Path(__file__).with_name("results_training.md")  # python -m bench.bench_training's last run
    if training.exists():
        lines += ["", "Training throughput (measured with `python -m bench.bench_training`, commands below; copied from "
                  "bench/results_training.md):", "", *training.read_text().splitlines()[1:]]
    text = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({"meta": meta, "rows": rows, "usv_parallel": usv_rows, "jit": jits}, indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
