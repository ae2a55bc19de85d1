"""Training throughput: SB3 agent-steps/s on smc-gym's ids against a Gymnasium peer, same run.

    python -m bench.bench_training [--algos ppo,sac,td3] [--ids residual|pure|all|none|ID,...]
        [--routes dummy,native] [--num-envs 64] [--pairs 3] [--iterations 2]
        [--off-policy-vec-steps 32] [--curve 4,16,64,256] [--curve-id ID] [--curve-route native]
        [--out FILE.json]

Issue #18's protocol. Per algorithm, per id and route: one untimed warm-up ``learn`` (first
resets, numba kernels loaded or compiled), then a timed ``learn`` of ``--iterations`` PPO
iterations (``iterations x N x n_steps`` agent steps; SAC/TD3 ``iterations x N x --off-policy-vec-steps``)
on a fresh model, alternating with the peer's; the figure is the median over ``--pairs`` pairs,
the ratio the median of the per-pair ratios (the peer runs just before, so a busy machine
slows both alike). torch runs at one thread.

Routes (each a factory ``n -> SB3 VecEnv``; any other VecEnv factory can be timed with
:func:`time_learn`):

* ``peer``: ``make_vec_env("CartPole-v1", n_envs=N)`` for PPO; SAC/TD3 need a continuous
  action space, so their peer is ``make_vec_env("Pendulum-v1", n_envs=N)``;
* ``dummy``: ``make_vec_env(<id>, n_envs=N)``, SB3's ``DummyVecEnv`` of N single envs (today's
  route);
* ``native``: :class:`train.vec_env.SB3VecEnv` over ``gym.make_vec(<id>, num_envs=N,
  vectorization_mode="vector_entry_point", autoreset_mode=SAME_STEP)``; an id without such a
  vector env is skipped with the reason;
The compiled batched kernels (``smc_gym.jit``, the ``fast`` extra) are part of the ``native``
route whenever numba is installed and ``SMC_GYM_JIT`` is not ``off``; run with
``SMC_GYM_JIT=off`` to time the pure numpy batch.

Hyperparameters: PPO ``n_steps=128, batch_size=1024, n_epochs=10`` (issue #18); SAC and TD3
``train_freq=1`` (one vector step, N transitions), ``gradient_steps=4``, ``batch_size=256``,
``learning_starts=0``, ``buffer_size=100_000``; all ``MlpPolicy`` on the CPU.

Where the time goes (microseconds per agent step, medians of the timed runs): ``env`` = the
VecEnv's ``step``/``reset`` (plant, sensors, base controller, wrappers, the SB3 adapter), of
which ``base`` = the base controller's ``act``; ``grad`` = the algorithm's ``train()``
(gradient steps); ``rest`` = the remainder of ``learn`` (policy forward in the rollout,
buffers, callbacks); ``peer env`` and ``peer own`` (grad + rest) the same for the peer.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import smc_gym  # noqa: E402,F401 - registers the ids
from smc_gym.registration import RESIDUAL_ENVS  # noqa: E402

PURE_IDS = ("smc_gym/CartPole-v0", "smc_gym/QTRAttitude-v0", "smc_gym/QuanserHover3DOF-v0", "smc_gym/USVFormation-v0")
RESIDUAL_IDS = tuple(RESIDUAL_ENVS)
PEERS = {"ppo": "CartPole-v1", "sac": "Pendulum-v1", "td3": "Pendulum-v1"}
PPO_KW = {"n_steps": 128, "batch_size": 1024, "n_epochs": 10}
OFF_POLICY_KW = {"train_freq": 1, "gradient_steps": 4, "batch_size": 256, "learning_starts": 0, "buffer_size": 100_000}

VecFactory = Callable[[int], object]


class Skip(Exception):
    """A route that cannot be built for an id (the message says why)."""


# ------------------------------------------------------------------------------ routes
def peer_route(algo: str) -> VecFactory:
    from stable_baselines3.common.env_util import make_vec_env

    return lambda n: make_vec_env(PEERS[algo], n_envs=n)


def dummy_route(env_id: str) -> VecFactory:
    from stable_baselines3.common.env_util import make_vec_env

    return lambda n: make_vec_env(env_id, n_envs=n)


def native_route(env_id: str) -> VecFactory:
    def make(n: int):
        try:
            from train.vec_env import SB3VecEnv
        except ImportError as e:  # pragma: no cover - depends on the tree
            raise Skip(f"train.vec_env.SB3VecEnv not importable ({e})") from e
        from gymnasium.vector import AutoresetMode

        try:
            venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                                autoreset_mode=AutoresetMode.SAME_STEP)
        except Exception as e:  # noqa: BLE001 - any failure to build means "no native route yet"
            raise Skip(f"no SAME_STEP vector entry point for {env_id}: {type(e).__name__}: {e}") from e
        try:
            return SB3VecEnv(venv)
        except ValueError as e:
            raise Skip(f"SB3VecEnv refuses {env_id}'s vector env: {e}") from e

    return make


ROUTES = {"dummy": dummy_route, "native": native_route}


# ----------------------------------------------------------------------------- timing
@dataclass
class Clock:
    """Seconds accumulated by the wrapped calls of one timed ``learn``."""

    env: float = 0.0
    base: float = 0.0
    grad: float = 0.0


def _timed(fn, clock: Clock, attr: str):
    def wrapper(*a, **k):
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            setattr(clock, attr, getattr(clock, attr) + time.perf_counter() - t0)

    return wrapper


def _base_policies(venv) -> list:
    """The base controllers under a VecEnv (each DummyVecEnv env's, or the native batch's)."""
    found = []
    for e in getattr(venv, "envs", None) or [getattr(venv, "vector_env", None)]:
        while e is not None:
            bp = getattr(e, "base_policy", None)
            if bp is not None:
                found.append(bp)
                break
            e = getattr(e, "env", None)
    return found


def instrument(venv, model, clock: Clock) -> Callable[[], None]:
    """Route the VecEnv's step/reset, the base controllers' act and the model's train
    through ``clock`` (instance attributes: nothing global is patched); returns the undo."""
    venv.step_wait = _timed(venv.step_wait, clock, "env")
    venv.reset = _timed(venv.reset, clock, "env")
    bases = _base_policies(venv)
    own = [vars(bp).get("act") for bp in bases]  # an act set on the instance (a wired kernel) stays
    for bp in bases:
        bp.act = _timed(bp.act, clock, "base")
    model.train = _timed(model.train, clock, "grad")

    def undo() -> None:  # back to the methods of before, for the next model
        del venv.step_wait, venv.reset
        for bp, act in zip(bases, own):
            if act is None:
                del bp.act
            else:
                bp.act = act

    return undo


def make_model(algo: str, venv, seed: int = 0):
    import torch
    from stable_baselines3 import PPO, SAC, TD3

    torch.set_num_threads(1)
    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    kw = PPO_KW if algo == "ppo" else OFF_POLICY_KW
    return cls("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **kw)


#: vector steps of one SAC/TD3 timed learn (--off-policy-vec-steps): gradient steps dominate
#: their time (4 per vector step), so a short run measures the same rate
OFF_POLICY_VEC_STEPS = 32


def steps_for(algo: str, n: int, iterations: int, vec_steps: int = OFF_POLICY_VEC_STEPS) -> int:
    """Agent steps of one timed learn: PPO ``iterations`` rollouts of n_steps x N; SAC/TD3
    ``iterations`` x ``vec_steps`` vector steps of N."""
    return iterations * n * (PPO_KW["n_steps"] if algo == "ppo" else vec_steps)


def time_learn(algo: str, venv, total: int, seed: int = 0) -> tuple[float, dict]:
    """(agent-steps/s, microseconds per agent step by part) of ``learn(total)`` on a fresh
    model over ``venv``; the parts: env, base, grad, rest, total (module docstring)."""
    model = make_model(algo, venv, seed)
    clock = Clock()
    undo = instrument(venv, model, clock)
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, progress_bar=False)
    dt = time.perf_counter() - t0
    undo()
    steps = model.num_timesteps
    parts = {"env": clock.env, "base": clock.base, "grad": clock.grad, "rest": dt - clock.env - clock.grad, "total": dt}
    return steps / dt, {k: 1e6 * v / steps for k, v in parts.items()}


@dataclass
class Row:
    algo: str
    env_id: str
    route: str
    n: int
    steps_s: float | None = None
    peer_steps_s: float | None = None
    ratio: float | None = None
    us: dict = field(default_factory=dict)  # microseconds per agent step: env, base, grad, rest, total
    peer_us: dict = field(default_factory=dict)
    skipped: str | None = None


def compare(algo: str, env_id: str, route: str, make: VecFactory, n: int, pairs: int, iterations: int,
            peer: VecFactory, vec_steps: int = OFF_POLICY_VEC_STEPS) -> Row:
    """Issue #18's paired measurement of one route against the peer (see the module docstring)."""
    row = Row(algo, env_id, route, n)
    try:
        return _compare(row, make, pairs, iterations, peer, vec_steps)
    except Skip as e:
        row.skipped = str(e)
    except Exception as e:  # noqa: BLE001 - a route that breaks is reported, the others still run
        row.skipped = f"failed: {type(e).__name__}: {e}"
    return row


