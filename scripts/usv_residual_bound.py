"""Is issue #6's USV acceptance reachable? A scripted residual on usv/asofntsmc, measured.

    python scripts/usv_residual_bound.py [--kp KX KY KPSI] [--kd KX KY KPSI] [--scenarios NAME ...]

The USV analogue of ``scripts/residual_bounds.py``: a hand-written residual with the
semantics of ``smc_gym/USVFormationResidual-v0`` / :class:`train.multiagent.ResidualParallelEnv`
(one usv/asofntsmc per follower runs every control step; agent_period 1; per follower
``u = clip(u_base + scale * a, actuator box)``, scale = (200 N, 200 N, 50 N m)), where ``a`` is
:func:`usv_expert_action` of that follower's residual-env observation: a saturated PD on the
OBSERVED generalized formation error, rotated into the body frame::

    z    = eta_i    - sum_j w_ij (eta_j + E_ij)          (own eta, slots' present * w_ij, eta_j + E_ij)
    zdot = etadot_i - sum_j w_ij etadot_j
    a    = clip(-R(psi_i)^T (kp z + kd zdot) / scale, -1, 1)     (per channel, kp, kd diagonal)

Scored with the leaderboard's own episode metrics (``eval.episodes.episode_metrics`` under
``eval.protocol.get_protocol("smc_gym/USVFormation-v0")``: IAE_z and the normalised chattering
index) on ``eval.acceptance.ACCEPTANCE_SETTINGS["usv"]`` at seed 200000, the base and the residual
each on its own fresh env.

Measured 2026-12-13 (``python scripts/usv_residual_bound.py``, i.e. the defaults
kp = (1e4, 1e4, 1e4), kd = (-3000, -3000, -1000); 32 s): 9/9 settings pass, worst ratio 0.869.

| setting | base IAE_z | residual IAE_z | ratio | CI ratio | base IAE_z share t < 3 s | passes |
| --- | ---: | ---: | ---: | ---: | ---: | --- |
| usv_paper_ex1, ds=0 | 28.055 | 23.381 | 0.833 | 0.795 | 0.87 | yes |
| usv_paper_ex1, ds=1 | 29.341 | 25.091 | 0.855 | 0.798 | 0.86 | yes |
| usv_paper_ex1, ds=2 | 31.193 | 27.062 | 0.868 | 0.811 | 0.83 | yes |
| usv_paper_ex1_pos, ds=0 | 35.232 | 30.32 | 0.861 | 0.876 | 0.87 | yes |
| usv_paper_ex1_pos, ds=1 | 38.566 | 33.507 | 0.869 | 0.867 | 0.85 | yes |
| usv_paper_ex1_pos, ds=2 | 42.589 | 36.601 | 0.859 | 0.871 | 0.82 | yes |
| usv_paper_ex1_alt4, ds=0 | 28.829 | 23.247 | 0.806 | 0.841 | 0.85 | yes |
| usv_paper_ex1_alt4, ds=1 | 31.745 | 24.992 | 0.787 | 0.882 | 0.82 | yes |
| usv_paper_ex1_alt4, ds=2 | 33.643 | 27.121 | 0.806 | 0.937 | 0.80 | yes |

What the search showed (coarse grids, 18 episodes each): ~85 % of the base's IAE_z is the
first 3 s (reaching from ~2-6 m / 1-2 rad); the base never saturates (|tau| < 1000 N of
2500), so the residual's 200 N / 50 N m is the limit: a high kp (the residual is essentially
bang-bang, -scale sign(R^T z), linear only for |z| < 0.02 m / 0.005 rad) is best (kp = 100:
0.90, 1000: 0.87, 1e4: 0.85 at ex1 ds=1). The base absorbs the correction once on its sliding
surface (its yaw effort drops by about what the residual adds), so the gain comes from the
reaching phase (and about half of the small steady error at ds=2). Positive kd (damping)
hurts (kp = 1000 at ex1 ds=1: kd = 0 / 1000 / 3000 give 0.87 / 0.90 / 0.99, CI 0.95 / 0.95 /
1.21); a NEGATIVE kd (switching on z - 0.3 zdot ~ z(t - 0.3 s), i.e. a delayed switch) keeps
IAE_z and lowers the CI by 10-25 %. Neither an
acceleration term (ka zddot from the measured a_i, a_j: ratio 0.92-0.97, CI up to 2.7x), a
multiple of u_base (ratio 0.96-1.0, CI 1.5x), nor an L1-greedy tanh(z/eps) shaping beat the
plain saturated PD. The same expert on the training scenario usv_train (random initial
states and disturbance scale, seeds 200000-200003): ratios 0.88, 0.81, 0.79, 0.83, CI 0.77-0.90.

It is a diagnostic and a behaviour-cloning target, not a shipped policy: it uses only the
observation, but its gains were picked by hand from a coarse grid.
"""

