"""Steps per second of every smc_gym env next to gymnasium's CartPole-v1, measured in one run.

    python -m bench.bench_envs [--seconds 0.25] [--repeats 12] [--out bench/results.md] [--envs ...]
        [--only all|single] [--first-repeats 5] [--cold-repeats 1] [--before TREE]

For each env: single env through ``gym.make`` with a fixed action and with its paper
baseline in the loop (the baseline's ``act`` counted), and the native vector env at
N = 1, 64, 1024 with and without the batched baseline. The peers, in the same process:
``CartPole-v1`` through ``gym.make`` with pre-drawn actions, and gymnasium's
``CartPoleVectorEnv`` at N = 1024. Timings are medians of ``--repeats`` timed runs of at
least ``--seconds`` each; every run is preceded by a run of its peer, and a ratio is the median
of those paired ratios (a machine whose speed drifts during the run, as shared cores do, still
gives fair ratios).

Issue #22 (single-env speed): every env single with its compiled kernels (``SMC_GYM_JIT=on``,
the ``fast`` extra) and in pure Python (``off``; read when an env or policy builds its kernels,
so both run in this process), whether both give the same floats, and the targets table; the
residual ids with their shipped residual policy (agent and control steps/s, the torch forward's
share); a fresh process's first step per env + baseline (:mod:`bench.profile_step`), compiled
and pure, numba's cache warm and cold, and with ``--before TREE`` another source tree's beside
(``git archive HEAD smc_gym agents | tar -x -C TREE``). ``--only single`` skips the vector and
PettingZoo tables. Issue #22's figures in ~4 minutes (all in ~7) on 2 cores:

    python -m bench.bench_envs --seconds 0.25 --repeats 9 [--only single]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import agents
import smc_gym
from bench.profile_step import first_steps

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
    """Median calls/s of ``fn(n) -> steps done`` over ``repeats`` runs of >= ``seconds``; with
    ``peer`` (a peer's run function) each run follows a run of the peer and the result is
    ``(median rate, median of the paired ratios)``, fair on a machine whose speed drifts."""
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


def single_loop(env, pol, obs, act=None, after_reset=None):
    """``run(n) -> n``: n control steps of ``env.step(act(obs))`` from ``obs`` (``act``: the
    policy's ``act``, a zero action without a policy), resetting env and policy at episode
    ends (then ``after_reset()``, if given); the one loop of the single-env figures."""
    a0 = np.zeros(env.action_space.shape)
    act = act or (pol.act if pol else lambda _o: a0)
    state = {"obs": obs}

    def run(n):
        obs = state["obs"]
        for _ in range(n):
            obs, r, te, tr, _ = env.step(act(obs))
            if te or tr:
                obs, _ = env.reset()
                if pol:
                    pol.reset()
                if after_reset is not None:
                    after_reset()
        state["obs"] = obs
        return n

    return run


def single_rate(env_id: str, policy: str | None, seconds: float, repeats: int, peer=None):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    pol = agents.make_policy(policy, env) if policy else None
    return _rate(single_loop(env, pol, obs), seconds, repeats, peer)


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


PEER_SIZES = (256, 1024, 4096)
# Peer figures of the reference machine class (quiet, medians; see
# docs/performance.md#against-the-projects-speed-targets)
ANCHOR_SINGLE = 162_000.0  # CartPole-v1 through gym.make, steps/s
ANCHOR_VECTOR = {256: 5.8e6, 4096: 24e6}  # CartPoleVectorEnv env-steps/s
# Issue #8 targets: single env + baseline as a ratio to CartPole-v1; batched N = 1024 + baseline
# in env-steps/s on the reference machine
SINGLE_TARGETS = {"smc_gym/CartPole-v0": 0.1, "smc_gym/QTRAttitude-v0": 0.25, "smc_gym/QuanserHover3DOF-v0": 0.25, "smc_gym/USVFormation-v0": 0.1}
BATCH_TARGETS = {"smc_gym/CartPole-v0": 0.2e6, "smc_gym/QTRAttitude-v0": 1e6, "smc_gym/QuanserHover3DOF-v0": 1e6}


def machine_factors(peer1: float, peers_vec: dict) -> dict:
    """How much faster the ANCHORS machine ran each peer than this run did.

    The factor is not one number: interpreter-bound work (one env, small batches) slowed more
    here than array-bound work (large batches). At N = 1024, between the two ANCHORS sizes, the
    geometric mean of the N = 256 and N = 4096 factors is used.
    """
    f = {"CartPole-v1": ANCHOR_SINGLE / peer1}
    if not peers_vec:  # --only single: no batched peer measured
        return f
    for n, v in ANCHOR_VECTOR.items():
        f[f"CartPoleVectorEnv N={n}"] = v / peers_vec[n]
    f["CartPoleVectorEnv N=1024 (geometric mean)"] = (f["CartPoleVectorEnv N=256"] * f["CartPoleVectorEnv N=4096"]) ** 0.5
    return f


def target_lines(rows: list, peer1: float, peerN: float, factors: dict) -> list:
    """Issue #8's targets next to this run's figures, raw and converted through the peers
    (``peerN`` None: no batched figures, single-env targets only)."""
    out = ["Issue #8 targets. Single env: the target is a ratio to CartPole-v1 (paired runs, see above)."]
    if peerN is not None:
        f1024 = factors["CartPoleVectorEnv N=1024 (geometric mean)"]
        out += ["Batched: the targets are env-steps/s on the ANCHORS machine, which ran the peer",
                f"CartPoleVectorEnv {f1024:.2f}x faster than this run did (N = 1024, interpolated between its",
                "N = 256 and N = 4096 figures); so each batched target is also given as the same ratio to the peer."]
    out += ["", "| target | measured | ratio to peer | target as ratio | met |", "| --- | ---: | ---: | ---: | --- |"]
    by = {row["env"]: row for row in rows if "error" not in row}
    for env_id, t in SINGLE_TARGETS.items():
        if env_id in by:
            v, q = by[env_id]["single+baseline"], by[env_id]["single+baseline ratio"]
            out.append(f"| single + baseline, {env_id} >= {t}x CartPole-v1 | {v:,.0f} | {q:.3f} | {t:.3f} | "
                       f"{'yes' if q >= t else 'no'} |")
    for env_id, t in BATCH_TARGETS.items():
        row = by.get(env_id, {})
        if "N=1024+baseline" in row and peerN is not None:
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
JIT_ENVS = tuple(BASELINE)  # every env has compiled kernels (smc_gym.jit), on the env side or the baseline's
# Issue #22: single env + its baseline through gym.make, compiled (the fast extra), ratio to CartPole-v1
TARGETS_22 = {"smc_gym/CartPole-v0": 0.25, "smc_gym/QTRAttitude-v0": 0.5, "smc_gym/QuanserHover3DOF-v0": 0.5, USV_ID: 0.25}
def trajectory_bytes(env_id: str, steps: int) -> bytes:
    """The bytes of ``steps`` control steps of env + baseline from seed 0: observations,
    rewards, flags and every float/array of ``info`` (a bitwise fingerprint of the path)."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    pol = agents.make_policy(BASELINE[env_id], env)
    parts = [obs]
    for _ in range(steps):
        obs, r, te, tr, info = env.step(pol.act(obs))
        parts += [obs, [r, te, tr]] + [v for v in info.values() if isinstance(v, (float, np.ndarray))]
        if te or tr:
            break
    return b"".join(np.asarray(p, dtype=np.float64).tobytes() for p in parts)


def jit_rows(env_ids, seconds: float, repeats: int, peer, rows=()) -> dict:
    """Each env single, with its compiled kernels (smc_gym.jit) and in pure Python, and whether
    both paths give the same floats (300 steps); the path the single-env table ran under
    (``SMC_GYM_JIT`` as set, default compiled) takes that table's figures."""
    from smc_gym import jit

    if not jit.available():
        return {}
    main_mode = "on" if jit.enabled() else "off"
    by = {row["env"]: row for row in rows if "error" not in row}
    keys = ("single", "single ratio", "single+baseline", "single+baseline ratio")
    old, out = os.environ.get(jit.ENV_VAR), {}
    try:  # envs read SMC_GYM_JIT when built, a baseline when it builds its law (first act): keep it set
        for env_id in env_ids:
            out[env_id], prints = {}, {}
            for mode in ("on", "off"):
                os.environ[jit.ENV_VAR] = mode
                prints[mode] = trajectory_bytes(env_id, 300)
                if mode == main_mode and env_id in by:
                    out[env_id][mode] = {k: by[env_id][k] for k in keys}
                    continue
                a, ra = single_rate(env_id, None, seconds, repeats, peer)
                b, rb = single_rate(env_id, BASELINE[env_id], seconds, repeats, peer)
                out[env_id][mode] = dict(zip(keys, (a, ra, b, rb)))
            out[env_id]["same floats"] = prints["on"] == prints["off"]
    finally:
        os.environ.pop(jit.ENV_VAR) if old is None else os.environ.__setitem__(jit.ENV_VAR, old)
    return out


def _table(head: str, rows, left: str = "l") -> list:
    """A markdown table: ``head`` its cells joined by ``|``; ``left``: "l" per left-aligned column (else right)."""
    al = [" --- |" if c == "l" else " ---: |" for c in left.ljust(head.count("|") + 1, "r")]
    return ["| " + head.replace("|", " | ") + " |", "|" + "".join(al), *("| " + " | ".join(r) + " |" for r in rows)]


def _f(v, fmt: str = ",.0f") -> str:  # a rate as in every table
    return format(v, fmt) if isinstance(v, float) else str(v)


def targets22_lines(rows, jits: dict) -> list:
    """Issue #22's targets next to this run's figures."""
    by = {row["env"]: row for row in rows if "error" not in row}
    body = []
    for env_id, t in TARGETS_22.items():
        j = jits.get(env_id)
        if j is not None:
            on, off = j["on"]["single+baseline ratio"], j["off"]["single+baseline ratio"]
            body.append([f"{env_id} + {BASELINE[env_id]} >= {t}x", f"{on:.3f}", "yes" if on >= t else "no", f"{off:.3f}",
                         "yes" if j["same floats"] else "NO"])
        elif env_id in by:
            body.append([f"{env_id} + {BASELINE[env_id]} >= {t}x", "numba not installed", "no",
                         f"{by[env_id]['single+baseline ratio']:.3f}", "n/a"])
    out = ["Issue #22 targets: single env + its baseline through gym.make, one env.step(policy.act(obs)) per",
           "control step, ratio to CartPole-v1 (paired runs), compiled (SMC_GYM_JIT=on, the fast extra); the",
           "pure-Python ratio beside it (no target); same floats: 300 steps of observations, rewards, flags and",
           "every info array bitwise equal on both paths.", "",
           *_table("target|compiled ratio|met|pure Python ratio|same floats", body, "lrlrl")]
    return out


def first_lines(firsts: dict, before: dict, modes, tree) -> list:
    """The first-step table (s), and against ``before`` (another tree's): as fast, within 10% (noise), or not."""
    body = []
    for env_id, d in firsts.items():
        for m in modes:
            now = [d[m]["warm"], d[m]["cold"]]
            row = [f"{env_id} + {BASELINE[env_id]}", "compiled" if m == "on" else "pure", *(f"{v:.2f}" for v in now)]
            if before:
                was = [before[env_id][m]["warm"], before[env_id][m]["cold"]]
                row += [*(f"{v:.2f}" for v in was), ", ".join(
                    "yes" if a <= b else ("within 10%" if a <= 1.1 * b else "no") for a, b in zip(now, was))]
            body.append(row)
    return ["First step of a fresh process (s; import + make + reset + baseline act + first step, median; warm: numba's",
            "cache filled by an untimed run; cold: an empty NUMBA_CACHE_DIR" + (f"; before: {tree}" if before else "") + "):", "",
            *_table("env + baseline|path|warm|cold" + ("|before, warm|before, cold|as fast (warm, cold)" if before else ""), body, "llrrrrl")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.25)
    ap.add_argument("--repeats", type=int, default=12)
    ap.add_argument("--out", default="bench/results.md")
    ap.add_argument("--envs", nargs="*", default=None)
    ap.add_argument("--sizes", nargs="*", type=int, default=[1, 64, 1024])
    ap.add_argument("--only", choices=("all", "single"), default="all",
                    help="single: issue #22's single-env figures only (no vector or PettingZoo tables)")
    ap.add_argument("--first-repeats", type=int, default=5, help="fresh processes per warm first-step figure (median)")
    ap.add_argument("--cold-repeats", type=int, default=1, help="fresh processes per cold first-step figure (median)")
    ap.add_argument("--before", default=None, help="a source tree (smc_gym/, agents/) whose first-step latency to report beside")
    args = ap.parse_args(argv)
    if args.before and not (Path(args.before) / "smc_gym" / "__init__.py").exists():
        ap.error(f"--before {args.before}: no smc_gym package there (make one: git archive HEAD smc_gym agents | tar -x -C DIR)")
    if min(args.seconds, args.repeats, args.first_repeats, args.cold_repeats) <= 0:
        ap.error("--seconds, --repeats, --first-repeats and --cold-repeats must be > 0")
    import torch

    from smc_gym import jit

    torch.set_num_threads(1)
    s, r, single = args.seconds, args.repeats, args.only == "single"
    peer1 = _rate(peer_single_run(), s, r)
    peers_vec = {} if single else {n: _rate(peer_vector_run(n), s, r) for n in PEER_SIZES}
    peerN = peers_vec.get(1024)
    # every figure below is paired with a peer run just before it (ratios robust to drift)
    p1, pN = peer_single_run(), None if single else peer_vector_run(1024)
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
        has_vec = gym.spec(env_id).vector_entry_point is not None and not single
        for n in args.sizes if has_vec else ():
            row[f"N={n}"], row[f"N={n} ratio"] = vector_rate(env_id, n, None, s, r, peer=pN)
            row[f"N={n}+baseline"], row[f"N={n}+baseline ratio"] = vector_rate(env_id, n, pol, s, r, peer=pN)
        if has_vec and 1024 in args.sizes:
            k = "N=1024+baseline, per-env time"
            row[k], row[k + " ratio"] = vector_rate(env_id, 1024, pol, s, r, share_time=False, peer=pN)
        rows.append(row)
    usv_rows = []
    if not single and (args.envs is None or "usv_formation_v0" in (args.envs or [])):
        for n in (2, 10):
            try:
                a, ra = usv_parallel_rate(n, False, s, r, p1)
                b, rb = usv_parallel_rate(n, True, s, r, p1)
                usv_rows.append({"followers": n, "env": a, "env ratio": ra, "env+baseline": b, "env+baseline ratio": rb})
            except Exception as exc:  # noqa: BLE001 - report and continue
                usv_rows.append({"followers": n, "error": f"{type(exc).__name__}: {exc}"})
    ok = [row["env"] for row in rows if "error" not in row]
    jits = jit_rows([e for e in JIT_ENVS if e in ok], s, r, p1, rows)
    from bench.profile_breakdown import residual_rate  # (it imports this module)

    res = [residual_rate(rid, s, r, p1) for rid, spec in smc_gym.RESIDUAL_ENVS.items() if spec[0] in ok]
    modes = ("on", "off") if jit.available() else ("off",)
    firsts = {e: first_steps(e, BASELINE[e], modes, args.first_repeats, args.cold_repeats) for e in ok}
    before = {e: first_steps(e, BASELINE[e], modes, args.first_repeats, args.cold_repeats, args.before) for e in ok} if args.before else {}
    meta = {"date": time.strftime("%Y-%m-%d %H:%M:%S"), "python": platform.python_version(), "numpy": np.__version__,
            "gymnasium": gym.__version__, "torch": f"{torch.__version__}, {torch.get_num_threads()} thread",
            "smc_gym": smc_gym.__version__, "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "compiled kernels (smc_gym.jit)": (f"numba {__import__('numba').__version__}, SMC_GYM_JIT={jit.mode()}, used: "
                                               f"{jit.enabled()}") if jit.available() else "numba not installed",
            "peer CartPole-v1 (gym.make) steps/s": peer1,
            **{f"peer CartPoleVectorEnv N={n} env-steps/s": v for n, v in peers_vec.items()}}
    factors = machine_factors(peer1, peers_vec)
    meta["machine factor (ANCHORS figure / this run's peer)"] = ", ".join(f"{k} {v:.2f}" for k, v in factors.items())
    cmd = " ".join(["python -m bench.bench_envs", f"--seconds {s} --repeats {r}", *(["--only single"] if single else []),
                    f"--first-repeats {args.first_repeats}", *([f"--before {args.before}"] if args.before else [])])
    lines = ["# smc-gym benchmark", "", f"Command: `{cmd}`", ""]
    lines += [f"- {k}: {v:,.0f}" if isinstance(v, float) else f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "Single env through gym.make (steps/s; ratio to CartPole-v1 run just before each measurement):", "",
              *_table("env|fixed action|ratio|with baseline|ratio", (
                  [row["env"], f"error: {row['error']}", "", "", ""] if "error" in row else
                  [row["env"], _f(row["single"]), f"{row['single ratio']:.3f}", _f(row["single+baseline"]),
                   f"{row['single+baseline ratio']:.3f}"] for row in rows))]
    vec = [row for row in rows if "error" not in row and f"N={args.sizes[0]}" in row]
    if vec:
        lines += ["", "Native vector env (env-steps/s; ratio to CartPoleVectorEnv N=1024 run just before each measurement):", "",
                  *_table("env|" + "|".join(f"N={n}|N={n} + baseline" for n in args.sizes), (
                      [row["env"], *(f"{row[k]:,.0f} ({row[k + ' ratio']:.3f})" for n in args.sizes
                                     for k in (f"N={n}", f"N={n}+baseline"))] for row in vec))]
    if usv_rows:
        lines += ["", "PettingZoo USV parallel env (steps/s, one step = every follower; ratio to CartPole-v1):", "",
                  *_table("followers|env|ratio|env + ASOFNTSMC per follower|ratio", (
                      [str(u["followers"]), f"error: {u['error']}", "", "", ""] if "error" in u else
                      [str(u["followers"]), _f(u["env"]), f"{u['env ratio']:.3f}", _f(u["env+baseline"]),
                       f"{u['env+baseline ratio']:.3f}"] for u in usv_rows))]
    stag = [row for row in rows if "N=1024+baseline, per-env time" in row]
    if stag:
        lines += ["", "N = 1024 + baseline when the envs' clocks differ (after unequal episode ends the hooks get",
                  "per-env time arrays instead of one shared float time; same values):", "",
                  *_table("env|shared time|per-env time", (
                      [row["env"], *(f"{row[k]:,.0f} ({row[k + ' ratio']:.3f})" for k in
                                     ("N=1024+baseline", "N=1024+baseline, per-env time"))] for row in stag))]
    if jits:
        lines += ["", "Compiled kernels (SMC_GYM_JIT=on) vs pure Python (off), single env, same floats; first step = a",
                  "fresh process's import + make + reset + baseline act + first step, with numba's cache warm, and",
                  "cold (an empty cache: the first run on a machine compiles):", "",
                  *_table("env|path|fixed action|ratio|with baseline|ratio|first step (s)", (
                      [env_id, name, _f(m["single"]), f"{m['single ratio']:.3f}", _f(m["single+baseline"]),
                       f"{m['single+baseline ratio']:.3f}", f"{firsts[env_id][mode]['warm']:.2f}"
                       + (f" (cold {firsts[env_id][mode]['cold']:.1f})" if mode == "on" else "")]
                      for env_id, j in jits.items() for mode, name in (("on", "compiled (numba)"), ("off", "pure Python"))
                      for m in (j[mode],)), "ll")]
    lines += ["", *targets22_lines(rows, jits), "", *first_lines(firsts, before, modes, args.before)]
    if res:
        lines += ["", "Residual ids with their shipped residual policy (agents/trained/<plant>_residual, its trained",
                  "base, scale, period), one env.step(actor(obs)) per agent step; ratios to CartPole-v1 steps/s; the",
                  "forward alone = the actor (observation normalisation + float64 torch MLP) per agent step:", "",
                  *_table("residual id|policy|agent period|forwards per agent step|agent steps/s|ratio|control steps/s|"
                          "ratio|forward (us per agent step)|forward share", (
                              [x["id"], x["policy"], str(x["agent period"]), str(x["forwards"]),
                               _f(x["agent steps/s"]), f"{x['agent ratio']:.3f}", _f(x["control steps/s"]),
                               f"{x['control ratio']:.3f}", f"{x['forward us']:.1f}", f"{x['forward share']:.0%}"]
                              for x in res), "ll")]
    lines += ["", *target_lines(rows, peer1, peerN, factors)]
    training = Path(__file__).with_name("results_training.md")  # python -m bench.bench_training's last run
    if training.exists():
        lines += ["", "Training throughput (measured with `python -m bench.bench_training`, commands below; copied from "
                  "bench/results_training.md):", "", *training.read_text().splitlines()[1:]]
    text = "\n".join(lines) + "\n"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({"meta": meta, "rows": rows, "usv_parallel": usv_rows, "jit": jits, "residual": res,
                                                    "first_step": firsts, "first_step_before": before}, indent=2) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
