"""Where a batched control step's time goes: a native vector env + its batched baseline at N.

    python -m bench.profile_batched smc_gym/QTRAttitude-v0 [--num-envs 64] [--steps 1000]
        [--repeats 5] [--kernels] [--profile] [--top 25]

Times ``venv.step(policy.act(obs))`` (``gym.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")`` with the id's paper baseline, batched) and its parts,
each the median over ``--repeats`` runs of ``--steps`` steps (the machine is shared: read the
medians, and compare figures of one run only):

* ``step + base``: the whole control step, in microseconds per batched step and env-steps/s;
* ``base``: ``policy.act(obs)`` alone (the batched law);
* ``env``: ``venv.step`` alone, and inside it the plant integration (the compiled
  ``_stepper`` or the numpy RK4), the info dict and the rest (action check, commit, sensors,
  reward, step protocol), from wrappers on the env's own hooks (instance attributes).

Without ``--kernels`` the env and the policy are built with ``SMC_GYM_JIT=off`` (numpy
throughout); with it, ``on``: the library's compiled batched kernels (:mod:`smc_gym.jit`), the
plant RK4 (the env's ``_make_batch_stepper``: ``smc_gym.dynamics.<plant>_kernel``) and the
batched law of a policy with a ``kernel_law`` (:func:`agents.compiled.make_batch_act`), each
listed in the report's head. ``--compare`` runs both. Same floats either way
(``tests/test_batched_kernels.py``). ``--profile`` adds cProfile's functions by own time (the
profiler inflates Python call overhead: read shares).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import statistics
import sys
import time

import gymnasium as gym
import numpy as np

import agents
import smc_gym  # noqa: F401 - registers the ids
from bench.bench_envs import BASELINE
from smc_gym import jit


def wire_kernels(venv, policy) -> list[str]:
    """The compiled batched kernels the library runs in ``venv`` and ``policy`` (wired by the
    env's ``_make_batch_stepper`` and :meth:`agents.base.ComponentPolicy.compiled` when
    :func:`smc_gym.jit.enabled`); an empty list on the numpy path. Nothing is patched: the
    name stays for ``bench.bench_training``'s ``kernels`` route."""
    wired = []
    if getattr(venv, "_stepper", None) is not None:
        st = venv._stepper.__self__  # a BatchStepper: jit's (names its kernel module) or the plant's own
        wired.append(f"{venv.proto.plant} plant RK4 ({getattr(st, 'module', type(st).__module__)})")
    for p in getattr(policy, "policies", [policy]):  # a USV StackedPolicy: one per follower
        compiled = getattr(p, "compiled", None)
        if getattr(p, "num_envs", None) is not None and compiled is not None and compiled() is not None:
            wired.append(f"{p.name} law, batched (agents.compiled.make_batch_act)")
            break
    return wired