def _compare(row: Row, make: VecFactory, pairs: int, iterations: int, peer: VecFactory, vec_steps: int) -> Row:
    algo, n = row.algo, row.n
    venv = make(n)
    pvenv = peer(n)
    total = steps_for(algo, n, iterations, vec_steps)
    warm = steps_for(algo, n, 1, vec_steps)
    time_learn(algo, venv, warm)  # untimed warm-ups
    time_learn(algo, pvenv, warm)
    runs, peer_runs = [], []
    for r in range(pairs):
        peer_runs.append(time_learn(algo, pvenv, total, seed=r))
        runs.append(time_learn(algo, venv, total, seed=r))
    venv.close()
    pvenv.close()
    row.steps_s = statistics.median(s for s, _ in runs)
    row.peer_steps_s = statistics.median(s for s, _ in peer_runs)
    row.ratio = statistics.median(a[0] / b[0] for a, b in zip(runs, peer_runs))
    row.us = _median_split([u for _, u in runs])
    row.peer_us = _median_split([u for _, u in peer_runs])
    return row


def _median_split(splits: list[dict]) -> dict:
    return {k: statistics.median(u[k] for u in splits) for k in splits[0]}


# ----------------------------------------------------------------------------- output
def table(rows: list[Row]) -> str:
    """Markdown: agent-steps/s, the peer's, their ratio, and microseconds per agent step by
    part (route: env, of it base, grad, rest; peer: env, and grad + rest = the algorithm's own)."""
    out = ["| algo | id | route | N | agent-steps/s | peer | ratio | env | base | grad | rest | peer env | peer own |",
           "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in rows:
        if r.skipped:
            out.append(f"| {r.algo} | {r.env_id} | {r.route} | {r.n} | skipped: {r.skipped} |" + " |" * 8)
            continue
        u, p = r.us, r.peer_us
        out.append(f"| {r.algo} | {r.env_id} | {r.route} | {r.n} | {r.steps_s:,.0f} | {r.peer_steps_s:,.0f} | "
                   f"{r.ratio:.2f} | {u['env']:.1f} | {u['base']:.1f} | {u['grad']:.1f} | {u['rest']:.1f} | "
                   f"{p['env']:.1f} | {p['grad'] + p['rest']:.1f} |")
    return "\n".join(out)


def _ids(spec: str) -> list[str]:
    if spec == "none":  # only the --curve
        return []
    if spec == "residual":
        return list(RESIDUAL_IDS)
    if spec == "pure":
        return list(PURE_IDS)
    if spec == "all":
        return list(RESIDUAL_IDS) + list(PURE_IDS)
    return [s for s in spec.split(",") if s]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algos", default="ppo")
    ap.add_argument("--ids", default="residual", help="residual | pure | all | none | comma-separated ids")
    ap.add_argument("--routes", default="dummy,native")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=2, help="PPO iterations per timed learn")
    ap.add_argument("--off-policy-vec-steps", type=int, default=OFF_POLICY_VEC_STEPS,
                    help="SAC/TD3: vector steps per timed learn and iteration")
    ap.add_argument("--curve", default="", help="N values for the agent-steps/s curve (e.g. 4,16,64,256)")
    ap.add_argument("--curve-id", default="smc_gym/QTRAttitudeResidual-v0")
    ap.add_argument("--curve-route", default="native")
    ap.add_argument("--out", default="", help="write the rows as JSON here")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    rows: list[Row] = []
    for algo in args.algos.split(","):
        peer = peer_route(algo)
        for env_id in _ids(args.ids):
            for route in args.routes.split(","):
                rows.append(compare(algo, env_id, route, ROUTES[route](env_id), args.num_envs, args.pairs,
                                    args.iterations, peer, args.off_policy_vec_steps))
                print(table(rows[-1:]).splitlines()[-1], flush=True)
        if args.curve and algo == "ppo":
            for n in (int(v) for v in args.curve.split(",")):
                rows.append(compare(algo, args.curve_id, args.curve_route, ROUTES[args.curve_route](args.curve_id), n,
                                    args.pairs, args.iterations, peer))
                print(table(rows[-1:]).splitlines()[-1], flush=True)
    print()
    shown = sys.argv[1:] if argv is None else argv
    print(f"Command: python -m bench.bench_training {' '.join(shown)}".rstrip())
    print(f"torch threads: {torch.get_num_threads()}, numpy {np.__version__}, gymnasium {gym.__version__}")
    print(table(rows))
    if args.out:
        with open(args.out, "w") as f:
            json.dump([r.__dict__ for r in rows], f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
