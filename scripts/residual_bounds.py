"""Is issue #6's acceptance reachable at all? A scripted PD residual on the paper SMC, measured.

    python scripts/residual_bounds.py [--plant qtr hover cartpole] [--settings all|nominal]

The residual RL policies must beat their base SMC by >= 10 % on the primary metric, without
raising the chattering index (CI) by more than 20 %, at every acceptance setting. This script
answers whether that bar is within reach of the residual channel itself, independently of any
learning: a hand-written residual with the same semantics as :class:`smc_gym.wrappers.ResidualSMC`
(the base SMC runs every control step on the plain env's observation; every ``agent_period``
steps the residual ``a = clip(-(kp e + kd edot) / scale, -1, 1)`` is computed from the OBSERVED
tracking error and held; ``u = clip(u_base + scale a)`` to the actuator box), scored with the
leaderboard's own episode metrics (``eval.episodes.episode_metrics``) on the acceptance grid
(``eval.acceptance.ACCEPTANCE_SETTINGS``) at a held-out seed.

It is a diagnostic, not a shipped policy: it uses only what a policy may use (observation,
``env.dt``), but its gains were picked by hand from a couple of trials, not learned.
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import agents
import smc_gym  # noqa: F401 - registers the ids
from eval.acceptance import ACCEPTANCE_SETTINGS
from eval.episodes import episode_metrics
from eval.protocol import get_protocol
from smc_gym.registration import RESIDUAL_ENVS
from smc_gym.rollout import rollout
from smc_gym.scenarios import get_scenario

SEED = 200_000  # the paper seed of the shipped-policy evaluation; never a training seed

# plant -> (env id, residual id, indices of (y, r, ydot or None, rdot or None) in the observation, kp, kd)
PLANTS = {
    "cartpole": ("smc_gym/CartPole-v0", "smc_gym/CartPoleResidual-v0", ([0], [4], [1], [5]), 100.0, 0.0),
    "qtr": ("smc_gym/QTRAttitude-v0", "smc_gym/QTRAttitudeResidual-v0", ([0, 1, 2], [3, 4, 5], None, None), 20.0, 0.0),
    "hover": ("smc_gym/QuanserHover3DOF-v0", "smc_gym/QuanserHover3DOFResidual-v0",
              ([0, 1, 2], [6, 7, 8], [3, 4, 5], [9, 10, 11]), 2.0, 0.2),
}


class ScriptedResidual:
    """base SMC + a held PD correction on the observed error (ResidualSMC semantics)."""

    def __init__(self, env, base: str, scale, period: int, idx, kp: float, kd: float) -> None:
        self.base = agents.make_policy(base, env)
        box = env.action_space
        self.low, self.high = box.low.astype(np.float64), box.high.astype(np.float64)
        self.scale = np.broadcast_to(np.asarray(scale, dtype=np.float64), box.shape)
        self.period, self.dt = int(period), float(env.unwrapped.dt)
        self.y, self.r, self.yd, self.rd = idx
        self.kp, self.kd = kp, kd
        self.reset()

    def reset(self) -> None:
        self.base.reset()
        self.k, self.a, self.e_prev = 0, np.zeros(self.scale.shape), None

    def act(self, obs: np.ndarray) -> np.ndarray:
        u = np.asarray(self.base.act(obs), dtype=np.float64)
        if self.k % self.period == 0:
            e = obs[self.y] - obs[self.r]
            if self.yd is not None:
                ed = obs[self.yd] - obs[self.rd]
            else:  # no measured rate: backward difference over the agent period
                ed = np.zeros_like(e) if self.e_prev is None else (e - self.e_prev) / (self.period * self.dt)
            self.e_prev = e
            a = np.clip(-(self.kp * e + self.kd * ed) / self.scale[: e.shape[0]], -1.0, 1.0)
            self.a = np.resize(a, self.scale.shape)
        self.k += 1
        return np.clip(u + self.scale * self.a, self.low, self.high)


def score(env_id: str, setting: dict, policy_fn) -> dict:
    st = dict(setting)
    scenario = st.pop("scenario")
    env = gym.make(env_id, scenario=scenario, disable_env_checker=True, **st)
    pol = policy_fn(env)
    proto = get_protocol(env_id)
    traj = rollout(env, pol, seed=SEED, info_keys=tuple(proto.info_keys))
    m = episode_metrics(traj, proto, env, get_scenario(scenario, proto.plant))
    env.close()
    return {"primary": m[proto.primary], "ci": m["ci"], "unit": proto.primary_unit}


def compare(b: dict, r: dict, setting: dict) -> tuple[float, float, bool, str]:
    """Base ``b`` against residual ``r`` (scores of one setting): the primary and CI ratios,
    whether the residual passes (primary ratio <= 0.9, CI ratio <= 1.2), and the setting as text."""
    ratio = r["primary"] / b["primary"] if b["primary"] else math.nan
    ci = r["ci"] / b["ci"] if b["ci"] else math.nan
    desc = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in setting.items())
    return ratio, ci, ratio <= 0.9 and ci <= 1.2, desc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", nargs="*", default=["qtr", "hover", "cartpole"], choices=sorted(PLANTS))
    ap.add_argument("--settings", choices=("all", "nominal"), default="all",
                    help="all: the whole acceptance grid; nominal: only the settings without parameter mismatch")
    ap.add_argument("--kp", type=float, help="override the plant's proportional gain")
    ap.add_argument("--kd", type=float, help="override the plant's derivative gain")
    args = ap.parse_args(argv)
    for plant in args.plant:
        env_id, res_id, idx, kp, kd = PLANTS[plant]
        kp = kp if args.kp is None else args.kp
        kd = kd if args.kd is None else args.kd
        _, base, scale, period = RESIDUAL_ENVS[res_id]
        settings = ACCEPTANCE_SETTINGS[plant]
        if args.settings == "nominal":  # mismatch factor 1 (or none), every disturbance scale
            settings = [s for s in settings
                        if all(v == 1.0 for k, v in s.items() if k.endswith("_scale") and k != "disturbance_scale")]
        t0 = time.perf_counter()
        print(f"\n## {plant}: base {base}, residual scale {scale}, agent_period {period}, kp {kp}, kd {kd}, seed {SEED}")
        print("| setting | base primary | residual primary | ratio | CI ratio | passes (<= 0.9, CI <= 1.2) |")
        print("| --- | ---: | ---: | ---: | ---: | --- |")
        worst, n_pass = 0.0, 0
        for st in settings:
            b = score(env_id, st, lambda env, base=base: agents.make_policy(base, env))
            r = score(env_id, st, lambda env, a=(base, scale, period, idx, kp, kd): ScriptedResidual(env, *a))
            ratio, ci, ok, desc = compare(b, r, st)
            n_pass += ok
            worst = max(worst, ratio)
            print(f"| {desc} | {b['primary']:.5g} | {r['primary']:.5g} | {ratio:.3f} | {ci:.3f} | {'yes' if ok else 'no'} |")
        print(f"\n{plant}: {n_pass}/{len(settings)} settings pass; worst primary ratio {worst:.3f}; "
              f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
