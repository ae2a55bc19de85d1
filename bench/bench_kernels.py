"""What each compiled kernel buys, per class that declares one: compiled (numba) against pure Python.

    python -m bench.bench_kernels [--seconds 0.2] [--repeats 5] [--out bench/results_kernels.md]

For every scripted baseline (``agents.list_policies()`` without the learned entries) on its
plant's single env, and for every plant's own compiled RK4: microseconds per call of
``policy.act(obs)`` and of the env's ``step`` with a fixed action, each in a fresh process
with ``SMC_GYM_JIT=on`` and with ``off`` (the same floats: tests/test_jit.py and
tests/test_recorded_digests.py), and the wall time of that process's import + make + reset +
first act + first step with numba's cache warm (the cost a user pays at every start). The
``kernel`` column says which class owns a compiled law (``kernel_law``) and whether the env
has a compiled stepper; "pays" compares the time saved per step with the start-up cost, as
steps needed to earn it back. Times are medians of ``--repeats`` runs of ``--seconds``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

PLANT_ENV = {
    "cartpole": "smc_gym/CartPole-v0",
    "qtr": "smc_gym/QTRAttitude-v0",
    "hover": "smc_gym/QuanserHover3DOF-v0",
    "usv": "smc_gym/USVFormation-v0",
}
LEARNED = ("residual", "rl")


def _median_us(fn, seconds: float, repeats: int) -> float:
    fn()
    out = []
    for _ in range(repeats):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            for _ in range(64):
                fn()
            n += 64
        out.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(out)


def worker(name: str, seconds: float, repeats: int) -> dict:
    """Runs in the fresh process: times one policy (``name``) or one env's step (``env:<id>``)."""
    t0 = time.perf_counter()
    import gymnasium as gym
    import numpy as np

    import agents
    import smc_gym  # noqa: F401 - registers the ids

    env_id = name[4:] if name.startswith("env:") else PLANT_ENV[name.split("/")[0]]
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    pol = None if name.startswith("env:") else agents.make_policy(name, env)
    a = pol.act(obs) if pol else np.zeros(env.action_space.shape)
    env.step(a)
    first = time.perf_counter() - t0
    u = env.unwrapped
    u = getattr(u, "par", u)  # the USV single-agent view steps its parallel env
    facts = {"first_step_s": first, "stepper": getattr(u, "_stepper", None) is not None}
    if pol is None:
        def step():
            _, _, te, tr, _ = env.step(a)
            if te or tr:
                env.reset()

        facts["us"] = _median_us(step, seconds, repeats)
    else:
        # the class that owns the law declares it (a USV policy: its per-follower policies)
        owners = [type(pol)] + [type(p) for p in getattr(pol, "policies", ())]
        facts["kernel_law"] = any(getattr(c, "kernel_law", None) is not None for c in owners)
        facts["us"] = _median_us(lambda: pol.act(obs), seconds, repeats)
    return facts


def measure(name: str, jit: str, seconds: float, repeats: int) -> dict:
    env = {**os.environ, "SMC_GYM_JIT": jit, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "bench.bench_kernels", "--worker", name, "--seconds", str(seconds),
           "--repeats", str(repeats)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.2)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="bench/results_kernels.md")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker, args.seconds, args.repeats)))
        return 0
    import agents

    names = [n for n in agents.list_policies() if n.split("/")[1] not in LEARNED and "#" not in n]
    rows = []
    for name in [f"env:{e}" for e in PLANT_ENV.values()] + names:
        on, off = measure(name, "on", args.seconds, args.repeats), measure(name, "off", args.seconds, args.repeats)
        saved = off["us"] - on["us"]
        extra = on["first_step_s"] - off["first_step_s"]
        what = ("compiled stepper" if on["stepper"] else "no stepper") if name.startswith("env:") else (
            "kernel_law" if on.get("kernel_law") else "no kernel")
        pays = f"{extra / (saved * 1e-6):,.0f} steps" if saved > 0 else "never (no saving)"
        rows.append((name, what, on["us"], off["us"], on["first_step_s"], off["first_step_s"], pays))
        print(rows[-1], flush=True)
    lines = [
        "# Compiled kernels: what each pays (single env)", "",
        f"Command: `python -m bench.bench_kernels --seconds {args.seconds} --repeats {args.repeats}`", "",
        "`env:<id>` rows time `env.step` with a fixed action (the plant's compiled RK4 or the pure one);",
        "the other rows time `policy.act(obs)` of a scripted baseline. First step: a fresh process's",
        "import + make + reset + act + step, numba cache warm. Break-even: the extra start-up of the",
        "compiled process divided by the time it saves per call (numba's own import, ~0.7 s of that",
        "extra, is paid once per process whatever number of kernels it loads).", "",
        "| what | kernel | compiled (us) | pure (us) | first step compiled (s) | first step pure (s) | break-even |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for name, what, a, b, fa, fb, pays in rows:
        lines.append(f"| {name} | {what} | {a:.1f} | {b:.1f} | {fa:.2f} | {fb:.2f} | {pays} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
