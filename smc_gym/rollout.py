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