class Parts:
    """Seconds spent in the env's integration and info dict during one timed replay.

    The integration is timed around the env's compiled ``_stepper`` (rebuilt at each restack,
    so the wrapper is put back after each) or, on the numpy path, around
    :func:`smc_gym.dynamics.integrators.rk4` as :mod:`smc_gym.envs.vector` calls it (that module
    global is swapped for the replay and restored by :meth:`undo`); ``_infos`` on the instance.
    """

    def __init__(self, venv) -> None:
        from smc_gym.envs import vector

        self.t = {"integrate": 0.0, "infos": 0.0}
        self.venv, self._vector, self._rk4 = venv, vector, vector.rk4
        vector.rk4 = self._timed(vector.rk4, "integrate")
        venv._infos = self._timed(venv._infos, "infos")
        restack = venv._restack

        def _restack(idx):  # a new stepper at each restack: wrap it again
            restack(idx)
            self._wrap_stepper()

        venv._restack = _restack
        self._wrap_stepper()

    def _timed(self, fn, key: str):
        def timed(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            self.t[key] += time.perf_counter() - t0
            return out

        return timed

    def _wrap_stepper(self) -> None:
        if self.venv._stepper is not None:
            self.venv._stepper = self._timed(self.venv._stepper, "integrate")

    def undo(self) -> None:
        """Back to the class's hooks, the module's rk4 and an unwrapped stepper."""
        self._vector.rk4 = self._rk4
        del self.venv._infos, self.venv._restack
        self.venv._restack(range(0))


def make(env_id: str, n: int, kernels: bool):
    """(venv, batched baseline) built with ``SMC_GYM_JIT`` = on (the compiled kernels) or off
    (numpy), the variable restored after."""
    old = os.environ.get(jit.ENV_VAR)
    os.environ[jit.ENV_VAR] = "on" if kernels else "off"
    try:
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
        venv.reset(seed=0)
        pol = agents.make_policy(BASELINE[env_id], venv)
        wired = wire_kernels(venv, pol)  # the law's kernel is built here, under the mode
    finally:
        if old is None:
            del os.environ[jit.ENV_VAR]
        else:
            os.environ[jit.ENV_VAR] = old
    return venv, pol, wired


def measure(env_id: str, n: int, steps: int, repeats: int, kernels: bool) -> dict:
    """Medians (us per batched step) of the loop, the law alone and the env alone (the loop's
    actions replayed from the same reset, so the env runs the same trajectory)."""
    venv, pol, wired = make(env_id, n, kernels)

    def loop(k: int, record: list | None = None) -> None:
        obs, _ = venv.reset(seed=0)
        pol.reset()
        for _ in range(k):
            a = pol.act(obs)
            if record is not None:
                record.append((obs, a))
            obs, _, te, tr, _ = venv.step(a)
            d = te | tr
            if d.any():
                pol.reset(np.flatnonzero(d))

    def replay(rec: list) -> None:
        venv.reset(seed=0)
        for _, a in rec:
            venv.step(a)

    def act_only(rec: list) -> None:
        pol.reset()
        for obs, _ in rec:
            pol.act(obs)

    rec: list = []
    loop(min(steps, 50), rec)  # warm-up (kernels loaded from numba's cache, or compiled)
    rows = {"step + base": [], "base": [], "env": [], "integrate": [], "infos": []}
    for _ in range(repeats):
        rec = []
        t0 = time.perf_counter()
        loop(steps, rec)
        rows["step + base"].append((time.perf_counter() - t0) / steps)
        t0 = time.perf_counter()
        act_only(rec)
        rows["base"].append((time.perf_counter() - t0) / steps)
        parts = Parts(venv)
        t0 = time.perf_counter()
        replay(rec)
        rows["env"].append((time.perf_counter() - t0) / steps)
        parts.undo()
        rows["integrate"].append(parts.t["integrate"] / steps)
        rows["infos"].append(parts.t["infos"] / steps)
    us = {k: 1e6 * statistics.median(v) for k, v in rows.items()}
    us["env rest"] = us["env"] - us["integrate"] - us["infos"]
    return {"env_id": env_id, "n": n, "kernels": wired, "us": us, "env_steps_s": n / (us["step + base"] * 1e-6),
            "runs": {k: [1e6 * x for x in v] for k, v in rows.items()}}


def report(r: dict) -> str:
    us = r["us"]
    lines = [f"{r['env_id']} + {BASELINE[r['env_id']]}, N = {r['n']}, kernels: {', '.join(r['kernels']) or 'none'}",
             f"  step + base  {us['step + base']:8.1f} us/step  ({r['env_steps_s']:,.0f} env-steps/s)",
             f"  base (act)   {us['base']:8.1f}",
             f"  env (step)   {us['env']:8.1f}  = integrate {us['integrate']:.1f} + infos {us['infos']:.1f}"
             f" + rest {us['env rest']:.1f}"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("env_id")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--kernels", action="store_true", help="SMC_GYM_JIT=on: the compiled kernels (else off: numpy)")
    ap.add_argument("--compare", action="store_true", help="both: numpy (off), then the compiled kernels (on)")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--top", type=int, default=25)
    args = ap.parse_args(argv)
    for k in ((False, True) if args.compare else (args.kernels,)):
        print(report(measure(args.env_id, args.num_envs, args.steps, args.repeats, k)), flush=True)
    if args.profile:
        venv, pol, _ = make(args.env_id, args.num_envs, args.kernels)
        obs, _ = venv.reset(seed=0)
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(args.steps):
            obs, _, te, tr, _ = venv.step(pol.act(obs))
        prof.disable()
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(args.top)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
