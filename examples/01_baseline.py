"""Example 1: make an env with ``gym.make`` and run one of the papers' SMC controllers on it.

    python examples/01_baseline.py                 # the full 20 s QTR step scenario (~2 s)
    python examples/01_baseline.py --duration 1    # a shorter episode
    python examples/01_baseline.py --env smc_gym/CartPole-v0 --policy cartpole/ftsmc_sta

Prints the episode's tracking metrics, computed with :mod:`smc_gym.metrics` from what the
env reports in ``info`` (``info["state"]`` and ``info["reference"]`` after every step).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import agents  # the paper controllers: agents.make_policy(name, env), agents.list_policies()
import smc_gym  # noqa: F401 - importing smc_gym registers the "smc_gym/..." env ids
from smc_gym import metrics


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="smc_gym/QTRAttitude-v0", help="a plain env id")
    p.add_argument("--policy", default="qtr/lfntsm_eso", help=f"one of {agents.list_policies()}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=None, help="episode length in s (default: the scenario's)")
    args = p.parse_args()

    # Env kwargs such as duration, dt, scenario or disturbance_scale go straight to gym.make.
    kwargs = {} if args.duration is None else {"duration": args.duration}
    env = gym.make(args.env, **kwargs)
    base = env.unwrapped  # the plant env: dt, scenario, state_names, position_index
    policy = agents.make_policy(args.policy, env)  # the controller reads dt and the nominal model from env
    print(f"env {args.env} (scenario {base.scenario.name!r}, dt {base.dt} s, {base.duration} s), policy {args.policy}")

    # The standard Gymnasium loop. reset() the policy at every episode start: SMC controllers
    # carry internal state (observers, integrals, adaptive gains).
    obs, info = env.reset(seed=args.seed)
    policy.reset()
    idx = list(base.position_index)  # the state entries the reference tracks
    errors, controls, total_reward = [], [], 0.0
    while True:
        action = policy.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        total_reward += float(reward)
        # after step k, info holds t_(k+1), the state and reference at t_(k+1), and the
        # control u actually applied (clipped to the action box) over [t_k, t_(k+1))
        errors.append(info["state"][idx] - info["reference"][: len(idx)])
        controls.append(info["control"])
        if terminated or truncated:
            break
    env.close()

    e, u = np.array(errors), np.array(controls)  # (K, channels)
    dt = base.dt
    names = [base.state_names[i].split(" ")[0] for i in idx]
    print(f"steps {len(e)}, t_end {info['t']:.3f} s, diverged {bool(info.get('diverged', False))}, "
          f"return {total_reward:.4f}")
    # the leaderboard's primary metrics (eval/protocol.py) are these, in the env's own units
    # (there: degrees for the QTR and the hover, and e sampled as each protocol says)

    def per(values) -> str:  # "phi 0.0024, theta 0.0105, psi 0.0027"
        return ", ".join(f"{n} {x:.4g}" for n, x in zip(names, np.atleast_1d(values)))

    print(f"ISE per channel  : {per(metrics.ise(e, dt))} (rad^2 s)")
    print(f"IAE per channel  : {per(metrics.iae(e, dt))} (rad s)")
    print(f"ISE (summed)     : {float(np.sum(metrics.ise(e, dt))):.6g} rad^2 s "
          f"= {float(np.sum(metrics.ise(np.degrees(e), dt))):.6g} deg^2 s")
    print(f"IAE (summed)     : {float(np.sum(metrics.iae(e, dt))):.6g} rad s")
    print(f"control energy   : {np.round(metrics.control_energy(u, dt), 4).tolist()}")
    print(f"chattering index : {np.round(metrics.chattering_index(u, len(u) * dt), 4).tolist()}")


if __name__ == "__main__":
    main()