from __future__ import annotations

import argparse
import datetime
import time
from typing import Any

import gymnasium as gym
import numpy as np
from residual_bounds import compare  # scripts/residual_bounds.py, next to this script

import agents
import smc_gym  # noqa: F401 - registers the ids
from eval.acceptance import ACCEPTANCE_SETTINGS
from eval.episodes import episode_metrics
from eval.protocol import get_protocol
from smc_gym.registration import RESIDUAL_ENVS
from smc_gym.rollout import rollout
from smc_gym.scenarios import get_scenario
from train.warmstart import usv_pd_action

SEED = 200_000  # the paper seed of the shipped-policy evaluation; never a training seed
ENV_ID = "smc_gym/USVFormation-v0"
RES_ID = "smc_gym/USVFormationResidual-v0"
_, BASE, SCALE, PERIOD = RESIDUAL_ENVS[RES_ID]  # usv/asofntsmc, (200, 200, 50), 1

# One follower's observation (env card of smc_gym/envs/usv_formation.py): own eta (0-2),
# etadot (3-5), a (6-8), then D slots of 12 from 9: present, is_leader, w_ij, eta_j + E_ij (3),
# etadot_j (3), a_j (3); leader jerk (3), t (1): 13 + 12 D floats (37 for D = 2). The residual
# wrappers append u_base / tau_max (3): 16 + 12 D (40). Both lengths are accepted.


DEFAULT_PARAMS: dict[str, Any] = {
    "kp": (1.0e4, 1.0e4, 1.0e4),  # N/m, N/m, N m/rad on z (inertial frame, before R^T)
    "kd": (-3000.0, -3000.0, -1000.0),  # N s/m, N s/m, N m s/rad on zdot (negative: see doc)
    "scale": SCALE,  # residual scale (N, N, N m) of smc_gym/USVFormationResidual-v0
}


def usv_expert_action(obs: np.ndarray, params: dict | None = None) -> np.ndarray:
    """Residual action in [-1, 1]^3 of one follower: obs (n_obs,) -> (3,), or (n, n_obs) -> (n, 3).

    ``a = clip(-R(psi)^T (kp z + kd zdot) / scale, -1, 1)``, z and zdot the generalized
    formation error and its rate from the observation (:func:`train.warmstart.usv_pd_action`), R(psi) the
    body-to-inertial rotation (R^T f = [c f_x + s f_y, -s f_x + c f_y, f_psi]). Pure and
    stateless; ``params`` overrides :data:`DEFAULT_PARAMS` (kp, kd, scale: 3 each).
    """
    p = {**DEFAULT_PARAMS, **(params or {})}
    a = usv_pd_action(obs, p["kp"], p["kd"], p["scale"])  # the same function smc-train's warm start clones
    return a[0] if np.asarray(obs).ndim == 1 else a


