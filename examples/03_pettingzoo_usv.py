"""Example 3: the USV formation as a PettingZoo parallel env, one SMC controller per follower.

    python examples/03_pettingzoo_usv.py                   # the paper's example 1, 30 s (~3 s)
    python examples/03_pettingzoo_usv.py --duration 2      # quicker
    python examples/03_pettingzoo_usv.py --scenario usv_triangle3 --policy usv/nftsmc39

Each follower ("usv_1", "usv_2", ...) observes its own state, its in-neighbours' broadcast
states and the leader's jerk, and applies a body-frame force/torque tau = (X, Y, N). Prints the
generalized formation error z_i = eta_i - sum_j w_ij (eta_j + offsets) per follower
(``info[agent]["formation_error"]``; m, m, rad) as IAE, final |z| and RMS.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import agents
from smc_gym import metrics
from smc_gym.envs import usv_formation_v0  # PettingZoo-style module: parallel_env(), env() (AEC)

QUICK = os.environ.get("SMC_EXAMPLES_QUICK") == "1"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="usv_paper_ex1", help="e.g. usv_paper_ex1, usv_triangle3, usv_train")
    p.add_argument("--policy", default="usv/asofntsmc", help="usv/asofntsmc, usv/asontsmc or usv/nftsmc39")
    p.add_argument("--duration", type=float, default=2.0 if QUICK else None,
                   help="episode length in s (default: the scenario's, 30 s)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()

    env = usv_formation_v0.parallel_env(scenario=args.scenario, duration=args.duration)
    # One controller instance per follower: make_policy(name, env, agent=a) reads only that
    # follower's observation. (make_policy(name, env) without agent= gives a PerAgentPolicy
    # doing the same dict-in/dict-out; on gym.make("smc_gym/USVFormation-v0"), the
    # single-agent view with stacked actions, it gives a StackedPolicy.)
    policies = {a: agents.make_policy(args.policy, env, agent=a) for a in env.possible_agents}
    print(f"usv_formation_v0 scenario {args.scenario!r}: agents {env.possible_agents}, dt {env.dt} s, "
          f"{env.duration} s, policy {args.policy}")
    for a in env.possible_agents:
        print(f"  {a}: obs {env.observation_space(a).shape}, action {env.action_space(a).shape} "
              f"(|tau| <= {env.action_space(a).high.tolist()})")

    observations, infos = env.reset(seed=args.seed)
    for pol in policies.values():
        pol.reset()
    z = {a: [] for a in env.possible_agents}  # formation error of each follower at t_0 .. t_K
    returns = {a: 0.0 for a in env.possible_agents}
    for a in env.possible_agents:
        z[a].append(infos[a]["formation_error"])
    # The PettingZoo parallel loop: env.agents empties when the episode ends (all followers
    # are truncated together at the duration; a diverged state terminates them all).
    while env.agents:
        actions = {a: policies[a].act(observations[a]) for a in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        for a in rewards:
            returns[a] += rewards[a]
            z[a].append(infos[a]["formation_error"])
    env.close()

    dt = env.dt
    print(f"{'agent':>6} {'IAE_z (m s)':>12} {'|z(T)|_1':>10} {'RMS z x,y,psi':>28} {'return':>9}")
    total = 0.0
    for a in env.possible_agents:
        e = np.array(z[a])[:-1]  # samples t_0 .. t_(K-1), as the leaderboard's protocol
        iae = float(np.sum(metrics.iae(e, dt)))  # dt * sum ||z||_1
        total += iae
        rms = np.round(metrics.rms(e), 4).tolist()
        print(f"{a:>6} {iae:>12.4f} {float(np.abs(z[a][-1]).sum()):>10.4f} {str(rms):>28} {returns[a]:>9.3f}")
    print(f"formation error IAE_z (sum over followers): {total:.4f} m s")


if __name__ == "__main__":
    main()
