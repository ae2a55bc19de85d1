"""Run a policy in an env and return a typed trajectory record (python-control TimeResponseData style)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Trajectory:
    """One episode, sampled at the control period.

    Times are t_0 .. t_K (K steps). ``states``, ``references``, ``observations`` and
    ``disturbances`` are taken at those instants (row k at t_k: row 0 from ``reset``);
    ``actions`` (the policy's output) and ``controls`` (``info["control"]``, the physical
    control applied over [t_k, t_(k+1))) and ``rewards`` have K rows.
    """

    t: np.ndarray
    states: np.ndarray
    references: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    controls: np.ndarray
    rewards: np.ndarray
    disturbances: np.ndarray
    terminated: bool
    truncated: bool
    diverged: bool
    dt: float
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.actions.shape[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _act(policy: Any, obs: np.ndarray) -> np.ndarray:
    if hasattr(policy, "act"):
        return policy.act(obs)
    if hasattr(policy, "predict"):  # an SB3 model
        a, _ = policy.predict(obs, deterministic=True)
        return a
    return policy(obs)


def rollout(
    env: Any,
    policy: Any,
    seed: int | None = None,
    max_steps: int | None = None,
    info_keys: tuple[str, ...] = (),
) -> Trajectory:
    """Run ``policy`` (``act(obs)``, an SB3 model, or a callable) for one episode of ``env``.

    The policy is ``reset()`` before the episode. ``info_keys`` names extra info entries to
    record (stacked per step into ``extras``, row 0 from reset).
    """
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    t, xs, refs, obss, dists = [info["t"]], [info["state"]], [info["reference"]], [obs], [info["disturbance"]]
    extras = {k: [np.asarray(info[k])] for k in info_keys}
    acts, ctrls, rews = [], [], []
    terminated = truncated = diverged = False
    k = 0
    while True:
        a = _act(policy, obs)
        obs, r, terminated, truncated, info = env.step(a)
        acts.append(np.asarray(a, dtype=np.float64))
        ctrls.append(info["control"])
        rews.append(r)
        t.append(info["t"])
        xs.append(info["state"])
        refs.append(info["reference"])
        obss.append(obs)
        dists.append(info["disturbance"])
        for kk in info_keys:
            extras[kk].append(np.asarray(info[kk]))
        diverged = bool(info.get("diverged", False))
        k += 1
        if terminated or truncated or (max_steps is not None and k >= max_steps):
            break
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    return Trajectory(
        t=np.asarray(t, dtype=np.float64),
        states=np.asarray(xs),
        references=np.asarray(refs),
        observations=np.asarray(obss),
        actions=np.asarray(acts),
        controls=np.asarray(ctrls),
        rewards=np.asarray(rews, dtype=np.float64),
        disturbances=np.asarray(dists),
        terminated=bool(terminated),
        truncated=bool(truncated),
        diverged=diverged,
        dt=float(getattr(base, "dt", np.nan)),
        extras={k: np.asarray(v) for k, v in extras.items()},
    )


def run_batched(venv: Any, policy: Any, steps: int, seed: int | None = None) -> dict[str, np.ndarray]:
    """Drive a vector env with a batched policy for ``steps`` steps (NEXT_STEP autoreset).

    Envs that ended at the previous step are reset by the vector env at this step; the
    policy's internal states of those envs are reset before it acts on their first
    observation. Returns stacked ``obs`` (steps+1, N, .), ``actions``, ``rewards``,
    ``terminated``, ``truncated``.
    """
    obs, _ = venv.reset(seed=seed)
    policy.reset()
    done = np.zeros(venv.num_envs, dtype=bool)
    rec: dict[str, list] = {"obs": [obs], "actions": [], "rewards": [], "terminated": [], "truncated": []}
    for _ in range(steps):
        a = policy.act(obs)
        obs, r, te, tr, _ = venv.step(a)
        if done.any():  # these envs were reset by this step: their policy state starts anew
            policy.reset(np.flatnonzero(done))
        done = te | tr
        rec["obs"].append(obs)
        rec["actions"].append(a)
        rec["rewards"].append(r)
        rec["terminated"].append(te)
        rec["truncated"].append(tr)
    return {k: np.asarray(v) for k, v in rec.items()}