class ScriptedResidual:
    """Stacked usv/asofntsmc + scale * usv_expert_action per follower, on the single-agent view.

    As ``agents.learned.ResidualPolicy`` on ``smc_gym/USVFormation-v0``: the base runs every
    control step on the stacked observation; every ``agent_period`` steps each follower's
    residual is computed from its own slice plus u_base / tau_max (the residual-env
    observation) and held; ``u = clip(u_base + scale a)``. Zero gains reproduce the base.
    """

    def __init__(self, env, params: dict | None = None) -> None:
        self.base = agents.make_policy(BASE, env)
        box = env.action_space
        self.low, self.high = box.low.astype(np.float64), box.high.astype(np.float64)
        self.n = env.unwrapped.n_followers
        self.params = {**DEFAULT_PARAMS, **(params or {})}
        self.scale = np.tile(np.asarray(self.params["scale"], dtype=np.float64), self.n)
        self.period = int(PERIOD)
        self.reset()

    def reset(self) -> None:
        self.base.reset()
        self.k, self.delta = 0, np.zeros_like(self.scale)

    def act(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        u = np.asarray(self.base.act(obs), dtype=np.float64)
        if self.k % self.period == 0:
            a_obs = np.concatenate([obs.reshape(self.n, -1), (u / self.high).reshape(self.n, -1)], axis=1)
            self.delta = self.scale * usv_expert_action(a_obs, self.params).reshape(-1)
        self.k += 1
        return np.clip(u + self.delta, self.low, self.high)


def score(setting: dict, policy_fn, seed: int = SEED) -> dict:
    """IAE_z, CI and the share of IAE_z in the first 3 s of one episode (as eval.acceptance.policy_episode)."""
    st = dict(setting)
    scenario = st.pop("scenario")
    env = gym.make(ENV_ID, scenario=scenario, disable_env_checker=True, **st)
    proto = get_protocol(ENV_ID)
    try:
        pol = policy_fn(env)
        keys = tuple(proto.info_keys) + (("formation_error",) if proto.error_source == "formation_error" else ())
        traj = rollout(env, pol, seed=int(seed), info_keys=keys)
        m = episode_metrics(traj, proto, env, get_scenario(scenario, proto.plant))
        dt = float(traj.dt)
        z = np.abs(np.asarray(traj.extras["formation_error"], dtype=np.float64)).reshape(len(traj.t), -1)[:-1]
        early = float(np.sum(z[: int(round(3.0 / dt))]) * dt)
    finally:
        env.close()
    return {"primary": float(m[proto.primary]), "ci": float(m["ci"]), "early": early}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kp", type=float, nargs=3, default=list(DEFAULT_PARAMS["kp"]), metavar=("KX", "KY", "KPSI"))
    ap.add_argument("--kd", type=float, nargs=3, default=list(DEFAULT_PARAMS["kd"]), metavar=("KX", "KY", "KPSI"))
    ap.add_argument("--scenarios", nargs="*", default=None, help="only these scenarios of the acceptance grid")
    ap.add_argument("--seed", type=int, default=SEED)
    args = ap.parse_args(argv)
    params = {"kp": tuple(args.kp), "kd": tuple(args.kd)}
    settings = [s for s in ACCEPTANCE_SETTINGS["usv"] if not args.scenarios or s["scenario"] in args.scenarios]
    t0 = time.perf_counter()
    print(f"\n## usv ({datetime.date.today()}): base {BASE}, residual scale {SCALE}, agent_period {PERIOD}, "
          f"kp {params['kp']}, kd {params['kd']}, seed {args.seed}")
    print("| setting | base IAE_z | residual IAE_z | ratio | CI ratio | base IAE_z share t < 3 s | passes (<= 0.9, CI <= 1.2) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | --- |")
    worst, n_pass = 0.0, 0
    for st in settings:
        b = score(st, lambda env: agents.make_policy(BASE, env), args.seed)
        r = score(st, lambda env: ScriptedResidual(env, params), args.seed)
        ratio, ci, ok, desc = compare(b, r, st)
        n_pass += ok
        worst = max(worst, ratio)
        print(f"| {desc} | {b['primary']:.5g} | {r['primary']:.5g} | {ratio:.3f} | {ci:.3f} | "
              f"{b['early'] / b['primary']:.2f} | {'yes' if ok else 'no'} |")
    print(f"\nusv: {n_pass}/{len(settings)} settings pass; worst IAE_z ratio {worst:.3f}; {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
